"""Run history: CF-annotated netCDF written as the run goes, read back with xarray, also
while the run is still writing it.

Layout: dimensions ``time`` (unlimited), ``particle`` (fluid particles, stable ids),
``spatial`` (2 or 3) and ``wall_particle``; coordinates ``time`` (s of simulated time),
``particle``, ``phase(particle)`` with ``flag_values``/``flag_meanings`` and the label
``spatial_label(spatial)`` ("x", "y", "z"); particle variables
``position``, ``velocity``, ``pressure`` and every saved plugin field over
``(time, particle[, spatial])``; scalar diagnostics over ``time``; global attributes with
the scene and the plugins and their parameters as JSON strings; ``run_status``
(``finished``, ``stopped`` by a guard, ``interrupted``) once the run has ended.

How a history is written so that it can be read at any moment of the run
-------------------------------------------------------------------------
A history at ``run.nc`` is, while its run goes, two things:

* ``run.nc`` itself, the *base*: a closed netCDF file holding every static variable
  (particle ids, phases, wall positions) and the attributes, and the records of earlier
  runs (none for a new run; the earlier legs for a ``--restart``);
* ``run.nc.records/``, one small self-contained netCDF file per record written since,
  ``r00000012.nc`` for record 12 (time, step, dt, the particle fields, the phases and the
  diagnostics, each with its units and long name).

Each record file is written under a hidden temporary name, closed, and only then renamed to
its final name (``os.replace``, atomic on POSIX). A reader therefore only ever sees whole,
closed files: it never opens a file the writer still has open, so neither HDF5's file lock
nor a half-written record can meet it, and a reader that keeps files open (ParaView does)
holds nothing the writer needs: the writer never opens a visible file for writing again.
:func:`open_history` joins the base and the record files in order (records of the base
first; a record file whose number the base already holds is skipped, so a reader racing
the end-of-run consolidation sees every record once) and returns one dataset. A kill -9
leaves the base and every renamed record file: the history reads back up to its last
record, and ``--restart`` continues from it and appends more record files.

When the run ends (finished, stopped by a guard, or interrupted) the writer *consolidates*:
it copies the base and the record files into a single netCDF file under a temporary name,
renames it over ``run.nc`` (atomic again: a reader has either the old base plus the record
files or the new file) and removes ``run.nc.records/``. A finished history is thus one
ordinary netCDF file, as ``xarray.open_dataset``, h5py, ``sphframe export``, ``sweep``
and ``accuracy --keep-histories`` expect; the price is one copy of the history at the end
of each run (a restarted run copies its earlier legs once more).

The alternative, HDF5's single-writer/multiple-reader mode, is not reachable from
netCDF4-python and forbids creating variables once readers are attached (diagnostics
appear at the first record); opening, appending and closing the one file per record would
still fail against a reader that keeps it open. Durability is as before: a record is safe
from the death of the process once renamed (the data sit in the OS page cache), not from a
power loss (nothing is fsynced).

Cost, measured with ``benchmarks/live_history.py`` (Laplace drop at the case's output
interval, one numba thread, a loaded 2-core machine): a record file takes 17-37 ms at 10k
particles (0.8-1.0 % of the 46 steps between records) and 28-300 ms at 160k (0.006-0.03 %
of 741 steps); consolidation costs 29-51 and 41-320 ms per record, once at the end.

A dataset returned during the run holds the records written when it was opened; its
scalar variables are read at once, its particle variables lazily, record by record, from
the file that holds the record (a record file the consolidation has removed since is read
from the single file, where it has the same index). Open it again for later records.

Every variable carries an HDF5 Fletcher-32 checksum, so damaged bytes are an error on
reading (``open_history(..., load=True)``) instead of silently wrong numbers.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import shutil
import socket
import sys
from datetime import datetime, timezone

import netCDF4
import numpy as np
import xarray as xr
from xarray.backends import BackendArray
from xarray.core import indexing

from .provenance import history_attrs, version

log = logging.getLogger(__name__)

#: suffix of the folder of record files next to a history being written
RECORDS = ".records"
#: the layout of the history files this version writes (the ``history_layout`` attribute;
#: files without it are layout 1, before the component names became the label
#: ``spatial_label``); a file of a later layout, from a newer sphframe, is refused by name
#: rather than misread. Raise it when a change to the file's variables or their meaning
#: would make an older sphframe read a file wrongly.
HISTORY_LAYOUT = 2
#: values of the ``run_status`` attribute, and of :func:`run_state`
FINISHED, STOPPED, INTERRUPTED, RUNNING, GONE, FAILED = (
    "finished", "stopped", "interrupted", "running", "gone", "failed")

def _jsonable(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    return str(o)


def to_json(obj) -> str:
    return json.dumps(obj, default=_jsonable, sort_keys=True)


class HistoryError(ValueError):
    """A history file that cannot be read as an sphframe history, or written."""


# ---- the files of a history ----------------------------------------------------------

def records_dir(path) -> str:
    """The folder of record files of the history at ``path`` (present while it is written)."""
    return os.fspath(path) + RECORDS


def _record_name(k: int) -> str:
    return f"r{k:08d}.nc"


def _record_files(rdir):
    """``[(record number, path)]`` of the renamed record files in ``rdir``, in order."""
    try:
        names = os.listdir(rdir)
    except FileNotFoundError:
        return []
    out = []
    for name in names:
        if name.startswith("r") and name.endswith(".nc") and name[1:-3].isdigit():
            out.append((int(name[1:-3]), os.path.join(rdir, name)))
    return sorted(out)


def _following(files, first, path):
    """The record files numbered ``first, first + 1, ...`` (earlier ones are in the base)."""
    files = [(k, f) for k, f in files if k >= first]
    for expect, (k, f) in enumerate(files, start=first):
        if k != expect:
            raise HistoryError(f"{path!r} is incomplete: record file {_record_name(expect)!r} "
                               f"is missing from {records_dir(path)!r} (found "
                               f"{os.path.basename(f)!r})")
    return [f for _, f in files]


@contextlib.contextmanager
def replacing(path):
    """Yield a hidden temporary path beside ``path``; when the block succeeds, rename it
    over ``path`` (atomic on POSIX: a reader sees the old file or the whole new one)."""
    folder, name = os.path.split(os.path.abspath(path))
    tmp = os.path.join(folder, f".{name}.{os.getpid()}.tmp")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _atomic_netcdf(path, fill):
    """Create a netCDF4 file at ``path`` by filling a hidden temporary and renaming it."""
    with replacing(path) as tmp:
        with netCDF4.Dataset(tmp, "w", format="NETCDF4") as ds:
            fill(ds)


def _write_text_atomic(path, text):
    with replacing(path) as tmp, open(tmp, "w") as fh:
        fh.write(text)


# ---- writing --------------------------------------------------------------------------

def _define_records(ds, sim, fields, n):
    """Dimensions and the per-record variables (time, step, dt, particle fields)."""
    ds.createDimension("time", None)
    ds.createDimension("particle", n)
    dim = sim.state.dim
    ds.createDimension("spatial", dim)
    # every variable carries an HDF5 Fletcher-32 checksum, so damaged bytes are an
    # error on reading instead of silently wrong numbers (see open_history)
    t = ds.createVariable("time", "f8", ("time",), fletcher32=True)
    # seconds of simulated time, not a date: CF's standard_name "time" (and axis "T")
    # would ask for units "s since <date>", which xarray decodes into datetimes
    t.units = "s"
    t.long_name = "simulated time"
    sv = ds.createVariable("step", "i8", ("time",), fletcher32=True)
    sv.long_name = "step number"
    sv.units = "1"                          # a count (CF: dimensionless)
    dtv = ds.createVariable("dt", "f8", ("time",), fletcher32=True)
    dtv.units = "s"
    dtv.long_name = "time step taken to reach this record"
    specs = sim.state.specs
    for name in fields:
        spec = specs[name]
        comp = _component_dims(spec.shape, dim)
        for d, size in zip(comp, spec.shape, strict=True):
            if d not in ds.dimensions:
                ds.createDimension(d, size)
        var = ds.createVariable(spec.stored_as, spec.dtype, ("time", "particle", *comp),
                                zlib=False, fletcher32=True, chunksizes=(1, n, *spec.shape))
        var.units = spec.units
        var.long_name = spec.long_name or name
        var.coordinates = "phase spatial_label" if "spatial" in comp else "phase"
        if name == "p":
            # the pressure is fixed up to a constant: say which
            side = sim.scene.pressure_reference
            var.comment = (f"gauge: zero mean over the fluid particles within dx of the "
                           f"{side} side" if side is not None else
                           "gauge: zero volume-weighted mean over the fluid")


def _component_dims(shape, dim) -> tuple:
    """The netCDF dimensions of a field's components: an axis of the space's size is
    ``spatial`` (a tensor's second one ``spatial2``), any other of size ``m``
    ``componentM`` (``componentM_K`` for its ``K``-th repeat within the field)."""
    out = []
    for k, size in enumerate(shape):
        if size == dim and "spatial" not in out:
            out.append("spatial")
        elif size == dim and "spatial2" not in out:
            out.append("spatial2")
        else:
            name = f"component{size}"
            out.append(name if name not in out else f"{name}_{k}")
    return tuple(out)


def _define_phase(ds, sim):
    ph = ds.createVariable("phase", "i4", ("particle",), fletcher32=True)
    ph.long_name = "phase index of the particle"
    names = [f.name for f in sim.scene.fluids]
    ph.flag_values = np.arange(len(names), dtype=np.int32)
    ph.flag_meanings = " ".join(n.replace(" ", "_") for n in names)
    ph[:] = sim.state.fluid_by_id("phase").astype(np.int32)


class HistoryWriter:
    """Write a history record by record, readable at every moment (module docstring).

    ``mode="w"`` starts a new history at ``path`` (replacing one there); ``mode="a"``
    continues the history at ``path`` (after :meth:`Simulation.restart`), numbering the
    new records after its last one. :meth:`close` consolidates the history into the single
    file ``path`` and marks how the run ended (``run_status``).
    """

    def __init__(self, path, sim, mode="w"):
        if mode not in ("w", "a"):
            raise ValueError(f"HistoryWriter: mode must be 'w' or 'a', got {mode!r}")
        self.path = os.fspath(path)
        self.rdir = records_dir(self.path)
        self.sim = sim
        self.attrs = {}
        self._open = True
        st = sim.state
        folder = os.path.dirname(os.path.abspath(self.path))
        if not os.path.isdir(folder):
            raise HistoryError(f"cannot write the history file {self.path!r}: the folder "
                               f"{folder!r} does not exist")
        # an unfinished run's history: live (another writer would number its records like
        # this one, and the first to end would remove them under the other), or killed,
        # with records a restart continues from (a new run does not wipe them in silence)
        state = (run_state(self.path) if os.path.exists(self.path) and
                 os.path.isdir(self.rdir) else None)
        if state == RUNNING and not _own_records(self.path):
            raise HistoryError(f"{self.path!r} is being written by another run; write this "
                               f"one elsewhere (--out)")
        if mode == "w":
            if state == GONE:
                raise HistoryError(
                    f"{self.path!r} holds the records of a run that was killed: continue it "
                    f"(--restart {self.path}, Simulation.restart), consolidate it "
                    f"(sphframe.history.consolidate; a sweep's cases: "
                    f"sphframe.sweep.settle_interrupted), or remove it and its "
                    f"{os.path.basename(self.rdir)} folder for a new run")
            self.fields = sim.saved_fields()
            # a folder of records left by an earlier run at this path goes first, so that
            # no reader can pair the new base with old records
            shutil.rmtree(self.rdir, ignore_errors=True)
            self._parts = [(os.path.abspath(self.path), np.zeros(0))]
            self.k = 0
        else:
            if not os.path.exists(self.path):
                raise HistoryError(f"cannot append to the history file {self.path!r}: "
                                   f"no such file")
            base, times, files = _parts_of(self.path)
            with netCDF4.Dataset(base) as ds:
                names = set(ds.variables)
            self.fields = [n for n in sim.saved_fields()
                           if st.specs[n].stored_as in names]
            self._parts = [(os.path.abspath(base), times)] + \
                          [(os.path.abspath(f), t) for f, t in files]
            self.k = len(times) + len(files)
            # a leg after a stop or a failure: that diagnosis was the earlier leg's (it is
            # kept in the 'history' attribute), this leg sets its own
            self.attrs.update(stopped=None, failed=None)
        self.n = st.n_fluid
        try:
            os.makedirs(self.rdir, exist_ok=True)
            for name in os.listdir(self.rdir):      # temporaries of a killed writer
                if name.startswith("."):
                    os.unlink(os.path.join(self.rdir, name))
            _write_text_atomic(os.path.join(self.rdir, "writer.json"), json.dumps(
                {"pid": os.getpid(), "host": socket.gethostname(),
                 "started": datetime.now(timezone.utc).isoformat(timespec="seconds")}))
        except OSError as exc:
            raise HistoryError(f"cannot write the records of {self.path!r} in "
                               f"{self.rdir!r}: {exc.strerror or exc}") from exc
        if mode == "w":
            # the (empty) records folder exists before the new base: a reader meanwhile
            # sees the old base alone, and the base of a live run always has its folder
            try:
                _atomic_netcdf(self.path, self._fill_base)
            except OSError as exc:
                shutil.rmtree(self.rdir, ignore_errors=True)
                raise HistoryError(f"cannot write the history file {self.path!r}: "
                                   f"{exc.strerror or exc}") from exc
            except BaseException:
                # an interrupt (or an error) before the base exists: no folder left
                # behind without its history
                shutil.rmtree(self.rdir, ignore_errors=True)
                raise
        # an XDMF view at the default place, written before this run, follows the records
        default_view = os.path.splitext(self.path)[0] + ".xdmf"
        if os.path.exists(default_view):
            register_view(self.path, default_view)

    def _fill_base(self, ds):
        sim, st = self.sim, self.sim.state
        _define_records(ds, sim, self.fields, st.n_fluid)
        ds.createDimension("wall_particle", st.n_boundary)
        p = ds.createVariable("particle", "i8", ("particle",))
        p.long_name = "particle id"
        p[:] = np.arange(st.n_fluid)
        # the components' names: a label (CF auxiliary coordinate), since a coordinate
        # variable proper must be numeric
        sp = ds.createVariable("spatial_label", str, ("spatial",))
        sp.long_name = "cartesian component"
        for k in range(st.dim):
            sp[k] = "xyz"[k]
        _define_phase(ds, sim)
        wx = ds.createVariable("wall_position", "f8", ("wall_particle", "spatial"),
                               fletcher32=True)
        wx.coordinates = "spatial_label"
        wx.units = "m"
        wx.long_name = "position of wall (dummy) particles"
        wx[:] = st.x[st.n_fluid:]
        ds.Conventions = "CF-1.8"
        ds.history_layout = np.int32(HISTORY_LAYOUT)
        ds.title = f"sphframe run of scene '{sim.scene.name}'"
        ds.institution = "sphframe"
        ds.source = f"sphframe {version()} (incompressible SPH, Almasi et al. 2019)"
        ds.history = f"{datetime.now(timezone.utc).isoformat(timespec='seconds')} created"
        # provenance: sphframe version, git commit and dirty flag, scheme, threads, versions
        for key, val in history_attrs(sim).items():
            ds.setncattr(key, val)
        ds.plugins = to_json(sim.plugin_attrs())
        ds.plugin_names = " ".join(sim.scene.plugin_names)
        # the ones that change the state or the step: a restart refuses to go on without
        # one of these, even where its code is not installed (the others only read)
        from .registry import acts_on_state, plugin_name

        ds.acting_plugins = " ".join(plugin_name(p) for p in sim.scene.plugins
                                     if acts_on_state(p))
        ds.scene = to_json(sim.scene_attrs())
        scheme = getattr(sim, "scheme_attrs", None)
        if scheme is not None:
            ds.scheme = sim.scheme_name
            ds.scheme_params = to_json(scheme())
        ds.dx = st.dx
        ds.smoothing_length = st.h
        ds.run_status = RUNNING

    def write(self, diagnostics: dict) -> None:
        """Add one record (the simulation's current state and ``diagnostics``)."""
        st = self.sim.state

        def fill(ds):
            _define_records(ds, self.sim, self.fields, self.n)
            _define_phase(ds, self.sim)
            ds.sphframe_record = np.int64(self.k)
            ds.source = f"sphframe {version()}: record {self.k} of {self.path}"
            ds["time"][0] = st.t
            ds["step"][0] = st.step
            ds["dt"][0] = st.dt
            for name in self.fields:
                ds[st.specs[name].stored_as][0] = st.fluid_by_id(name)
            for key, val in diagnostics.items():
                var = ds.createVariable(key, "f8", ("time",), fill_value=np.nan,
                                        fletcher32=True)
                unit, long_name = self.sim.diagnostic_meta(key)
                var.units = unit
                var.long_name = long_name
                var[0] = float(val)

        target = os.path.join(self.rdir, _record_name(self.k))
        try:
            _atomic_netcdf(target, fill)
        except OSError as exc:
            raise HistoryError(f"cannot write record {self.k} of {self.path!r} to "
                               f"{target!r}: {exc.strerror or exc}") from exc
        self._parts.append((os.path.abspath(target), np.array([st.t])))
        self.k += 1
        self._update_views()

    def set_attr(self, name, value) -> None:
        """A global attribute of the history (it lands in the file when the run ends)."""
        self.attrs[name] = value

    def _update_views(self):
        views = _views(self.path)
        if not views:
            return
        from .export import xdmf_from_parts

        layout = (self._parts, self.n, _field_components(self._parts[0][0]))
        for out in views:
            try:
                xdmf_from_parts(*layout, out)
            except OSError as exc:                   # a view is a convenience: warn only
                log.warning("cannot rewrite the XDMF view %s: %s", out, exc)

    def close(self) -> None:
        """End the run: consolidate into one file and mark how the run ended."""
        if not self._open:
            return
        self._open = False
        from .interrupt import interrupt_in

        unwinding = sys.exc_info()[1]               # closing while an exception unwinds
        if self.attrs.get("stopped"):
            status = STOPPED
        elif interrupt_in(unwinding) is not None:   # Ctrl-C, SIGTERM (maybe numba-wrapped)
            status = INTERRUPTED
        elif unwinding is not None:
            status = FAILED                         # an error, named in 'failed'
            self.attrs["failed"] = f"{type(unwinding).__name__}: {unwinding}"[:2000]
        else:
            status = FINISHED
        attrs = dict(self.attrs, run_status=status)
        try:
            consolidate(self.path, attrs, force=True)     # the writer itself
        except (OSError, RuntimeError, HistoryError) as exc:
            # the base and the record files stay: the history still reads back whole
            log.warning("could not consolidate %s (%s); its records stay in %s", self.path,
                        exc, self.rdir)


def _copy_var(dst, name, v, dims=None):
    """Define in ``dst`` a variable like the netCDF4 variable ``v`` (filters, chunks)."""
    filt = v.filters() or {}
    chunks = v.chunking()
    kw = {"zlib": bool(filt.get("zlib")), "fletcher32": bool(filt.get("fletcher32"))}
    if v.dtype is not str and chunks != "contiguous" and chunks is not None:
        kw["chunksizes"] = chunks
    if "_FillValue" in v.ncattrs():
        kw["fill_value"] = v.getncattr("_FillValue")
    out = dst.createVariable(name, v.dtype, dims or v.dimensions, **kw)
    out.setncatts({a: v.getncattr(a) for a in v.ncattrs() if a != "_FillValue"})
    return out


def _writer_of(path):
    """Who writes the records of ``path`` (``writer.json``: pid, host), or None when the
    folder holds no readable note (being created, or gone)."""
    try:
        with open(os.path.join(records_dir(path), "writer.json")) as fh:
            return json.load(fh)
    except (OSError, ValueError):
        return None


def _own_records(path) -> bool:
    """Whether the records folder of ``path`` was started by this process (a writer of
    this process whose consolidation failed, not another live run)."""
    who = _writer_of(path) or {}
    return who.get("host") == socket.gethostname() and int(who.get("pid", -1)) == os.getpid()


def consolidate(path, attrs=None, force=False) -> None:
    """Copy the base and the record files of the history at ``path`` into one netCDF file
    (under a temporary name, then renamed over ``path``), set the global ``attrs``, and
    remove the records folder. The writer does this when its run ends (``force``); after
    a kill -9 it can be called by hand (``open_history`` reads either form), and the
    history is then marked ``run_status = "gone"`` (unless ``attrs`` says otherwise). A
    history whose run is still writing it, or may be (written on another host:
    :func:`run_state` cannot tell), is refused with a :class:`HistoryError` unless
    ``force``: removing the records folder under a live writer would lose its later
    records."""
    path = os.fspath(path)
    attrs = dict(attrs or {})
    if os.path.isdir(records_dir(path)):
        if not force and run_state(path) == RUNNING:
            raise HistoryError(
                f"consolidate: {path!r} is still being written (or its writer runs on "
                f"another host); wait for the run to end, or pass force=True if it is "
                f"known to be dead")
        attrs.setdefault("run_status", GONE)    # its writer died (or is taken to be dead)
    base, times, files = _parts_of(path)
    views = _views(path)

    def fill(dst):
        with netCDF4.Dataset(base) as src:
            src.set_auto_maskandscale(False)
            for name, dim in src.dimensions.items():
                dst.createDimension(name, None if dim.isunlimited() else len(dim))
            dst.setncatts({a: src.getncattr(a) for a in src.ncattrs()})
            for name, v in src.variables.items():
                out = _copy_var(dst, name, v)
                out.set_auto_maskandscale(False)
                if "time" not in v.dimensions:
                    out[:] = v[:]
                else:
                    for k in range(len(times)):
                        out[k] = v[k]
        k = len(times)
        for f, _ in files:
            with netCDF4.Dataset(f) as src:
                src.set_auto_maskandscale(False)
                for name, v in src.variables.items():
                    if "time" not in v.dimensions:
                        continue                     # phases: the base has them
                    if name not in dst.variables:    # a diagnostic that appeared later
                        _copy_var(dst, name, v)
                    out = dst[name]
                    out.set_auto_maskandscale(False)
                    out[k] = v[0]
            k += 1
        for key, val in attrs.items():
            if val is not None:
                dst.setncattr(key, val)
            elif key in dst.ncattrs():              # None: remove (an earlier leg's)
                stamp = datetime.now(timezone.utc).isoformat(timespec="seconds")
                dst.history = f"{dst.history}\n{stamp} restarted; before: {key} = " \
                              f"{dst.getncattr(key)}"
                dst.delncattr(key)
        if files:
            stamp = datetime.now(timezone.utc).isoformat(timespec="seconds")
            dst.history = f"{dst.history}\n{stamp} {len(files)} records appended"

    _atomic_netcdf(path, fill)
    if views:
        from .export import xdmf_from_parts

        whole = [(os.path.abspath(path), _times(path))]
        for out in views:
            try:
                xdmf_from_parts(whole, _n_particles(path), _field_components(path), out)
            except OSError as exc:
                log.warning("cannot rewrite the XDMF view %s: %s", out, exc)
    shutil.rmtree(records_dir(path), ignore_errors=True)


# ---- XDMF views that follow a running history -----------------------------------------

def _views(path):
    try:
        with open(os.path.join(records_dir(path), "views")) as fh:
            return [line.strip() for line in fh if line.strip()]
    except FileNotFoundError:
        return []


def register_view(path, xdmf) -> bool:
    """Ask the writer of the running history at ``path`` to rewrite the XDMF file ``xdmf``
    after every record (and to point it at the single file when the run ends). Returns
    False when no run is writing ``path``."""
    rdir = records_dir(path)
    if not os.path.isdir(rdir):
        return False
    xdmf = os.path.abspath(xdmf)
    if xdmf not in _views(path):
        with open(os.path.join(rdir, "views"), "a") as fh:
            fh.write(xdmf + "\n")
    return True


def _times(f):
    with netCDF4.Dataset(f) as ds:
        return np.asarray(ds["time"][:], dtype=float)


def _n_particles(f):
    with netCDF4.Dataset(f) as ds:
        return len(ds.dimensions["particle"])


def _field_components(f):
    """``{name: components}`` of the scalar and vector particle fields of a history file
    (a tensor, with two component axes, has no place in the XDMF view and is left out)."""
    with netCDF4.Dataset(f) as ds:
        return {name: (v.shape[2] if len(v.dimensions) == 3 else 1)
                for name, v in ds.variables.items()
                if v.dimensions[:2] == ("time", "particle") and len(v.dimensions) <= 3
                and name != "position"}


def _consistent(path, read):
    """``read()`` (of the base and the record files of ``path``) retried until the base
    was not replaced meanwhile by the end-of-run consolidation."""
    for _ in range(20):
        try:
            ino = os.stat(path).st_ino
            got = read()
            if os.stat(path).st_ino == ino:
                return got
        except FileNotFoundError:
            if not os.path.exists(path):
                raise HistoryError(f"no history file at {path!r}") from None
        except OSError as exc:
            raise HistoryError(f"{path!r} is not a readable netCDF history ({exc})") from exc
    raise HistoryError(f"{path!r} keeps changing while being read; try again")


def _parts_of(path):
    """The base file, its record times and ``[(record file, times)]`` after it, as of one
    moment of the writer."""
    path = os.fspath(path)

    def read():
        times = _times(path)
        files = _following(_record_files(records_dir(path)), len(times), path)
        return path, times, [(f, _times(f)) for f in files]

    return _consistent(path, read)


# ---- reading --------------------------------------------------------------------------

def record_count(path) -> int:
    """How many records the history at ``path`` holds now (base plus record files),
    without opening the record files."""
    path = os.fspath(path)

    def read():
        n = len(_times(path))
        return n + len(_following(_record_files(records_dir(path)), n, path))

    return _consistent(path, read)


def run_state(path) -> str:
    """How the run writing ``path`` stands: ``running``; ``gone`` (its records are there
    but the writing process on this host no longer exists: a kill -9); or the
    ``run_status`` of a history whose run has ended (``finished``, ``stopped``,
    ``interrupted``, ``failed``, ``gone``; ``finished`` for histories older than the
    attribute)."""
    path = os.fspath(path)
    if not os.path.exists(path):
        raise HistoryError(f"no history file at {path!r}")
    rdir = records_dir(path)
    if os.path.isdir(rdir):
        who = _writer_of(path)
        if who is None:
            return RUNNING                           # just being created
        if who.get("host") == socket.gethostname() and not _alive(int(who.get("pid", -1))):
            # the folder may have been removed by the writer's end meanwhile
            return GONE if os.path.isdir(rdir) else run_state(path)
        return RUNNING
    try:
        with netCDF4.Dataset(path) as ds:
            status = getattr(ds, "run_status", FINISHED)
    except OSError as exc:
        raise HistoryError(f"{path!r} is not a readable netCDF history ({exc})") from exc
    if status == RUNNING:
        return GONE                                  # a base whose writer died at its start
    return status


def _alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class _Records(BackendArray):
    """A particle variable of a running history over all its records, each read from the
    file that holds it when indexed: the base (record ``j`` at its index ``j``) or record
    file ``r{k}``. A record file removed by the end-of-run consolidation is found in the
    single file, at the same index."""

    def __init__(self, path, name, shape, dtype, sources):
        self.path, self.name, self.sources = path, name, sources
        self.shape, self.dtype = tuple(shape), np.dtype(dtype)

    def __getitem__(self, key):
        return indexing.explicit_indexing_adapter(key, self.shape,
                                                  indexing.IndexingSupport.BASIC, self._read)

    def _one(self, k, rest):
        f, j = self.sources[k]
        try:
            ds = netCDF4.Dataset(f)
        except OSError:
            # removed by the consolidation: before the open (FileNotFoundError) or while
            # HDF5 opened it (then a bare "HDF error"); the single file holds the record
            if os.path.exists(f):
                raise
            f, j = self.path, k
            ds = netCDF4.Dataset(f)
        with ds:
            v = ds[self.name]
            v.set_auto_maskandscale(False)
            return np.asarray(v[(j,) + rest], dtype=self.dtype)

    def _read(self, key):
        ks = range(self.shape[0])[key[0]]
        if isinstance(ks, int):
            return self._one(ks, key[1:])
        inner = np.empty(self.shape[1:], dtype=bool)[key[1:]].shape
        out = np.empty((len(ks),) + inner, dtype=self.dtype)
        for m, k in enumerate(ks):
            out[m] = self._one(k, key[1:])
        return out


def _open_base(path):
    try:
        ds = xr.open_dataset(path, engine="netcdf4")
    except FileNotFoundError:
        raise
    except Exception as exc:  # corrupt or truncated
        raise HistoryError(f"{path!r} is not a readable netCDF history ({exc})") from exc
    missing = [v for v in ("time", "position", "velocity", "phase") if v not in ds.variables]
    if missing:
        ds.close()
        raise HistoryError(f"{path!r} is not an sphframe history: it lacks {missing}")
    layout = ds.attrs.get("history_layout", 1)
    try:
        layout = int(layout)
        newer = layout > HISTORY_LAYOUT
    except (TypeError, ValueError):
        newer = True
    if newer:
        ds.close()
        raise HistoryError(f"{path!r} has history layout {layout} (written by sphframe "
                           f"{ds.attrs.get('sphframe_version', '?')}); this sphframe "
                           f"({version()}) reads layouts up to {HISTORY_LAYOUT}: read it with "
                           f"a newer sphframe")
    return ds


#: the scalars of record files read so far, by (file, record, its inode, mtime, size): a
#: record file is renamed into place whole and never written again, so a reader that
#: polls a live run (sphframe watch) opens each record file once, not at every look
_SCALARS_SEEN: dict = {}
_SCALARS_KEPT = 200_000


def _record_scalars(f, k, path):
    """The variables over time only (time, step, dt, diagnostics) of record file ``f``:
    ``{name: (value, attrs)}``; checks that it is record ``k`` of ``path``."""
    st = os.stat(f)                                  # FileNotFoundError: consolidated
    key = (os.path.abspath(f), k, os.path.abspath(path), st.st_ino, st.st_mtime_ns,
           st.st_size)
    got = _SCALARS_SEEN.get(key)
    if got is None:
        got = _read_record_scalars(f, k, path)
        if len(_SCALARS_SEEN) >= _SCALARS_KEPT:
            _SCALARS_SEEN.clear()
        _SCALARS_SEEN[key] = got
    return got


def _read_record_scalars(f, k, path):
    try:
        ds = netCDF4.Dataset(f)
    except FileNotFoundError:
        raise
    except OSError as exc:
        raise HistoryError(f"record file {f!r} of {path!r} is not a readable netCDF "
                           f"history ({exc})") from exc
    with ds:
        if getattr(ds, "sphframe_record", -1) != k or "position" not in ds.variables:
            raise HistoryError(f"{f!r} in {records_dir(path)!r} is not record {k} of "
                               f"{path!r}")
        out = {}
        for name, v in ds.variables.items():
            if v.dimensions == ("time",):
                v.set_auto_maskandscale(False)
                try:
                    value = v[0]
                except RuntimeError as exc:          # a failed checksum
                    raise damaged(path, f"{f}: {exc}") from exc
                out[name] = (value, {a: v.getncattr(a) for a in v.ncattrs()
                                     if a != "_FillValue"})
        return out


def _join(path):
    """The base of ``path`` and its record files as one dataset, particle variables read
    lazily record by record."""
    for _ in range(20):
        try:
            ino = os.stat(path).st_ino
            ds = _open_base(path)
        except FileNotFoundError:
            if not os.path.exists(path):
                raise HistoryError(f"no history file at {path!r}") from None
            continue
        rdir = records_dir(path)
        if not os.path.isdir(rdir):
            if os.stat(path).st_ino == ino:
                return ds
            # the run ended between the two looks: the base opened above is the one the
            # consolidation replaced (it holds none of the records), and its records
            # folder is gone with it
            ds.close()
            continue
        n_base = ds.sizes["time"]
        try:
            files = _following(_record_files(rdir), n_base, path)
            scalars = [_record_scalars(f, k, path) for k, f in enumerate(files, n_base)]
            if os.stat(path).st_ino != ino:
                raise FileNotFoundError(path)        # consolidated meanwhile
        except FileNotFoundError:
            ds.close()
            continue
        except HistoryError:
            ds.close()
            raise
        return _assemble(path, ds, files, scalars)
    raise HistoryError(f"{path!r} keeps changing while being read; try again")


def _assemble(path, ds, files, scalars):
    n_base = ds.sizes["time"]
    n = n_base + len(files)
    sources = [(path, j) for j in range(n_base)] + [(f, 0) for f in files]
    variables = {}
    for name, var in ds.variables.items():
        if "time" not in var.dims:
            variables[name] = var
        elif var.dims == ("time",):
            attrs = dict(var.attrs)
            values = [var.values] + [np.atleast_1d(r[name][0]) if name in r else
                                     np.full(1, np.nan) for r in scalars]
            variables[name] = xr.Variable(var.dims, np.concatenate(values), attrs)
        else:
            lazy = _Records(path, name, (n,) + var.shape[1:], var.dtype, sources)
            variables[name] = xr.Variable(var.dims, indexing.LazilyIndexedArray(lazy),
                                          dict(var.attrs))
    for r in scalars:                                # diagnostics the base lacks
        for name, (_, attrs) in r.items():
            if name not in variables:
                col = np.full(n, np.nan)
                for q, rr in enumerate(scalars):
                    if name in rr:
                        col[n_base + q] = rr[name][0]
                variables[name] = xr.Variable(("time",), col, attrs)
    coords = [c for c in ds.coords]
    out = xr.Dataset({k: v for k, v in variables.items() if k not in coords},
                     coords={k: variables[k] for k in coords},
                     attrs=dict(ds.attrs, run_status=RUNNING))
    out.set_close(ds.close)
    return out


def damaged(path, exc, what="data", tail="") -> HistoryError:
    """The error for a history whose bytes fail to read back (a failed checksum): one
    wording for every reader (open, restart, export, watch)."""
    return HistoryError(f"{os.fspath(path)!r} is damaged: its {what} cannot be read "
                        f"({exc}){tail}")


def read_every_record(ds, path=None, tail="") -> None:
    """Read every variable of ``ds`` once, one record at a time, so that a failed checksum
    (damaged bytes) raises here without holding the whole history in memory: netCDF's
    RuntimeError or OSError as it comes, or, given the history's ``path``, the
    :func:`damaged` error for it (``tail`` appended to its message)."""
    try:
        for var in ds.data_vars.values():
            if "time" in var.dims and var.ndim > 1:
                for k in range(ds.sizes["time"]):
                    var.isel(time=k).load()
            else:
                var.load()
    except (RuntimeError, OSError) as exc:
        if path is None:
            raise
        raise damaged(path, exc, tail=tail) from exc


def open_history(path, load: bool = False) -> xr.Dataset:
    """Open a history file as an :class:`xarray.Dataset` (lazily, read-only).

    Works while the run still writes it: the dataset then holds every record written so
    far, each whole, and ``attrs["run_status"] == "running"``; open it again for later
    records. The scene and plugin attributes stay JSON strings;
    ``json.loads(ds.attrs["plugins"])`` gives them back as dicts. A missing, truncated or
    foreign file is a :class:`HistoryError`. With ``load=True`` every variable is read
    into memory at once, so damaged data (a failed checksum) is a :class:`HistoryError`
    here too.
    """
    path = os.fspath(path)
    if not os.path.exists(path):
        raise HistoryError(f"no history file at {path!r}")
    rdir = records_dir(path)
    for _ in range(20):
        ds = _join(path)
        if not load:
            return ds
        joined = ds.attrs.get("run_status") == RUNNING      # base and record files
        try:
            ds.load()
            return ds
        except (RuntimeError, OSError) as exc:
            if joined and not os.path.isdir(rdir):
                continue        # the run consolidated its records while they were read
            raise damaged(path, exc) from exc
        finally:
            ds.close()
    raise HistoryError(f"{path!r} keeps changing while being read; try again")
