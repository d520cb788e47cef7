"""The engine's three parts, each driven on its own: the build (scene -> model), a scheme
(one step on a model, no runner), the runner (schedule, guards and rollback, with a
stand-in scheme)."""

from __future__ import annotations

import numpy as np
import pytest

from sphframe import Box, Fluid, Scene, cases
from sphframe.build import build, lattice_volume
from sphframe.guards import SimulationDiverged
from sphframe.plugins import Gravity, Walls
from sphframe.poisson import SolveFailed
from sphframe.runner import OutputSchedule, Runner, output_times
from sphframe.schemes import make_scheme, names
from sphframe.schemes.base import Scheme


def still_box(**kw):
    args = dict(domain=Box(1.0, 1.0), dx=0.1, fluids=[Fluid("w", rho=1000.0, mu=1.0)],
                physics=["viscosity", Gravity((0.0, -9.81))], boundaries=[Walls()],
                pressure_reference="top")
    args.update(kw)
    return Scene(**args)


def test_build_allocates_sorts_and_leaves_the_geometry_to_compute():
    m = build(still_box())
    st = m.state
    assert st.n_fluid == 100 and st.n_boundary > 0
    assert {"x", "v", "p", "mu", "wall_normal"} <= set(st.arrays)
    assert not m.fresh
    # the lattice volume of the walls, and psi of a full lattice everywhere after the
    # geometry (walls complete every support)
    assert st.vol[st.n_fluid:] == pytest.approx(lattice_volume(0.1, st.h))
    m.current_geometry()
    assert m.fresh
    np.testing.assert_allclose(m.psi, m.psi0, rtol=1e-12)
    # sorted by cell: the stable ids are a permutation of the lattice order
    assert sorted(st.ids) == list(range(st.n_fluid))


def test_build_takes_the_scheme_fields():
    from sphframe.state import FieldSpec

    m = build(still_box(), fields=[FieldSpec("extra", (2,), saved=True, owner="scheme")])
    assert m.state["extra"].shape == (m.state.n, 2)


def test_scheme_steps_a_model_without_a_runner():
    """The balanced scheme alone keeps a fluid at rest under gravity at rest, with the
    hydrostatic pressure, and reaches the output time it is given exactly."""
    m = build(still_box(dt_fixed=0.004))
    s = make_scheme("balanced")
    s.attach(m)
    s.prime()
    st = m.state
    for _ in range(3):
        s.step(t_stop=0.01)
    assert st.step == 3 and st.t == pytest.approx(0.01, abs=1e-15)
    assert st.dt == pytest.approx(0.003)                  # 0.004 + 0.003 + 0.003
    assert np.abs(st.v[: st.n_fluid]).max() < 1e-9
    y = st.x[: st.n_fluid, 1]
    p = st.p[: st.n_fluid]
    np.testing.assert_allclose(p - p.mean(), -1000 * 9.81 * (y - y.mean()), atol=1e-6)


def test_output_times():
    assert output_times(0.0, 1.0, 0.25) == [0.25, 0.5, 0.75, 1.0]
    assert output_times(0.5, 1.0) == [1.0]
    assert output_times(0.0, 1.0, 0.4) == [0.4, 0.8, 1.0]
    with pytest.raises(ValueError, match="t_end"):
        output_times(1.0, 0.5)
    with pytest.raises(ValueError, match="output_every"):
        output_times(0.0, 1.0, -1.0)
    # lazy: a run to 1e9 s stopped after a few steps lists nothing more
    it = iter(OutputSchedule(0.0, 1e9, 0.01))
    assert [next(it) for _ in range(3)] == [0.01, 0.02, 0.03]
    assert list(OutputSchedule(0.0, 1.0, times=[0.2, 1.0])) == [0.2, 1.0]
    with pytest.raises(ValueError, match="output times must increase"):
        OutputSchedule(0.0, 1.0, times=[0.5, 0.2, 1.0])


class _Facade:
    """What the guards and the history writer read, for a runner without Simulation."""

    def __init__(self, model):
        self.model = model
        self.state = model.state
        self.scene = model.scene
        self.space = model.space
        self.runner = None

    @property
    def dt_floor(self):
        return self.runner.dt_floor


class _Stub(Scheme):
    """Moves every particle by ``dt v`` with a constant velocity; fails on request."""

    name = "stub"

    def __init__(self, fail_at=None, how="nan"):
        super().__init__()
        self.fail_at = fail_at
        self.how = how
        self.invalidated = 0

    def invalidate(self):
        self.invalidated += 1
        super().invalidate()

    def step(self, t_stop=None):
        st = self.state
        nf = st.n_fluid
        dt, reason, _ = self.choose_step(None, t_stop)
        st.dt, st.dt_reason = dt, reason
        st.x[:nf] += dt * st.v[:nf]
        if st.step + 1 == self.fail_at:
            if self.how == "solve":             # a solve fails inside the step
                raise SolveFailed("pressure", 1000, 1.0, 1e-8)
            st.v[3] = np.nan
        st.t += dt
        st.step += 1


def _runner(fail_at=None, how="nan"):
    m = build(still_box(dt_max=0.01, initial_velocity=lambda x: np.tile([0.1, 0.0],
                                                                         (len(x), 1))))
    s = _Stub(fail_at, how)
    s.attach(m)
    s.prime()
    f = _Facade(m)
    r = Runner(f, s)
    f.runner = r
    return r, s, m.state


@pytest.mark.parametrize("how, check", [("nan", "non-finite values"),
                                        ("solve", "pressure solve")])
def test_runner_rolls_back_a_failed_step(how, check):
    r, s, st = _runner(fail_at=3, how=how)
    r.step()
    r.step()
    x_good = st.fluid_by_id("x").copy()
    with pytest.raises(SimulationDiverged) as e:
        r.step()
    assert e.value.check == check and e.value.step == 3
    assert st.step == 2 and st.t == pytest.approx(0.02)
    np.testing.assert_array_equal(st.fluid_by_id("x"), x_good)
    assert np.all(np.isfinite(st.v)) and s.invalidated == 1


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
def test_an_overflowing_velocity_stops_the_run_instead_of_dividing_by_zero():
    """A velocity so large that |v|^2 overflows gives a zero CFL step: a guard trip
    (rolled back to the state before the step), not a ZeroDivisionError from inside the
    step; as an initial condition it is refused when the scene is built."""
    r, s, st = _runner()
    r.step()
    st.v[5] = 1e200
    x = st.x.copy()
    with pytest.raises(SimulationDiverged, match="time step collapsed"):
        r.step()
    assert st.step == 1 and st.v[5, 0] == 1e200 and np.array_equal(st.x, x)
    with pytest.raises(ValueError, match=r"initial_velocity gives speeds up to 1e\+200"):
        build(still_box(dt_max=None, initial_velocity=lambda x: np.tile([1e200, 0.0],
                                                                        (len(x), 1))))


def test_runner_sets_the_time_step_floor_after_the_first_step():
    r, _, st = _runner()
    assert r.dt_floor == 0.0
    r.step()
    assert r.dt_floor == pytest.approx(1e-6 * st.dt)


def test_every_scheme_is_named_and_unknown_names_are_rejected():
    assert "balanced" in names()
    for n in names():
        assert make_scheme(n).name == n
    with pytest.raises(ValueError, match="unknown scheme 'nope'; schemes: balanced, ipc2, "
                                         "paper"):
        make_scheme("nope")


def test_simulation_facade_keeps_its_api():
    from sphframe import Simulation

    sim = Simulation(cases.get("couette").scene(16), threads=1)
    for attr in ("state", "scene", "pm", "nbrs", "space", "timers", "ppe", "dt_floor",
                 "threads"):
        getattr(sim, attr)
    sim.step()
    assert sim.state.step == 1 and sim.timers["forces"] > 0
    d = sim.diagnostics()
    assert {"kinetic_energy", "max_speed", "ppe_iterations", "ppe_residual"} <= set(d)
    assert sim.threads == 1
