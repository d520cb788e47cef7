"""A history read while its run writes it: from another process, after a kill -9, by
``sphframe watch`` and through a registered XDMF view."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET

import netCDF4
import numpy as np
import pytest

from sphframe import HistoryError, Simulation, open_history
from sphframe.cli import main
from sphframe.history import HistoryWriter, record_count, records_dir, run_state

HERE = os.path.dirname(os.path.abspath(__file__))


def start_run(path, records, pause):
    """The tiny two-phase run of tests/live_writer.py in its own process."""
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    return subprocess.Popen([sys.executable, os.path.join(HERE, "live_writer.py"),
                             str(path), str(records), str(pause)], env=env,
                            stderr=subprocess.PIPE)


def wait_for(cond, proc, limit=120.0):
    t0 = time.monotonic()
    while not cond():
        if proc.poll() is not None and not cond():
            raise AssertionError(f"the run ended early: {proc.stderr.read().decode()}")
        if time.monotonic() - t0 > limit:
            raise AssertionError("timed out")
        time.sleep(0.05)


def check_whole(ds):
    """Every record is complete: all variables over time have its length, values finite,
    one step per record."""
    n = ds.sizes["time"]
    for name, var in ds.variables.items():
        if "time" in var.dims:
            assert var.shape[var.dims.index("time")] == n, name
    for name in ("position", "velocity", "pressure", "time", "kinetic_energy",
                 "pace_record_time"):
        assert np.all(np.isfinite(ds[name].values)), name
    np.testing.assert_array_equal(ds.step.values, np.arange(n))
    np.testing.assert_allclose(ds.pace_record_time.values, ds.time.values)
    return n


def test_another_process_reads_whole_growing_records(tmp_path):
    path = tmp_path / "h.nc"
    proc = start_run(path, 30, 0.2)
    try:
        wait_for(lambda: path.exists() and record_count(path) >= 1, proc)
        # a reader that keeps files open (as ParaView does): the base and a record file
        held = [netCDF4.Dataset(path)]
        first = records_dir(path) + "/r00000000.nc"
        if os.path.exists(first):
            held.append(netCDF4.Dataset(first))
        sizes, live = [], 0
        while proc.poll() is None:
            try:
                ds = open_history(path, load=True)
            except HistoryError as exc:      # must never happen during a run
                raise AssertionError(f"read failed during the run: {exc}") from exc
            sizes.append(check_whole(ds))
            live += ds.attrs["run_status"] == "running"
            time.sleep(0.1)
        assert proc.wait() == 0, proc.stderr.read().decode()
    finally:
        proc.kill()
    for h in held:
        h.close()
    assert sizes == sorted(sizes)                 # records only ever grow
    assert live >= 3 and len(set(sizes)) >= 3, sizes
    ds = open_history(path, load=True)
    assert check_whole(ds) == 31 and ds.attrs["run_status"] == "finished"
    assert not os.path.exists(records_dir(path))  # consolidated into one file
    with netCDF4.Dataset(path) as nc:
        assert len(nc.dimensions["time"]) == 31 and nc["position"].filters()["fletcher32"]


def test_kill_9_leaves_every_written_record_and_restart_appends(tmp_path, capsys):
    path = tmp_path / "h.nc"
    proc = start_run(path, 200, 0.2)
    try:
        wait_for(lambda: path.exists() and record_count(path) >= 4, proc)
        assert run_state(path) == "running"
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    finally:
        proc.kill()
    files = sorted(f for f in os.listdir(records_dir(path)) if f.startswith("r"))
    assert len(files) >= 4
    assert run_state(path) == "gone"
    ds = open_history(path, load=True)
    # every record renamed before the kill is there, whole (a record half-written at the
    # kill is a hidden temporary, never seen)
    assert check_whole(ds) == len(files)
    np.testing.assert_allclose(ds.time.values, 0.004 * np.arange(len(files)), atol=1e-12)
    last = ds.isel(time=-1)
    # watch sees the dead run and ends at once with status 3
    assert main(["watch", str(path), "--poll", "0.05", "--out", str(tmp_path / "w")]) == 3
    assert "run gone" in capsys.readouterr().out
    # restart continues from the last record and appends to the same history
    from test_history import tiny_scene

    sim = Simulation(tiny_scene(), threads=1).restart(path)
    assert sim.state.t == pytest.approx(float(last.time))
    np.testing.assert_array_equal(sim.state.fluid_by_id("x"), last.position.values)
    out = sim.run(float(last.time) + 0.008, 0.004, out=path)
    assert out.sizes["time"] == len(files) + 2
    np.testing.assert_array_equal(out.step.values, np.arange(len(files) + 2))
    assert out.attrs["run_status"] == "finished"
    assert not os.path.exists(records_dir(path))
    # the leg without the pacing plugin has no such diagnostic: NaN there, kept before
    assert np.all(np.isnan(out.pace_record_time.values[-2:]))
    np.testing.assert_allclose(out.pace_record_time.values[:-2], ds.time.values)


def test_consolidate_by_hand_refuses_a_live_run_and_marks_a_dead_one(tmp_path):
    from sphframe.history import consolidate
    from sphframe.sweep import settle_interrupted

    path = tmp_path / "h.nc"
    proc = start_run(path, 200, 0.2)
    try:
        wait_for(lambda: path.exists() and record_count(path) >= 3, proc)
        # the writer is alive: removing its records folder would lose its later records
        with pytest.raises(HistoryError, match="still being written"):
            consolidate(path)
        assert settle_interrupted([str(path)], wait=0.2) == []      # left alone, too
        assert os.path.isdir(records_dir(path))
        # nor does a restart append to it: two writers would number their records alike
        from test_history import tiny_scene

        sim = Simulation(tiny_scene(), threads=1).restart(path)
        with pytest.raises(HistoryError, match="is being written by another run"):
            sim.run(sim.state.t + 0.004, 0.004, out=path)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    finally:
        proc.kill()
    n = len([f for f in os.listdir(records_dir(path)) if f.startswith("r")])
    other = tmp_path / "copy.nc"
    import shutil

    shutil.copy(path, other)
    shutil.copytree(records_dir(path), records_dir(other))
    # by hand: one file, every record, marked gone (its writer died)
    consolidate(path)
    assert not os.path.exists(records_dir(path)) and run_state(path) == "gone"
    ds = open_history(path, load=True)
    assert check_whole(ds) == n and ds.attrs["run_status"] == "gone"
    # a new run to the killed run's file is refused: its records would be wiped
    with pytest.raises(HistoryError, match="holds the records of a run that was killed"):
        Simulation(tiny_scene(), threads=1).run(0.004, 0.004, out=other)
    assert len([f for f in os.listdir(records_dir(other)) if f.startswith("r")]) == n
    # a sweep's worker killed with its cluster: settled as interrupted
    assert settle_interrupted([str(other)]) == [str(other)]
    assert run_state(other) == "interrupted"
    assert open_history(other, load=True).sizes["time"] == n
    # a worker killed before its file's first write leaves a folder alone: removed, and
    # settling never raises while an interrupt unwinds
    lone = tmp_path / "lone.nc"
    os.makedirs(records_dir(lone))
    assert settle_interrupted([str(lone), str(tmp_path / "none.nc")]) == []
    assert not os.path.exists(records_dir(lone))


def test_watch_without_display_writes_a_png_per_record_and_ends_with_the_run(
        tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    path = tmp_path / "h.nc"
    proc = start_run(path, 10, 0.6)
    try:
        wait_for(lambda: path.exists(), proc)
        rc = main(["watch", str(path), "--poll", "0.1", "--timeout", "60",
                   "--diagnostics", "kinetic_energy", "pace_record_time"])
        assert proc.wait() == 0
    finally:
        proc.kill()
    cap = capsys.readouterr()
    out = cap.out.splitlines()
    assert rc == 0, cap.err
    assert out[-1] == f"run finished: 11 records in {path}"
    seen = [int(m.group(1)) for line in out if (m := re.match(r"record (\d+):", line))]
    assert len(seen) >= 3 and seen == sorted(set(seen)) and seen[-1] == 10, out
    png = tmp_path / "h-watch.png"
    with open(png, "rb") as fh:
        assert fh.read(8) == b"\x89PNG\r\n\x1a\n"
    assert os.path.getsize(png) > 20_000
    assert not [f for f in os.listdir(tmp_path) if f.endswith(".tmp")]


def test_watch_times_out_while_no_record_arrives(tmp_path, capsys):
    from test_history import tiny_scene

    path = tmp_path / "h.nc"
    sim = Simulation(tiny_scene(), threads=1)
    w = HistoryWriter(path, sim)
    try:
        w.write(sim.diagnostics())
        assert main(["watch", str(path), "--poll", "0.05", "--timeout", "0.3",
                     "--out", str(tmp_path / "w")]) == 1
        assert "no new record for 0.3 s (run running)" in capsys.readouterr().out
        assert os.path.exists(tmp_path / "w-watch.png")
    finally:
        w.close()
    assert run_state(path) == "finished"


@pytest.mark.parametrize("args, message", [
    (["missing.nc"], "no history file at"),
    (["other.nc"], "not an sphframe history"),
    (["h.nc", "--poll", "0"], "poll = 0.0 must be a positive time"),
    (["h.nc", "--timeout", "-1"], "timeout = -1.0 must be a positive time"),
    (["h.nc", "--field", "nope"], "no field 'nope'"),
    (["h.nc", "--diagnostics", "nope"], "no diagnostic ['nope']"),
])
def test_watch_bad_input_is_one_line_and_status_2(tmp_path, capsys, monkeypatch, args,
                                                  message):
    from test_history import tiny_scene

    monkeypatch.chdir(tmp_path)
    with netCDF4.Dataset("other.nc", "w") as nc:
        nc.createDimension("time", 1)
        nc.createVariable("time", "f8", ("time",))[:] = [0.0]
    Simulation(tiny_scene(), threads=1).run(0.004, out="h.nc")
    assert main(["watch", *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err


def test_exported_view_follows_the_run_and_ends_in_the_single_file(tmp_path):
    pytest.importorskip("h5py")
    from test_plot_export import resolve_xdmf

    path = tmp_path / "h.nc"
    view = tmp_path / "view.xdmf"
    proc = start_run(path, 8, 0.4)
    try:
        wait_for(lambda: path.exists() and record_count(path) >= 2, proc)
        assert main(["export", str(path), "--out", str(view)]) == 0

        def files(root):
            return [d.text.split(":")[0] for d in root.iter("DataItem")
                    if d.get("Format") == "HDF"]

        live = ET.parse(view).getroot()
        n_live = len(live.findall("./Domain/Grid/Grid"))
        assert n_live >= 2
        assert any(f.startswith("h.nc.records/r") for f in files(live))
        # each record's data items lead (h5py, not xarray) to that record's values
        grids = live.findall("./Domain/Grid/Grid")
        with open_history(path) as ds:
            for k, g in enumerate(grids[:3]):
                np.testing.assert_array_equal(
                    resolve_xdmf(g.find("Geometry/DataItem"), tmp_path), ds.position.values[k])
                attrs = {a.get("Name"): a.find("DataItem") for a in g.findall("Attribute")}
                np.testing.assert_array_equal(resolve_xdmf(attrs["velocity_y"], tmp_path),
                                              ds.velocity.values[k, :, 1])
                np.testing.assert_array_equal(resolve_xdmf(attrs["phase"], tmp_path),
                                              ds.phase.values)
        assert proc.wait() == 0
    finally:
        proc.kill()
    root = ET.parse(view).getroot()
    grids = root.findall("./Domain/Grid/Grid")
    assert len(grids) == 9 > n_live
    assert set(files(root)) == {"h.nc"}
    with open_history(path) as ds:
        np.testing.assert_allclose([float(g.find("Time").get("Value")) for g in grids],
                                   ds.time.values)


def running_history(path, records):
    """A history at ``path`` that a run is still writing: ``records`` records of the tiny
    two-phase scene, one step apart, its writer (returned) not yet closed."""
    from test_history import tiny_scene

    sim = Simulation(tiny_scene(), threads=1)
    w = HistoryWriter(path, sim)
    for _ in range(records):
        w.write(sim.diagnostics())
        sim.step()
    return w


def test_open_history_while_the_run_ends_between_opening_and_looking(tmp_path, monkeypatch):
    # the writer's end (consolidation: a new file renamed over the base, then the records
    # folder removed) can fall between opening the base and looking for the folder; the
    # base then opened is the replaced one, which holds no record (sphframe watch read an
    # empty dataset and failed with an IndexError in CI)
    import sphframe.history as history

    path = tmp_path / "h.nc"
    w = running_history(path, 3)
    assert os.path.isdir(records_dir(path))
    real_open = history._open_base
    calls = []

    def open_then_end_the_run(p):
        ds = real_open(p)
        if not calls:
            w.close()                      # the run ends right after the base was opened
        calls.append(p)
        return ds

    monkeypatch.setattr(history, "_open_base", open_then_end_the_run)
    with open_history(path) as ds:
        assert ds.sizes["time"] == 3
        assert ds.attrs["run_status"] == "finished"
    assert len(calls) == 2                 # the first look was retried


def test_open_history_load_while_the_run_ends_between_joining_and_reading(tmp_path,
                                                                          monkeypatch):
    # open_history(load=True) joins the base and the record files, then reads them; the
    # writer's end can remove the records folder in between: the read is retried on the
    # consolidated file, not reported as damage
    import xarray as xr

    path = tmp_path / "h.nc"
    w = running_history(path, 3)
    real_load = xr.Dataset.load
    calls = []

    def end_the_run_then_load(self, **kw):
        calls.append(1)
        if len(calls) == 1:
            w.close()                      # consolidated: the record files are gone,
            raise OSError("[Errno -101] NetCDF: HDF error")     # as a read of one fails
        return real_load(self, **kw)

    monkeypatch.setattr(xr.Dataset, "load", end_the_run_then_load)
    ds = open_history(path, load=True)
    assert ds.sizes["time"] == 3 and ds.attrs["run_status"] == "finished"
    assert np.isfinite(ds.position.values).all()
    assert len(calls) == 2                 # the first read was retried


def test_a_record_file_removed_while_hdf5_opens_it_is_read_from_the_single_file(
        tmp_path, monkeypatch):
    # the consolidation's rmtree can unlink a record file between netCDF's look and HDF5's
    # open: that open fails with a bare "HDF error" (not FileNotFoundError), and the folder
    # may still be there (CI under load: "h.nc is damaged ... r00000020.nc")
    import sphframe.history as history

    path = tmp_path / "h.nc"
    w = running_history(path, 3)
    ds = open_history(path)                # lazy: particle variables read per record
    w.close()                              # consolidated, records folder removed
    os.makedirs(records_dir(path))         # ... as if rmtree had not reached the folder yet
    class HDF5Open:                        # history's netCDF4, xarray's left alone
        def __getattr__(self, name):
            return getattr(netCDF4, name)

        def Dataset(self, f, *a, **kw):
            if not os.path.exists(f):
                raise OSError(-101, "NetCDF: HDF error", f)
            return netCDF4.Dataset(f, *a, **kw)

    monkeypatch.setattr(history, "netCDF4", HDF5Open())
    x = ds.position.values
    ds.close()
    with open_history(path) as single:
        np.testing.assert_array_equal(x, single.position.values)
    assert x.shape[0] == 3 and np.isfinite(x).all()


def test_sigterm_keeps_the_records_and_the_run_restarts(tmp_path):
    """A batch scheduler ends a job with SIGTERM: the run unwinds as from Ctrl-C (status
    143), its history is one consolidated file marked interrupted, and it restarts."""
    path = tmp_path / "c.nc"
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    proc = subprocess.Popen([sys.executable, "-m", "sphframe", "run", "couette", "--nx", "10",
                             "--t-end", "1000", "--out", str(path), "--quiet",
                             "--threads", "1"], env=env, stderr=subprocess.PIPE)
    try:
        wait_for(lambda: path.exists() and record_count(path) >= 3, proc)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=60) == 143
    finally:
        proc.kill()
    assert "terminated" in proc.stderr.read().decode()
    assert not os.path.exists(records_dir(path))           # consolidated
    ds = open_history(path, load=True)
    n = ds.sizes["time"]
    assert n >= 3 and ds.attrs["run_status"] == "interrupted"
    assert main(["run", "couette", "--nx", "10", "--restart", str(path), "--quiet",
                 "--threads", "1", "--t-end", str(float(ds.time[-1]) + 0.1)]) == 0
    assert open_history(path).sizes["time"] > n


def test_a_reader_that_polls_reads_each_record_file_once(tmp_path, monkeypatch):
    """sphframe watch opens the history at every poll: the scalars of a record file (which
    never changes once in place) are read once, and a new file at the same place (a new
    run at the same path) is read again."""
    import sphframe.history as history

    path = tmp_path / "h.nc"
    w = running_history(path, 4)
    reads = []
    real = history._read_record_scalars
    monkeypatch.setattr(history, "_read_record_scalars",
                        lambda f, k, p: reads.append(k) or real(f, k, p))
    for _ in range(3):
        with open_history(path) as ds:
            assert ds.sizes["time"] == 4
    assert sorted(reads) == [0, 1, 2, 3]
    w.write(w.sim.diagnostics())
    with open_history(path) as ds:
        assert ds.sizes["time"] == 5
    assert sorted(reads) == [0, 1, 2, 3, 4]
    w.close()
    # a new run at the same path: new record files under the same names are read anew
    reads.clear()
    w = running_history(path, 3)
    with open_history(path) as ds:
        np.testing.assert_array_equal(ds.step.values, [0, 1, 2])
    assert sorted(reads) == [0, 1, 2]
    w.close()


def test_ctrl_c_during_a_step_stops_after_it(monkeypatch):
    """A signal during a step is raised when the step ends (not inside a numba kernel,
    where it came back as a SystemError); a second one, or one outside a step, at once."""
    from sphframe import interrupt

    with pytest.raises(KeyboardInterrupt):
        with interrupt.stepping():
            interrupt.handler(signal.SIGINT, None)      # noted, not raised here
            done = True
    assert done and interrupt._pending is None
    with pytest.raises(interrupt.Terminated):
        with interrupt.stepping():
            interrupt.handler(signal.SIGTERM, None)
    with pytest.raises(KeyboardInterrupt):
        with interrupt.stepping():
            interrupt.handler(signal.SIGINT, None)
            interrupt.handler(signal.SIGINT, None)      # the second: at once
    with pytest.raises(KeyboardInterrupt):
        interrupt.handler(signal.SIGINT, None)          # outside a step: at once
    assert interrupt._steps == 0 and interrupt._pending is None


def test_a_signal_during_a_run_waits_for_a_checkpoint(monkeypatch):
    """In a run the first signal is only noted, wherever it comes (netCDF's and numpy's C
    code run handlers themselves and may clear what they raise: 7 SIGTERMs in 130 were
    lost and the run went on), and raised at the next checkpoint; one noted in
    a step that fails replaces the failure."""
    from sphframe import interrupt

    with pytest.raises(interrupt.Terminated):
        with interrupt.stepping():
            interrupt.handler(signal.SIGTERM, None)     # noted, not raised here
            noted = True
            interrupt.checkpoint()                      # raised here
            raise AssertionError("not reached")
    assert noted and interrupt._pending is None and interrupt._steps == 0
    with pytest.raises(KeyboardInterrupt) as info:
        with interrupt.stepping():
            interrupt.handler(signal.SIGINT, None)
            raise RuntimeError("the step failed")
    assert isinstance(info.value.__context__, RuntimeError)
    assert interrupt._pending is None and interrupt._steps == 0


def test_a_signal_while_a_record_is_written_keeps_that_record(tmp_path, monkeypatch):
    """The signal comes during the third record's write: the write completes, the run
    stops at the checkpoint after it, and the history holds the three records, marked
    interrupted (the handler used to raise inside the write, which lost the record)."""
    from test_history import tiny_scene

    from sphframe import interrupt

    calls = []
    real = HistoryWriter.write

    def write(self, diagnostics):
        calls.append(1)
        if len(calls) == 3:
            interrupt.handler(signal.SIGTERM, None)     # as if it came during the write
        real(self, diagnostics)

    monkeypatch.setattr(HistoryWriter, "write", write)
    path = tmp_path / "h.nc"
    sim = Simulation(tiny_scene(), threads=1)
    with pytest.raises(interrupt.Terminated):
        sim.run(1.0, output_every=0.004, out=path)       # a record every step or two
    assert len(calls) == 3
    with open_history(path) as ds:
        assert ds.sizes["time"] == 3 and ds.attrs["run_status"] == "interrupted"
    assert interrupt._pending is None and interrupt._steps == 0


def test_ctrl_c_in_a_cli_run_exits_130_and_keeps_the_records(tmp_path):
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    for k in range(2):            # the signal lands at different places of a step
        path = tmp_path / f"l{k}.nc"
        proc = subprocess.Popen([sys.executable, "-m", "sphframe", "run", "laplace", "--nx",
                                 "40", "--out", str(path), "--quiet", "--threads", "1"],
                                env=env, stderr=subprocess.PIPE)
        try:
            wait_for(lambda p=path: p.exists() and record_count(p) >= 2, proc)
            proc.send_signal(signal.SIGINT)
            assert proc.wait(timeout=60) == 130, proc.stderr.read().decode()
        finally:
            proc.kill()
        err = proc.stderr.read().decode()
        assert "interrupted" in err and "Traceback" not in err
        assert open_history(path).attrs["run_status"] == "interrupted"
