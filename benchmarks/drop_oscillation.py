"""A 2D drop's mode-2 oscillation against Rayleigh's frequency: the restoring curvature as
the pressure sees it.

A drop of radius r, released at rest as an ellipse of the same area (semi-axes r (1 + eps)
and r / (1 + eps)), in a closed box of ``--box`` r, both fluids of density 1 and viscosity
``--mu``, gamma = 1, r = 1. Its deformation D = (sqrt(Ixx) - sqrt(Iyy)) / (sqrt(Ixx) +
sqrt(Iyy)) (the drop particles' second moments) is sampled every 0.05 and fitted with
``A exp(-beta t) cos(omega t + phi) + c``. Rayleigh's inviscid frequency of mode n for a
2D drop in another fluid is ``omega^2 = n (n^2 - 1) gamma / ((rho_in + rho_out) r^3)``,
3 for n = 2 here. ``omega^2 / omega_R^2`` is the fraction of the restoring stiffness the
discrete surface tension carries (less the viscous and finite-amplitude shifts, which do
not depend on the curvature's discretisation): the measure that
``benchmarks/csf_curvature.py`` approaches statically, here through the balanced
projection's own pressure.

    python benchmarks/drop_oscillation.py --r-dx 8 12 --spread band fringe interface
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def oscillation(r_dx, spread="band", mu=0.02, eps=0.15, box=8.0, t_end=8.0, every=0.05,
                to_interface=True):
    """One run; returns a dict with the fitted ``omega``, ``beta`` and their context."""
    from scipy.optimize import curve_fit

    from sphframe import Box, Ellipse, Fluid, Scene, Simulation
    from sphframe.plugins import SurfaceTension, Walls

    r = 1.0
    side = box * r
    c = side / 2
    shape = Ellipse((c, c), r * (1 + eps), r / (1 + eps))
    scene = Scene(domain=Box(side, side), dx=r / r_dx,
                  fluids=[Fluid("outer", rho=1.0, mu=mu),
                          Fluid("drop", rho=1.0, mu=mu, region=shape)],
                  physics=["viscosity",
                           SurfaceTension(1.0, spread=spread, to_interface=to_interface)],
                  boundaries=[Walls()])
    sim = Simulation(scene, threads=1)
    st = sim.state
    nf = st.n_fluid
    times, defs = [], []
    t0 = time.perf_counter()
    k = 0
    while True:
        drop = st.phase[:nf] == 1               # the order changes when particles re-sort
        x = st.x[:nf][drop] - c
        a, b = np.sqrt((x[:, 0] ** 2).mean()), np.sqrt((x[:, 1] ** 2).mean())
        times.append(st.t)
        defs.append((a - b) / (a + b))
        if st.t >= t_end * (1 - 1e-12):
            break
        k += 1
        target = min(t_end, k * every)
        while st.t < target * (1 - 1e-12):
            sim.step(target)
    wall = time.perf_counter() - t0
    t, d = np.array(times), np.array(defs)

    def model(t, amp, beta, omega, phase, offset):
        return amp * np.exp(-beta * t) * np.cos(omega * t + phase) + offset

    omega_r = np.sqrt(2 * (2**2 - 1) / 2.0)     # n (n^2 - 1) gamma / ((rho_i + rho_o) r^3)
    p, _ = curve_fit(model, t, d, p0=[d[0], 0.1, omega_r, 0.0, 0.0])
    return {"r_dx": r_dx, "spread": spread, "to_interface": to_interface, "mu": mu,
            "eps": eps, "box_over_r": box,
            "omega": float(abs(p[2])), "omega_rayleigh": float(omega_r),
            "omega_ratio": float(abs(p[2]) / omega_r),
            "stiffness_ratio": float((p[2] / omega_r) ** 2), "damping": float(p[1]),
            "D0": float(d[0]), "n_fluid": int(nf), "steps": int(st.step),
            "wall_s": round(wall, 2)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--r-dx", type=float, nargs="+", default=[8.0, 12.0])
    ap.add_argument("--spread", nargs="+", default=["band"],
                    help="the surface_tension plugin's curvature spreading")
    ap.add_argument("--to-interface", type=int, nargs="+", default=[1], choices=[0, 1],
                    help="SurfaceTension(to_interface=...): 1 (the default) carries each "
                         "curvature to the C = 1/2 level before it is spread")
    ap.add_argument("--mu", type=float, default=0.02, help="viscosity of both fluids")
    ap.add_argument("--eps", type=float, default=0.15, help="initial aspect: a = r (1 + eps)")
    a = ap.parse_args(argv)
    from sphframe.plugins.surface_tension import SPREADS

    if any(not r >= 4.0 for r in a.r_dx):
        raise SystemExit(f"--r-dx must be >= 4 (particles per drop radius), got {a.r_dx}")
    if any(sp not in SPREADS for sp in a.spread):
        raise SystemExit(f"--spread must be one of {', '.join(SPREADS)}, got {a.spread}")
    if not 0.0 < a.eps < 0.5:
        raise SystemExit(f"--eps must lie in (0, 0.5), got {a.eps}")
    if not a.mu > 0.0:
        raise SystemExit(f"--mu must be > 0, got {a.mu}")
    for r_dx in a.r_dx:
        for spread in a.spread:
            for ti in a.to_interface:
                print(json.dumps(oscillation(r_dx, spread, mu=a.mu, eps=a.eps,
                                             to_interface=bool(ti))), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
