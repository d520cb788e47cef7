"""The heat plugin's validations (issue 16): conduction between walls against the series
solution, the Rayleigh-Benard onset against linear stability theory, a hot drop in a
cold bulk of another conductivity; and its contract (entry point, bad input).

Everything is in units of the gap (or box) ``L``, the diffusion time ``L^2 / kappa`` and
the temperature difference; every run uses one numba thread.
"""

from __future__ import annotations

from importlib.metadata import entry_points

import numpy as np
import pytest
from sphframe_heat import Heat

import sphframe
from sphframe import Box, Circle, Fluid, Scene, Simulation
from sphframe.plugins import Periodic, Walls


def run(scene, t_end, every):
    return Simulation(scene, threads=1).run(t_end=t_end, output_every=every)


# ---- contract ----------------------------------------------------------------------------
def test_found_through_its_entry_point():
    eps = {ep.name: ep.value for ep in entry_points(group="sphframe.plugins")}
    assert eps.get("heat") == "sphframe_heat:Heat"
    assert "heat" in sphframe.known_plugins()


def test_bad_input_fails_early_naming_the_parameter():
    with pytest.raises(ValueError, match="conductivity"):
        Heat(conductivity=-1.0)
    with pytest.raises(ValueError, match="diffusion_number"):
        Heat(conductivity=1.0, diffusion_number=0.9)
    with pytest.raises(ValueError, match="walls side"):
        Heat(conductivity=1.0, walls={"front": 1.0})
    # a wall temperature on a periodic side: the scene says so at construction
    with pytest.raises(ValueError, match="left"):
        Scene(domain=Box(1.0, 1.0), dx=0.1, fluids=[Fluid("f", rho=1.0, mu=1.0)],
              physics=[Heat(conductivity=1.0, walls={"left": 1.0})],
              boundaries=[Periodic("x"), Walls(bottom="no-slip", top="no-slip")])
    # per-fluid values must name every fluid
    with pytest.raises(ValueError, match="missing"):
        Scene(domain=Box(1.0, 1.0), dx=0.1,
              fluids=[Fluid("a", rho=1.0, mu=1.0),
                      Fluid("b", rho=1.0, mu=1.0, region=Circle((0.5, 0.5), 0.2))],
              physics=[Heat(conductivity={"a": 1.0})], boundaries=[Walls()])


# ---- (a) conduction between two walls ----------------------------------------------------
def conduction_series(y, t, t1, t2, nmax=400):
    """``T(y, t)`` between a wall at ``t1`` (y = 0) and one at ``t2`` (y = 1) from a uniform
    ``t1`` (kappa = 1): the steady line plus the decaying sine series of ``(t1 - t2) y``."""
    n = np.arange(1, nmax + 1)[:, None]
    theta = (2.0 * (-1.0) ** (n + 1) / (n * np.pi) * np.sin(n * np.pi * y)
             * np.exp(-(n * np.pi) ** 2 * t)).sum(axis=0)
    return t1 + (t2 - t1) * y + (t1 - t2) * theta


def test_conduction_between_walls_follows_the_series_solution():
    nx, t1, t2 = 40, 1.0, 0.0
    dx = 1.0 / nx
    heat = Heat(conductivity=1.0, heat_capacity=1.0, initial=t1,
                walls={"bottom": t1, "top": t2})
    sc = Scene(domain=Box(10 * dx, 1.0), dx=dx, fluids=[Fluid("f", rho=1.0, mu=1.0)],
               physics=[heat], boundaries=[Periodic("x"), Walls(bottom="no-slip", top="no-slip")],
               shifting=False)
    ds = run(sc, 0.4, 0.01)
    t = ds.time.values
    errors = [np.abs(ds.temperature.values[k]
                     - conduction_series(ds.position.values[k, :, 1], t[k], t1, t2)).max()
              for k in range(len(t)) if t[k] >= 0.01 - 1e-12]
    # issue 16: max error <= 1 % of (T1 - T2) at nx = 40 over t >= 0.01 gap^2 / kappa
    assert max(errors) <= 0.01 * (t1 - t2), max(errors)
    # the Nusselt diagnostics against the same series: with e_n = exp(-n^2 pi^2 t), the
    # hot plate's heat over k dT L / D is 1 - 2 sum (-1)^(n+1) e_n, the cold plate's
    # 1 + 2 sum e_n; within the same 1 % from t = 0.05 (before, the cold plate's flux is
    # the steep start of the jump)
    n = np.arange(1, 401)[:, None]
    e = np.exp(-(n * np.pi) ** 2 * t[None, :])
    nu_hot = 1.0 - 2.0 * ((-1.0) ** (n + 1) * e).sum(axis=0)
    nu_cold = 1.0 + 2.0 * e.sum(axis=0)
    late = t >= 0.05 - 1e-12
    for name, exact in (("nusselt_hot", nu_hot), ("nusselt_cold", nu_cold),
                        ("nusselt", 0.5 * (nu_hot + nu_cold))):
        err = np.abs(ds[name].values[late] - exact[late]).max()
        assert err <= 0.01, (name, err)


# ---- (b) Rayleigh-Benard onset -----------------------------------------------------------
#: the box is 2 gaps wide (wavenumber pi): a lattice needs dx to divide both the gap and the
#: width, and 2 pi / 3.117 = 2.0158 gaps is no ratio of small integers. Linear theory
#: (Chebyshev collocation, 60 points, rigid plates, Pr = 1) at k = pi: Ra_c = 1707.92
#: (1707.76 at k = 3.117), growth rates -1.637 at Ra = 1500 and +5.543 at Ra = 2500
#: (kappa / H^2); interpolating those two linearly gives 1728.0.
RA_C = 1707.76
SIGMA_THEORY = {1500: -1.637, 2500: 5.543}


def growth_rate(ra, ny, t_end=0.6, eps=1e-3):
    """Growth rate (kappa / H^2) of the temperature perturbation's amplitude on
    ``cos(pi x) sin(pi y)``, fitted over t in [0.2, t_end] (after the start-up in which the
    flow builds up from rest)."""
    k = np.pi
    dx = 1.0 / ny

    def initial(x):
        return 1.0 - x[:, 1] + eps * np.cos(k * x[:, 0]) * np.sin(np.pi * x[:, 1])

    # H = kappa = nu = dT = 1: Ra = g beta
    heat = Heat(conductivity=1.0, heat_capacity=1.0, initial=initial,
                walls={"bottom": 1.0, "top": 0.0}, expansion=1.0, reference=0.5,
                gravity=(0.0, -float(ra)))
    sc = Scene(domain=Box(2.0, 1.0), dx=dx, fluids=[Fluid("f", rho=1.0, mu=1.0)],
               physics=["viscosity", heat],
               boundaries=[Periodic("x"), Walls(bottom="no-slip", top="no-slip")])
    ds = run(sc, t_end, 0.02)
    t = ds.time.values
    amp = np.array([((ds.temperature.values[i] - (1.0 - ds.position.values[i, :, 1]))
                     * np.cos(k * ds.position.values[i, :, 0])
                     * np.sin(np.pi * ds.position.values[i, :, 1])).sum()
                    for i in range(len(t))])
    sel = t >= 0.2 - 1e-12
    return float(np.polyfit(t[sel], np.log(np.abs(amp[sel])), 1)[0])


@pytest.mark.parametrize("ny", [20, pytest.param(30, marks=pytest.mark.slow)])
def test_rayleigh_benard_onset(ny):
    s_low, s_high = growth_rate(1500, ny), growth_rate(2500, ny)
    assert s_low < 0.0 < s_high, (s_low, s_high)
    ra_c = 1500.0 - 1000.0 * s_low / (s_high - s_low)
    # issue 16: the critical Ra from the growth rates within 5 % of 1707.76
    assert abs(ra_c / RA_C - 1.0) <= 0.05, (ra_c, s_low, s_high)


def test_buoyancy_as_a_potential_keeps_the_conduction_profile_at_rest():
    """Between plates the conduction profile is a rest state at any Ra. As an interfacial
    potential the buoyancy is balanced by the pressure to the solver's tolerance; the same
    force added as an acceleration is balanced only up to the projection's mismatch."""
    def vmax(balanced):
        heat = Heat(conductivity=1.0, heat_capacity=1.0, initial=lambda x: 1.0 - x[:, 1],
                    walls={"bottom": 1.0, "top": 0.0}, expansion=1.0, reference=0.5,
                    gravity=(0.0, -2500.0), balanced=balanced)
        sc = Scene(domain=Box(2.0, 1.0), dx=1.0 / 16, fluids=[Fluid("f", rho=1.0, mu=1.0)],
                   physics=["viscosity", heat],
                   boundaries=[Periodic("x"), Walls(bottom="no-slip", top="no-slip")])
        ds = run(sc, 0.2, 0.1)
        return float(np.sqrt((ds.velocity.values[-1] ** 2).sum(axis=1)).max())

    # kappa / H units: a growing mode at Ra = 2500 from 1e-6 stays below 1e-5 by t = 0.2
    assert vmax(True) < 1e-6
    assert vmax(False) > 1e-3


# ---- (c) a hot drop in a cold bulk -------------------------------------------------------
def test_hot_drop_conserves_heat_and_its_interface_flux():
    """A drop (k = 4, rho c_p = 2) at T = 1 in a bulk (k = 1, rho c_p = 1) at T = 0,
    insulated walls, fluid at rest: the heat content stays, the interface flux the plugin
    reports is what the drop loses, and the box ends uniform at the heat-capacity-weighted
    mean temperature."""
    nx = 32
    heat = Heat(conductivity={"bulk": 1.0, "drop": 4.0},
                heat_capacity={"bulk": 1.0, "drop": 2.0},
                initial={"bulk": 0.0, "drop": 1.0})
    sc = Scene(domain=Box(1.0, 1.0), dx=1.0 / nx,
               fluids=[Fluid("bulk", rho=1.0, mu=1.0),
                       Fluid("drop", rho=1.0, mu=1.0, region=Circle((0.5, 0.5), 0.25))],
               physics=[heat], boundaries=[Walls()], shifting=False)
    ds = run(sc, 0.4, 0.0025)
    h = ds.heat_content.values
    hd = ds.heat_content_dispersed.values
    c_total = float(ds.heat_capacity_total.values[0])
    t_eq = float(h[0]) / c_total
    exchanged = float(hd[0] - hd[-1])
    assert exchanged > 0.0
    # conservation: within 1 % of the heat the drop gives away
    assert np.abs(h - h[0]).max() <= 0.01 * exchanged, np.abs(h - h[0]).max() / exchanged
    # flux continuity: the heat the plugin reports crossing the interface (trapezoid in
    # time over records 2.5e-3 apart, from t = 0.02 when the rate varies slowly enough) is
    # the drop's loss, within 1 %
    t = ds.time.values
    q = ds.interface_heat_flow.values
    sel = (t >= 0.02 - 1e-12) & (t <= 0.1 + 1e-12)
    crossed = float(np.trapezoid(q[sel], t[sel]))
    lost = float(hd[sel][-1] - hd[sel][0])
    assert abs(crossed / lost - 1.0) <= 0.01, (crossed, lost)
    # equilibrium: uniform at H / C within 1 % of the temperature difference
    final = ds.temperature.values[-1]
    assert np.abs(final - t_eq).max() <= 0.01, (np.abs(final - t_eq).max(), t_eq)
