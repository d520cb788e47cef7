"""Gravity in the projection's own operators (the potential ``(rho, g . x)``).

A fluid at rest under gravity is an exact discrete equilibrium when the force and the
pressure gradient that holds it are the same pair differences. Added as a body force
``g`` to the intermediate velocity, the pressure that balances it comes from a Laplacian
that is not the divergence of the corrected gradient: on a disordered particle set, and
next to an interface where the corrector's coefficients are capped (density ratios above
10), the two do not cancel and the fluid starts to move.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from sphframe import Box, Fluid, HistoryError, Scene, Simulation
from sphframe.plugins import Gravity, Periodic, Walls

G = 9.81


def tank(rho_top, dx, scheme="balanced"):
    """A closed unit box: water below y = 0.5 and a fluid of ``rho_top`` above (water
    throughout for ``rho_top`` 1000), both at rest at t = 0, pressure gauged at the top."""
    fluids = [Fluid("heavy", rho=1000.0, mu=1e-2)]
    if rho_top != 1000.0:
        fluids = [Fluid("light", rho=rho_top, mu=1e-2),
                  Fluid("heavy", rho=1000.0, mu=1e-2, region=Box(1.0, 0.5))]
    return Scene(domain=Box(1.0, 1.0), dx=dx, fluids=fluids,
                 physics=["viscosity", Gravity((0.0, -G))], boundaries=[Walls()],
                 pressure_reference="top", shifting=False, scheme=scheme)


def hydrostatic(y, rho_top, y_top):
    """The weight of the column above ``y`` minus that above the gauge layer ``y_top``."""
    def above(z):
        top = rho_top * (1.0 - np.maximum(z, 0.5))
        return G * (top + 1000.0 * np.maximum(0.5 - z, 0.0))
    return above(y) - above(y_top)


@pytest.mark.parametrize("scheme", ["balanced", "ipc2"])
@pytest.mark.parametrize("rho_top", [1.0, 1000.0 / 11.0])
def test_layers_above_the_cap_ratio_stay_at_rest(rho_top, scheme):
    """Density ratios 1000 and 11, beyond the corrector's cap (10). Measured: 2-5e-9 m/s
    after 0.25 s, the pressure within 1e-9 rho g H of the two slopes; as a body force
    (before the ninth session) the water was thrown up at 0.56 / 0.74 m/s (balanced, ratio 1000
    / 11) and 0.40 / 0.54 m/s (ipc2)."""
    dx = 1.0 / 16.0
    ds = Simulation(tank(rho_top, dx, scheme)).run(0.25, output_every=0.125)
    v = ds.velocity.values
    vmax = float(np.sqrt((v * v).sum(-1)).max())
    assert vmax < 1e-6 * np.sqrt(G), f"spurious velocity {vmax:.3g} m/s"
    y = ds.position.values[-1][:, 1]
    p = ds.pressure.values[-1]
    exact = hydrostatic(y, rho_top, 1.0 - 0.5 * dx)
    assert np.abs(p - exact).max() < 1e-6 * 1000.0 * G
    ds.close()


def test_layers_stay_at_rest_in_3d():
    """A closed unit cube, dx = 1/10, water under a fluid 1000 times lighter. Measured:
    3.1e-8 m/s after 0.25 s; as a body force (before the ninth session) 0.57 m/s."""
    sc = Scene(domain=Box(1.0, 1.0, 1.0), dx=0.1,
               fluids=[Fluid("light", rho=1.0, mu=1e-2),
                       Fluid("heavy", rho=1000.0, mu=1e-2, region=Box((1.0, 0.5, 1.0)))],
               physics=["viscosity", Gravity()], boundaries=[Walls()],
               pressure_reference="top", shifting=False)
    ds = Simulation(sc).run(0.25, output_every=0.125)
    v = ds.velocity.values
    vmax = float(np.sqrt((v * v).sum(-1)).max())
    assert vmax < 1e-6 * np.sqrt(G), f"spurious velocity {vmax:.3g} m/s"
    ds.close()


def test_a_disordered_tank_stays_at_rest():
    """Water on a lattice jittered by up to 0.2 dx. Measured: 1.6e-9 m/s after 0.2 s; as
    a body force 0.065 m/s (the mismatch of the pressure equation's Laplacian and the
    corrected gradient, times g; 0.16 m/s at dx = 1/32)."""
    sim = Simulation(tank(1000.0, 1.0 / 24.0))
    st = sim.state
    nf = st.n_fluid
    st.x[:nf] += 0.2 * st.dx * np.random.default_rng(1).uniform(-1.0, 1.0, (nf, 2))
    ds = sim.run(0.2, output_every=0.1)
    v = ds.velocity.values
    vmax = float(np.sqrt((v * v).sum(-1)).max())
    assert vmax < 1e-6 * np.sqrt(G), f"spurious velocity {vmax:.3g} m/s"
    ds.close()


@pytest.mark.parametrize("scheme", ["balanced", "ipc2", "paper"])
def test_gravity_acts_once_in_every_scheme(scheme):
    """The column's weight, whether gravity enters as the potential (``balanced``,
    ``ipc2``) or as a force (``paper``, which never calls the balanced-force hook): the
    bottom row's pressure is rho g (H - y) (``paper``'s eq. 9 misses it by half a percent,
    README), never twice that, never zero."""
    dx = 1.0 / 16.0
    ds = Simulation(tank(1000.0, dx, scheme)).run(0.02)
    y = ds.position.values[-1][:, 1]
    p = ds.pressure.values[-1]
    bottom = y < dx
    ratio = p[bottom] / hydrostatic(y[bottom], 1000.0, 1.0 - 0.5 * dx)
    assert np.abs(ratio - 1.0).max() < 1e-2
    ds.close()


def test_a_periodic_component_of_gravity_stays_a_force():
    """g along a periodic axis has no potential (x wraps): it drives the channel. Over
    the first 0.01 s the mean velocity of the water between no-slip walls 1 m apart is
    g_x t less the walls' viscous drag (a few per cent at nu 1e-5 m2/s); the wall-normal
    component is held by the pressure."""
    gx = 0.5
    sc = Scene(domain=Box(1.0, 1.0), dx=1.0 / 16.0,
               fluids=[Fluid("water", rho=1000.0, mu=1e-2)],
               physics=["viscosity", Gravity((gx, -G))],
               boundaries=[Periodic("x"), Walls(bottom="no-slip", top="no-slip")])
    ds = Simulation(sc).run(0.01)
    v = ds.velocity.values[-1]
    t = float(ds.time.values[-1])
    assert 0.9 < v[:, 0].mean() / (gx * t) <= 1.0
    assert np.abs(v[:, 1]).max() < 1e-6 * gx * t
    # and the wall-normal component is held: the pressure's slope is rho g
    y = ds.position.values[-1][:, 1]
    slope = np.polyfit(y, ds.pressure.values[-1], 1)[0]
    assert slope == pytest.approx(-1000.0 * G, rel=1e-3)
    ds.close()


def test_the_corrector_cap_is_a_scene_choice():
    """``Scene.corrector_cap_ratio``: None lifts the cap. Hysing's test case 2 (density
    ratio 1000) at nx = 20 to t = 1.2 s: measured V_max1 0.2423 m/s at 0.710 s uncapped
    (-4.0 % from the benchmark's 0.2524 at 0.7332), 0.2243 at 0.831 capped (-11 %); the
    bound, 6 %, is twice the table's tolerance."""
    from sphframe import cases

    case = cases.get("hysing2")
    sc = case.scene(20)
    sc.corrector_cap_ratio = None
    sim = Simulation(sc, threads=1)
    ds = sim.run(1.2, output_every=case.output_every(sc))
    v1, _, extra = case.evaluate(ds, sc)
    assert abs(v1 / 0.2524 - 1.0) < 0.06, v1
    assert abs(extra["t_V_max1"] / 0.7332 - 1.0) < 0.05, extra["t_V_max1"]
    assert json.loads(ds.attrs["scheme_params"])["acceleration_cap_ratio"] is None
    ds.close()
    with pytest.raises(ValueError, match=r"corrector_cap_ratio = 1 is out of range \(1, inf\)"):
        Scene(domain=Box(1.0, 1.0), dx=0.1, fluids=[Fluid("w", rho=1000.0, mu=1e-3)],
              corrector_cap_ratio=1)


def test_the_cap_spares_a_heavy_fluid_whose_viscosity_damps_the_mode():
    """``Scene.corrector_cap_viscous_number``: in a step whose heavy-fluid viscous number
    ``nu dt / dx^2`` reaches it, the heavy particles keep the path-averaged coefficient;
    below it, and always with None, they are capped at their own ``1/rho``."""
    from sphframe import cases

    def coefficients(dt, threshold=0.01):
        sc = cases.get("hysing2").scene(20)
        sc.corrector_cap_viscous_number = threshold
        sim = Simulation(sc, threads=1)
        scheme, st, nb = sim._scheme, sim.state, sim.nbrs
        st.dt = dt
        full = scheme.inverse_density_pairs(nb).copy()
        return full, scheme.acceleration_pairs(nb, full).copy(), sim

    nu_heavy, dx = 10.0 / 1000.0, 1.0 / 20.0
    at = lambda number: number * dx * dx / nu_heavy          # noqa: E731
    full, capped, sim = coefficients(at(0.009))
    assert np.any(capped < full)                  # below the threshold: capped pairs
    st, nb = sim.state, sim.nbrs
    rows = np.repeat(np.arange(st.n_fluid), np.diff(nb.offsets))
    heavy = st.rho[rows] > 10.0 * st.rho[nb.j]
    assert np.all(capped[heavy] <= 1.0 / st.rho[rows][heavy] * (1 + 1e-15))
    full, spared, _ = coefficients(at(0.011))
    assert np.array_equal(spared, full)           # at and above it: none
    full, always, _ = coefficients(at(0.011), threshold=None)
    assert np.array_equal(always, capped) and np.any(always < full)
    with pytest.raises(ValueError, match=r"corrector_cap_viscous_number = -1.0 is out of range"):
        Scene(domain=Box(1.0, 1.0), dx=0.1, fluids=[Fluid("w", rho=1000.0, mu=1e-3)],
              corrector_cap_viscous_number=-1.0)


def test_a_restart_names_a_changed_corrector_cap(tmp_path):
    """A history written uncapped does not continue under the default cap in silence: the
    refusal names the scene setting, not only the scheme's parameter."""
    sc = tank(1.0, 1.0 / 8.0)
    sc.corrector_cap_ratio = None
    out = tmp_path / "uncapped.nc"
    Simulation(sc).run(0.02, out=out)
    with pytest.raises(HistoryError, match=r"acceleration_cap_ratio' \(Scene\.corrector_cap_"):
        Simulation(tank(1.0, 1.0 / 8.0)).restart(out)
