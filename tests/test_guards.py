"""Run guards: an unstable run stops with a diagnosis and loses nothing."""

from __future__ import annotations

import os

import numpy as np
import pytest
import xarray as xr

from sphframe import Box, Fluid, Scene, Simulation
from sphframe.cases.laplace import laplace_scene
from sphframe.guards import SimulationDiverged
from sphframe.plugins import Walls


def test_time_step_far_above_the_limit_stops_with_diagnosis(tmp_path):
    sc = laplace_scene(20)
    sim = Simulation(sc)
    found = sim.pm.hook.sph_dt_limit(state=sim.state, nbrs=sim.model.current_geometry())
    limit = min(lim[0] for lim in found if lim)
    sc.dt_fixed = 200 * limit
    out = tmp_path / "unstable.nc"
    with pytest.raises(SimulationDiverged) as e:
        sim.run(t_end=2000 * limit * 200, output_every=5 * 200 * limit, out=out)
    err = e.value
    msg = str(err)
    assert err.check in ("non-finite values", "non-finite force", "particle left the domain",
                         "pressure solve", "time step collapsed")
    assert f"step {err.step}" in msg and "dt_fixed" in msg and str(out) in msg
    if err.particle is not None:
        assert err.phase in ("bulk", "drop") and len(err.position) == 2
    # the file opens with xarray, holds the records before the trip plus the last good
    # state, all finite, and says why it stopped
    ds = xr.open_dataset(out)
    assert ds.sizes["time"] >= 2
    assert np.all(np.isfinite(ds.velocity.values)) and np.all(np.isfinite(ds.position.values))
    assert float(ds.time[-1]) <= err.t
    assert "stopped" in ds.attrs and err.check in ds.attrs["stopped"]
    assert ds.attrs["run_status"] == "stopped"           # what sphframe watch ends on
    ds.close()
    # the simulation object is left at the last good state
    assert np.all(np.isfinite(sim.state.v))


def test_kinetic_energy_bound_trips():
    sc = Scene(domain=Box(1.0, 1.0), dx=0.1, fluids=[Fluid("w", rho=1.0, mu=0.1)],
               physics=["viscosity"], boundaries=[Walls()], max_kinetic_energy=1e-3,
               initial_velocity=lambda x: np.column_stack([np.sin(np.pi * x[:, 1]),
                                                           0 * x[:, 0]]))
    with pytest.raises(SimulationDiverged, match="kinetic energy bound"):
        Simulation(sc).run(0.05)


def test_guard_parameters_validated():
    for name in ("dt_min", "dt_fixed", "max_kinetic_energy"):
        with pytest.raises(ValueError, match=name):
            Scene(domain=Box(1.0, 1.0), dx=0.1, fluids=[Fluid("w", rho=1.0)],
                  boundaries=[Walls()], **{name: -1.0})


def test_fixed_step_above_the_stability_limit_is_said_once(caplog):
    """A fixed step runs as given, but a warning at the first step names the limit it
    breaks and by how much; below every limit nothing is said."""
    import logging

    from sphframe import cases

    for factor, said in ((40.0, 1), (0.5, 0)):
        sc = cases.get("couette").scene(16)
        sim = Simulation(sc)
        found = sim.pm.hook.sph_dt_limit(state=sim.state, nbrs=sim.model.current_geometry())
        limit = min(lim[0] for lim in found if lim)
        sc.dt_fixed = factor * limit
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger="sphframe"):
            sim.step()
            sim.step()
        msgs = [r.getMessage() for r in caplog.records if "dt_fixed" in r.getMessage()]
        assert len(msgs) == said
        assert sim.state.dt == pytest.approx(sc.dt_fixed)
        if said:
            assert "viscosity" in msgs[0] and "times the stability limit" in msgs[0]


def test_a_run_of_more_than_ten_million_steps_is_announced(caplog, tmp_path):
    import logging

    from sphframe import Plugin, cases, hookimpl

    class Enough(Exception):
        pass

    class StopAtTwo(Plugin):                # the user who reads the warning and stops
        name = "stop_at_two"

        @hookimpl
        def sph_after_step(self, state):
            if state.step == 2:
                raise Enough

    sc = cases.get("couette").scene(16)
    sim = Simulation(Scene(**{**{f: getattr(sc, f) for f in ("domain", "dx", "fluids",
                                                          "boundaries", "dt_max")},
                              "physics": [*sc.physics, StopAtTwo()]}))
    with caplog.at_level(logging.WARNING, logger="sphframe"), pytest.raises(Enough):
        sim.run(t_end=1e6, output_every=1e6, out=tmp_path / "long.nc")
    said = [r.getMessage() for r in caplog.records if "steps; check" in r.getMessage()]
    assert len(said) == 1 and "reaching t = 1e+06 s takes about" in said[0]
    caplog.clear()
    # a run told to stop after a few steps does not take that long: nothing to say
    with caplog.at_level(logging.WARNING, logger="sphframe"):
        Simulation(cases.get("couette").scene(16)).run(t_end=1e6, output_every=1e6,
                                                       out=tmp_path / "capped.nc", max_steps=2)
    assert not [r for r in caplog.records if "steps; check" in r.getMessage()]
    sim2 = Simulation(cases.get("couette").scene(16))
    with caplog.at_level(logging.WARNING, logger="sphframe"):
        sim2.run(t_end=0.01, out=tmp_path / "short.nc")
    assert not [r for r in caplog.records if "steps; check" in r.getMessage()]


def test_a_fixed_step_with_no_stability_limit_at_all_runs():
    """At rest with no forces no limit applies: the fixed step is simply taken."""
    sc = Scene(domain=Box(1.0, 1.0), dx=0.1, fluids=[Fluid("w", rho=1.0)],
               boundaries=[Walls()], dt_fixed=0.01)
    sim = Simulation(sc)
    sim.step()
    assert sim.state.dt == pytest.approx(0.01)


def _pushed(dim, axis, when):
    """A tiny box of water whose plugin moves five particles 1.5 box lengths along
    ``axis`` (or makes their acceleration NaN, ``axis=None``) in the step ``when``."""
    from sphframe import Plugin, hookimpl

    class Push(Plugin):
        name = "push"
        dimensions = (2, 3)

        @hookimpl
        def sph_forces(self, state, acc):
            if state.step == when:
                if axis is None:
                    acc[:5] = np.nan
                else:
                    state.x[:5, axis] += 1.5

    box = Box(1.0, 1.0, 1.0) if dim == 3 else Box(1.0, 1.0)
    return Scene(domain=box, dx=0.125 if dim == 3 else 0.1,
                 fluids=[Fluid("w", rho=1000.0, mu=1.0)], physics=["viscosity", Push()],
                 boundaries=[Walls()], dt_fixed=0.01)


@pytest.mark.parametrize("dim,axis", [(2, 1), (3, 2)])
def test_a_particle_through_any_wall_stops_the_run(dim, axis):
    with pytest.raises(SimulationDiverged, match=f"crossed a wall on the {'xyz'[axis]}-axis"):
        Simulation(_pushed(dim, axis, 1), threads=1).run(0.05)


def test_a_stop_right_after_a_record_keeps_the_times_increasing(tmp_path):
    # records every step; the step after the third record fails: the last good state is
    # that record, which must not be written twice
    out = tmp_path / "nan.nc"
    with pytest.raises(SimulationDiverged, match="non-finite"):
        Simulation(_pushed(2, None, 3), threads=1).run(0.1, output_every=0.01, out=out)
    ds = xr.open_dataset(out)
    assert ds.sizes["time"] == 4 and np.all(np.diff(ds.time.values) > 0)
    assert list(ds.step.values) == [0, 1, 2, 3]
    ds.close()


@pytest.mark.parametrize("fixed", [False, True])
@pytest.mark.parametrize("bad, says", [(0.1, r"returned 0.1; a limit is \(dt, reason\)"),
                                       ((-1.0, "x"), r"returned dt = -1.0 s for 'x'; a limit "
                                                     r"must be a positive"),
                                       (("0.1", "x"), r"returned dt = '0.1' for 'x'; a "
                                                      r"limit's dt is a number")])
def test_a_time_step_limit_of_the_wrong_form_is_refused_at_construction(fixed, bad, says):
    """At construction (each plugin's limit is asked once on the initial state), naming
    the plugin; and at a later step, where a limit goes wrong then."""
    from sphframe import Plugin, cases, hookimpl

    class Bare(Plugin):
        name = "bare"

        def __init__(self, after=-1):
            self.after = after

        @hookimpl
        def sph_dt_limit(self, state):              # a hookimpl may take fewer arguments
            return bad if state.step > self.after else None

    sc = cases.get("couette").scene(16)
    fields = {f: getattr(sc, f) for f in ("domain", "dx", "fluids", "boundaries", "dt_max")}
    fields["dt_fixed"] = 1e-3 if fixed else None
    with pytest.raises(ValueError, match=r"plugin 'bare': sph_dt_limit " + says):
        Simulation(Scene(**fields, physics=[*sc.physics, Bare()]))
    sim = Simulation(Scene(**fields, physics=[*sc.physics, Bare(after=1)]))
    sim.step()
    sim.step()
    if not fixed:                                   # a fixed step asks the limits once
        with pytest.raises(ValueError, match=r"plugin 'bare': sph_dt_limit " + says):
            sim.step()


def test_a_plugin_force_gone_nan_is_named():
    with pytest.raises(SimulationDiverged, match=r"non-finite force at step 4.*plugin 'push' "
                                                 r"\(sph_forces\) gave a NaN or infinite "
                                                 r"acceleration to 5 particle"):
        Simulation(_pushed(2, None, 3), threads=1).run(0.1, output_every=0.01)


def test_a_step_cut_to_the_output_time_keeps_its_limit_in_the_diagnosis():
    sc = _pushed(2, 1, 1)
    sc.dt_fixed = None
    sc.dt_max = 0.013                        # records every 0.01: each step is cut
    with pytest.raises(SimulationDiverged) as e:
        Simulation(sc, threads=1).run(0.05, output_every=0.01)
    assert "time step limited by dt_max, shortened to the output time" in str(e.value)
    assert "lower dt_max" in e.value.suggestion


def test_a_run_without_a_file_that_fails_at_its_start_leaves_no_temporary(tmp_path):
    """A run without ``out=`` refused at its first record (a plugin's diagnostic clashes
    with the core's) removes its temporary history; a guard stop keeps its file, named."""
    import glob
    import tempfile

    from sphframe import Plugin, cases, hookimpl

    class Clash(Plugin):
        name = "clash"

        @hookimpl
        def sph_diagnostics(self, state):
            return {"kinetic_energy": 1.0}

    sc = cases.get("couette").scene(16)
    before = set(glob.glob(os.path.join(tempfile.gettempdir(), "sphframe-*.nc")))
    with pytest.raises(ValueError, match="kinetic_energy"):
        Simulation(Scene(**{**{f: getattr(sc, f) for f in ("domain", "dx", "fluids",
                                                            "boundaries", "dt_max")},
                            "physics": [*sc.physics, Clash()]})).run(0.01)
    assert set(glob.glob(os.path.join(tempfile.gettempdir(), "sphframe-*.nc"))) == before
    # a guard stop keeps its temporary history, and its diagnosis names it
    with pytest.raises(SimulationDiverged) as e:
        Simulation(_pushed(2, None, 3), threads=1).run(0.1, output_every=0.01)
    kept = set(glob.glob(os.path.join(tempfile.gettempdir(), "sphframe-*.nc"))) - before
    assert len(kept) == 1 and kept.pop() in str(e.value)


def test_a_guard_stop_under_stretched_limits_names_dt_scale():
    """With dt_scale > 1 every limit was stretched by the user: the diagnosis says so first
    (it blamed 'body forces and the electric field' in a scene with neither)."""
    from sphframe import cases
    from sphframe.guards import check_state

    sc = cases.get("couette").scene(16)
    sc.dt_scale = 3.0
    sim = Simulation(sc, threads=1)
    sim.step()
    sim.state.v[0, 0] = np.nan
    with pytest.raises(SimulationDiverged) as e:
        check_state(sim)
    assert "dt_scale = 3" in e.value.cause and "lower dt_scale" in e.value.suggestion
    sc.dt_scale = 1.0
    with pytest.raises(SimulationDiverged) as e:
        check_state(sim)
    assert "dt_scale" not in str(e.value)


def test_a_fixed_step_longer_than_the_output_interval_is_said(caplog):
    import logging

    from sphframe import cases

    sc = cases.get("couette").scene(16)
    sc.dt_fixed = 0.004
    with caplog.at_level(logging.WARNING, logger="sphframe"):
        ds = Simulation(sc, threads=1).run(0.006, 0.002)
    assert "dt_fixed = 0.004 s is longer than the output interval 0.002 s" in caplog.text
    np.testing.assert_allclose(ds.dt.values[1:], 0.002)     # the steps taken, recorded
