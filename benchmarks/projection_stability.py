"""Whether the pressure projection adds energy at a density ratio, in seconds: the
spectral radius of the step's own linear map.

By default a drop ``--ratio`` times lighter than its surroundings (``laplace_scene``, no
surface tension), at rest. With the particles held in place, no shifting, no volume relaxation
and a fixed step, one step of the default ``balanced`` scheme is a linear map of the
velocities, ``v^{n+1} = S v^n`` (the viscous predictor and the projection). The script
builds ``S`` column by column (one step from each unit velocity, the positions put back
after it) and prints its eigenvalues of largest modulus. A radius above 1 is a mode
that grows every step whatever the step's size: this is the instability the corrector
cap (``Scene.corrector_cap_ratio``) prevents. A heavy drop at rest with a random 1e-3 m/s
start gains speed for 1500 steps without the cap, and the radius says the same in one
step from each unit velocity. The viscous part of a step is about ``nu dt / dx^2``: at
the default ``--dt`` 2.5e-6 on the heavy side at nx = 20, well below the growth the cap
removes (8e-5), so there ``S`` is nearly the projection alone.

``--case NAME`` maps a validation case's own scene instead (e.g. ``hysing2``, the bubble
at rest at t = 0 with its gravity and surface tension; each column is the step from a
unit velocity less the step from rest, which removes the forces that do not depend on
the velocity), and ``--dt natural`` takes the scene's own first step: whether a mode
grows at the step the run would take, viscous damping included.

For each radius above 1 the script also says where the growing mode lives: its share on
the first heavy layer (heavy particles within 1.5 dx of a light one) and its radial
share (the part along the line from the centre of the light phase).

    python benchmarks/projection_stability.py --nx 20 30 --cap 10 none
    python benchmarks/projection_stability.py --case hysing2 --nx 20 --dt natural

One JSON line per (nx, cap) with ``--json``, a table otherwise. The cost is one step per
velocity component and a dense eigensolve: nx = 20 (800 unknowns) takes a few seconds,
nx = 40 (6400) about a minute.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np


def parse(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--nx", type=int, nargs="+", default=[20],
                    help="particles across the 4r box (12-48; default 20)")
    ap.add_argument("--case", default="light-drop",
                    help="'light-drop' (default: a drop --ratio times lighter, no surface "
                         "tension) or a case of 'sphframe list' (its own scene at --nx)")
    ap.add_argument("--ratio", type=float, default=1000.0,
                    help="light-drop's density ratio bulk / drop (1-1e4; default 1000)")
    ap.add_argument("--gamma", type=float, default=0.0,
                    help="light-drop's surface tension, N/m (0-1; default 0; 0.01 is the "
                         "Laplace case's: a drop held at its capillary step)")
    ap.add_argument("--cap", nargs="+", default=["10", "none"],
                    help="Scene.corrector_cap_ratio values to compare: a number > 1, or "
                         "'none' for no cap (default: 10 none)")
    ap.add_argument("--dt", default="1e-7",
                    help="the fixed step, s (0 < dt <= 0.1), or 'natural': the scene's own "
                         "first step (default 1e-7: nearly the projection alone)")
    ap.add_argument("--json", action="store_true", help="one JSON object per line")
    a = ap.parse_args(argv)
    for nx in a.nx:
        if not 12 <= nx <= 48:
            ap.error(f"--nx = {nx} is out of range [12, 48] (a dense eigensolve of "
                     f"2 nx^2 unknowns)")
    if not (0.0 <= a.gamma <= 1.0):
        ap.error(f"--gamma = {a.gamma} is out of range [0, 1] N/m")
    if not (1.0 <= a.ratio <= 1e4):
        ap.error(f"--ratio = {a.ratio} is out of range [1, 1e4]")
    if a.dt == "natural":
        a.dt = None
    else:
        try:
            a.dt = float(a.dt)
        except ValueError:
            ap.error(f"--dt {a.dt!r}: a step in s or 'natural'")
        if not (0.0 < a.dt <= 0.1):
            ap.error(f"--dt = {a.dt} is out of range (0, 0.1] s")
    if a.case != "light-drop":
        from sphframe import cases

        if a.case not in cases.names():
            ap.error(f"--case: unknown case {a.case!r}; 'light-drop' or one of "
                     f"{', '.join(cases.names())}")
    caps = []
    for c in a.cap:
        if c.lower() == "none":
            caps.append(None)
            continue
        try:
            v = float(c)
        except ValueError:
            ap.error(f"--cap {c!r}: a number > 1 or 'none'")
        if not v > 1.0:
            ap.error(f"--cap = {v} is out of range (1, inf) (or 'none')")
        caps.append(v)
    a.cap = caps
    return a


def make_scene(case, nx, ratio, gamma=0.0):
    """The scene whose step is mapped: the light drop (surface tension ``gamma``), or a
    case's own scene at ``nx``; shifting and volume relaxation off in either."""
    if case == "light-drop":
        from sphframe.cases.laplace import laplace_scene

        sc = laplace_scene(nx, gamma=gamma, rho_ratio=ratio, shifting=False)
    else:
        from sphframe import cases

        sc = cases.get(case).scene(nx)
        sc.shifting = False
    sc.volume_relaxation_time = None
    sc.volume_relaxation = 0.0
    return sc


def natural_step(case, nx, ratio, cap, gamma=0.0):
    """The scene's own first step (its stability limits at rest)."""
    from sphframe.integrator import Simulation

    sc = make_scene(case, nx, ratio, gamma)
    sc.corrector_cap_ratio = cap
    sim = Simulation(sc, threads=1)
    sim.step()
    return float(sim.state.dt)


def step_operator(case, nx, ratio, cap, dt, gamma=0.0):
    """``(S, sim, x0, loosened)``: the one-step map of the fluid velocities at frozen
    positions (each column the step from a unit velocity less the step from rest, so
    that forces that do not depend on the velocity, gravity or surface tension, drop
    out), and how many of its columns were solved at 1e-6 instead of 1e-9."""
    from sphframe.guards import SimulationDiverged
    from sphframe.integrator import Simulation

    sc = make_scene(case, nx, ratio, gamma)
    sc.corrector_cap_ratio = cap
    sc.dt_fixed = dt
    # the map must be the step's, not the solver's: solve far below the modes' growth
    sc.meta["ppe_rtol"] = 1e-9
    sim = Simulation(sc, threads=1)
    st = sim.state
    nf, dim = st.n_fluid, st.dim
    x0 = st.x.copy()
    s = np.zeros((nf * dim, nf * dim))
    ppe = sim.scheme.ppe
    rtol = ppe.rtol
    loosened = 0
    rest = None
    for c in range(-1, nf * dim):
        for attempt in range(2):
            st.x[:] = x0
            sim.model.fresh = False
            st.v[:] = 0.0
            st.p[:] = 0.0
            # every column the same first step: no re-sort of the particles, the same time
            st.t = 0.0
            st.step = 0
            if c >= 0:
                st.v[c // dim, c % dim] = 1.0
            try:
                sim.step()
                break
            except SimulationDiverged:
                # a unit velocity on one light particle can stall CG near 1e-6 (seen at
                # nx = 30): that column is taken at 1e-6 instead, and counted
                if attempt:
                    raise
                ppe.rtol = 1e-6
                loosened += 1
        ppe.rtol = rtol
        if c < 0:
            rest = st.v[:nf].ravel().copy()
        else:
            s[:, c] = st.v[:nf].ravel() - rest
    st.x[:] = x0
    return s, sim, x0, loosened


def where(mode, sim, x0):
    """The growing mode's share on the first heavy layer and its radial share."""
    st = sim.state
    nf, dim = st.n_fluid, st.dim
    x = x0[:nf]
    u = mode.reshape(nf, dim)
    e = (np.abs(u) ** 2).sum(1)
    rho = st.rho[:nf]
    heavy = rho > rho.min()
    light = ~heavy
    d = np.sqrt(((x[heavy, None, :] - x[None, light, :]) ** 2).sum(-1)).min(1)
    first = np.zeros(nf, bool)
    first[np.flatnonzero(heavy)[d < 1.5 * st.dx]] = True
    ctr = x[light].mean(0)
    er = x - ctr
    er /= np.maximum(np.sqrt((er ** 2).sum(1)), 1e-300)[:, None]
    radial = np.abs((u * er).sum(1)) ** 2
    return float(e[first].sum() / e.sum()), float(radial.sum() / e.sum())


def run(nx, ratio, cap, dt, case="light-drop", gamma=0.0):
    """One JSON row; ``dt`` None: the scene's own first step."""
    t0 = time.perf_counter()
    if dt is None:
        dt = natural_step(case, nx, ratio, cap, gamma)
    s, sim, x0, loosened = step_operator(case, nx, ratio, cap, dt, gamma)
    ev, vec = np.linalg.eig(s)
    order = np.argsort(-np.abs(ev))
    top = ev[order[:4]]
    radius = float(abs(top[0]))
    rho = sim.state.rho[: sim.state.n_fluid]
    row = {"case": case, "nx": nx, "n_fluid": sim.state.n_fluid,
           "ratio": float(rho.max() / rho.min()),
           "gamma": gamma if case == "light-drop" else None,
           "corrector_cap_ratio": cap, "dt": dt, "spectral_radius": radius,
           "growth_per_step": radius - 1.0,
           "top_eigenvalues": [[float(z.real), float(z.imag)] for z in top],
           "steps_to_e_fold": (1.0 / math.log(radius)) if radius > 1.0 else None,
           "columns_at_1e-6": loosened}
    if radius > 1.0:
        first, radial = where(vec[:, order[0]], sim, x0)
        row["mode_on_first_heavy_layer"] = first
        row["mode_radial_share"] = radial
    row["wall_s"] = time.perf_counter() - t0
    return row


def main(argv=None):
    a = parse(argv)
    rows = []
    for nx in a.nx:
        for cap in a.cap:
            row = run(nx, a.ratio, cap, a.dt, a.case, a.gamma)
            rows.append(row)
            if a.json:
                print(json.dumps(row), flush=True)
    if not a.json:
        print(f"{'case':>12} {'nx':>4} {'dt':>9} {'cap':>6} {'radius':>12} "
              f"{'growth/step':>12} {'first layer':>12} {'radial':>8} {'wall s':>7}")
        for r in rows:
            cap = "none" if r["corrector_cap_ratio"] is None else f"{r['corrector_cap_ratio']:g}"
            fl = r.get("mode_on_first_heavy_layer")
            rd = r.get("mode_radial_share")
            fl = "" if fl is None else f"{fl:.2f}"
            rd = "" if rd is None else f"{rd:.2f}"
            print(f"{r['case']:>12} {r['nx']:4d} {r['dt']:9.3g} {cap:>6} "
                  f"{r['spectral_radius']:12.8f} {r['growth_per_step']:12.2e} {fl:>12} "
                  f"{rd:>8} {r['wall_s']:7.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
