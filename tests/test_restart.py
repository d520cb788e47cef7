"""Checkpoint and restart from the netCDF history."""

from __future__ import annotations

import numpy as np
import pytest

from sphframe import HistoryError, Simulation, cases, open_history


def couette_scene():
    return cases.get("couette").scene(16)


def test_restart_continues_like_an_uninterrupted_run(tmp_path):
    full = Simulation(couette_scene()).run(0.2, 0.05, out=tmp_path / "full.nc")
    part = tmp_path / "part.nc"
    Simulation(couette_scene()).run(0.1, 0.05, out=part)
    resumed = Simulation(couette_scene()).restart(part)
    assert resumed.state.t == pytest.approx(0.1)
    ds = resumed.run(0.2, 0.05, out=part)
    # one file with every record of both legs, at the same times as the full run
    np.testing.assert_allclose(ds.time.values, full.time.values, atol=1e-12)
    assert list(ds.step.values) == list(full.step.values)
    # same result to round-off and solver tolerance (summation order and the AMG
    # hierarchy differ after the restart)
    dv = np.abs(ds.velocity.values[-1] - full.velocity.values[-1]).max()
    dx = np.abs(ds.position.values[-1] - full.position.values[-1]).max()
    assert dv < 1e-10 and dx < 1e-10      # measured 2.7e-14 and 3.8e-15
    assert open_history(part).sizes["time"] == full.sizes["time"]


def test_restart_rejects_a_different_scene(tmp_path):
    out = tmp_path / "h.nc"
    Simulation(couette_scene()).run(0.01, out=out)
    other = Simulation(cases.get("couette").scene(20))
    with pytest.raises(HistoryError, match="particles"):
        other.restart(out)


def test_restart_from_truncated_file_is_a_clear_error(tmp_path):
    out = tmp_path / "h.nc"
    Simulation(couette_scene()).run(0.01, out=out)
    bad = tmp_path / "bad.nc"
    bad.write_bytes(out.read_bytes()[: out.stat().st_size // 2])
    with pytest.raises(HistoryError):
        Simulation(couette_scene()).restart(bad)


def test_two_phase_ehd_restart_matches_and_keeps_phases(tmp_path):
    """A drop with the electric field, restarted after a particle re-sort: phases,
    densities and the drop's material stay on their particles (unsaved fields), and the
    resumed run follows the uninterrupted one."""
    from sphframe.cases.ehd_drop import ehd_drop_scene

    def scene():
        return ehd_drop_scene(24, S=0.5, R=3.0, ca_e=0.2, box_over_r=8.0)

    full = Simulation(scene()).run(0.06, 0.03, out=tmp_path / "full.nc")
    part = tmp_path / "part.nc"
    first = Simulation(scene())
    first.run(0.03, 0.03, out=part)
    assert first.state.step > Simulation.resort_every         # re-sorted before the stop
    assert not np.array_equal(first.state.ids, np.arange(first.state.n_fluid))
    resumed = Simulation(scene()).restart(part)
    st = resumed.state
    nf = st.n_fluid
    np.testing.assert_array_equal(st.fluid_by_id("phase"), full.phase.values)
    np.testing.assert_array_equal(st["sigma"][:nf], np.where(st.phase[:nf] == 1, 3.0, 1.0))
    ds = resumed.run(0.06, 0.03, out=part)
    for name in ("field_deformation", "drop_area", "free_charge_total"):
        assert ds[name].values[-1] == pytest.approx(full[name].values[-1], rel=1e-6,
                                                    abs=1e-9)
    dx = np.abs(ds.position.values[-1] - full.position.values[-1]).max()
    assert dx < 1e-9 * 0.08


@pytest.mark.parametrize("drop,match", [
    ("total_acceleration", "lacks total_acceleration, the state the ipc2 scheme continues"),
    ("step", "cannot restart this scene"), ("dt", "cannot restart this scene")])
def test_a_history_without_what_the_step_needs_is_refused_in_one_line(drop, match, tmp_path):
    """A history of another layout (an ipc2 run written before the scheme saved its state,
    or without the step counter) cannot continue exactly: refused, not started cold."""
    import xarray as xr

    sc = cases.get("taylor-green").scene(16)
    full = tmp_path / "full.nc"
    Simulation(sc, threads=1, scheme="ipc2").run(0.02, 0.01, out=full)
    with xr.open_dataset(full) as ds:
        ds.load().drop_vars(drop).to_netcdf(tmp_path / "cut.nc")
    with pytest.raises(HistoryError, match=match):
        Simulation(cases.get("taylor-green").scene(16), threads=1,
                   scheme="ipc2").restart(tmp_path / "cut.nc")


def test_a_plugin_resumes_its_running_sum_from_the_restart_record(tmp_path):
    """sph_restarted hands a plugin the last record's scalars after the fields are
    restored: a drag plugin that keeps its dissipated energy in a Python float resumes it,
    so energy_total continues as in the uninterrupted run (without the hook the sum
    restarted from 0 and energy_total jumped by the energy taken out before)."""
    from sphframe import Plugin, hookimpl

    class Drag(Plugin):
        name = "drag"

        def __init__(self, c=2.0):
            self.c = c
            self.lost = 0.0
            self.seen = []

        def params(self):
            return {"c": self.c}

        @hookimpl
        def sph_forces(self, state, nbrs, acc):
            acc -= self.c * state.v[: state.n_fluid]

        @hookimpl
        def sph_after_step(self, state, nbrs):
            nf = state.n_fluid
            v = state.v[:nf]
            m = state.rho[:nf] * state.vol[:nf]
            self.lost += state.dt * self.c * float((m * (v * v).sum(axis=1)).sum())

        @hookimpl
        def sph_diagnostics(self, state, nbrs):
            return {"drag_dissipation": (self.lost, "J m-1", "energy taken by the drag")}

        @hookimpl
        def sph_restarted(self, state, record):
            self.seen.append((state.t, sorted(record)))
            self.lost = record["drag_dissipation"]

    def scene():
        import dataclasses

        sc = couette_scene()
        return dataclasses.replace(sc, physics=[*sc.physics, Drag()])

    full = Simulation(scene()).run(0.2, 0.05, out=tmp_path / "full.nc")
    part = tmp_path / "part.nc"
    Simulation(scene()).run(0.1, 0.05, out=part)
    sim = Simulation(scene())
    drag = next(p for p in sim.scene.physics if isinstance(p, Drag))
    sim.restart(part)
    assert len(drag.seen) == 1 and drag.seen[0][0] == pytest.approx(0.1)
    assert {"drag_dissipation", "kinetic_energy", "energy_total"} <= set(drag.seen[0][1])
    ds = sim.run(0.2, 0.05, out=part)
    assert full.drag_dissipation.values[-1] > 0.0
    np.testing.assert_allclose(ds.drag_dissipation.values, full.drag_dissipation.values,
                               rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(ds.energy_total.values, full.energy_total.values, rtol=1e-9)


def test_a_record_a_sliver_before_the_end_is_merged_into_it(tmp_path, caplog):
    """t_end a round-off past a record time: the run records once, at t_end, without a
    sliver step (whose pressure is the last divergence over a tiny dt: a Laplace drop's
    jump read -17 Pa for 1 Pa); a restart to a time a fraction of a step on is warned of."""
    import logging

    oe = 0.01
    ds = Simulation(couette_scene()).run(2 * oe + 1e-9, oe, out=tmp_path / "a.nc")
    np.testing.assert_allclose(ds.time.values, [0.0, oe, 2 * oe + 1e-9], atol=1e-15)
    steps = np.diff(ds.step.values)
    assert np.all(steps >= 1)
    whole = Simulation(couette_scene()).run(2 * oe, oe, out=tmp_path / "b.nc")
    # the same steps, the last one longer by the 1e-9 s: no sliver
    assert list(ds.step.values) == list(whole.step.values)
    np.testing.assert_allclose(ds.pressure.values[-1], whole.pressure.values[-1],
                               atol=1e-6 * np.abs(whole.pressure.values[-1]).max())
    # the sliver between the first two records, decided after the first step
    one = Simulation(couette_scene()).run(oe + 1e-9, oe, out=tmp_path / "c.nc")
    np.testing.assert_allclose(one.time.values, [0.0, oe + 1e-9], atol=1e-15)
    assert one.dt.values[-1] > 0.5 * one.dt.values[1]
    sim = Simulation(couette_scene()).restart(tmp_path / "a.nc")
    with caplog.at_level(logging.WARNING, logger="sphframe"):
        sim.run(2 * oe + 2e-9, oe, out=tmp_path / "a.nc")
    assert "its one step is a sliver" in caplog.text


def test_a_leg_after_a_stop_drops_its_diagnosis_and_an_error_is_failed(tmp_path):
    """A history stopped by a guard and continued to its end reads finished without the
    first leg's 'stopped' diagnosis (kept in 'history'); a run that an error ends (not an
    interrupt) is marked failed, the error named."""
    import netCDF4

    from sphframe import Plugin, hookimpl
    from sphframe.guards import SimulationDiverged

    path = tmp_path / "stop.nc"
    sc = cases.get("poiseuille").scene(20, force=1e12)
    sc.dt_fixed = 0.01
    with pytest.raises(SimulationDiverged):
        Simulation(sc).run(1.0, out=path)
    with netCDF4.Dataset(path) as nc:
        assert nc.run_status == "stopped" and nc.stopped
    sim = Simulation(cases.get("poiseuille").scene(20, force=1e12)).restart(path)
    sim.run(2e-6, out=path)
    with netCDF4.Dataset(path) as nc:
        assert nc.run_status == "finished" and "stopped" not in nc.ncattrs()
        assert "restarted; before: stopped = particle left the domain" in nc.history

    class Boom(Plugin):
        name = "boom"

        @hookimpl
        def sph_after_step(self, state):
            if state.step == 2:
                raise RuntimeError("the plugin's own bug")

    import dataclasses

    sc = couette_scene()
    out = tmp_path / "f.nc"
    with pytest.raises(RuntimeError, match="own bug"):
        Simulation(dataclasses.replace(sc, physics=[*sc.physics, Boom()])).run(0.01, out=out)
    with netCDF4.Dataset(out) as nc:
        assert nc.run_status == "failed"
        assert nc.failed == "RuntimeError: the plugin's own bug"

    class Wrapped(Plugin):                  # an interrupt as numba hands it back
        name = "wrapped"

        @hookimpl
        def sph_after_step(self, state):
            if state.step == 2:
                try:
                    raise KeyboardInterrupt
                except KeyboardInterrupt:
                    raise SystemError("returned a result with an exception set")  # noqa: B904

    with pytest.raises(SystemError):
        Simulation(dataclasses.replace(sc, physics=[*sc.physics, Wrapped()])).run(
            0.01, out=out)
    with netCDF4.Dataset(out) as nc:
        assert nc.run_status == "interrupted" and "failed" not in nc.ncattrs()


def test_a_history_without_a_record_is_refused_for_what_it_is(tmp_path):
    from sphframe.history import HistoryWriter

    path = tmp_path / "empty.nc"
    sim = Simulation(couette_scene())
    w = HistoryWriter(path, sim)          # a run interrupted before its first record
    w.close()
    assert open_history(path).sizes["time"] == 0
    with pytest.raises(HistoryError, match="holds no record .*start a new run"):
        Simulation(couette_scene()).restart(path)
