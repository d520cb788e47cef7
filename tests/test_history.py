"""The netCDF run history: layout, CF metadata, JSON attributes, and unreadable files."""

from __future__ import annotations

import json

import netCDF4
import numpy as np
import pytest
import xarray as xr

import sphframe
from sphframe import Box, Circle, Fluid, HistoryError, Scene, Simulation, open_history
from sphframe.geometry import lattice
from sphframe.plugins import Gravity, Walls

T_END = 0.05
EVERY = 0.02            # records at 0, 0.02, 0.04 and the end 0.05


def tiny_scene(*extra):
    """100 particles, two phases; ``extra`` plugins join the physics."""
    return Scene(domain=Box(1.0, 1.0), dx=0.1,
                 fluids=[Fluid("water", rho=1000.0, mu=1.0),
                         Fluid("heavy oil", rho=1200.0, mu=1.0, region=Circle((0.5, 0.3), 0.2))],
                 physics=["viscosity", Gravity((0.0, -9.81)), *extra], boundaries=[Walls()],
                 dt_max=0.004, name="tiny")


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    path = tmp_path_factory.mktemp("hist") / "h.nc"
    sim = Simulation(tiny_scene())
    ds_mem = sim.run(T_END, EVERY, out=path)
    return sim, ds_mem, path


def test_returned_dataset_equals_file(run):
    sim, ds_mem, path = run
    with open_history(path) as ds:
        xr.testing.assert_identical(ds.load(), ds_mem)
    assert sim.out_path == str(path)


@pytest.mark.parametrize("opener", [open_history, lambda p: xr.open_dataset(p)])
def test_dimensions_and_coordinates(run, opener):
    sim, _, path = run
    with opener(path) as ds:
        assert ds.sizes["time"] == 4
        assert ds.sizes["particle"] == sim.state.n_fluid == 100
        assert ds.sizes["spatial"] == 2
        assert ds.sizes["wall_particle"] == sim.state.n_boundary
        np.testing.assert_allclose(ds.time.values, [0.0, 0.02, 0.04, 0.05], atol=1e-12)
        assert ds.time.dtype == np.float64
        assert ds.time.attrs["units"] == "s"
        # CF: seconds of simulated time, no date (so no standard_name "time"), and the
        # components' names as a label, not as a (string) coordinate variable
        assert "standard_name" not in ds.time.attrs and "axis" not in ds.time.attrs
        assert list(ds.spatial_label.values) == ["x", "y"] and "spatial" not in ds.variables
        assert ds.velocity.spatial_label.dims == ("spatial",)
        assert ds.pressure.attrs["comment"] == ("gauge: zero volume-weighted mean over the "
                                                "fluid")
        np.testing.assert_array_equal(ds.particle.values, np.arange(100))
        assert "phase" in ds.coords and ds.phase.dims == ("particle",)
        assert ds.position.dims == ("time", "particle", "spatial")
        assert ds.velocity.dims == ("time", "particle", "spatial")
        assert ds.pressure.dims == ("time", "particle")
        np.testing.assert_array_equal(ds.step.values, [0, 5, 10, 13])


def test_variable_attributes(run):
    _, _, path = run
    with open_history(path) as ds:
        expect = {"position": ("m", "particle position"),
                  "velocity": ("m s-1", "particle velocity"),
                  "pressure": ("Pa", "pressure"),
                  "wall_position": ("m", None),
                  "kinetic_energy": ("J m-1", "kinetic energy per unit depth"),
                  "step": ("1", "step number"), "dt": ("s", None)}
        for name, (units, long_name) in expect.items():
            assert ds[name].attrs["units"] == units
            assert ds[name].attrs["long_name"]
            if long_name:
                assert ds[name].attrs["long_name"] == long_name
        assert ds.phase.attrs["flag_meanings"] == "water heavy_oil"
        np.testing.assert_array_equal(ds.phase.attrs["flag_values"], [0, 1])


def test_global_attributes(run):
    sim, _, path = run
    with open_history(path) as ds:
        a = ds.attrs
        assert a["Conventions"].startswith("CF")
        assert a["title"] == "sphframe run of scene 'tiny'"
        assert a["sphframe_version"] == sphframe.__version__
        plugins = json.loads(a["plugins"])
        assert isinstance(plugins, dict)
        assert set(plugins) == {"viscosity", "gravity", "walls", "shifting"}
        assert plugins["gravity"]["g"] == [0.0, -9.81]
        assert plugins["walls"]["sides"]["left"] == "no-slip"
        assert a["plugin_names"].split() == sim.scene.plugin_names
        scene = json.loads(a["scene"])
        assert scene["dx"] == 0.1 and scene["name"] == "tiny"
        assert [f["name"] for f in scene["fluids"]] == ["water", "heavy oil"]
        assert a["dx"] == 0.1
        assert a["smoothing_length"] == pytest.approx(0.16)


def test_records_are_in_stable_particle_order(run):
    sim, _, path = run
    with open_history(path) as ds:
        # record 0 is the initial lattice in particle-id order (storage is re-sorted)
        np.testing.assert_allclose(ds.position.values[0], lattice(sim.scene.domain, 0.1))
        # particles move little between records: the id mapping is consistent
        step = np.abs(np.diff(ds.position.values, axis=0)).max()
        assert step < 0.02
        phase = ds.phase.values
        x0 = ds.position.values[0]
        inside = np.sum((x0 - [0.5, 0.3]) ** 2, axis=1) <= 0.2**2
        np.testing.assert_array_equal(phase, inside.astype(int))


def test_record_count_with_output_every_dividing_t_end(tmp_path):
    sim = Simulation(tiny_scene())
    ds = sim.run(0.04, 0.01, out=tmp_path / "a.nc")
    np.testing.assert_allclose(ds.time.values, [0, 0.01, 0.02, 0.03, 0.04], atol=1e-12)
    assert sim.state.t == pytest.approx(0.04, abs=1e-12)


def test_max_steps_stops_early_and_still_writes(tmp_path):
    sim = Simulation(tiny_scene())
    ds = sim.run(1.0, 0.5, out=tmp_path / "b.nc", max_steps=3)
    assert sim.state.step == 3
    assert ds.sizes["time"] == 2
    assert ds.step.values[-1] == 3


def test_run_without_out_leaves_no_file(tmp_path, monkeypatch):
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    sim = Simulation(tiny_scene())
    ds = sim.run(0.008)
    assert ds.sizes["time"] == 2
    assert list(tmp_path.iterdir()) == []


def test_missing_file(tmp_path):
    with pytest.raises(HistoryError, match="no history file at"):
        open_history(tmp_path / "nope.nc")


def test_truncated_file(run, tmp_path):
    _, _, path = run
    data = path.read_bytes()
    bad = tmp_path / "truncated.nc"
    bad.write_bytes(data[: len(data) // 2])
    with pytest.raises(HistoryError, match="not a readable netCDF history"):
        open_history(bad)


def test_text_file(tmp_path):
    bad = tmp_path / "notes.nc"
    bad.write_text("this is not netCDF\n" * 20)
    with pytest.raises(HistoryError, match="not a readable netCDF history"):
        open_history(bad)


def test_netcdf_that_is_not_a_history(tmp_path):
    other = tmp_path / "other.nc"
    with netCDF4.Dataset(other, "w") as nc:
        nc.createDimension("time", 3)
        nc.createVariable("time", "f8", ("time",))[:] = [0, 1, 2]
    with pytest.raises(HistoryError, match=r"not an sphframe history: it lacks \['position'"):
        open_history(other)


def test_history_error_is_a_value_error():
    assert issubclass(HistoryError, ValueError)


def test_uniform_translation_keeps_particle_identity_across_resorts(tmp_path):
    # a doubly periodic lattice moving uniformly is an exact solution (no pressure, no
    # shifting on a perfect lattice); 28 steps include a storage re-sort at step 20, and
    # the history must still follow each particle by its id
    from sphframe.plugins import Periodic

    v0 = np.array([1.0, 0.5])
    sc = Scene(domain=Box(1.0, 1.0), dx=0.1, fluids=[Fluid("w", rho=1.0)],
               boundaries=[Periodic("x", "y")],
               initial_velocity=lambda x: np.tile(v0, (x.shape[0], 1)))
    sim = Simulation(sc)
    ds = sim.run(1.0, 0.25, out=tmp_path / "t.nc")
    assert sim.state.step > Simulation.resort_every
    assert np.any(sim.state.ids != np.arange(sim.state.n_fluid))   # storage was permuted
    x0 = lattice(sc.domain, 0.1)
    for k, t in enumerate(ds.time.values):
        d = ds.position.values[k] - (x0 + v0 * t)
        d -= np.round(d)                                             # periodic image
        assert np.abs(d).max() < 1e-12, f"record {k} (t = {t})"
        assert np.abs(ds.velocity.values[k] - v0).max() < 1e-12
        assert np.abs(ds.pressure.values[k]).max() < 1e-9


# ---- a history while its run writes it (record files beside the base) -------------------

@pytest.fixture()
def live(tmp_path):
    """A history with three records in record files, its writer not closed (as a kill
    -9 leaves it)."""
    from sphframe.history import HistoryWriter

    path = tmp_path / "live.nc"
    sim = Simulation(tiny_scene())
    w = HistoryWriter(path, sim)
    for _ in range(3):
        w.write(sim.diagnostics())
        sim.step()
    return path, tmp_path / "live.nc.records"


def test_live_history_reads_its_record_files(live):
    path, rdir = live
    ds = open_history(path, load=True)
    assert ds.sizes["time"] == 3 and ds.attrs["run_status"] == "running"
    np.testing.assert_array_equal(ds.step.values, [0, 1, 2])
    assert ds.position.attrs["units"] == "m" and "phase" in ds.coords
    assert ds.kinetic_energy.attrs["units"] == "J m-1"
    # each record file is itself a closed netCDF file with its record
    with netCDF4.Dataset(rdir / "r00000001.nc") as nc:
        assert nc.sphframe_record == 1 and nc["step"][0] == 1


def test_live_history_with_a_missing_record_file(live):
    path, rdir = live
    (rdir / "r00000001.nc").unlink()
    with pytest.raises(HistoryError, match="is incomplete: record file 'r00000001.nc' is "
                                           "missing"):
        open_history(path)


def test_live_history_with_a_truncated_record_file(live):
    path, rdir = live
    f = rdir / "r00000002.nc"
    f.write_bytes(f.read_bytes()[:2000])
    with pytest.raises(HistoryError, match="record file .*r00000002.nc.* is not a readable "
                                           "netCDF history"):
        open_history(path)


def test_live_history_with_a_foreign_record_file(live):
    path, rdir = live
    (rdir / "r00000001.nc").write_bytes((rdir / "r00000002.nc").read_bytes())
    with pytest.raises(HistoryError, match="r00000001.nc.* is not record 1 of"):
        open_history(path)


def test_live_history_with_a_damaged_record_file(live):
    path, rdir = live
    f = rdir / "r00000002.nc"
    with netCDF4.Dataset(f) as nc:
        values = np.ascontiguousarray(nc["position"][0], dtype="<f8").tobytes()
    data = bytearray(f.read_bytes())
    at = data.find(values)
    assert at > 0
    data[at + 5] ^= 0xFF
    f.write_bytes(bytes(data))
    with pytest.raises(HistoryError, match="is damaged: its data cannot be read"):
        open_history(path, load=True)


def test_consolidating_a_killed_run_gives_the_single_file(live):
    from sphframe.history import consolidate

    path, rdir = live
    before = open_history(path, load=True)
    consolidate(path, {"run_status": "interrupted"}, force=True)   # its writer: this process
    assert not rdir.exists()
    with xr.open_dataset(path) as ds:
        xr.testing.assert_equal(ds.load().drop_attrs(), before.drop_attrs())
        assert ds.attrs["run_status"] == "interrupted"


def test_live_dataset_still_reads_after_the_run_consolidated(live):
    from sphframe.history import consolidate

    path, rdir = live
    ds = open_history(path)                  # lazy: particle variables not read yet
    consolidate(path, {"run_status": "finished"}, force=True)   # as the writer does at its end
    assert not rdir.exists()
    with open_history(path) as whole:
        np.testing.assert_array_equal(ds.position.values, whole.position.values)
        np.testing.assert_array_equal(ds.pressure.isel(time=1).values,
                                      whole.pressure.values[1])
    ds.close()


@pytest.mark.parametrize("dim", [2, 3])
def test_saved_tensors_and_fixed_vectors_are_recorded_and_restart(dim, tmp_path):
    """A plugin's saved ``("dim", "dim")`` tensor and fixed ``(2,)`` vector (the shapes
    docs/plugins.md allows) go into the history with dimensions of their own, read back,
    and restart."""

    class Stress(sphframe.Plugin):
        name = "stress"
        dimensions = (2, 3)

        @sphframe.hookimpl
        def sph_declare_fields(self, scene):
            return [sphframe.FieldSpec("tau", ("dim", "dim"), saved=True, units="Pa"),
                    sphframe.FieldSpec("pair", (2,), saved=True)]

        @sphframe.hookimpl
        def sph_after_step(self, state):
            nf = state.n_fluid
            # x-dependent values, so that a record and a restart carry them per particle
            state["tau"][:nf] = state.x[:nf, 0, None, None] * np.arange(dim * dim).reshape(
                dim, dim)
            state["pair"][:nf] = state.x[:nf, :2] + state.t

    box = Box(1.0, 1.0, 1.0) if dim == 3 else Box(1.0, 1.0)
    sc = Scene(domain=box, dx=0.125 if dim == 3 else 0.1,
               fluids=[Fluid("water", rho=1000.0, mu=1.0)],
               physics=["viscosity", Gravity((0.0,) * (dim - 1) + (-9.81,)), Stress()],
               boundaries=[Walls()], dt_max=0.004, name="tensor")
    path = tmp_path / "t.nc"
    sim = Simulation(sc, threads=1)
    sim.run(0.02, 0.01, out=path)
    with open_history(path) as ds:
        assert ds.tau.dims == ("time", "particle", "spatial", "spatial2")
        assert ds.tau.shape[2:] == (dim, dim) and ds.tau.attrs["units"] == "Pa"
        want = "spatial" if dim == 2 else "component2"
        assert ds.pair.dims == ("time", "particle", want)
        last = ds.isel(time=-1)
        np.testing.assert_array_equal(last.tau.values, sim.state.fluid_by_id("tau"))
        np.testing.assert_array_equal(last.pair.values, sim.state.fluid_by_id("pair"))
        n = ds.sizes["time"]
    # the XDMF view shows the vector, component by component, and leaves the tensor out
    from sphframe.export import write_xdmf

    view = open(write_xdmf(path, tmp_path / "t.xdmf")).read()
    assert 'Name="pair_x"' in view and 'Name="pair_y"' in view and "tau" not in view
    sim2 = Simulation(sc, threads=1).restart(path)
    np.testing.assert_array_equal(sim2.state.fluid_by_id("tau"), sim.state.fluid_by_id("tau"))
    out = sim2.run(0.03, 0.01, out=path)
    assert out.sizes["time"] == n + 1 and out.tau.shape[1:] == (sim.state.n_fluid, dim, dim)
    # plot colours by a tensor's Frobenius norm, and refuses it as arrows in one line
    from sphframe.plotting import plot_history

    assert len(plot_history(path, field="tau", out=tmp_path / "p")) == 2
    if dim == 2:
        with pytest.raises(ValueError, match="arrows = 'tau' is not a saved vector field"):
            plot_history(path, arrows="tau", out=tmp_path / "q")


def test_a_history_of_a_newer_layout_is_refused_by_name(tmp_path, capsys):
    """A history written by a newer sphframe whose file layout this one does not know is
    refused in one line (plot, export, restart), not misread; this version's files say
    their layout."""
    import netCDF4

    from sphframe.cli import main
    from sphframe.history import HISTORY_LAYOUT

    path = tmp_path / "h.nc"
    Simulation(tiny_scene(), threads=1).run(0.004, 0.004, out=path)
    with netCDF4.Dataset(path) as nc:
        assert int(nc.history_layout) == HISTORY_LAYOUT
    with netCDF4.Dataset(path, "a") as nc:
        nc.history_layout = np.int32(HISTORY_LAYOUT + 1)
        nc.sphframe_version = "9.9.0"
    with pytest.raises(HistoryError, match=rf"has history layout {HISTORY_LAYOUT + 1} "
                                           r"\(written by sphframe 9.9.0\)"):
        open_history(path)
    with pytest.raises(HistoryError, match="history layout"):
        Simulation(tiny_scene(), threads=1).restart(path)
    for cmd in (["plot", str(path), "--out", str(tmp_path / "p")],
                ["export", str(path), "--xdmf", "--out", str(tmp_path / "x.xdmf")]):
        assert main(cmd) == 2
        err = capsys.readouterr().err
        assert "history layout" in err and err.count("\n") == 1
