"""Hard cases: coarse, fixed numbers of steps, and each must stay healthy.

Every case asserts, through :func:`hard_helpers.assert_healthy`: all fields finite, kinetic
energy below a stated bound (the run guard enforces it during the run), the dispersed
phase's area within a stated tolerance, no particle outside the domain, and no guard trip.
The tolerances come from measured runs (figures next to each); run the file alone with
``pytest -m hard``. Other hard cases (bubble break-up, EHD drop, Couette drop) belong here
too, one test function each.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hard_helpers import assert_healthy, relative_drift, run_hard

from sphframe import cases
from sphframe.cases.laplace import laplace_scene
from sphframe.integrator import lattice_volume

pytestmark = pytest.mark.hard

VOLUME_TOL = 5e-3           # Taylor-Green total particle volume: measured drift 1.3e-3


def test_laplace_drop_density_ratio_1000_viscosity_ratio_100():
    """A drop 1000 times lighter and 100 times less viscous than the bulk, nx = 20, 1500
    steps at the stability limits (dt about 1e-3 s, capillary; the former viscous limit
    of min(rho) / max(mu), 1.28e-5 s, took the same 1500 steps to t = 0.0192 s).

    Measured (issue 17's limits): 1390 steps to t = 1.92 s; drop area drift 1.6e-4 by
    t = 0.0192 s (the span and tolerance of the former test, then 1.5e-5 in 1500 steps)
    and 6.8e-3 by t = 1.92 s, against the laplace case's area tolerance of 1 % (validation
    table); kinetic energy at most 2.3e-6 of the surface energy 2 pi r gamma; capillary
    number of the spurious currents at most 0.022, 0.0070 with the curvature carried to the
    interface (``to_interface``, the default since; area drift 1.8e-3 by t = 1.92 s) (the
    pressure-jump diagnostic is NaN at this resolution: no particle lies deeper than 3h
    inside the drop).
    """
    n_steps = 1500
    sc = laplace_scene(20, rho_ratio=1000, mu_ratio=100)
    m = sc.meta
    surface_energy = 2 * math.pi * m["r"] * m["gamma"]
    early = 1500 * 0.125 * sc.h**2 * (m["rho"] / m["rho_ratio"]) / m["mu"]
    sim, ds, _ = run_hard(sc, n_steps, output_every=early / 4,
                          ke_bound=1e-3 * surface_energy)
    assert sim.state.t > 50 * early             # the step is no longer the old bound's
    assert_healthy(sim, ds, n_steps=n_steps, ke_max=1e-3 * surface_energy, area_tol=1e-2)
    assert relative_drift(ds.drop_area.sel(time=slice(0.0, early * (1 + 1e-9))).values) \
        <= 2e-4
    assert np.nanmax(ds.capillary_number.values) < 0.05
    # the scene is symmetric: the drop stays put (measured centroid shift 1.4e-10 dx)
    cx, cy = ds.drop_centroid_x.values, ds.drop_centroid_y.values
    assert np.hypot(cx - cx[0], cy - cy[0]).max() < 1e-4 * sc.dx


def test_long_taylor_green_run():
    """Taylor-Green vortices at Re = 1000, nx = 20, 3000 steps of dt = 0.005 s (t = 15 s,
    15 vortex turnover times L/U).

    Nothing drives the flow, so its kinetic energy may only fall. Measured: it falls at
    every record, to 0.057 of the start, and stays between 0.537 and 1 times the analytic
    decay ``exp(-16 pi^2 nu t)`` (the coarse lattice adds dissipation).
    """
    n_steps, dt = 3000, 0.005
    case = cases.get("taylor-green")
    sc = case.scene(20, re=1000.0)
    sc.dt_max = dt
    ke0 = 0.25                      # 0.5 rho U^2 / 2 over the unit square
    sim, ds, _ = run_hard(sc, n_steps, output_every=n_steps * dt / 20, ke_bound=ke0)
    assert_healthy(sim, ds, n_steps=n_steps, ke_max=ke0)
    assert sim.state.t == pytest.approx(n_steps * dt)
    ke = ds.kinetic_energy.values
    assert np.all(np.diff(ke) < 0)
    ratio = ke / (ke[0] * np.exp(-16 * np.pi**2 * sc.meta["nu"] * ds.time.values))
    assert ratio.min() > 0.45 and ratio.max() <= 1.0 + 1e-9
    # the particles keep filling the periodic box: total volume conserved
    nf = sim.state.n_fluid
    vol0 = nf * lattice_volume(sc.dx, sc.h)
    assert relative_drift([vol0, sim.state.vol[:nf].sum()]) < VOLUME_TOL


@pytest.mark.parametrize("S, R, ca_e, sign", [(0.5, 3.0, 1.0, 1), (1.0, 0.1, 0.5, -1)])
def test_ehd_drop_strong_field(S, R, ca_e, sign):
    """A drop in a field ten times the linear regime's (ehd-drop, nx = 32, 300 steps, to
    t = 0.2 s): it stretches to |D_N| ~ 0.65-0.72 along (prolate) or across (oblate) the
    field.

    Measured: prolate D_N = 0.64, area drift 1.0 %, kinetic energy at most 2.2e-3 J/m;
    oblate D_N = -0.72, area drift 1.6 %, kinetic energy at most 1.05e-2 J/m (surface
    energy 2 pi r gamma = 6.3e-2 J/m).
    """
    from sphframe.cases.ehd_drop import ehd_drop_scene

    sc = ehd_drop_scene(32, S=S, R=R, ca_e=ca_e, box_over_r=8.0)
    bound = 0.4 * 2 * math.pi * sc.meta["r"] * sc.meta["gamma"]
    sim, ds, _ = run_hard(sc, 300, output_every=0.02, ke_bound=bound)
    assert_healthy(sim, ds, n_steps=300, ke_max=bound, area_tol=0.03)
    assert sign * ds.field_deformation.values[-1] > 0.4
    assert np.all(np.isfinite(ds.electric_field.values))


def test_couette_drop_extreme_field():
    """The Couette drop with S = 10, R = 0.2 (paper Fig. 11) at E0 = 5 V/m (Ca_E = 0.1),
    nx = 96, 300 steps (t* = 1.6): the drop stretches along the flow into a slender
    spindle.

    Measured: D_f 0.72, area drift 6.7e-3 (2.4e-2 at nx = 64, where r = 4 dx), kinetic
    energy at most 1.9e-4 J/m.
    """
    sc = cases.get("couette-drop").scene(96, S=10.0, R=0.2, E0=5.0, t_star_end=2.0)
    sim, ds, _ = run_hard(sc, 300, output_every=0.05)
    assert_healthy(sim, ds, n_steps=300, ke_max=1e-3, area_tol=0.015)
    assert ds.drop_deformation.values[-1] > 0.4
