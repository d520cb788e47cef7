"""sphframe against PySPH on the same Taylor-Green problem, one thread each, side by side.

    python benchmarks/peer.py --pysph-python .venv-pysph/bin/python          # nx 50 100, 3 runs
    python benchmarks/peer.py --pysph-python .venv-pysph/bin/python --nx 50 --repeat 5

The script installs nothing. PySPH (1.0b2 on PyPI) is best kept in a venv of its own, so
that sphframe's install never depends on it (it pins nothing of ours, but it brings Cython,
compyle and a C compiler step on first use):

    python -m venv .venv-pysph
    .venv-pysph/bin/pip install pysph cython compyle mako scipy

``--pysph-python`` names that interpreter (default: this one); when PySPH is not importable
there the script says so and exits with status 2 before running anything.

The problem: doubly periodic Taylor-Green vortices in the unit square, U = 1, L = 1,
rho = 1, Re = 100 (nu = 0.01), nx x nx particles, run to t = 0.5. PySPH side: its example
``pysph.examples.taylor_green`` with ``--scheme isph --shift-freq 1 --nx NX --tf T``
(Cummins-Rudman projection, quintic spline with h = dx, fixed dt = min(0.25 h / U,
0.125 h^2 / nu), simple shifting every step, BiCGSTAB from scipy for the PPE), with its
shifting's MPI reduction replaced by PySPH's serial ``dummy_reduce_array`` (a serial
install has no MPI). sphframe side: ``sphframe.cases.get("taylor-green").scene(nx)``, its
default scheme and CFL (dt from the Courant and viscous limits), ``Simulation(scene,
threads=1)``. Both children run with OMP_NUM_THREADS = NUMBA_NUM_THREADS = 1.

Each run is a fresh interpreter. An untimed warm-up run of each code per nx first fills the
compile caches (PySPH's Cython modules, numba's cache). Timed, for both: the stepping loop
from t = 0 to t_end only. Not timed: imports, building the particles, and loading the
compiled code (sphframe: a throwaway copy of the scene stepped three times; PySPH: its
``setup()`` and the shifting tool's evaluator made before the clock starts). The runs
alternate between the two codes (the order flips every repetition), so both see the same
machine load; ``load_before``/``load_after`` is the 1-minute load average.

One JSON line per run: code, version, scheme, nx, n_particles, n_steps, t, wall_s, cpu_s,
particle_steps_per_s (and per CPU second), l1_error, loads. The L1 error is computed here,
by one function for both codes, from the particle positions and velocities at the end:
``mean(| |v| - |v_exact| |) / mean(|v_exact|)`` against the exact decaying vortex (the
measure of PySPH's example and of sphframe's case). After the runs, one summary line per nx
with the medians and the ratio of medians (sphframe over PySPH) of particle-steps/s, of the
same per CPU second, and of the wall time to t_end (PySPH over sphframe); a readable table
goes to stderr.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

U, L, RE = 1.0, 1.0, 100.0
NU = U * L / RE
CODES = ("sphframe", "pysph")
INSTALL_HINT = ("install it in a venv of its own: python -m venv .venv-pysph && "
                ".venv-pysph/bin/pip install pysph cython compyle mako scipy; then pass "
                "--pysph-python .venv-pysph/bin/python")


def exact_velocity(x, y, t):
    """The decaying Taylor-Green vortex of both codes (u, v) at the points (x, y)."""
    k = 2 * np.pi / L
    dec = U * np.exp(-2 * k * k * NU * t)
    return -np.cos(k * x) * np.sin(k * y) * dec, np.sin(k * x) * np.cos(k * y) * dec


def l1_error(x, y, u, v, t):
    """L1 velocity-magnitude error over the mean exact magnitude."""
    ue, ve = exact_velocity(np.asarray(x), np.asarray(y), t)
    vm, vme = np.hypot(u, v), np.hypot(ue, ve)
    return float(np.mean(np.abs(vm - vme)) / np.mean(vme))


def _load():
    return round(os.getloadavg()[0], 2)


def _row(code, version, scheme, nx, n, n_steps, t, wall, cpu, x, y, u, v):
    return {"code": code, "version": version, "scheme": scheme, "nx": nx, "n_particles": n,
            "n_steps": n_steps, "t": round(float(t), 9), "threads": 1,
            "wall_s": round(wall, 6), "cpu_s": round(cpu, 6),
            "particle_steps_per_s": round(n * n_steps / wall, 1),
            "particle_steps_per_cpu_s": round(n * n_steps / cpu, 1),
            "l1_error": l1_error(x, y, u, v, t)}


def run_sphframe(nx, t_end):
    """sphframe's run in this process (called in the child)."""
    import numba

    import sphframe
    from sphframe import Simulation, cases

    numba.set_num_threads(1)
    case = cases.get("taylor-green")
    warm = Simulation(case.scene(nx), threads=1)     # loads the numba cache, untimed
    for _ in range(3):
        warm.step()
    del warm
    sim = Simulation(case.scene(nx), threads=1)
    st = sim.state
    n_steps = 0
    t0, c0 = time.perf_counter(), time.process_time()
    while st.t < t_end * (1 - 1e-12):
        sim.step(t_end)
        n_steps += 1
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    x, v = st.fluid_by_id("x"), st.fluid_by_id("v")
    return _row("sphframe", sphframe.__version__, sim.scheme_name, nx, st.n_fluid, n_steps,
                st.t, wall, cpu, x[:, 0], x[:, 1], v[:, 0], v[:, 1])


def run_pysph(nx, t_end):
    """PySPH's run in this process (called in the child, PySPH's interpreter)."""
    import pysph
    import pysph.base.reduce_array as reduce_array
    import pysph.sph.wc.shift as shift

    # a serial install: the shifting's max |v| must not go through MPI
    shift.parallel_reduce_array = reduce_array.dummy_reduce_array
    from pysph.examples.taylor_green import TaylorGreen
    from pysph.sph.wc.shift import ShiftPositions

    with tempfile.TemporaryDirectory(prefix="peer-pysph-") as out:
        app = TaylorGreen(output_dir=out)
        app.setup(["--scheme", "isph", "--nx", str(nx), "--shift-freq", "1",
                   "--re", str(RE), "--tf", repr(t_end), "--disable-output", "-q"])
        for tool in app.tools:       # make the shifting's evaluator now, not on step 1
            if isinstance(tool, ShiftPositions):
                tool._sph_eval = tool._get_sph_eval(tool.kind)
        t0, c0 = time.perf_counter(), time.process_time()
        app.solver.solve(False)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        fluid = next(pa for pa in app.particles if pa.name == "fluid")
        n = int(fluid.num_real_particles)         # the periodic ghosts come after these
        return _row("pysph", pysph.__version__, "isph", nx, n, int(app.solver.count),
                    app.solver.t, wall, cpu, fluid.x[:n], fluid.y[:n], fluid.u[:n],
                    fluid.v[:n])


def _env():
    env = dict(os.environ)
    for k in ("OMP_NUM_THREADS", "NUMBA_NUM_THREADS", "OPENBLAS_NUM_THREADS",
              "MKL_NUM_THREADS"):
        env[k] = "1"
    return env


def child(python, code, nx, t_end):
    """One run in a fresh interpreter; returns its JSON row."""
    cmd = [python, os.path.abspath(__file__), "--_child", code, str(nx), repr(t_end)]
    res = subprocess.run(cmd, env=_env(), capture_output=True, text=True, check=False)
    if res.returncode != 0:
        raise RuntimeError(f"{code} run failed (nx = {nx}, {python}):\n{res.stderr[-3000:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def pysph_missing(python):
    """None when PySPH imports in ``python``, else the reason (for the message)."""
    try:
        res = subprocess.run([python, "-c", "import pysph, scipy; print(pysph.__version__)"],
                             capture_output=True, text=True, check=False, timeout=120)
    except OSError as exc:
        return str(exc)
    if res.returncode != 0:
        lines = res.stderr.strip().splitlines()
        return lines[-1] if lines else f"exit status {res.returncode}"
    return None


def summary(rows, nx):
    """Medians per code and the ratios of medians for one nx."""
    by = {c: [r for r in rows if r["code"] == c and r["nx"] == nx] for c in CODES}

    def med(code, key):
        return statistics.median(r[key] for r in by[code])

    out = {"summary": True, "nx": nx, "runs": len(by["sphframe"])}
    for key in ("n_steps", "wall_s", "cpu_s", "particle_steps_per_s",
                "particle_steps_per_cpu_s", "l1_error"):
        out["median_" + key] = {c: med(c, key) for c in CODES}
    out["ratio_particle_steps_per_s"] = round(
        med("sphframe", "particle_steps_per_s") / med("pysph", "particle_steps_per_s"), 3)
    out["ratio_particle_steps_per_cpu_s"] = round(
        med("sphframe", "particle_steps_per_cpu_s") / med("pysph", "particle_steps_per_cpu_s"),
        3)
    out["ratio_wall_to_t_end"] = round(med("pysph", "wall_s") / med("sphframe", "wall_s"), 3)
    loads = [x for c in CODES for r in by[c] for x in (r["load_before"], r["load_after"])]
    out["load_min_max"] = [min(loads), max(loads)]
    return out


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "--_child":
        code, nx, t_end = argv[1], int(argv[2]), float(argv[3])
        run = run_sphframe if code == "sphframe" else run_pysph
        print(json.dumps(run(nx, t_end)))
        return 0
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--nx", type=int, nargs="+", default=[50, 100])
    p.add_argument("--repeat", type=int, default=3, help="timed runs per code and nx")
    p.add_argument("--t-end", type=float, default=0.5)
    p.add_argument("--pysph-python", default=sys.executable,
                   help="interpreter in which PySPH is importable (default: this one)")
    p.add_argument("--no-warmup", action="store_true",
                   help="skip the untimed warm-up run of each code per nx")
    args = p.parse_args(argv)
    for name, val, lo in (("--repeat", args.repeat, 1), ("--nx", min(args.nx), 10)):
        if val < lo:
            p.error(f"{name} = {val} is out of range (>= {lo})")
    if not args.t_end > 0:
        p.error(f"--t-end = {args.t_end} is out of range (> 0)")
    why = pysph_missing(args.pysph_python)
    if why is not None:
        print(f"peer: PySPH is not importable from {args.pysph_python} ({why}); "
              f"{INSTALL_HINT}", file=sys.stderr)
        return 2
    pythons = {"sphframe": sys.executable, "pysph": args.pysph_python}
    rows = []
    for nx in args.nx:
        if not args.no_warmup:
            for code in CODES:
                child(pythons[code], code, nx, min(args.t_end, 0.02))
        for rep in range(args.repeat):
            for code in (CODES if rep % 2 == 0 else CODES[::-1]):
                load = _load()
                r = child(pythons[code], code, nx, args.t_end)
                r.update(rep=rep, load_before=load, load_after=_load())
                rows.append(r)
                print(json.dumps(r), flush=True)
    sums = [summary(rows, nx) for nx in args.nx]
    for s in sums:
        print(json.dumps(s), flush=True)
    print(f"{'nx':>4s} {'code':9s} {'steps':>5s} {'wall s':>7s} {'p-steps/s':>10s} "
          f"{'/cpu-s':>9s} {'L1':>7s}   (medians of {args.repeat} runs)", file=sys.stderr)
    for s in sums:
        for c in CODES:
            print(f"{s['nx']:4d} {c:9s} {s['median_n_steps'][c]:5.0f} "
                  f"{s['median_wall_s'][c]:7.2f} {s['median_particle_steps_per_s'][c]:10.0f} "
                  f"{s['median_particle_steps_per_cpu_s'][c]:9.0f} "
                  f"{s['median_l1_error'][c]:7.4f}", file=sys.stderr)
        print(f"     sphframe / PySPH: {s['ratio_particle_steps_per_s']:.2f}x particle-steps/s "
              f"({s['ratio_particle_steps_per_cpu_s']:.2f}x per CPU s), "
              f"{s['ratio_wall_to_t_end']:.2f}x less wall time to t = {args.t_end}; "
              f"load {s['load_min_max'][0]}-{s['load_min_max'][1]}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
