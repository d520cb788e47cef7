"""Every scheme: the single-phase physics, guards, rollback and restart, the choice by
name, and what sets each scheme apart (the temporal error of ipc2, the paper's
per-particle pressure equation, volume relaxation as a rate)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sphframe import Box, Fluid, HistoryError, Scene, Simulation, cases, open_history
from sphframe.guards import SimulationDiverged
from sphframe.plugins import Periodic, Walls
from sphframe.schemes import names

SCHEMES = names()


def test_the_schemes():
    assert SCHEMES == ["balanced", "ipc2", "paper"]


# ---- choosing a scheme ----------------------------------------------------------------

def test_scheme_by_scene_and_by_simulation(tmp_path):
    sc = cases.get("couette").scene(16)
    assert Simulation(sc).scheme_name == "balanced"
    sc.scheme = "ipc2"
    assert Simulation(sc).scheme_name == "ipc2"
    sim = Simulation(sc, scheme="paper")                 # the argument wins
    assert sim.scheme_name == "paper"
    ds = sim.run(0.01, out=tmp_path / "h.nc")
    assert ds.attrs["scheme"] == "paper"
    assert "pressure_solver" in ds.attrs["scheme_params"]


@pytest.mark.parametrize("make", [
    lambda: Scene(domain=Box(1.0, 1.0), dx=0.1, fluids=[Fluid("w", rho=1.0)],
                  boundaries=[Walls()], scheme="rk4"),
    lambda: Simulation(cases.get("couette").scene(16), scheme="rk4"),
])
def test_unknown_scheme_lists_the_schemes(make):
    with pytest.raises(ValueError, match="unknown scheme 'rk4'; schemes: balanced, ipc2, "
                                         "paper"):
        make()


def test_restart_needs_the_scheme_that_wrote_the_history(tmp_path):
    out = tmp_path / "h.nc"
    Simulation(cases.get("couette").scene(16), scheme="ipc2").run(0.01, out=out)
    with pytest.raises(HistoryError, match="written by the scheme 'ipc2'.*runs 'balanced'"):
        Simulation(cases.get("couette").scene(16)).restart(out)


# ---- single-phase physics of every scheme -------------------------------------------

@pytest.mark.parametrize("scheme", SCHEMES)
def test_couette(scheme):
    r = cases.get("couette").validate(scheme=scheme)
    assert r.extra["scheme"] == scheme
    # tolerance of the case (2 %); measured 1.2e-3 (balanced, paper), 3.6e-3 (ipc2: a
    # larger error right after the impulsive start, the same from t = 0.1 on)
    assert r.passed, (scheme, r.value)
    assert r.extra["steady_error"] < 1e-3


@pytest.mark.parametrize("scheme, bound", [("balanced", 1e-6), ("ipc2", 1e-6),
                                           ("paper", 1e-2)])
def test_hydrostatic(scheme, bound):
    """balanced and ipc2 hold the discrete hydrostatic balance to round-off. The paper's
    eq. 9 Laplacian carries 8 / (2 + tr a) where the wall flux form needs 2: on the
    lattice (tr a = 1.98) the pressure slope is off by about half a percent, and the
    fluid moves until the walls take up the difference (measured error 3.7e-3)."""
    r = cases.get("hydrostatic").validate(scheme=scheme)
    assert r.value < bound, (scheme, r.value)
    if scheme == "paper":
        assert r.value > 1e-4                       # not exact, for the reason above
    else:
        assert r.passed


@pytest.mark.parametrize("scheme", SCHEMES)
def test_taylor_green_passes(scheme):
    r = cases.get("taylor-green").validate(scheme=scheme)
    assert r.passed, (scheme, r.value)


# ---- guards, rollback, restart --------------------------------------------------------

@pytest.mark.parametrize("scheme", SCHEMES)
def test_guard_trips_and_rolls_back(scheme, tmp_path):
    from sphframe.cases.laplace import laplace_scene

    sc = laplace_scene(20)
    sim = Simulation(sc, scheme=scheme)
    found = sim.pm.hook.sph_dt_limit(state=sim.state, nbrs=sim.model.current_geometry())
    limit = min(lim[0] for lim in found if lim)
    sc.dt_fixed = 200 * limit
    out = tmp_path / "unstable.nc"
    with pytest.raises(SimulationDiverged) as e:
        sim.run(t_end=2000 * limit * 200, output_every=5 * 200 * limit, out=out)
    assert e.value.check in ("non-finite values", "non-finite force",
                             "particle left the domain", "pressure solve",
                             "time step collapsed"), str(e.value)
    assert f"step {e.value.step}" in str(e.value) and str(out) in str(e.value)
    ds = open_history(out)
    assert "stopped" in ds.attrs and ds.attrs["scheme"] == scheme
    assert np.all(np.isfinite(ds.velocity.values))
    ds.close()
    assert np.all(np.isfinite(sim.state.v)) and sim.state.step == e.value.step - 1


@pytest.mark.parametrize("scheme", SCHEMES)
def test_restart_continues_like_an_uninterrupted_run(scheme, tmp_path):
    def scene():
        return cases.get("couette").scene(16)

    full = Simulation(scene(), scheme=scheme).run(0.2, 0.05, out=tmp_path / "full.nc")
    part = tmp_path / "part.nc"
    first = Simulation(scene(), scheme=scheme)
    first.run(0.1, 0.05, out=part)
    assert first.state.step > Simulation.resort_every
    resumed = Simulation(scene(), scheme=scheme).restart(part)
    ds = resumed.run(0.2, 0.05, out=part)
    assert list(ds.step.values) == list(full.step.values)
    dv = np.abs(ds.velocity.values[-1] - full.velocity.values[-1]).max()
    dx = np.abs(ds.position.values[-1] - full.position.values[-1]).max()
    assert dv < 1e-10 and dx < 1e-10, (dv, dx)


def test_ipc2_keeps_its_state_in_the_history(tmp_path):
    ds = Simulation(cases.get("couette").scene(16), scheme="ipc2").run(
        0.02, out=tmp_path / "h.nc")
    for name in ("total_acceleration", "shift_velocity", "pressure_1", "pressure_2"):
        assert name in ds and np.all(np.isfinite(ds[name].values)), name


# ---- temporal error -------------------------------------------------------------------

def _tg_difference(scheme, dts, ref, nx=30, t=0.05):
    """Velocity L1 difference at ``t`` between runs at ``dts`` and at ``ref`` (particle
    by particle: at this early time the particles have not yet rearranged)."""
    def run(dt):
        sc = cases.get("taylor-green").scene(nx, shifting=False)
        sc.dt_fixed = dt
        sim = Simulation(sc, scheme=scheme)
        while sim.state.t < t * (1 - 1e-12):
            sim.step(t)
        return sim.state.fluid_by_id("v")

    vr = run(ref)
    return [float(np.mean(np.linalg.norm(run(dt) - vr, axis=1))
                  / np.mean(np.linalg.norm(vr, axis=1))) for dt in dts]


def test_temporal_error_of_the_schemes():
    """Taylor-Green nx = 30 without shifting, t = 0.05, dt = 0.005 ... 0.00125 against
    dt = 0.000125. Both schemes are first order (measured slopes 1.0 and 1.0, errors
    4.0e-3 ... 1.0e-3 and 1.4e-3 ... 3.5e-4): the SPH projection is approximate
    (the pressure equation's Laplacian is not the divergence of the corrected gradient),
    so each projection leaves a velocity ``~ dt grad L^-1 (L - D G) p`` that moves the
    particles by ``dt^2`` per step. ipc2's constant is a third of balanced's."""
    dts = [0.005, 0.0025, 0.00125]
    eb = _tg_difference("balanced", dts, 0.000125)
    ei = _tg_difference("ipc2", dts, 0.000125)
    slope = lambda e: math.log(e[0] / e[-1]) / math.log(dts[0] / dts[-1])  # noqa: E731
    assert 0.8 < slope(eb) < 1.3, eb
    assert 0.8 < slope(ei) < 1.3, ei
    assert all(i < 0.45 * b for i, b in zip(ei, eb)), (ei, eb)


def test_ipc2_limits_its_shift_extrapolation_smoothly_for_a_smooth_law():
    """ipc2 advances the shifting displacement by Adams-Bashforth 2 and keeps Euler's
    where the rate reversed (the limiter: AB2 is stable on a decay for half of Euler's
    step). That switch costs the order, so with ``Shifting(taper=True)`` (smooth: no jump
    at the support, a smooth cap) the correction is weighted by ((1 + cos) / 2)^2 instead:
    nearly 1 for a rate that turns slowly, 0 for a reversed one."""
    from sphframe.plugins import Shifting
    from sphframe.schemes.ipc2 import ab2_shift

    def shifted(smooth, prev):
        dr = np.array([[0.002, 0.0], [0.002, 0.0], [0.002, 0.0]])
        prev = np.array(prev, dtype=float)
        ab2_shift(dr, 0.01, prev, 0.005, 1 if smooth else 0)
        return dr[:, 0], prev

    rates = [[-0.1, 0.0], [0.1, 0.0], [0.0, 0.1]]     # reversed, ahead, turned by 90 deg
    dr, prev = shifted(False, rates)
    assert dr[0] == 0.002 and dr[2] == 0.002
    assert dr[1] == pytest.approx(0.002 + 0.005 * (0.2 - 0.1))
    np.testing.assert_allclose(prev, [[0.2, 0.0]] * 3)
    dr, _ = shifted(True, rates)
    np.testing.assert_allclose(dr, [0.002, 0.002 + 0.005 * 0.1, 0.002 + 0.25 * 0.005 * 0.2])
    turned = np.array([[np.cos(1e-3), np.sin(1e-3)]]) * 0.2   # turned by 1e-3: AB2 to 1e-6
    dr = np.array([[0.002, 0.0]])
    ab2_shift(dr, 0.01, turned.copy(), 0.005, 1)
    full = 0.002 + 0.005 * (0.2 - turned[0, 0])
    assert abs(dr[0, 0] - full) < 1e-6 * abs(full - 0.002)
    dr = np.array([[0.002, 0.0]])
    ab2_shift(dr, 0.01, np.array([[-0.1, 0.0]]), 0.005, 2)       # plain AB2: no limit
    assert dr[0, 0] == pytest.approx(0.002 + 0.005 * 0.3)
    modes = {}
    for name, law in (("xu", Shifting()), ("taper", Shifting(taper=True))):
        sim = Simulation(cases.get("taylor-green").scene(12, shifting=law), threads=1,
                         scheme="ipc2")
        modes[name] = sim.scheme._shift_mode
    assert modes == {"xu": 0, "taper": 1}


def _xu_tapered(y, x, h, coef, cap):
    """Xu's law tapered at the support (``Shifting(taper=True)``) in numpy, on the unit
    periodic square at positions ``y``, over the pairs within 2h at ``x``."""
    def sep(z):
        d = z[:, None, :] - z[None, :, :]
        return d - np.round(d)

    keep = np.linalg.norm(sep(x), axis=2) < 2 * h
    d = sep(y)
    r = np.linalg.norm(d, axis=2)
    q2 = (r / (2 * h)) ** 2
    w = np.where(keep & (r > 0) & (q2 < 1), (1 - q2) ** 2, 0.0)
    s = (w[:, :, None] * d / np.where(r > 0, r, 1.0)[:, :, None] ** 3).sum(axis=1)
    dr = coef * ((w * r).sum(axis=1) / w.sum(axis=1))[:, None] ** 2 * s
    return dr / np.sqrt(1 + (dr ** 2).sum(axis=1) / cap ** 2)[:, None]


def test_ipc2_midpoint_shift_is_the_law_at_the_half_step_positions(monkeypatch):
    """``shift_limiter = "midpoint"``: the displacement of a step is the law evaluated at
    ``x^n + dt/2 (v^{n+1/2} + dr_Euler / dt)`` with the speed of ``v^{n+1/2} = v^n + dt/2
    F^n``, over the pairs of ``x^n``. Checked against the law written out in numpy on a
    lattice disturbed by 0.1 dx, where the half step changes the shift by half of itself.
    A pair that enters the support during the half step is not in the list: with it the
    law differs by 0.4 % here (its weight is the taper's, O(dt^2))."""
    from sphframe.plugins import Shifting
    from sphframe.schemes.ipc2 import IPC2Scheme

    monkeypatch.setattr(IPC2Scheme, "shift_limiter", "midpoint")
    sc = cases.get("taylor-green").scene(12, shifting=Shifting(taper=True))
    sim = Simulation(sc, threads=1, scheme="ipc2")
    st = sim.state
    nf = st.n_fluid
    st.x[:nf] += np.random.default_rng(1).uniform(-0.1, 0.1, (nf, 2)) * sc.dx
    sim.scheme.prime()
    sim.step()
    x, v, F = (st.x[:nf].copy(), st.v[:nf].copy(), st["total_acceleration"][:nf].copy())
    sim.step()
    dt, cap, alpha, h = st.dt, 0.2 * sc.dx, 0.1, st.h
    speed = lambda u: float(np.linalg.norm(u, axis=1).max())  # noqa: E731
    euler = _xu_tapered(x, x, h, alpha * speed(v) * dt, cap)
    vh = v + 0.5 * dt * F
    y = x + 0.5 * dt * vh + 0.5 * euler
    want = _xu_tapered(y, x, h, alpha * speed(vh) * dt, cap)
    got = st["shift_velocity"][:nf] * dt
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * np.abs(want).max())
    assert np.abs(euler - want).max() > 0.3 * np.abs(want).max()


def test_ipc2_midpoint_shift_stays_bounded_where_plain_adams_bashforth_does_not(monkeypatch):
    """Taylor-Green nx = 30 to t = 0.5 at the default Courant number with the tapered law:
    plain AB2 on the shift (``"none"``) loses the arrangement (L1 35 %: AB2 is stable on a
    decay for half of Euler's step, and shifting sits near that bound); the midpoint rule,
    stable to Euler's step, reads 4.0 % (the smooth limiter 2.7 %, Xu's law 0.68 %)."""
    from sphframe.cases.taylor_green import tg_velocity
    from sphframe.plugins import Shifting
    from sphframe.schemes.ipc2 import IPC2Scheme

    def l1(rule):
        monkeypatch.setattr(IPC2Scheme, "shift_limiter", rule)
        sc = cases.get("taylor-green").scene(30, shifting=Shifting(taper=True))
        sim = Simulation(sc, threads=1, scheme="ipc2")
        st = sim.state
        while st.t < 0.5 * (1 - 1e-12):
            sim.step(0.5)
        nf = st.n_fluid
        s = np.linalg.norm(st.v[:nf], axis=1)
        e = np.linalg.norm(tg_velocity(st.x[:nf], st.t, nu=sc.meta["nu"]), axis=1)
        return float(np.mean(np.abs(s - e)) / np.mean(e))

    mid, ab2 = l1("midpoint"), l1("none")
    assert mid < 0.06 and ab2 > 0.2, (mid, ab2)
    # the second evaluation reads pair vectors only: a law not marked smooth is refused
    monkeypatch.setattr(IPC2Scheme, "shift_limiter", "midpoint")
    with pytest.raises(ValueError, match="shift_limiter 'midpoint' needs displacement "
                                         r"plugins with smooth_displacement.*\['shifting'\]"):
        Simulation(cases.get("taylor-green").scene(12), threads=1, scheme="ipc2")


# ---- the paper's pressure equation ----------------------------------------------------

def test_paper_pressure_matrix_is_not_symmetric_and_its_solve_converges():
    sc = cases.get("taylor-green").scene(20)
    sim = Simulation(sc, scheme="paper")
    sim.step()
    ppe = sim.ppe
    assert ppe.method == "bicgstab"
    assert ppe.stats["last_residual"] <= 1e-8
    # the same step with the rows' own coefficients: rows scale with 1/rho_i* and
    # 8/(2 + tr a_i), so the matrix differs from its transpose
    a = ppe.level_matrix(0)
    assert abs(a - a.T).max() > 1e-6 * abs(a).max()


# ---- volume relaxation as a rate ------------------------------------------------------

def _relaxing_box(dt, **relax):
    """A box at rest whose particles are compressed and stretched along x (a smooth
    number-density error, zero at the walls)."""
    sc = Scene(domain=Box(1.0, 1.0), dx=0.05, fluids=[Fluid("w", rho=1.0, mu=0.1)],
               physics=["viscosity"], boundaries=[Walls()], shifting=False, dt_fixed=dt,
               **relax)
    sim = Simulation(sc)
    x = sim.state.x[: sim.state.n_fluid]
    x[:, 0] += 0.3 * sc.dx * np.sin(2 * np.pi * x[:, 0])
    sim.scheme.prime()
    return sim


def _decay(dt, t=0.01, **relax):
    """Number-density error after ``t`` over its initial value."""
    sim = _relaxing_box(dt, **relax)
    m = sim.model

    def err():
        m.current_geometry()
        return float(np.abs(m.psi - m.psi0).mean() / m.psi0)

    e0 = err()
    while sim.state.t < t * (1 - 1e-12):
        sim.step(t)
    return err() / e0


def test_volume_relaxation_is_a_rate():
    """The number-density error decays as exp(-t / tau) whatever the step; the older
    per-step fraction relaxes faster at the shorter step."""
    fine, coarse = _decay(0.001, volume_relaxation_time=0.01), _decay(
        0.002, volume_relaxation_time=0.01)
    # after one time constant exp(-1) = 0.37 of a linear decay is left (measured 0.426
    # and 0.430: the particles next to the walls relax more slowly)
    assert 0.3 < fine < 0.5 and 0.3 < coarse < 0.5, (fine, coarse)
    assert abs(fine - coarse) < 0.02, (fine, coarse)
    old_fine, old_coarse = _decay(0.001, volume_relaxation=0.1), _decay(
        0.002, volume_relaxation=0.1)
    assert old_fine < 0.75 * old_coarse, (old_fine, old_coarse)      # 0.41 and 0.64


def test_relaxation_solved_beside_the_pressure_changes_no_bit(monkeypatch):
    """`balanced` solves the relaxation potential in the pressure's CG run; a run must be
    bit for bit the one with the two solves in sequence."""
    from sphframe.poisson import AMGSolver

    def run():
        sim = Simulation(cases.get("laplace").scene(20))
        for _ in range(12):
            sim.step()
        st = sim.state
        return st.x.copy(), st.v.copy(), st.p.copy(), st["volume_potential"].copy()

    fused = run()
    assert np.abs(fused[3]).max() > 0.0                 # the relaxation did act

    def in_sequence(self, a, b, x0, other, b2, x02, pin=-1):
        return self.solve(a, b, x0, pin), self._solve_shared(other, a, b2, x02, pin)

    monkeypatch.setattr(AMGSolver, "solve_pair", in_sequence)
    for u, w in zip(fused, run(), strict=True):
        np.testing.assert_array_equal(u, w)


@pytest.mark.parametrize("kw, words", [
    ({"volume_relaxation_time": 0.0}, ["volume_relaxation_time = 0.0", "(0, inf)"]),
    ({"volume_relaxation_time": -1.0}, ["volume_relaxation_time = -1.0", "(0, inf)"]),
    ({"volume_relaxation_time": 0.1, "volume_relaxation": 0.05}, ["not both"]),
])
def test_volume_relaxation_time_checked(kw, words):
    with pytest.raises(ValueError) as e:
        Scene(domain=Box(1.0, 1.0), dx=0.1, fluids=[Fluid("w", rho=1.0)],
              boundaries=[Periodic("x", "y")], **kw)
    for w in words:
        assert w in str(e.value)


def test_volume_displacement_gives_the_pressure_gradient_from_the_same_pass():
    """With ``pressure_gradient`` the volume relaxation's displacement and the pressure's
    -grad p / rho come from one two-component gradient, bit for bit the two gradients;
    where the relaxation's solve failed the displacement is zero, the failure counted,
    and the pressure gradient still given."""
    from sphframe import operators as op
    from sphframe.poisson import SolveFailed

    sim = Simulation(cases.get("laplace").scene(nx=20), threads=1)
    sim.step()
    sch, st = sim.scheme, sim.state
    nb = sim.model.current_geometry()
    rng = np.random.default_rng(8)
    st.p[:] = rng.normal(size=st.n)
    phi = rng.normal(size=st.n_fluid)
    w = rng.uniform(0.5, 2.0, nb.n_pairs)
    pg = np.full((st.n_fluid, st.dim), np.nan)
    dr = sch.volume_displacement(nb, None, w, 0.1, solution=phi, pressure_gradient=pg)
    assert np.array_equal(pg, op.gradient(st, nb, st.p, weights=w, sign=-1.0))
    alone = op.gradient(st, nb, st["volume_potential"], weights=w, sign=-1.0)
    assert np.array_equal(dr, alone) and np.any(dr != 0.0)
    pg[:] = np.nan
    skipped = sch.relaxation_skipped
    dr = sch.volume_displacement(nb, None, w, 0.1, solution=SolveFailed("v", 5, 1.0, 1e-6),
                                 pressure_gradient=pg)
    assert np.all(dr == 0.0) and sch.relaxation_skipped == skipped + 1
    assert np.array_equal(pg, op.gradient(st, nb, st.p, weights=w, sign=-1.0))
