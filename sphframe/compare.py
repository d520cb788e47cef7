"""Accuracy against cost, scheme against scheme (``sphframe accuracy CASE --scheme A B``).

For each scheme (and each Courant number given) the case runs at every resolution
("space" rows: error, wall time and the observed order between consecutive resolutions);
then at one resolution with fixed steps halving from the scheme's own mean step ("time"
rows). The observed order in time comes from the metric's successive differences,
``log2(|m(dt) - m(dt/2)| / |m(dt/2) - m(dt/4)|)``, which needs no reference solution
(and beside it, when the case has a reference, the order of the error against it, which
stalls once the spatial error dominates). Writes ``PREFIX.csv`` and, with matplotlib,
``PREFIX.png``: error against the run's process CPU time (one thread; on a shared
machine steadier than the wall time, which the CSV holds too), one line per scheme (and
Courant number).
"""

from __future__ import annotations

import csv
import math

import numpy as np

from .accuracy import resolutions, warm_up

COLUMNS = ["case", "kind", "scheme", "cfl", "dt_fixed", "nx", "n_particles", "n_steps",
           "wall_s", "cpu_s", "value", "reference", "rel_error", "order", "order_vs_reference",
           "passed", "diverged"]


def _order(a, b, ratio):
    if not (a > 0 and b > 0 and math.isfinite(a) and math.isfinite(b)):
        return float("nan")
    return float(np.log(a / b) / np.log(ratio))


def _validate(case, nx, kind, scheme, cfl, dt_fixed, threads, params):
    """One run as a row; a run a guard stops is a row too (error NaN, ``diverged`` set)."""
    import time

    from .guards import SimulationDiverged

    c0 = time.process_time()
    try:
        r = case.validate(nx, threads=threads, scheme=scheme, cfl=cfl, dt_fixed=dt_fixed,
                          **params)
    except SimulationDiverged as exc:
        from .schemes import DEFAULT

        nan = float("nan")
        return {"case": case.name, "kind": kind, "scheme": scheme or DEFAULT, "cfl": cfl,
                "dt_fixed": dt_fixed, "nx": nx, "n_particles": 0, "n_steps": exc.step,
                "wall_s": nan, "cpu_s": nan, "value": nan, "reference": nan, "rel_error": nan,
                "order": nan, "order_vs_reference": nan, "passed": False,
                "diverged": str(exc).split(". Likely")[0]}
    row = _row(kind, r, r.extra["scheme"], None if kind == "time" else r.extra["cfl"],
               dt_fixed)
    row["cpu_s"] = round(time.process_time() - c0, 3)
    return row


def _row(kind, r, scheme, cfl, dt_fixed):
    d = r.to_dict()
    return {"case": r.case, "kind": kind, "scheme": scheme, "cfl": cfl, "dt_fixed": dt_fixed,
            "nx": r.nx, "n_particles": r.n_particles, "n_steps": r.n_steps,
            "wall_s": r.wall_s, "cpu_s": float("nan"), "value": r.value, "reference": r.reference,
            "rel_error": r.rel_error, "order": float("nan"),
            "order_vs_reference": float("nan"), "passed": d["passed"], "diverged": ""}


def compare_schemes(case, schemes, nxs, prefix, cfls=None, time_nx=None, time_levels=3,
                    threads=None, params=None, echo=None) -> dict:
    """Run ``case`` for each scheme over ``nxs`` (and each of ``cfls``), then at
    ``time_nx`` (default the coarsest) with ``time_levels`` fixed steps halving from the
    scheme's mean step there (0: no time rows). Returns ``{"rows", "png"}``."""
    from .schemes import check_name

    schemes = [check_name(s, "accuracy: scheme") for s in schemes] or [None]
    cfls = list(cfls) if cfls else [None]
    if time_levels not in (0,) and time_levels < 3:
        raise ValueError(f"accuracy: time_levels = {time_levels} must be 0 or >= 3 (three "
                         f"steps give one observed order)")
    params = {**getattr(case, "accuracy_params", {}), **(params or {})}
    say = echo or (lambda s: None)
    nxs = resolutions(case, nxs)                     # bad input named before any run
    time_nx = nxs[0] if time_nx is None else case.check_nx(time_nx)
    warm_up(case, min(nxs), threads, params, schemes)     # untimed: kernels, AMG, writer
    rows = []
    for scheme in schemes:
        for cfl in cfls:
            line = []
            for nx in nxs:
                row = _validate(case, nx, "space", scheme, cfl, None, threads, params)
                if row["cfl"] is None:
                    row["cfl"] = cfl if cfl is not None else case.scene(nx, **params).cfl
                if line:
                    row["order"] = _order(line[-1]["rel_error"], row["rel_error"],
                                          nx / line[-1]["nx"])
                line.append(row)
                say(_text(row))
            rows += line
        if not time_levels:
            continue
        base = next((q for q in rows if q["kind"] == "space" and q["nx"] == time_nx
                     and q["scheme"] == (scheme or q["scheme"])), None)
        if base is None:
            base = _validate(case, time_nx, "space", scheme, cfls[0], None, threads, params)
        if not np.isfinite(base["rel_error"]):
            continue                                # no step to start the study from
        sim_t = case.t_end(case.scene(time_nx, **params))
        dt0 = float(f"{sim_t / max(base['n_steps'], 1):.3g}")
        line = []
        for k in range(time_levels):
            dt = dt0 / 2**k
            row = _validate(case, time_nx, "time", scheme, None, dt, threads, params)
            line.append(row)
            if len(line) >= 2:
                row["order_vs_reference"] = _order(line[-2]["rel_error"], row["rel_error"], 2)
            if len(line) >= 3:
                a = abs(line[-3]["value"] - line[-2]["value"])
                b = abs(line[-2]["value"] - row["value"])
                row["order"] = _order(a, b, 2)
            say(_text(row))
        rows += line
    with open(f"{prefix}.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    return {"rows": rows, "png": _plot(case, rows, prefix)}


def _text(row) -> str:
    step = (f"dt {row['dt_fixed']:.3g}" if row["kind"] == "time"
            else f"cfl {row['cfl']:.3g}")
    if row.get("diverged"):
        return (f"{row['case']} {row['scheme']:9s} {row['kind']:5s} nx {row['nx']:4d} "
                f"{step:11s} stopped: {row['diverged']}")
    return (f"{row['case']} {row['scheme']:9s} {row['kind']:5s} nx {row['nx']:4d} {step:11s} "
            f"steps {row['n_steps']:6d} wall {row['wall_s']:8.2f} s cpu {row['cpu_s']:8.2f} s"
            f"  value {row['value']:.5g}"
            f"  error {row['rel_error']:.3e}  order {row['order']:5.2f}"
            + (f"  (vs reference {row['order_vs_reference']:5.2f})"
               if row["kind"] == "time" else ""))


def _plot(case, rows, prefix):
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    fig, ax = plt.subplots(figsize=(6.5, 4.8))
    keys = []
    for q in rows:
        k = (q["kind"], q["scheme"], q["cfl"] if q["kind"] == "space" else None)
        if k not in keys:
            keys.append(k)
    colours = {}
    for kind, scheme, cfl in keys:
        sel = [q for q in rows if q["kind"] == kind and q["scheme"] == scheme
               and (kind == "time" or q["cfl"] == cfl) and np.isfinite(q["rel_error"])]
        if not sel:
            continue
        x = [q["cpu_s"] for q in sel]
        y = [max(q["rel_error"], 1e-16) for q in sel]
        label = (f"{scheme}: nx {', '.join(str(q['nx']) for q in sel)} (CFL {cfl:g})"
                 if kind == "space" else
                 f"{scheme}: dt halving at nx {sel[0]['nx']}")
        colour = colours.setdefault(scheme, f"C{len(colours)}")
        ax.loglog(x, y, "o-" if kind == "space" else "s--", color=colour, label=label,
                  alpha=1.0 if kind == "space" else 0.6)
    ax.set_xlabel("CPU time of the run, one thread (s)")
    ax.set_ylabel(f"relative error: {case.metric}")
    ax.set_title(f"{case.name}: accuracy against cost, by scheme")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(f"{prefix}.png", dpi=120)
    plt.close(fig)
    return f"{prefix}.png"
