"""The energy budget: kinetic (core), gravitational, surface and viscous terms, each from
the plugin that owns it, and their sum ``energy_total``."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sphframe import Simulation, cases
from sphframe.cases.laplace import laplace_scene


@pytest.mark.parametrize("scheme, lost", [("balanced", 0.06), ("ipc2", 0.03)])
def test_taylor_green_kinetic_energy_goes_into_dissipation(scheme, lost):
    """Periodic box, no walls: what the kinetic energy loses the viscous force has
    dissipated, but for the scheme's own loss (measured 4.6 % and 2.1 % of the initial
    energy by t = 0.5 at nx = 30)."""
    sc = cases.get("taylor-green").scene(30)
    ds = Simulation(sc, scheme=scheme).run(0.5, 0.1)
    ke, d, tot = (ds[k].values for k in ("kinetic_energy", "viscous_dissipation",
                                         "energy_total"))
    assert d[0] == 0.0 and np.all(np.diff(d) > 0)
    np.testing.assert_allclose(tot, ke + d, rtol=1e-12)
    # the dissipation itself: the exact energy decays as exp(-16 pi^2 nu t)
    exact = ke[0] * (1 - math.exp(-16 * math.pi**2 * 0.01 * 0.5))
    assert d[-1] == pytest.approx(exact, rel=0.1)
    assert 0.0 < 1.0 - tot[-1] / tot[0] < lost


def test_square_drop_surface_energy_turns_into_dissipation():
    """A square drop relaxing: its interface shortens (surface energy gamma * length
    falls by 6 %), the flow dissipates it, the total keeps within 0.5 %."""
    from sphframe.cases.laplace import SquareDrop

    sc = SquareDrop().scene(40)
    ds = Simulation(sc).run(0.3, 0.1)
    es = ds["surface_energy"].values
    gamma, r = 0.01, 0.01
    # a square of the circle's area has the perimeter 4 sqrt(pi) r
    assert es[0] == pytest.approx(gamma * 4 * math.sqrt(math.pi) * r, rel=0.05)
    assert es[-1] < 0.97 * es[0]
    assert ds["viscous_dissipation"].values[-1] > 0.5 * (es[0] - es[-1])
    tot = ds["energy_total"].values
    assert abs(tot[-1] / tot[0] - 1) < 5e-3


def test_static_drop_surface_energy_is_gamma_times_the_circumference():
    sim = Simulation(laplace_scene(40))
    e = sim.diagnostics()["surface_energy"]
    assert e == pytest.approx(0.01 * 2 * math.pi * 0.01, rel=0.03)


def test_gravitational_energy_of_a_box_at_rest():
    c = cases.get("hydrostatic")
    sim = Simulation(c.scene(20))
    d0 = sim.diagnostics()
    # -sum m g.x = M g H / 2 for a full box of height H (g along -y)
    assert d0["gravitational_energy"] == pytest.approx(c.rho * 1.0 * c.g * 0.5, rel=0.02)
    sim.run(0.1, 0.05)
    d1 = sim.diagnostics()
    assert d1["gravitational_energy"] == pytest.approx(d0["gravitational_energy"], rel=1e-9)


def test_restart_continues_the_dissipation(tmp_path):
    def scene():
        return cases.get("taylor-green").scene(20)

    full = Simulation(scene()).run(0.2, 0.1, out=tmp_path / "full.nc")
    part = tmp_path / "part.nc"
    Simulation(scene()).run(0.1, 0.1, out=part)
    ds = Simulation(scene()).restart(part).run(0.2, 0.1, out=part)
    assert ds["viscous_dissipation"].values[-1] == pytest.approx(
        full["viscous_dissipation"].values[-1], rel=1e-9)


def test_gravity_through_a_periodic_axis_counts_its_work(tmp_path):
    """Poiseuille flow is driven by a body force along the periodic x: a position there is
    no potential, so the budget takes the force's work instead. It closes (energy_total
    stays near zero while the dissipation grows past the kinetic energy), and a restart
    continues the work from the history."""
    sc = cases.get("poiseuille").scene(12)
    sim = Simulation(sc, threads=1)
    ds = sim.run(0.6, 0.2, out=tmp_path / "p.nc")
    diss = float(ds.viscous_dissipation[-1])
    assert diss > 2 * float(ds.kinetic_energy[-1]) > 0
    assert np.all(np.abs(ds.energy_total.values) < 0.01 * diss)
    sim2 = Simulation(cases.get("poiseuille").scene(12), threads=1).restart(tmp_path / "p.nc")
    ds2 = sim2.run(0.8, 0.2, out=tmp_path / "p.nc")
    assert ds2.gravitational_energy[-1] < ds.gravitational_energy[-1]   # the work goes on
    assert np.all(np.abs(ds2.energy_total.values) < 0.01 * float(ds2.viscous_dissipation[-1]))
