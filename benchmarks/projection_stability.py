"""Whether the step has a mode that grows every step at a density ratio, in seconds: the
spectral radius of the step's own linear map (a radius says what repeats over many
steps, not what one step does to the kinetic energy).

By default a drop ``--ratio`` times lighter than its surroundings (``laplace_scene``, no
surface tension), at rest. With the particles held in place, no shifting, no volume relaxation
and a fixed step, one step of the default ``balanced`` scheme is a linear map of the
velocities near rest, ``v^{n+1} = S v^n`` (the viscous predictor and the projection).
The script builds ``S`` column by column: one step from a small velocity on one
component of one particle, less the step from rest, divided by that velocity. The probe
moves its particle by 1e-7 dx within the step, because the projection runs at the
positions ``x + dt v`` and a larger probe would move the geometry with it. The positions
and every field are put back after each column. The script prints the eigenvalues of
largest modulus. A radius above 1 is a mode that grows every step at that step size:
the instability the corrector cap (``Scene.corrector_cap_ratio``) prevents. A light drop
at rest with a random 1e-3 m/s start gains speed for 1500 steps without the cap; the
radius shows the same in one step per unknown. The viscous part of a step is about
``nu dt / dx^2``. At the default ``--dt`` and nx = 20 that is 2.5e-6 on the heavy side,
well below the growth the cap removes (8e-5), and 2.5e-3 inside the light drop (nu =
0.1 m2/s there): the heavy side's map is nearly the projection alone.

``--case NAME`` maps a validation case's own scene instead (e.g. ``hysing2``, the bubble
at rest at t = 0). Gravity and surface tension do not depend on the velocity: at frozen
positions they add a constant to the step and leave ``S`` alone, so ``S`` is built
without them. ``--dt natural`` takes the scene's own first step at rest:
whether a mode grows at the step size the run starts with, the viscous part included
(surface tension then sets only the step's size).

For each radius above 1 the script also says where the growing mode lives: its share on
the first heavy layer (heavy particles within 1.5 dx of a light one) and its radial
share (the part along the line from the centre of the light phase).

    python benchmarks/projection_stability.py --nx 20 30 --cap 10 none
    python benchmarks/projection_stability.py --case hysing2 --nx 20 --dt natural

``--cap`` maps the cap in every step (``Scene.corrector_cap_viscous_number`` None). The
default scene spares a fluid whose viscous number ``nu dt / dx^2`` reaches that setting;
each row gives the heaviest fluid's (``heavy_viscous_number``) and whether the default
would spare it at the mapped step (``default_spares_heavy``), so the uncapped map is the
one the default runs when that is true.

One JSON line per (nx, cap) with ``--json``, a table otherwise; each says the largest
relative residual a column's pressure solve was accepted at (``max_ppe_residual``) and
how far one column moves when its probe is ten times larger (``linearity``). The
capped radii sit within about 1e-6 of 1, which is the level of that solver noise. The
cost is one step per unknown and a dense eigensolve: the light drop at nx = 20 (800
unknowns) takes a few seconds, at nx = 40 (3200) about 90 s; more than
:data:`MAX_UNKNOWNS` is refused.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np

#: the largest map the dense eigensolve is given (unknowns: fluid particles x dim)
MAX_UNKNOWNS = 13000


def parse(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--nx", type=int, nargs="+", default=[20],
                    help="resolution: the light drop's particles across its 4r box "
                         "(12-48), or the case's nx (default 20)")
    ap.add_argument("--case", default="light-drop",
                    help="'light-drop' (default: a drop --ratio times lighter, no surface "
                         "tension) or a case of 'sphframe list' (its own scene at --nx)")
    ap.add_argument("--ratio", type=float, default=None,
                    help="light-drop's density ratio bulk / drop (1-1e4; default 1000)")
    ap.add_argument("--gamma", type=float, default=None,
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
    if a.case == "light-drop":
        for nx in a.nx:
            if not 12 <= nx <= 48:
                ap.error(f"--nx = {nx} is out of range [12, 48] (a dense eigensolve of "
                         f"2 nx^2 unknowns)")
        a.ratio = 1000.0 if a.ratio is None else a.ratio
        a.gamma = 0.0 if a.gamma is None else a.gamma
        if not (0.0 <= a.gamma <= 1.0):
            ap.error(f"--gamma = {a.gamma} is out of range [0, 1] N/m")
        if not (1.0 <= a.ratio <= 1e4):
            ap.error(f"--ratio = {a.ratio} is out of range [1, 1e4]")
    else:
        for name in ("ratio", "gamma"):
            if getattr(a, name) is not None:
                ap.error(f"--{name} is light-drop's; --case {a.case} uses its own scene")
        a.ratio, a.gamma = 1.0, 0.0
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
        for nx in a.nx:
            try:
                cases.get(a.case).check_nx(nx)
            except ValueError as exc:
                ap.error(f"--nx: {exc}")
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


#: the forces that do not depend on the velocity: they add to a frozen step a part that
#: does not depend on it either, so the map is built without them (their pressures, a
#: thousand times the probe's, would otherwise put the solver's tolerance into every
#: column); the natural step is taken with them
AFFINE = ("Gravity", "SurfaceTension", "gravity", "surface_tension")


def make_scene(case, nx, ratio, gamma=0.0, affine=True):
    """The scene whose step is mapped: the light drop (surface tension ``gamma``), or a
    case's own scene at ``nx``; shifting and volume relaxation off in either; with
    ``affine=False`` without the forces of :data:`AFFINE`."""
    if case == "light-drop":
        from sphframe.cases.laplace import laplace_scene

        sc = laplace_scene(nx, gamma=gamma, rho_ratio=ratio, shifting=False)
    else:
        from sphframe import cases

        sc = cases.get(case).scene(nx)
        sc.shifting = False
    sc.volume_relaxation_time = None
    sc.volume_relaxation = 0.0
    if not affine:
        sc.physics = [p for p in sc.physics
                      if (p if isinstance(p, str) else type(p).__name__) not in AFFINE]
    return sc


def natural_step(case, nx, ratio, cap, gamma=0.0):
    """The scene's own first step (its stability limits at rest)."""
    from sphframe.integrator import Simulation

    sc = make_scene(case, nx, ratio, gamma)
    sc.corrector_cap_ratio = cap
    sc.corrector_cap_viscous_number = None          # the cap itself, in every step
    sim = Simulation(sc, threads=1, scheme="balanced")
    sim.step()
    return float(sim.state.dt)


def step_operator(case, nx, ratio, cap, dt, gamma=0.0):
    """The one-step map of the fluid velocities near rest at frozen positions, as a dict:
    ``S``, ``sim``, ``x0`` (the positions), ``loosened`` (columns whose pressure solve
    stalled at rtol 1e-9 and were taken at 1e-6), ``max_ppe_residual`` (the largest
    relative residual a column's solve was accepted at) and ``linearity`` (the relative
    change of the first column when its probe is ten times larger). Each column is the
    step from a small velocity less the step from rest, over that velocity, in the scene
    without the forces of :data:`AFFINE`."""
    from sphframe.guards import SimulationDiverged
    from sphframe.integrator import Simulation

    sc = make_scene(case, nx, ratio, gamma, affine=False)
    sc.corrector_cap_ratio = cap
    # the cap itself in every step (the default spares a fluid whose viscous number
    # reaches Scene.corrector_cap_viscous_number; the row says whether it would here)
    sc.corrector_cap_viscous_number = None
    sc.dt_fixed = dt
    # the map must be the step's, not the solver's: solve far below the modes' growth
    sc.meta["ppe_rtol"] = 1e-9
    # the map of balanced's step (another scheme carries state from step to step)
    sim = Simulation(sc, threads=1, scheme="balanced")
    st = sim.state
    nf, dim = st.n_fluid, st.dim
    n = nf * dim
    if n > MAX_UNKNOWNS:
        raise ValueError(f"--nx {nx} with --case {case}: {n} unknowns, more than the "
                         f"{MAX_UNKNOWNS} a dense eigensolve takes here; choose a smaller "
                         f"--nx")
    x0 = st.x.copy()
    # every field as built, put back before each column (plugins' fields included: a
    # warm start must not carry from one column to the next)
    saved = {k: a.copy() for k, a in st.arrays.items()}
    ppe = sim.scheme.ppe
    rtol = ppe.rtol
    # the probe moves its particle by 1e-7 dx within the step
    amp = 1e-7 * st.dx / dt
    stats = {"loosened": 0, "max_ppe_residual": 0.0}

    def column(c, size):
        for attempt in range(2):
            for k, a in saved.items():
                st.arrays[k][:] = a
            sim.model.fresh = False
            # every column the same first step: no re-sort of the particles, the same time
            st.t = 0.0
            st.step = 0
            if c >= 0:
                st.v[c // dim, c % dim] += size
            try:
                sim.step()
                break
            except SimulationDiverged:
                # a probe on one light particle can stall CG near 1e-6 (seen at nx = 30):
                # that column is taken at 1e-6 instead, and counted
                if attempt:
                    raise
                ppe.rtol = 1e-6
                stats["loosened"] += 1
        ppe.rtol = rtol
        stats["max_ppe_residual"] = max(stats["max_ppe_residual"],
                                        float(ppe.stats["last_residual"]))
        return st.v[:nf].ravel().copy()

    rest = column(-1, 0.0)
    s = np.zeros((n, n))
    for c in range(n):
        s[:, c] = (column(c, amp) - rest) / amp
    big = (column(0, 10.0 * amp) - rest) / (10.0 * amp)
    lin = float(np.linalg.norm(big - s[:, 0]) / max(np.linalg.norm(s[:, 0]), 1e-300))
    for k, a in saved.items():
        st.arrays[k][:] = a
    return {"S": s, "sim": sim, "x0": x0, "linearity": lin, **stats}


def where(mode, sim, x0):
    """The growing mode's share (of its sum of |u|^2 over the particles, not of kinetic
    energy) on the first heavy layer, and its radial share about the centre of the light
    phase; ``(None, None)`` with a single density."""
    st = sim.state
    nf, dim = st.n_fluid, st.dim
    x = x0[:nf]
    u = mode.reshape(nf, dim)
    e = (np.abs(u) ** 2).sum(1)
    rho = st.rho[:nf]
    heavy = rho > rho.min()
    light = ~heavy
    if not heavy.any():
        return None, None
    # heavy particles with a light neighbour closer than 1.5 dx, from the model's own
    # neighbour lists at the held positions
    st.x[:] = x0
    sim.model.fresh = False
    nb = sim.model.current_geometry()
    npair = nb.n_pairs
    rows = np.repeat(np.arange(nf), np.diff(nb.offsets[: nf + 1]))
    jj = nb.j[:npair]
    r2 = nb.rx[:npair] ** 2 + nb.ry[:npair] ** 2
    if dim == 3:
        r2 = r2 + nb.rz[:npair] ** 2
    near = (jj < nf) & (r2 < (1.5 * st.dx) ** 2)
    near &= heavy[rows] & light[np.minimum(jj, nf - 1)]
    first = np.zeros(nf, bool)
    first[rows[near]] = True
    ctr = x[light].mean(0)
    er = x - ctr
    er /= np.maximum(np.sqrt((er ** 2).sum(1)), 1e-300)[:, None]
    radial = np.abs((u * er).sum(1)) ** 2
    return float(e[first].sum() / e.sum()), float(radial.sum() / e.sum())


def heavy_viscous_number(sim, dt):
    """``heavy_viscous_number``: the least ``nu dt / dx^2`` over the particles of the
    heaviest fluid (None without viscosity), and ``default_spares_heavy``: whether the
    default ``Scene.corrector_cap_viscous_number`` would spare them from the cap at this
    step."""
    from sphframe import Scene
    from sphframe.schemes.balanced import viscous_numbers

    st = sim.state
    st.dt = dt
    number = viscous_numbers(st, sim.scene.dx)
    if number is None:
        return {"heavy_viscous_number": None, "default_spares_heavy": False}
    rho = st.rho[: st.n_fluid]
    least = float(number[rho == rho.max()].min())
    default = Scene.__dataclass_fields__["corrector_cap_viscous_number"].default
    return {"heavy_viscous_number": least,
            "default_spares_heavy": default is not None and least >= default}


def run(nx, ratio, cap, dt, case="light-drop", gamma=0.0):
    """One JSON row; ``dt`` None: the scene's own first step."""
    t0 = time.perf_counter()
    if dt is None:
        dt = natural_step(case, nx, ratio, cap, gamma)
    m = step_operator(case, nx, ratio, cap, dt, gamma)
    s, sim, x0 = m["S"], m["sim"], m["x0"]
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
           "columns_at_1e-6": m["loosened"], "max_ppe_residual": m["max_ppe_residual"],
           "linearity": m["linearity"], **heavy_viscous_number(sim, dt)}
    if radius > 1.0:
        first, radial = where(vec[:, order[0]], sim, x0)
        row["mode_on_first_heavy_layer"] = first
        row["mode_radial_share"] = radial
    row["wall_s"] = time.perf_counter() - t0
    return row


def main(argv=None):
    from sphframe.guards import SimulationDiverged

    a = parse(argv)
    rows = []
    for nx in a.nx:
        for cap in a.cap:
            try:
                row = run(nx, a.ratio, cap, a.dt, a.case, a.gamma)
            except ValueError as exc:
                print(f"projection_stability: error: {exc}", file=sys.stderr)
                return 2
            except SimulationDiverged as exc:
                print(f"projection_stability: error: the step at --dt {a.dt} did not hold "
                      f"({exc}); choose a smaller --dt", file=sys.stderr)
                return 2
            rows.append(row)
            if a.json:
                print(json.dumps(row), flush=True)
    if not a.json:
        print(f"{'case':>12} {'nx':>4} {'dt':>9} {'cap':>6} {'radius':>12} "
              f"{'growth/step':>12} {'first layer':>12} {'radial':>8} {'ppe res':>8} "
              f"{'wall s':>7}")
        for r in rows:
            cap = "none" if r["corrector_cap_ratio"] is None else f"{r['corrector_cap_ratio']:g}"
            fl = r.get("mode_on_first_heavy_layer")
            rd = r.get("mode_radial_share")
            fl = "" if fl is None else f"{fl:.2f}"
            rd = "" if rd is None else f"{rd:.2f}"
            print(f"{r['case']:>12} {r['nx']:4d} {r['dt']:9.3g} {cap:>6} "
                  f"{r['spectral_radius']:12.8f} {r['growth_per_step']:12.2e} {fl:>12} "
                  f"{rd:>8} {r['max_ppe_residual']:8.1e} {r['wall_s']:7.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
