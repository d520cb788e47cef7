"""Time-step limits from the discrete operators (issue 17): the viscous limit is the
Gershgorin bound of the viscous Laplacian itself, the viscosity gradient of the full
stress is the one that Laplacian sees, the capillary limits use the interface's mean
density."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sphframe import Box, Circle, Fluid, Plugin, Scene, Simulation
from sphframe import operators as op
from sphframe.kernel import kernel_values
from sphframe.plugins import Periodic, Walls
from sphframe.timestep import interface_density


class Needs(Plugin):
    name = "needs"
    requires = ("correction_fluid", "moment_trace")


def _cloud(periodic, jitter, seed=3, nx=20):
    """A unit box of two fluids (a disc of rho 1000, mu 1 in rho 1, mu 0.01), walls with a
    no-slip velocity condition or periodic on both axes, positions jittered by ``jitter``
    dx."""
    bounds = [Periodic("x", "y")] if periodic else [Walls()]
    sim = Simulation(Scene(domain=Box(1.0, 1.0), dx=1.0 / nx, boundaries=bounds,
                           physics=["viscosity", Needs()], dt_max=1e-3,
                           fluids=[Fluid("light", rho=1.0, mu=0.01),
                                   Fluid("heavy", rho=1000.0, mu=1.0,
                                         region=Circle((0.5, 0.5), 0.25))]))
    st = sim.state
    nf = st.n_fluid
    rng = np.random.default_rng(seed)
    st.x[:nf] += jitter * st.dx * rng.uniform(-1.0, 1.0, (nf, 2))
    return sim, st, sim.model.geometry()


def _limit(sim, name):
    """The ``(dt, reason, hint)`` of the plugin whose reason starts with ``name``."""
    found = sim._scheme.hook.sph_dt_limit(state=sim.state, nbrs=sim.model.current_geometry())
    return next(lim for lim in found if lim and lim[1].startswith(name))


def _euler_growth(st, nb, coef, bc, factor, steps=150, seed=1):
    """max |u| after ``steps`` forward-Euler steps of ``du/dt = L u / rho`` at ``factor``
    times ``1 / max(rate)``, over its starting value (random data: every mode)."""
    nf = st.n_fluid
    rate = op.laplacian_rate(st, nb, coef=coef, bc=bc, divide=st.rho)
    dt = factor / rate.max()
    u = np.zeros((st.n, 2))
    u[:nf] = np.random.default_rng(seed).standard_normal((nf, 2))
    u0 = np.abs(u[:nf]).max()
    out = np.empty((nf, 2))
    for _ in range(steps):
        u[:nf] += dt * op.laplacian(st, nb, u, out, coef=coef, bc=bc, divide=st.rho)
    return np.abs(u[:nf]).max() / u0


@pytest.mark.parametrize("periodic", [True, False])
def test_explicit_viscous_step_at_the_rate_bound_never_grows(periodic):
    """At ``dt = 1 / max(rate)`` the forward-Euler matrix ``I + dt L`` has rows with a
    non-negative diagonal and absolute row sums at most 1, so ``max |u|`` cannot grow, on a
    jittered two-fluid cloud with a harmonic ``mu_ij`` that jumps 100x and ``rho`` 1000x,
    walls with their no-slip mirror included; at twice the bound the same data blows up
    (the bound is within 2x of the operator's true limit)."""
    sim, st, nb = _cloud(periodic, 0.2)
    coef = op.pair_mean(st, nb, st["mu"])
    bc = None if periodic else st.boundary("v")
    assert _euler_growth(st, nb, coef, bc, 1.0) <= 1.0 + 1e-12
    assert _euler_growth(st, nb, coef, bc, 2.0) > 10.0


def test_viscous_limit_on_a_lattice_is_the_kernel_sum():
    """One fluid on a periodic lattice: the viscosity plugin's limit is
    ``rho / (mu (4 / tr a) sum_j V |F_ij|)``, computed here from the kernel alone: 0.208
    h^2 / nu for h = 1.6 dx, 1.66x the former ``0.125 h^2 / nu``."""
    nx = 20
    dx = 1.0 / nx
    sim = Simulation(Scene(domain=Box(1.0, 1.0), dx=dx, boundaries=[Periodic("x", "y")],
                           physics=["viscosity"], dt_max=1.0,
                           fluids=[Fluid("water", rho=2.0, mu=0.5)]))
    sim.step()
    dt, reason, _ = _limit(sim, "viscosity")
    h = sim.state.h
    g = np.arange(-4, 5) * dx
    gx, gy = np.meshgrid(g, g)
    r = np.hypot(gx, gy).ravel()
    r = r[(r > 0) & (r < 2 * h)]
    _, f = kernel_values(r, h)
    vol = dx * dx
    tr_a = float((-f * r * r).sum() * vol)
    expect = 2.0 / (0.5 * 4.0 / tr_a * float(-f.sum()) * vol)
    assert dt == pytest.approx(expect, rel=1e-9)
    assert dt == pytest.approx(0.208 * h**2 * 2.0 / 0.5, rel=2e-3)


def test_full_stress_viscosity_gradient_is_the_one_the_laplacian_sees():
    """``grad mu`` of the full-stress term is taken from the pair viscosities ``mu_ij`` of
    the Laplacian (``2 B sum_j V_j (mu_ij - mu_i) F r``): across a 100x jump it lies on
    the viscous side (the light fluid sees the harmonic ``mu_ij``, about ``2 mu``, as the
    Laplacian does, so its own ``mu / rho`` bounds the step), while its integral across
    the interface is the jump, as the plain gradient's is; for a smooth ``mu`` the two
    agree to O(h)."""
    from sphframe.plugins._viscosity_kernels import series_weights

    nx = 40
    sim = Simulation(Scene(domain=Box(1.0, 1.0), dx=1.0 / nx,
                           boundaries=[Periodic("x", "y")], physics=[Needs()],
                           dt_max=1.0, fluids=[Fluid("water", rho=1.0)]))
    st = sim.state
    nb = sim.model.geometry()
    nf = st.n_fluid
    x = st.x[:, 0]
    w = np.empty(nb.n_pairs)
    for mu, smooth in ((np.where((x > 0.25) & (x < 0.75), 1.0, 0.01), False),
                       (1.0 + 0.5 * np.sin(2 * np.pi * x), True)):
        series_weights(nb.offsets, nb.j, mu, nf, w)
        plain = op.gradient(st, nb, mu)[:, 0]
        series = op.gradient(st, nb, mu, weights=w)[:, 0]
        # a column of particles: its gradient integrates to the jumps (0 over the period)
        row = np.abs(st.x[:nf, 1] - st.x[0, 1]) < 1e-9
        left = row & (st.x[:nf, 0] < 0.5)
        jump = 0.99
        if smooth:
            exact = np.pi * np.cos(2 * np.pi * x[:nf])
            assert np.abs(plain - exact).max() < 0.02 * np.pi
            assert np.abs(series - exact).max() < 0.1 * np.pi
            continue
        for g in (plain, series):
            assert float(g[left].sum()) / nx == pytest.approx(jump, rel=1e-9)
        light = row & (mu[:nf] == 0.01) & (np.abs(plain) > 0.0)
        assert np.abs(series[light]).max() < 0.03 * np.abs(plain[light]).max()


def test_interface_density_is_the_mean_of_the_fluids_that_meet():
    def scene(*fluids):
        return Scene(domain=Box(1.0, 1.0), dx=0.1, fluids=list(fluids), boundaries=[Walls()],
                     dt_max=0.01)
    c = Circle((0.5, 0.5), 0.2)
    assert interface_density(scene(Fluid("w", rho=1000.0), Fluid("a", rho=1.0, region=c))) \
        == pytest.approx(500.5)
    # two drops in one bulk: the lighter pair; drops do not meet each other
    d = Circle((0.2, 0.2), 0.1)
    sc = scene(Fluid("w", rho=1000.0), Fluid("a", rho=1.0, region=c),
               Fluid("b", rho=10.0, region=d))
    assert interface_density(sc) == pytest.approx(500.5)
    assert interface_density(scene(Fluid("w", rho=3.0))) == 3.0


def test_capillary_limit_uses_the_mean_density():
    from sphframe.plugins import SurfaceTension

    gamma = 2.0
    sim = Simulation(Scene(domain=Box(1.0, 1.0), dx=0.05, boundaries=[Walls()],
                           physics=[SurfaceTension(gamma)], dt_max=1.0,
                           fluids=[Fluid("w", rho=1000.0), Fluid("a", rho=1.0,
                                                                 region=Circle((0.5, 0.5), 0.2))]))
    sim.step()
    h = sim.state.h
    expect = 0.25 * math.sqrt(500.5 * h**3 / (2 * math.pi * gamma))
    assert _limit(sim, "surface tension")[0] == pytest.approx(expect)


def test_dt_scale_multiplies_the_stability_limits_but_not_dt_max():
    def first_dt(**kw):
        sim = Simulation(Scene(domain=Box(1.0, 1.0), dx=0.05, boundaries=[Walls()],
                               physics=["viscosity"], fluids=[Fluid("w", rho=1.0, mu=0.1)],
                               **kw))
        sim.step()
        return sim.state.dt, sim.state.dt_reason

    dt1, why = first_dt(dt_max=1.0)
    assert why.startswith("viscosity")
    dt_half, _ = first_dt(dt_max=1.0, dt_scale=0.5)
    assert dt_half == pytest.approx(0.5 * dt1, rel=1e-12)
    # dt_max is a bound of its own: not scaled
    dt_cap, why = first_dt(dt_max=0.5 * dt1, dt_scale=2.0)
    assert why == "dt_max" and dt_cap == pytest.approx(0.5 * dt1)
