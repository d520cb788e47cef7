"""Observed order in time of each scheme: fixed resolution, fixed steps halving, each run
against a reference run of the same scheme at a much smaller step.

    python benchmarks/temporal_order.py --case taylor-green --json
    python benchmarks/temporal_order.py --case square-drop --scheme ipc2 --json

``taylor-green`` (nx = 50, dt = 0.01 ... 0.00125, reference 0.00015625, t = 0.5): the
velocity L1 difference to the reference, ``mean |v - v_ref| / mean |v_ref|``, two ways:
particle by particle (``particle``), and between the two velocity fields (``field``: a
least-squares Fourier fit of each run's particle velocities, modes up to 2 per axis,
compared on a 64 x 64 grid). ``--floor`` also runs a step 0.8 % off the reference's: the
difference between two runs whose time error is negligible, i.e. what the particles'
rearrangement alone puts between two runs (the noise floor of the measure).

``square-drop`` (nx = 40, dt = 0.002 ... 0.00025, reference 0.00003125, t to one
capillary time t_c): the shape's relaxation recorded every t_c / 40, as the spread of the
outline radius (``outline_radius_cv``, std/mean of R(theta) over 36 sectors), as the
interface length (``surface_energy / gamma``) and as the drop's fourth angular moment
(``mode4``, the square's own mode, an integral over the drop's particles); the difference
is the mean absolute deviation of the series from the reference's, relative to the
series' own change. (The second-moment deformation ``(A - B)/(A + B)`` stays at 1e-11: a
square's moments are those of a circle.)

Prints per scheme the differences, the orders between consecutive steps and their
least-squares slope; wall times are on whatever load the machine has (given beside).

``--shifting`` (taylor-green) sets the shifting law, as ``exact_projection.py
--shifting`` does (``xu``, the case's; ``xu-taper``, ``xu-taper-nocap``, ``fickian``);
``--exact-projection`` makes that script's exact projection (coarse pressure on a grid of
2 dx, LSQR) a scheme of the study, ``--scheme ipc2-exact``, with ``--shift-limiter``.

``--sensitivity EPS ...`` (taylor-green) measures how fast the particles forget a
perturbation: two runs at the finest step, one of them with the step multiplied by
``1 + EPS``, compared particle by particle and as fields at ten times up to t = 0.5
(``sensitivity``: one row per EPS), with the e-folding rate of the particle difference
between the first time and the time it stops growing. A perturbation that grows by many
orders of magnitude before t = 0.5 sets a floor under any step study: a time error is a
perturbation too.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

CASES = {
    "taylor-green": {"nx": 50, "dts": [0.01, 0.005, 0.0025, 0.00125], "ref": 0.00015625},
    "square-drop": {"nx": 40, "dts": [0.002, 0.001, 0.0005, 0.00025], "ref": 0.00003125},
}


def fourier_grid(x, v, modes=2, n=64, length=1.0):
    """The velocity field of the particles ``(x, v)``, fitted by least squares with the
    periodic modes ``|k| <= modes`` per axis, on an ``n x n`` grid."""
    k = np.arange(-modes, modes + 1)
    kx, ky = (a.ravel() for a in np.meshgrid(k, k, indexing="ij"))
    w = 2j * np.pi / length
    basis = np.exp(w * (np.outer(x[:, 0], kx) + np.outer(x[:, 1], ky)))
    c, *_ = np.linalg.lstsq(basis, v.astype(complex), rcond=None)
    g = (np.arange(n) + 0.5) * length / n
    gx, gy = (a.ravel() for a in np.meshgrid(g, g, indexing="ij"))
    return (np.exp(w * (np.outer(gx, kx) + np.outer(gy, ky))) @ c).real


def mode4(ds, phase=1):
    """The drop's fourth angular moment at each record, ``sum r^4 cos 4 theta / sum r^4``
    over its particles about their centroid (theta from the x axis): the square's mode,
    an integral over the drop like the second moments, so the particles that cross the
    outline move it little (the radius spread takes every sector's outermost particle)."""
    inside = ds.phase.values == phase
    x = ds.position.values[:, inside, :]
    d = x - x.mean(axis=1, keepdims=True)
    r2 = (d ** 2).sum(axis=2)
    theta = np.arctan2(d[..., 1], d[..., 0])
    return (r2 ** 2 * np.cos(4.0 * theta)).sum(axis=1) / (r2 ** 2).sum(axis=1)


def l1(a, b):
    return float(np.mean(np.linalg.norm(a - b, axis=1)) / np.mean(np.linalg.norm(b, axis=1)))


def _exact_projection():
    """benchmarks/exact_projection.py, imported from beside this script."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    try:
        import exact_projection
    finally:
        sys.path.pop(0)
    return exact_projection


def run(case, scheme, nx, dt, shifting=None):
    """One run with the fixed step ``dt``: what the case's measure needs, and the wall
    time; ``shifting``: a key of ``exact_projection.SHIFTING`` (None: the case's)."""
    from sphframe import Simulation, cases
    from sphframe.plugins import Shifting

    c = cases.get(case)
    sc = (c.scene(nx) if shifting is None else
          c.scene(nx, shifting=Shifting(**_exact_projection().SHIFTING[shifting])))
    sc.dt_fixed = dt
    sim = Simulation(sc, threads=1, scheme=scheme)
    t0 = time.perf_counter()
    if case == "taylor-green":
        while sim.state.t < 0.5 * (1 - 1e-12):
            sim.step(0.5)
        out = (sim.state.fluid_by_id("x"), sim.state.fluid_by_id("v"))
    else:
        t_c = float(np.sqrt(sc.meta["rho"] * sc.meta["r"] ** 3 / sc.meta["gamma"]))
        ds = sim.run(t_c, t_c / 40)
        out = {k: ds[k].values[1:] for k in ("outline_radius_cv", "surface_energy")}
        out["mode4"] = mode4(ds)[1:]
    return out, sim.state.step, time.perf_counter() - t0


def sensitivity(scheme, nx, dt, eps, times):
    """Particle and field differences between a run at ``dt`` and one at ``dt (1 + eps)``
    at each of ``times`` (taylor-green), and the e-folding rate of the particle one."""
    from sphframe import Simulation, cases

    def states(step):
        sc = cases.get("taylor-green").scene(nx)
        sc.dt_fixed = step
        sim = Simulation(sc, threads=1, scheme=scheme)
        out = []
        for t in times:
            while sim.state.t < t * (1 - 1e-12):
                sim.step(t)
            out.append((sim.state.fluid_by_id("x"), sim.state.fluid_by_id("v")))
        return out

    a, b = states(dt), states(dt * (1 + eps))
    part = [l1(vb, va) for (_, va), (_, vb) in zip(a, b, strict=True)]
    field = [l1(fourier_grid(xb, vb), fourier_grid(xa, va))
             for (xa, va), (xb, vb) in zip(a, b, strict=True)]
    # the growth rate up to the largest difference (after it the difference saturates)
    k = int(np.argmax(part))
    rate = (float(np.log(part[k] / part[0]) / (times[k] - times[0]))
            if k > 0 and part[0] > 0 else float("nan"))
    return {"eps": eps, "dt": dt, "times": list(times),
            "particle": [float(f"{e:.4g}") for e in part],
            "field": [float(f"{e:.4g}") for e in field],
            "growth_rate_per_s": round(rate, 2)}


def differences(case, runs, ref):
    if case == "taylor-green":
        xr, vr = ref
        gr = fourier_grid(xr, vr)
        return {"particle": [l1(v, vr) for _, v in runs],
                "field": [l1(fourier_grid(x, v), gr) for x, v in runs]}
    return {k: [float(np.mean(np.abs(d[k] - ref[k])) / np.ptp(ref[k])) for d in runs]
            for k in ref}


def orders(errs, dts):
    pairs = [float(np.log(errs[k] / errs[k + 1]) / np.log(dts[k] / dts[k + 1]))
             for k in range(len(errs) - 1)]
    slope = float(np.polyfit(np.log(dts), np.log(errs), 1)[0])
    return pairs, slope


def main(argv=None):
    p = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    p.add_argument("--case", default="taylor-green", choices=sorted(CASES))
    p.add_argument("--scheme", nargs="+", default=["balanced", "ipc2"])
    p.add_argument("--nx", type=int, default=None, help="resolution (default the case's)")
    p.add_argument("--dt", type=float, nargs="+", default=None, help="the steps (s)")
    p.add_argument("--ref", type=float, default=None, help="the reference's step (s)")
    p.add_argument("--floor", action="store_true",
                   help="also run a step 0.8 %% off the reference's (the noise floor)")
    p.add_argument("--sensitivity", type=float, nargs="+", default=None, metavar="EPS",
                   help="taylor-green: instead of the study, the growth of a relative "
                        "perturbation EPS of the finest step (e.g. 1e-10 1e-3)")
    p.add_argument("--shifting", default=None, choices=sorted(_exact_projection().SHIFTING),
                   help="taylor-green: the shifting law (default the case's, xu)")
    p.add_argument("--exact-projection", action="store_true",
                   help="register exact_projection.py's scheme as --scheme ipc2-exact")
    p.add_argument("--shift-limiter", default="auto",
                   help="ipc2-exact's shift rule (exact_projection.py --shift-limiter)")
    p.add_argument("--json", action="store_true", help="JSON lines only")
    args = p.parse_args(argv)
    import numba

    from sphframe import cases, schemes
    from sphframe.scene import check_number

    cfg = dict(CASES[args.case])
    try:
        if args.shifting is not None and args.case != "taylor-green":
            raise ValueError("--shifting is a taylor-green option")
        if args.exact_projection:
            if args.case != "taylor-green":
                raise ValueError("--exact-projection runs taylor-green only (doubly "
                                 "periodic, single phase)")
            _exact_projection().register(1e-2, None, "consistent", 2, "lsqr",
                                         args.shift_limiter)
        elif args.shift_limiter != "auto":
            raise ValueError("--shift-limiter is the rule of --exact-projection's scheme")
        for s in args.scheme:
            schemes.check_name(s, "temporal_order: --scheme")
        if args.nx is not None:
            cfg["nx"] = cases.get(args.case).check_nx(args.nx)
        if args.dt is not None:
            cfg["dts"] = [check_number("temporal_order", "--dt", d, lo=0.0, lo_open=True)
                          for d in args.dt]
        if args.ref is not None:
            cfg["ref"] = check_number("temporal_order", "--ref", args.ref, lo=0.0,
                                      lo_open=True)
        if args.sensitivity is not None:
            if args.case != "taylor-green":
                raise ValueError("--sensitivity is measured on taylor-green only")
            for e in args.sensitivity:
                check_number("temporal_order", "--sensitivity", e, lo=0.0, lo_open=True,
                             hi=0.1)
    except ValueError as exc:
        p.error(str(exc))
    numba.set_num_threads(1)
    if args.sensitivity is not None:
        times = [0.05 * k for k in range(1, 11)]
        for scheme in args.scheme:
            for eps in args.sensitivity:
                out = {"case": args.case, "scheme": scheme, "nx": cfg["nx"],
                       "sensitivity": sensitivity(scheme, cfg["nx"], cfg["dts"][-1], eps,
                                                  times),
                       "load": round(os.getloadavg()[0], 2)}
                print(json.dumps(out) if args.json else
                      "\n".join(f"{k}: {v}" for k, v in out.items()), flush=True)
        return 0
    for scheme in args.scheme:
        ref, ref_steps, ref_wall = run(args.case, scheme, cfg["nx"], cfg["ref"],
                                       args.shifting)
        res = [run(args.case, scheme, cfg["nx"], dt, args.shifting) for dt in cfg["dts"]]
        diff = differences(args.case, [r[0] for r in res], ref)
        out = {"case": args.case, "scheme": scheme, "nx": cfg["nx"], "dts": cfg["dts"],
               "shifting": args.shifting or "case", "shift_limiter": args.shift_limiter,
               "ref_dt": cfg["ref"], "steps": [r[1] for r in res], "ref_steps": ref_steps,
               "wall_s": [round(r[2], 3) for r in res], "ref_wall_s": round(ref_wall, 2)}
        for name, errs in diff.items():
            pairs, slope = orders(errs, cfg["dts"])
            out[name] = [float(f"{e:.4g}") for e in errs]
            out[f"{name}_orders"] = [round(o, 2) for o in pairs]
            out[f"{name}_slope"] = round(slope, 2)
        if args.floor:
            fl, _, _ = run(args.case, scheme, cfg["nx"], cfg["ref"] * 1.008, args.shifting)
            for name, errs in differences(args.case, [fl], ref).items():
                out[f"{name}_floor"] = float(f"{errs[0]:.4g}")
        out["load"] = round(os.getloadavg()[0], 2)
        print(json.dumps(out) if args.json else
              "\n".join(f"{k}: {v}" for k, v in out.items()), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
