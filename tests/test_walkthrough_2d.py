"""Defects a 2D walkthrough found (24 December, eighth session), each with the behaviour
a user expects; every test here failed on the code before its mend."""

import numpy as np
import pytest

from sphframe import (
    Box,
    Circle,
    Ellipse,
    Fluid,
    HistoryError,
    Scene,
    Simulation,
    hookimpl,
    open_history,
    register_plugin,
)
from sphframe.plugins import EHD, Interface, Periodic, SurfaceTension, Walls
from sphframe.registry import unregister_plugin


def test_drop_diagnostics_follow_a_drop_across_a_periodic_side():
    """A drop carried at a uniform speed (a Galilean translation) through the periodic x
    side: its shape, pressure jump and field measures are those it had in the middle of
    the box, and its centroid is where it went (mod the period). Before: the moments of
    the two halves read a deformation of 0.44-0.53, circularity 0.67, NaN field."""
    r, u = 0.01, 0.1
    side = 4 * r
    h = _carried_drop(r, side, u)
    still = _carried_drop(r, side, 0.0)
    dx = side / 24
    t = h.time.values
    want_x = np.mod(2 * r + u * t, side)
    got_x = h.drop_centroid_x.values
    dist = np.abs(np.mod(got_x - want_x + side / 2, side) - side / 2)
    assert dist.max() < 0.25 * dx, (got_x, want_x)
    last = -1          # centred on the side x = 0 = side
    assert abs(h.drop_deformation.values[last]) < 0.01
    assert abs(h.circularity.values[last] - still.circularity.values[last]) < 0.01
    assert abs(h.interface_perimeter.values[last] / still.interface_perimeter.values[last]
               - 1) < 0.02
    dp, dp0 = h.pressure_jump.values, still.pressure_jump.values
    assert abs(dp[last] / dp0[last] - 1.0) < 0.05, (dp, dp0)
    assert abs(h.field_deformation.values[last]) < 0.01
    field, field0 = h.drop_field.values, still.drop_field.values
    assert np.isfinite(field).all() and abs(field[last] / field0[last] - 1.0) < 0.01
    assert abs(h.surface_flow.values[last]) < 1e-3 * u


def _carried_drop(r, side, u):
    sc = Scene(domain=Box(side, side), dx=side / 24,
               fluids=[Fluid("bulk", rho=1000.0, mu=0.01, eps=1e-9, sigma=1e-6),
                       Fluid("drop", rho=1000.0, mu=0.01, eps=2e-9, sigma=1e-7,
                             region=Circle((2 * r, 2 * r), r))],
               physics=["viscosity", SurfaceTension(gamma=0.01), Interface(radius=r),
                        EHD(potential={"bottom": 0.0, "top": 10.0})],
               boundaries=[Walls(bottom="free-slip", top="free-slip"), Periodic("x")],
               volume_relaxation_time=0.04,
               initial_velocity=lambda x: np.tile([u, 0.0], (x.shape[0], 1)))
    return Simulation(sc, threads=1).run(t_end=0.2, output_every=0.05, progress=False)


class _Push:
    """A plain object with a hook implementation (no Plugin base, no history attrs)."""

    @hookimpl
    def sph_forces(self, state, acc):
        acc[:, 0] += 0.3


def _pushed(push):
    return Scene(domain=Box(1.0, 1.0), dx=1 / 12, fluids=[Fluid("w", rho=1000.0, mu=0.01)],
                 physics=["viscosity"] + ([push] if push is not None else []),
                 boundaries=[Periodic("x", "y")])


def test_a_restart_without_a_plain_object_plugin_that_wrote_the_history_is_refused(tmp_path):
    """A force given as a plain object with @hookimpl methods is recorded, so a restart
    without it (or with it added) is refused by name; with it, the restart goes on.
    Before: the force stopped at the restart point in silence (mean u 0.06 instead of
    0.12)."""
    out = str(tmp_path / "push.nc")
    Simulation(_pushed(_Push()), threads=1).run(t_end=0.1, output_every=0.05, out=out,
                                                progress=False)
    with pytest.raises(HistoryError, match="plugin '_push'"):
        Simulation(_pushed(None), threads=1).restart(out)
    h = Simulation(_pushed(_Push()), threads=1).restart(out).run(
        t_end=0.2, output_every=0.05, out=out, progress=False)
    u = h.velocity.values[-1, :, 0].mean()
    assert abs(u - 0.3 * 0.2) < 1e-9, u
    out2 = str(tmp_path / "none.nc")
    Simulation(_pushed(None), threads=1).run(t_end=0.05, output_every=0.05, out=out2,
                                             progress=False)
    with pytest.raises(HistoryError, match="plugin '_push'"):
        Simulation(_pushed(_Push()), threads=1).restart(out2)


def test_a_restart_from_a_history_whose_plugin_is_not_known_here_is_refused(tmp_path):
    """A plugin registered by name when the history was written, and not known in the
    restarting process (a notebook's, or an entry point not installed here): refused,
    saying to install or register it. Before: a log warning, and the run went on without
    the force while the file's plugin_names still listed it."""
    class WalkPush(_Push):
        name = "walkpush"

    register_plugin("walkpush", WalkPush)
    try:
        out = str(tmp_path / "push.nc")
        Simulation(_pushed("walkpush"), threads=1).run(t_end=0.05, output_every=0.05,
                                                       out=out, progress=False)
    finally:
        unregister_plugin("walkpush")
    with pytest.raises(HistoryError, match="'walkpush' .*not known here: install or register"):
        Simulation(_pushed(None), threads=1).restart(out)


def test_a_second_run_of_a_simulation_into_its_own_history_appends(tmp_path):
    """Continuing a Simulation in a notebook, run to 0.1 then to 0.2 into the same file,
    keeps the first leg's records and returns them all, as a restart from the file would.
    Before: the file held only the second leg's. Another file, or a file of another
    simulation, is written afresh."""
    out = str(tmp_path / "two.nc")
    sim = Simulation(_pushed(_Push()), threads=1)
    sim.run(t_end=0.1, output_every=0.05, out=out, progress=False)
    h = sim.run(t_end=0.2, output_every=0.05, out=out, progress=False)
    np.testing.assert_allclose(h.time.values, [0.0, 0.05, 0.1, 0.15, 0.2], atol=1e-12)
    np.testing.assert_allclose(open_history(out).time.values, h.time.values)
    other = Simulation(_pushed(_Push()), threads=1)
    h2 = other.run(t_end=0.05, output_every=0.05, out=out, progress=False)
    np.testing.assert_allclose(h2.time.values, [0.0, 0.05], atol=1e-12)
    # the file is the other simulation's now: the first one's next leg starts it afresh
    h3 = sim.run(t_end=0.25, output_every=0.05, out=out, progress=False)
    np.testing.assert_allclose(h3.time.values, [0.2, 0.25], atol=1e-12)


def _box(**kw):
    d = dict(domain=Box(1.0, 1.0), dx=1 / 16, fluids=[Fluid("b", rho=1000.0, mu=0.1)],
             physics=["viscosity"], boundaries=[Walls()])
    d.update(kw)
    return Scene(**d)


@pytest.mark.parametrize("make, needle", [
    (lambda: Walls(bottom="no-slip", top="free-slip", velocity={"top": (1.0, 0.0)}),
     r"velocity\['top'\] = \(1.0, 0.0\) on a free-slip side moves nothing"),
    (lambda: Ellipse((0.5, 0.5), 0.2, 0.1, angle="abc"),
     "Ellipse angle must be a finite number of radians, got 'abc'"),
    (lambda: Ellipse((0.5, 0.5), 0.2, 0.1, angle=float("nan")),
     "Ellipse angle must be a finite number of radians, got nan"),
    (lambda: _box(dt_min=1.0, dt_max=0.001), "dt_min = 1 s is above dt_max = 0.001 s"),
    (lambda: _box(dt_fixed=1e-5, dt_min=1e-3), "dt_fixed = 1e-05 s is below dt_min"),
    (lambda: _box(dx=1e-5), r"dx = 1e-05 gives 100000 x 100000 = 1e\+10 fluid particles, "
                            r"out of range \(at most 5e\+07"),
])
def test_inputs_the_walkthrough_found_are_refused_at_construction_by_name(make, needle):
    """Each used to pass construction and then be ignored (a free-slip wall's velocity),
    fail deep (math's TypeError, a 74.5 GiB MemoryError) or stop the run at its second step
    with a suggestion that pointed the wrong way."""
    with pytest.raises(ValueError, match=needle):
        make()


class _NanLimit:
    @hookimpl
    def sph_dt_limit(self, state, nbrs):
        return (float("nan"), "my stability limit")


def test_a_nan_time_step_limit_of_a_plugin_is_refused_naming_it():
    """A 0/0 in a plugin's limit: refused when the simulation is built, naming the plugin
    (before, the limit was dropped and the run went on at the others)."""
    with pytest.raises(ValueError, match="plugin '_nanlimit': sph_dt_limit returned dt = nan"):
        Simulation(_box(physics=["viscosity", _NanLimit()]), threads=1)


@pytest.mark.parametrize("scheme", ["balanced", "ipc2"])
def test_a_free_fall_through_a_periodic_box_keeps_its_energy_budget_closed(scheme):
    """Gravity along periodic axes takes its work with the step's mean velocity: a free
    fall (no dissipation) turns all of it into kinetic energy, step by step. Before, the
    end-of-step velocity left the budget open by KE / steps (half of KE after 2 steps)."""
    from sphframe.plugins import Gravity

    sc = Scene(domain=Box(1.0, 1.0), dx=1 / 16, fluids=[Fluid("w", rho=1000.0, mu=0.01)],
               physics=["viscosity", Gravity(g=(0.5, -9.81))],
               boundaries=[Periodic("x", "y")])
    h = Simulation(sc, threads=1, scheme=scheme).run(t_end=0.1, output_every=0.025,
                                                     progress=False)
    ke = h.kinetic_energy.values
    assert ke[-1] > 400.0
    assert np.abs(h.energy_total.values).max() < 1e-9 * ke[-1]


def test_interface_says_when_it_measures_two_dispersed_fluids_as_one(caplog):
    """Two drops of different fluids: one set of numbers for both, said once at build."""
    sc = Scene(domain=Box(1.0, 1.0), dx=1 / 20,
               fluids=[Fluid("b", rho=1000.0, mu=0.1),
                       Fluid("d1", rho=1000.0, mu=0.1, region=Circle((0.3, 0.5), 0.15)),
                       Fluid("d2", rho=1000.0, mu=0.1, region=Circle((0.7, 0.5), 0.1))],
               physics=["viscosity", Interface()], boundaries=[Walls()])
    with caplog.at_level("WARNING", logger="sphframe"):
        Simulation(sc, threads=1)
    assert "the dispersed fluids 'd1', 'd2' are measured as one phase" in caplog.text


class _Blowup:
    """A saved per-particle field that overflows to inf, then NaN, at step 3."""

    name = "blowup"

    @hookimpl
    def sph_declare_fields(self, scene):
        from sphframe import FieldSpec

        return [FieldSpec("blow", (), units="1", saved=True, owner="blowup")]

    @hookimpl
    def sph_after_step(self, state):
        nf = state.n_fluid
        if state.step >= 3:
            state["blow"][: nf // 2] = np.inf
            state["blow"][nf // 2:nf] = np.nan


def test_a_plugin_field_that_goes_non_finite_stops_the_run_naming_it(tmp_path):
    """The guards look at every saved floating field, not only x, v and p: a plugin's
    scalar that overflows stops the run at that step with the field and its owner named,
    and the history keeps the good steps. (Before: a walkthrough's scalar went to 1e283 and
    NaN in a run marked finished.)"""
    from sphframe.guards import SimulationDiverged

    out = tmp_path / "b.nc"
    sim = Simulation(_box(physics=["viscosity", _Blowup()], boundaries=[Periodic("x", "y")],
                          initial_velocity=lambda x: np.tile([0.1, 0.0], (x.shape[0], 1))),
                     threads=1)
    with pytest.raises(SimulationDiverged, match="NaN/inf in the field 'blow' of 'blowup'"):
        sim.run(t_end=1.0, output_every=sim.state.dt or 0.01, out=str(out), progress=False)
    h = open_history(str(out))
    assert np.isfinite(h["blow"].values).all()
    assert h.attrs["run_status"] != "finished"


def test_the_paper_scheme_stopped_by_a_density_ratio_says_to_use_balanced(tmp_path):
    """The paper scheme fails at a density ratio; its stop said to lower cfl, which fails
    again. It now names the ratio and the scheme to use."""
    from sphframe.guards import SimulationDiverged
    from sphframe.plugins import Gravity, SurfaceTension

    r = 0.01
    sc = Scene(domain=Box(4 * r, 4 * r), dx=4 * r / 24,
               fluids=[Fluid("bulk", rho=1000.0, mu=0.1),
                       Fluid("drop", rho=1.0, mu=0.01, region=Circle((2 * r, 2 * r), r))],
               physics=["viscosity", SurfaceTension(0.01), Gravity((0, -9.81))],
               boundaries=[Walls()], pressure_reference="top")
    with pytest.raises(SimulationDiverged,
                       match=r"paper scheme does not hold a density ratio \(1e\+03 here\): "
                             r"run scheme='balanced'"):
        Simulation(sc, threads=1, scheme="paper").run(
            t_end=0.01, output_every=0.001, out=str(tmp_path / "p.nc"), progress=False)
