"""Accuracy against cost: run a case at several resolutions, tabulate error and wall time."""

from __future__ import annotations

import csv

import numpy as np
import xarray as xr

from .convergence import convergence_columns
from .provenance import study_attrs


def warm_up(case, nx, threads, params, schemes=(None,)) -> None:
    """Three recorded steps of ``case`` at ``nx`` for each scheme, untimed and written to
    a temporary history: the first run of a process would otherwise pay, in its wall
    time, for loading the compiled kernels, the first AMG setup and the history writer's
    imports (measured: couette nx = 10 took 0.90 s first and 0.41 s after nx = 20), and
    the coarsest resolution would look dearer than the next."""
    import os
    import tempfile

    from .integrator import Simulation

    for scheme in schemes:
        sim = Simulation(case.scene(nx, **params), threads=threads, scheme=scheme)
        sim.step()
        fd, tmp = tempfile.mkstemp(suffix=".nc", prefix="sphframe-warm-up-")
        os.close(fd)
        try:
            sim.run(sim.state.t + 2.0 * sim.state.dt, sim.state.dt, out=tmp,
                    progress=False)
        finally:
            os.remove(tmp)


def resolutions(case, nxs) -> list[int]:
    """``nxs`` checked against ``case``'s range, each once (a study's resolutions)."""
    nxs = [case.check_nx(nx) for nx in nxs]
    if len(set(nxs)) != len(nxs):
        raise ValueError(f"accuracy: nx {nxs} repeats a resolution (each is run once)")
    return nxs


def accuracy_table(case, nxs, prefix, threads=None, params=None, echo=None,
                   keep_histories=False) -> dict:
    """Run ``case`` at each ``nx``; write ``prefix``.csv/.nc (and .png with matplotlib);
    with ``keep_histories`` also each run's history as ``prefix-nxN.nc``.

    Columns: nx, particles, steps, wall time, time per particle-step, the case's error
    (``rel_error``) and the observed convergence order between consecutive resolutions;
    then for every metric of the case's validation table (:mod:`sphframe.convergence`)
    its value, reference, error, order against the reference and, from the third
    resolution on, self-convergence order and Richardson estimate. The returned dict
    holds ``rows``, ``metrics`` (their names) and ``png``.
    """
    rows = []
    params = {**getattr(case, "accuracy_params", {}), **(params or {})}
    nxs = resolutions(case, nxs)                     # bad input named before any run
    warm_up(case, min(nxs), threads, params)
    for nx in nxs:
        out = f"{prefix}-nx{nx}.nc" if keep_histories else None
        r = case.validate(nx, out=out, threads=threads, **params)
        d = r.to_dict()
        d["us_per_particle_step"] = 1e6 * r.wall_s / max(r.n_particles * r.n_steps, 1)
        rows.append(d)
        if echo:
            echo(r.to_json())
    for k, d in enumerate(rows):
        if k == 0 or rows[k - 1]["rel_error"] <= 0 or d["rel_error"] <= 0:
            d["order"] = float("nan")
        else:
            d["order"] = float(np.log(rows[k - 1]["rel_error"] / d["rel_error"])
                               / np.log(d["nx"] / rows[k - 1]["nx"]))
    cols = ["case", "nx", "n_particles", "n_steps", "wall_s", "us_per_particle_step",
            "metric", "value", "reference", "rel_error", "order", "passed"]
    metrics, conv = convergence_columns(rows)
    cols += [c for c in conv if c not in cols]
    extra = sorted({k for d in rows for k, v in d.items()
                    if k not in cols and isinstance(v, (int, float, bool))})
    with open(f"{prefix}.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols + extra, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    ds = xr.Dataset(
        {c: ("nx", np.array([np.nan if d.get(c) is None else d[c] for d in rows],
                            dtype=float))
         for c in ["n_particles", "n_steps", "wall_s", "us_per_particle_step", "value",
                   "rel_error", "order", *conv, *extra]},
        coords={"nx": np.array([d["nx"] for d in rows])},
        attrs={"case": case.name, "metric": case.metric, "Conventions": "CF-1.8",
               **study_attrs()})
    ds["wall_s"].attrs.update(units="s", long_name="wall-clock time of the run")
    ds["rel_error"].attrs.update(units="1", long_name=case.metric)
    ds["nx"].attrs.update(units="1", long_name="resolution: the case's nx (particles across)")
    described = {"n_particles": ("1", "fluid particles"), "n_steps": ("1", "time steps"),
                 "us_per_particle_step": ("us", "wall time per particle and step"),
                 "order": ("1", "observed order of convergence of rel_error between this "
                                "resolution and the one before")}
    for name, (units, long_name) in described.items():
        ds[name].attrs.setdefault("units", units)
        ds[name].attrs.setdefault("long_name", long_name)
    ds["value"].attrs.setdefault("long_name", f"the measured value of: {case.metric}")
    # the per-metric columns of convergence_columns: what each one is, and the error's
    # and orders' units (the values keep the metric's own, which the case does not state)
    kinds = {"_reference": ("the reference value of", None),
             "_error": ("the error against the reference of", "1"),
             "_order": ("observed order of convergence, against the reference, of", "1"),
             "_self_order": ("self-convergence order (three resolutions) of", "1"),
             "_richardson": ("Richardson estimate of the converged value of", None)}
    for m in metrics:
        if m in ds:
            ds[m].attrs.setdefault("long_name", f"metric {m} (the case's measure)")
        for suffix, (text, units) in kinds.items():
            if m + suffix in ds:
                ds[m + suffix].attrs.setdefault("long_name", f"{text} metric {m}")
                if units is not None:
                    ds[m + suffix].attrs.setdefault("units", units)
    known = {"cfl": ("1", "Courant number of the run"),
             "sane": ("1", "1 if the run's sanity checks held (finite values, volume kept)"),
             "steady": ("1", "1 if the metric was steady over the last records"),
             "passed": ("1", "1 if the verdict was a pass (cases with a reference)"),
             "tolerance": ("1", "the validation table's tolerance on rel_error")}
    for name, (units, long_name) in known.items():
        if name in ds:
            ds[name].attrs.setdefault("units", units)
            ds[name].attrs.setdefault("long_name", long_name)
    for name in ds.data_vars:                      # the case's extra columns: named at least
        ds[name].attrs.setdefault("long_name", name.replace("_", " "))
    ds.to_netcdf(f"{prefix}.nc")
    out = {"rows": rows, "png": None, "metrics": metrics}
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return out
    fig, ax = plt.subplots(figsize=(5, 4))
    ax.loglog([d["wall_s"] for d in rows], [max(d["rel_error"], 1e-16) for d in rows], "o-")
    for d in rows:
        ax.annotate(f"nx={d['nx']}", (d["wall_s"], max(d["rel_error"], 1e-16)),
                    textcoords="offset points", xytext=(4, 4), fontsize=8)
    ax.set_xlabel("wall time (s)")
    ax.set_ylabel(f"relative error: {case.metric}")
    ax.set_title(f"{case.name}: accuracy against cost")
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(f"{prefix}.png", dpi=120)
    plt.close(fig)
    out["png"] = f"{prefix}.png"
    return out
