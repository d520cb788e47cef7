"""Throughput of the ISPH step: particle-steps per second, the time split, memory, start-up.

    python benchmarks/throughput.py                      # Taylor-Green nx 50 100 200 400
    python benchmarks/throughput.py --case taylor-green --nx 50 --threads 1 --json
    python benchmarks/throughput.py --case laplace       # Laplace drop 100x100, 200x200
    python benchmarks/throughput.py --case taylor-green --nx 50 --t-end 0.5   # L1 at t=0.5
    python benchmarks/throughput.py --nx 50 --startup    # + first-run compile, cached start

Each configuration runs in a fresh subprocess (so its peak memory is its own): the scene
is built, warmed up (numba compilation and the first AMG setup are not timed), then
advanced ``--steps`` steps, or to ``--t-end``. Reported per configuration:

* ``wall_s`` and ``cpu_s`` (process CPU time; on a shared machine the CPU time is the
  steadier figure) of the timed steps, ``particle_steps_per_s`` from ``wall_s`` and
  ``particle_steps_per_cpu_s`` from ``cpu_s``;
* ``ms_per_step`` (wall time; CPU time with ``--cpu-clock``): the run loop's phases
  (``Simulation.timers``: neighbours = candidate search + pair refresh, geometry,
  auxiliary, forces, predictor (dt, v*, shifting, x*), PPE assembly, PPE solve (which
  includes volume relaxation and AMG setups), update; ``other`` is the rest of the loop);
* ``ms_per_step_hooks``: every plugin hook implementation, timed on its own
  (``plugin.hook``), so a new plugin (an EHD solve, say) shows up by itself;
* ``ppe``: iterations per solve, AMG setups and their time;
* ``io_ms_per_record``: writing one history record of this scene (netCDF4);
* peak RSS, and RSS above the imported-but-empty process per particle;
* with ``--startup``: ``first_run_s`` (fresh numba cache: import, compile, build, one
  step) and ``cached_start_s`` (same with the cache from that run).

The Taylor-Green rows carry ``l1_error``, the L1 velocity-magnitude error (PySPH's
definition, as the case's metric) at the time reached, ``t``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time

PHASES = ["neighbours", "geometry", "auxiliary", "forces", "predictor", "ppe_assemble",
          "ppe_solve", "volume_relaxation", "update", "other"]


def _rss_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _time_hooks(sim):
    """Wrap every plugin hook implementation with a timer; returns the totals dict."""
    totals = {}
    for name in dir(sim.pm.hook):
        if not name.startswith("sph_"):
            continue
        caller = getattr(sim.pm.hook, name)
        for impl in caller.get_hookimpls():
            plugin = sim.pm.get_name(impl.plugin) or type(impl.plugin).__name__
            if plugin.startswith("_") or type(impl.plugin).__name__ == "_Core":
                continue
            key = f"{getattr(impl.plugin, 'name', plugin)}.{name[4:]}"
            fn = impl.function

            def timed(*a, _fn=fn, _key=key, **k):
                t0 = time.perf_counter()
                try:
                    return _fn(*a, **k)
                finally:
                    totals[_key] = totals.get(_key, 0.0) + time.perf_counter() - t0

            impl.function = timed
    return totals


_wall = time.perf_counter


def run_one(case_name, nx, steps, threads, t_end=None, warmup=3, cpu_clock=False, cfl=None,
            scheme=None, dt_scale=None):
    """One configuration in this process; returns the result dict. ``cfl`` overrides the
    scene's Courant number (the Taylor-Green error at CFL 0.25 is the time stepping's);
    ``scheme`` names the time-stepping scheme (default the case's)."""
    if cpu_clock:
        # every timer of the framework (time.perf_counter) then reads process CPU time
        time.perf_counter = time.process_time
    import numba
    import numpy as np

    from sphframe import Simulation, cases
    from sphframe.history import HistoryWriter

    numba.set_num_threads(threads)
    case = cases.get(case_name)
    scene = case.scene(nx)
    if cfl is not None:
        scene.cfl = float(cfl)
    if dt_scale is not None:
        scene.dt_scale = float(dt_scale)
    rss_import = _rss_mb()
    t0 = time.perf_counter()
    sim = Simulation(scene, threads=threads, scheme=scheme)
    build_s = time.perf_counter() - t0
    st = sim.state
    if t_end is None:
        for _ in range(warmup):
            sim.step()
    hook_totals = _time_hooks(sim)
    for k in sim.timers:
        sim.timers[k] = 0.0
    for k in ("setup_s", "solve_s", "iterations", "solves", "rebuilds"):
        sim.ppe.stats[k] = 0
    hook_totals.clear()
    n_steps = 0
    builds0 = sim.nbrs.n_builds
    t0, c0 = _wall(), time.process_time()
    if t_end is None:
        for _ in range(steps):
            sim.step()
        n_steps = steps
    else:
        while st.t < t_end * (1 - 1e-12):
            sim.step(t_end)
            n_steps += 1
    wall, cpu = _wall() - t0, time.process_time() - c0
    n = st.n_fluid
    out = {
        "case": case_name, "scheme": sim.scheme_name, "nx": nx, "n_particles": n,
        "n_steps": n_steps, "threads": threads,
        "wall_s": round(wall, 4), "cpu_s": round(cpu, 4),
        "particle_steps_per_s": round(n * n_steps / wall, 1),
        "particle_steps_per_cpu_s": round(n * n_steps / cpu, 1),
        "us_per_particle_step": round(1e6 * wall / (n * n_steps), 3),
        "build_s": round(build_s, 3), "t": st.t, "clock": "cpu" if cpu_clock else "wall",
        "pairs_per_particle": round(sim.nbrs.n_pairs / n, 2),
        "cell_searches_per_step": round((sim.nbrs.n_builds - builds0) / n_steps, 3),
    }
    split = {k: round(sim.timers.get(k, 0.0) / n_steps * 1e3, 3) for k in PHASES[:-1]}
    split["other"] = round((cpu if cpu_clock else wall) / n_steps * 1e3 - sum(split.values()), 3)
    out["ms_per_step"] = split
    out["ms_per_step_hooks"] = {k: round(v / n_steps * 1e3, 3)
                                for k, v in sorted(hook_totals.items())}
    ps = sim.ppe.stats
    out["ppe"] = {"iterations_per_solve": round(ps["iterations"] / max(ps["solves"], 1), 2),
                  "setups": ps["rebuilds"],
                  "setup_ms_per_step": round(ps["setup_s"] / n_steps * 1e3, 3),
                  "cg_ms_per_step": round(ps["solve_s"] / n_steps * 1e3, 3)}
    # history I/O: a few records of this scene to a scratch file
    fd, path = tempfile.mkstemp(suffix=".nc")
    os.close(fd)
    try:
        w = HistoryWriter(path, sim)
        diag = sim.diagnostics()
        t0 = time.perf_counter()
        for _ in range(3):
            w.write(diag)
        out["io_ms_per_record"] = round((time.perf_counter() - t0) / 3 * 1e3, 3)
        w.close()
    finally:
        os.unlink(path)
    peak = _rss_mb()
    out["peak_rss_mb"] = round(peak, 1)
    out["rss_import_mb"] = round(rss_import, 1)
    out["kb_per_particle"] = round((peak - rss_import) * 1024 / (n + st.n_boundary), 3)
    if case_name == "taylor-green":
        from sphframe.cases.taylor_green import tg_velocity

        x = st.fluid_by_id("x")
        v = st.fluid_by_id("v")
        ve = tg_velocity(x, st.t, nu=scene.meta["nu"])
        vm, vme = np.hypot(*v.T), np.hypot(*ve.T)
        out["l1_error"] = float(np.mean(np.abs(vm - vme)) / np.mean(vme))
    return out


def _child(args):
    """Run one configuration in a fresh interpreter; returns its result dict."""
    case, nx, steps, threads, t_end, clock, cfl, scheme, dt_scale = args
    env = dict(os.environ)
    env["NUMBA_NUM_THREADS"] = str(max(threads, int(env.get("NUMBA_NUM_THREADS", "1"))))
    cmd = [sys.executable, os.path.abspath(__file__), "--_child", case, str(nx), str(steps),
           str(threads), "" if t_end is None else str(t_end), clock,
           "" if cfl is None else str(cfl), scheme or "",
           "" if dt_scale is None else str(dt_scale)]
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    if res.returncode != 0:
        raise RuntimeError(f"benchmark child failed ({case} nx={nx}):\n{res.stderr[-3000:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


_STARTUP = ("import time, sys; t0 = time.perf_counter(); "
            "from sphframe import Simulation, cases; "
            "sim = Simulation(cases.get(sys.argv[1]).scene(int(sys.argv[2])), threads=1); "
            "sim.step(); print(time.perf_counter() - t0)")


def startup_times(case, nx):
    """(first run with an empty numba cache, the same with that cache) in seconds."""
    with tempfile.TemporaryDirectory(prefix="sphframe-numba-") as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, NUMBA_NUM_THREADS="1")
        out = []
        for _ in range(2):
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-c", _STARTUP, case, str(nx)], env=env,
                           check=True, capture_output=True)
            out.append(time.perf_counter() - t0)
    return out


def _load():
    try:
        return os.getloadavg()[0]
    except OSError:  # pragma: no cover
        return float("nan")


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "--_child":
        case, nx, steps, threads, t_end, clock, cfl, scheme, dt_scale = argv[1:10]
        r = run_one(case, int(nx), int(steps), int(threads),
                    t_end=float(t_end) if t_end else None, cpu_clock=clock == "cpu",
                    cfl=float(cfl) if cfl else None, scheme=scheme or None,
                    dt_scale=float(dt_scale) if dt_scale else None)
        print(json.dumps(r))
        return 0
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--case", default="taylor-green")
    p.add_argument("--nx", type=int, nargs="+", default=None,
                   help="resolutions (default: 50 100 200 400 for taylor-green, 100 200 for "
                        "laplace)")
    p.add_argument("--steps", type=int, default=20)
    p.add_argument("--t-end", type=float, default=None,
                   help="run to this time instead of --steps steps")
    p.add_argument("--threads", type=int, nargs="+", default=[1])
    p.add_argument("--startup", action="store_true",
                   help="also measure first-run (compile) and cached start-up time")
    p.add_argument("--cpu-clock", action="store_true",
                   help="time the phases in process CPU time (steadier on a shared machine; "
                        "wall_s stays wall time)")
    p.add_argument("--cfl", type=float, default=None,
                   help="Courant number instead of the case's (e.g. 0.08: Taylor-Green L1 "
                        "at t = 0.5 below PySPH's 1.4 %%)")
    p.add_argument("--dt-scale", type=float, default=None,
                   help="factor on every stability limit instead of the case's (e.g. 1 to "
                        "time ehd-drop-3d at the plain limits)")
    p.add_argument("--scheme", nargs="+", default=[None], metavar="NAME",
                   help="time-stepping scheme(s) (see 'sphframe list'; default the case's)")
    p.add_argument("--json", action="store_true", help="one JSON object per line")
    args = p.parse_args(argv)
    nxs = args.nx or ([50, 100, 200, 400] if args.case == "taylor-green" else [100, 200])
    from sphframe import cases
    from sphframe.scene import check_number

    try:            # the project's own checks, before any child process starts
        case = cases.get(args.case)
        for nx in nxs:
            case.check_nx(nx)
        check_number("throughput", "--steps", args.steps, lo=1)
        check_number("throughput", "--t-end", args.t_end, lo=0.0, lo_open=True,
                     allow_none=True)
        check_number("throughput", "--cfl", args.cfl, lo=0.0, hi=1.0, lo_open=True,
                     allow_none=True)
        check_number("throughput", "--dt-scale", args.dt_scale, lo=0.0, hi=4.0, lo_open=True,
                     allow_none=True)
        for th in args.threads:
            check_number("throughput", "--threads", th, lo=1, hi=os.cpu_count() or 1)
        from sphframe.schemes import check_name

        for sch in args.scheme:
            if sch is not None:
                check_name(sch, "throughput: --scheme")
    except ValueError as exc:
        p.error(str(exc))
    rows = []
    for sch in args.scheme:
        for th in args.threads:
            for nx in nxs:
                load = _load()
                r = _child((args.case, nx, args.steps, th, args.t_end,
                            "cpu" if args.cpu_clock else "wall", args.cfl, sch,
                            args.dt_scale))
                r["load_before"] = round(load, 2)
                r["load_after"] = round(_load(), 2)
                if args.startup and th == args.threads[0]:
                    first, cached = startup_times(args.case, nx)
                    r["first_run_s"] = round(first, 2)
                    r["cached_start_s"] = round(cached, 2)
                rows.append(r)
                if args.json:
                    print(json.dumps(r), flush=True)
    if not args.json:
        print(f"{'case':13s} {'scheme':8s} {'nx':>4s} {'N':>7s} {'thr':>3s} {'p-steps/s':>10s} "
              f"{'/cpu-s':>9s} {'us/p-st':>7s} " + " ".join(f"{k[:9]:>9s}" for k in PHASES)
              + f" {'it/solve':>8s} {'io ms':>6s} {'kB/p':>5s} {'L1':>7s} {'load':>5s}")
        for r in rows:
            l1 = f"{r['l1_error']:7.4f}" if "l1_error" in r else f"{'':7s}"
            print(f"{r['case']:13s} {r['scheme']:8s} {r['nx']:4d} {r['n_particles']:7d} "
                  f"{r['threads']:3d} "
                  f"{r['particle_steps_per_s']:10.0f} {r['particle_steps_per_cpu_s']:9.0f} "
                  f"{r['us_per_particle_step']:7.2f} "
                  + " ".join(f"{r['ms_per_step'][k]:9.2f}" for k in PHASES)
                  + f" {r['ppe']['iterations_per_solve']:8.2f} {r['io_ms_per_record']:6.1f}"
                  f" {r['kb_per_particle']:5.2f} {l1} {r['load_before']:5.2f}")
        print("(phases in ms per step, " + ("CPU" if args.cpu_clock else "wall") + " time)")
        hooks = sorted({k for r in rows for k in r["ms_per_step_hooks"]})
        if hooks:
            print("plugin hooks, ms per step:")
            for r in rows:
                print(f"  {r['case']} nx={r['nx']} thr={r['threads']}: " + ", ".join(
                    f"{k} {r['ms_per_step_hooks'][k]:.2f}" for k in hooks
                    if k in r["ms_per_step_hooks"]))
        for r in rows:
            if "first_run_s" in r:
                print(f"start-up {r['case']} nx={r['nx']}: first run (fresh numba cache) "
                      f"{r['first_run_s']:.1f} s, cached {r['cached_start_s']:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
