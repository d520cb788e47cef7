"""Measured drift and runtime of the hard cases of tests/test_hard.py (same scenes, same
numbers of steps), the figures its tolerances are set from.

    NUMBA_NUM_THREADS=1 python benchmarks/hard_cases.py
"""

from __future__ import annotations

import math
import os
import sys

import numba
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))

from hard_helpers import relative_drift, run_hard  # noqa: E402

from sphframe import cases  # noqa: E402
from sphframe.cases.laplace import laplace_scene  # noqa: E402
from sphframe.integrator import lattice_volume  # noqa: E402


def laplace_1000_100():
    sc = laplace_scene(20, rho_ratio=1000, mu_ratio=100)
    m = sc.meta
    es = 2 * math.pi * m["r"] * m["gamma"]
    # the span the former viscous limit (min rho / max mu) reached in 1500 steps
    early = 1500 * 0.125 * sc.h**2 * (m["rho"] / m["rho_ratio"]) / m["mu"]
    sim, ds, wall = run_hard(sc, 1500, early / 4, ke_bound=1e-3 * es)
    ke = ds.kinetic_energy.values
    cx, cy = ds.drop_centroid_x.values, ds.drop_centroid_y.values
    first = ds.drop_area.sel(time=slice(0.0, early * (1 + 1e-9))).values
    print(f"laplace rho_ratio 1000 mu_ratio 100, nx 20, {sim.state.step} steps to "
          f"t = {sim.state.t:.4g} s: wall {wall:.1f} s; drop area drift "
          f"{relative_drift(first):.2e} by t = {early:.4g} s, "
          f"{relative_drift(ds.drop_area.values):.2e} by the end; kinetic energy max "
          f"{ke.max():.3e} J/m ({ke.max() / es:.2e} of the surface energy); capillary number "
          f"max {np.nanmax(ds.capillary_number.values):.4f}; centroid shift "
          f"{np.hypot(cx - cx[0], cy - cy[0]).max() / sc.dx:.2e} dx")


def taylor_green_long():
    sc = cases.get("taylor-green").scene(20, re=1000.0)
    sc.dt_max = 0.005
    sim, ds, wall = run_hard(sc, 3000, 3000 * 0.005 / 20, ke_bound=0.25)
    ke = ds.kinetic_energy.values
    ratio = ke / (ke[0] * np.exp(-16 * np.pi**2 * sc.meta["nu"] * ds.time.values))
    nf = sim.state.n_fluid
    vd = relative_drift([nf * lattice_volume(sc.dx, sc.h), sim.state.vol[:nf].sum()])
    print(f"taylor-green Re 1000, nx 20, {sim.state.step} steps to t = {sim.state.t:.4g} s: "
          f"wall {wall:.1f} s; kinetic energy end/start {ke[-1] / ke[0]:.4f}, falling at every "
          f"record: {bool(np.all(np.diff(ke) < 0))}; KE / analytic decay in "
          f"[{ratio.min():.4f}, {ratio.max():.4f}]; total particle volume drift {vd:.2e}")


if __name__ == "__main__":
    import argparse

    argparse.ArgumentParser(description="Drift and runtime of the hard cases of "
                                        "tests/test_hard.py (Laplace drop at density ratio "
                                        "1000, Taylor-Green at Re 1000 for 3000 steps), on "
                                        "one thread; takes no options.").parse_args()
    numba.set_num_threads(1)
    laplace_1000_100()
    taylor_green_long()
