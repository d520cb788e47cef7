"""Throughput of the ISPH step: time per step split by phase, particle-steps per second.

    python benchmarks/throughput.py                       # Taylor-Green, N = 10k, 40k, 160k
    python benchmarks/throughput.py --case taylor-green --nx 50 --threads 1 --json
    python benchmarks/throughput.py --case laplace --nx 100 200

Each configuration is built, warmed up (numba compilation and the first AMG setup are not
timed), then advanced ``--steps`` steps. The split: neighbour search (cell list + CSR +
pair geometry), geometry (number density, correction tensors), auxiliary (plugins'
fields), forces, PPE assembly, PPE solve, update; ``other`` is what the run loop spends
outside them.
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time

import numpy as np


def run_one(case_name, nx, steps, threads, warmup=3):
    import numba

    from sphframe import Simulation, cases

    numba.set_num_threads(threads)
    case = cases.get(case_name)
    scene = case.scene(nx)
    t0 = time.perf_counter()
    sim = Simulation(scene, threads=threads)
    build_s = time.perf_counter() - t0
    sim._t_stop = None
    for _ in range(warmup):
        sim.step()
    for k in sim.timers:
        sim.timers[k] = 0.0
    for k in ("setup_s", "solve_s", "iterations", "solves", "rebuilds"):
        sim.ppe.stats[k] = 0
    t0 = time.perf_counter()
    for _ in range(steps):
        sim.step()
    wall = time.perf_counter() - t0
    st = sim.state
    n = st.n_fluid
    out = {
        "case": case_name, "nx": nx, "n_particles": n, "n_steps": steps, "threads": threads,
        "wall_s": round(wall, 4), "particle_steps_per_s": round(n * steps / wall, 1),
        "us_per_particle_step": round(1e6 * wall / (n * steps), 3),
        "build_s": round(build_s, 3),
        "ppe_iterations_per_solve": sim.ppe.stats["iterations"] / max(sim.ppe.stats["solves"], 1),
        "ppe_amg_setup_s": round(sim.ppe.stats["setup_s"], 4),
        "ppe_rebuilds": sim.ppe.stats["rebuilds"],
        "pairs_per_particle": round(sim.nbrs.n_pairs / n, 2),
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
    }
    split = {k: round(v / steps * 1e3, 3) for k, v in sim.timers.items()}
    split["other"] = round(wall / steps * 1e3 - sum(split.values()), 3)
    out["ms_per_step"] = split
    if case_name == "taylor-green":
        from sphframe.cases.taylor_green import tg_velocity

        x = st.fluid_by_id("x")
        v = st.fluid_by_id("v")
        ve = tg_velocity(x, st.t, nu=scene.meta["nu"])
        vm, vme = np.hypot(*v.T), np.hypot(*ve.T)
        out["t"] = st.t
        out["l1_error"] = float(np.mean(np.abs(vm - vme)) / np.mean(vme))
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--case", default="taylor-green")
    p.add_argument("--nx", type=int, nargs="+", default=None,
                   help="resolutions (default: 100 200 400 for taylor-green = 10k/40k/160k)")
    p.add_argument("--steps", type=int, default=20)
    p.add_argument("--threads", type=int, nargs="+", default=[1])
    p.add_argument("--json", action="store_true", help="one JSON object per line")
    args = p.parse_args(argv)
    nxs = args.nx or ([100, 200, 400] if args.case == "taylor-green" else [100])
    rows = []
    for th in args.threads:
        for nx in nxs:
            r = run_one(args.case, nx, args.steps, th)
            rows.append(r)
            if args.json:
                print(json.dumps(r), flush=True)
    if not args.json:
        keys = ["neighbours", "geometry", "auxiliary", "forces", "ppe_assemble", "ppe_solve",
                "update", "other"]
        print(f"{'case':14s} {'nx':>5s} {'N':>7s} {'thr':>3s} {'p-steps/s':>10s} "
              f"{'us/p-step':>9s} " + " ".join(f"{k[:10]:>10s}" for k in keys) + "  (ms/step)")
        for r in rows:
            print(f"{r['case']:14s} {r['nx']:5d} {r['n_particles']:7d} {r['threads']:3d} "
                  f"{r['particle_steps_per_s']:10.0f} {r['us_per_particle_step']:9.2f} "
                  + " ".join(f"{r['ms_per_step'][k]:10.2f}" for k in keys))
    return 0


if __name__ == "__main__":
    sys.exit(main())
