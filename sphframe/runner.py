"""What a run does: the time loop, the output schedule, guards and rollback, restart,
timers and progress.

A :class:`Runner` drives a scheme (:mod:`sphframe.schemes`) over a
:class:`~sphframe.build.Model`. Each step is guarded: the state before it is kept, and a
failed solve or a failed check (:func:`sphframe.guards.check_state`) restores it and
raises :class:`~sphframe.guards.SimulationDiverged`; a run that stops so writes the last
good state to its history first. The output schedule (:class:`OutputSchedule`) is handed
to :meth:`Runner.run`; the scheme reaches each record time in equal steps.
"""

from __future__ import annotations

import logging
import math
import os
import time

import numpy as np

from .guards import SimulationDiverged, check_state
from .interrupt import checkpoint, stepping
from .poisson import SolveFailed

log = logging.getLogger("sphframe")


class OutputSchedule:
    """When a run records: every ``every`` seconds after ``t_start`` and at ``t_end``, or
    at the given ``times``. Iterating yields the record times in order (lazily: a run to
    ``t_end = 1e9`` that stops after a few steps does not list its records)."""

    def __init__(self, t_start: float, t_end: float, every: float | None = None, times=None):
        for name, v in (("t_end", t_end), ("output_every", every)):
            if isinstance(v, (bool, np.bool_, str, bytes)):
                raise ValueError(f"run: {name} must be a number of seconds, got {v!r}")
        t_end = float(t_end)
        if not (t_end > t_start and math.isfinite(t_end)):
            raise ValueError(f"run: t_end = {t_end!r} must be finite and after the current "
                             f"time {t_start:g} (t_end > 0 for a new run)")
        if times is not None:
            times = [float(t) for t in times]
            if (not times or any(not (b > a) for a, b in zip([t_start, *times], times))
                    or times[-1] != t_end):
                raise ValueError(f"run: output times must increase from {t_start:g} and end "
                                 f"at t_end = {t_end:g}, got {times}")
        if every is None:
            every = t_end - t_start
        if not (every > 0 and math.isfinite(every)):
            raise ValueError(f"run: output_every = {every!r} must be a positive time (s)")
        self.t_start, self.t_end, self.every, self._times = float(t_start), t_end, every, times

    def __iter__(self):
        if self._times is not None:
            yield from self._times
            return
        k = 1
        while True:
            t = min(self.t_start + k * self.every, self.t_end)
            yield t
            if t >= self.t_end * (1 - 1e-12):
                return
            k += 1


def output_times(t_start: float, t_end: float, output_every: float | None = None) -> list:
    """The record times after ``t_start`` as a list (see :class:`OutputSchedule`)."""
    return list(OutputSchedule(t_start, t_end, output_every))


def _scene_differences(attrs, sim) -> list[str]:
    """What of the scene that wrote a history (its ``scene``, ``plugins`` and
    ``scheme_params`` attributes) differs from ``sim``'s: physics, fluids, geometry,
    resolution, the case, plugin and scheme settings. The Courant number may change on a
    restart (the guards suggest lowering it), and files without these attributes are not
    judged."""
    import json

    from .history import to_json

    out = []
    ours = {"scene": sim.scene_attrs(), "plugins": sim.plugin_attrs(),
            "scheme_params": sim.scheme_attrs()}
    for attr, mine in ours.items():
        text = attrs.get(attr)
        if text is None:
            continue
        try:
            theirs = json.loads(text)
        except ValueError:
            out.append(f"{attr} attribute (unreadable)")
            continue
        mine = json.loads(to_json(mine))              # the same rounding as the file's
        if attr == "scene":
            for d in (theirs, mine):
                d.pop("cfl", None)
                d.pop("initial_velocity", None)      # a restart starts from the record
                meta = d.pop("meta", None) or {}
                d["case"] = meta.get("case")
            if "size" not in (theirs.get("domain") or {}):
                (mine.get("domain") or {}).pop("size", None)    # written before it was kept
            keys = sorted(set(theirs) | set(mine))
            out += [k for k in keys if theirs.get(k) != mine.get(k)]
        elif attr == "plugins":
            # a plugin the file names in plugin_names but whose settings it does not
            # hold (written before every plugin was listed) counts as present there
            for k in (attrs.get("plugin_names") or "").split():
                theirs.setdefault(k, mine.get(k, {}))
            acting = attrs.get("acting_plugins")
            acting = None if acting is None else set(acting.split())
            out += [f"plugin {k}" for k in _plugin_differences(theirs, mine, sim, acting)]
        else:
            keys = sorted(set(theirs) | set(mine))
            out += [f"{attr} {k!r}" + (f" ({SCHEME_SETTINGS[k]})" if k in SCHEME_SETTINGS
                                       else "")
                    for k in keys if theirs.get(k) != mine.get(k)]
    return out


#: the scene settings behind scheme parameters, named when a restart refuses a mismatch
SCHEME_SETTINGS = {"acceleration_cap_ratio": "Scene.corrector_cap_ratio",
                   "cap_viscous_number": "Scene.corrector_cap_viscous_number"}


def _plugin_differences(theirs, mine, sim, acting=None) -> list[str]:
    """The plugins that act on the state (:func:`sphframe.registry.acts_on_state`) and
    are in only one of a history and ``sim``, or in both with other settings. A plugin
    that only reads the state (diagnostics) may come, go or change. One that is only in
    the history and not known here counts when the history lists it among the plugins
    that acted (``acting``, its ``acting_plugins`` attribute), or when the history does
    not say (None: an older file): continuing without a force it applied would change
    the physics in silence."""
    from .registry import acts_on_state, plugin_class, plugin_name

    here = {plugin_name(p): p for p in sim.pm.get_plugins()}
    out = []
    for k in sorted(set(theirs) | set(mine)):
        if k in theirs and k in mine and theirs[k] == mine[k]:
            continue
        if k in mine:
            # in this scene (with other settings, or not in the history): it counts unless
            # it is known to only read the state
            plugin = here.get(k)
            if plugin is None or acts_on_state(plugin):
                out.append(f"{k!r} (other settings)" if k in theirs else
                           f"{k!r} (in this scene, not in the history's)")
            continue
        plugin = plugin_class(k)                    # only in the history
        if plugin is None:
            if acting is None or k in acting:
                out.append(f"{k!r} (in the history's scene, acting on the state, and not "
                           f"known here: install or register it)")
        elif acts_on_state(plugin):
            out.append(f"{k!r} (in the history's scene, not in this one)")
    return out


class Runner:
    """Time loop, guards, rollback and restart of one simulation.

    ``sim`` is the object the guards and the history writer read (the
    :class:`~sphframe.integrator.Simulation` facade: ``state``, ``scene``, ``space``,
    ``dt_floor``, ``saved_fields()``, ``diagnostics()``); ``scheme`` advances its model.
    """

    def __init__(self, sim, scheme):
        self.sim = sim
        self.scheme = scheme
        self.model = scheme.model
        self.state = self.model.state
        self.dt_floor = 0.0
        self.resumed_from = None
        #: the step a run of this simulation ended at -> the history it wrote (the next
        #: run into the same file from that step appends)
        self._continues = {}
        self._good = None

    # ---- one guarded step -------------------------------------------------------------
    def step(self, t_stop=None) -> None:
        """Advance one step towards ``t_stop``; raise :class:`SimulationDiverged` if a guard
        trips, after rolling the state back to the last good step."""
        self._keep_good()
        try:
            self.scheme.step(t_stop)
        except SimulationDiverged:
            self._restore_good()
            raise
        except SolveFailed as exc:
            st = self.state
            why = getattr(exc, "hint", "") or "particles clustered or a huge density ratio"
            cause = f"the {exc.name} equation lost conditioning ({why})"
            err = SimulationDiverged(f"{exc.name} solve", st.step + 1, st.t + st.dt, str(exc),
                                     cause=cause,
                                     suggestion=_solve_suggestion(self.sim.scene, st))
            self._restore_good()
            raise err from exc
        try:
            check_state(self.sim)
        except SimulationDiverged:
            self._restore_good()
            raise
        if self.dt_floor == 0.0:
            self.dt_floor = self.model.scene.dt_min or 1e-6 * self.state.dt

    def _keep_good(self):
        st = self.state
        nf = st.n_fluid
        if self._good is None:
            self._good = {n: st.arrays[n][:nf].copy() for n in st.arrays}
            self._good_ids = st.ids.copy()
        for n, a in self._good.items():
            a[:] = st.arrays[n][:nf]
        self._good_ids[:] = st.ids
        self._good_scalars = (st.t, st.step, st.dt, st.dt_reason, st.dt_hint)

    def _restore_good(self):
        st = self.state
        nf = st.n_fluid
        before = st.ids.copy()
        for n, a in self._good.items():
            st.arrays[n][:nf] = a
        st.ids[:] = self._good_ids
        self.model.moved(before)
        st.t, st.step, st.dt, st.dt_reason, st.dt_hint = self._good_scalars
        self.scheme.invalidate()

    # ---- restart ----------------------------------------------------------------------
    def restart(self, path) -> None:
        """Continue from the last record of the history file ``path`` (see
        :meth:`sphframe.integrator.Simulation.restart`)."""
        from .history import HistoryError, damaged, open_history, read_every_record

        ds = open_history(path)
        try:
            st = self.state
            nf = st.n_fluid
            if ds.sizes.get("particle") != nf:
                raise HistoryError(f"{path!r} holds {ds.sizes.get('particle')} particles; "
                                   f"this scene has {nf}: restart needs the scene that wrote "
                                   f"it")
            if ds.sizes.get("time", 0) < 1:
                raise HistoryError(f"{path!r} holds no record (its run ended before the "
                                   f"first): there is nothing to continue; start a new run")
            if not np.array_equal(ds["phase"].values, st.fluid_by_id("phase")):
                raise HistoryError(f"{path!r}: the particles' phases differ from this scene's")
            written = ds.attrs.get("scheme", "balanced")      # older files: balanced
            if written != self.scheme.name:
                raise HistoryError(f"{path!r} was written by the scheme {written!r}; this "
                                   f"simulation runs {self.scheme.name!r}: restart with "
                                   f"scheme={written!r}")
            differ = _scene_differences(ds.attrs, self.sim)
            if differ:
                verb = "differs" if len(differ) == 1 else "differ"
                raise HistoryError(f"written by a scene whose {', '.join(differ)} {verb} "
                                   f"from this one's; restart needs the scene that wrote it "
                                   f"(the same case, nx and parameters)")
            stored = {name: st.specs[name].stored_as for name in self.sim.saved_fields()}
            absent = [name for name, var in stored.items() if var not in ds]
            needed = [n for n in absent if st.specs[n].owner in ("core", self.scheme.name)]
            if needed:
                # the step's own state (positions, velocities, a scheme's history of
                # accelerations and pressures) cannot be rebuilt: a restart would start
                # the scheme cold and drift from the run it continues
                raise HistoryError(
                    f"{path!r} lacks {', '.join(stored[n] for n in needed)}, the state the "
                    f"{self.scheme.name} scheme continues from (a history written before it "
                    f"was saved, or by another layout); it cannot be restarted exactly")
            if absent:
                log.warning("restart from %s: the history has no %s; those fields start from "
                            "their initial values", path, ", ".join(stored[n] for n in absent))
            # every record must read back (checksums): the restart appends to this file
            # and consolidates it at its end, which a damaged earlier record would fail
            # after the whole run
            read_every_record(ds)
            last = {name: ds[var].isel(time=-1).values for name, var in stored.items()
                    if var in ds}
            # the last record's scalars, for the plugins' sph_restarted
            record = {name: float(var.values[-1]) for name, var in ds.data_vars.items()
                      if var.dims == ("time",) and var.dtype.kind in "fiub"}
            t, step = float(ds["time"].values[-1]), int(ds["step"].values[-1])
            dt = float(ds["dt"].values[-1])
        except (KeyError, ValueError, IndexError) as exc:
            raise HistoryError(f"{path!r} cannot restart this scene: {exc}") from exc
        except (RuntimeError, OSError) as exc:        # netCDF/HDF5 reading damaged data
            raise damaged(path, exc, what="records") from exc
        finally:
            ds.close()
        for name, values in last.items():
            if not np.all(np.isfinite(values)):
                raise HistoryError(f"{path!r}: the last record's {name} is not finite")
        # put every field (the unsaved ones too: phase, density, material properties) in
        # particle-id order, the order of the history, before taking the saved values
        before = st.ids.copy()
        st.reorder_fluid(np.argsort(st.ids))
        self.model.moved(before)
        for name, values in last.items():
            st.arrays[name][:nf] = values
        st.t, st.step, st.dt = t, step, dt
        self.model.sort()
        self.scheme.invalidate()
        self.scheme.prime()
        self.model.hook.sph_restarted(state=st, record=record)
        self.resumed_from = os.path.abspath(os.fspath(path))

    # ---- the run ----------------------------------------------------------------------
    def run(self, schedule: OutputSchedule, out=None, progress=None, max_steps=None):
        """Advance through the record times of ``schedule``, recording at the start
        (unless appending after a restart) and at each of them.

        Writes the history to ``out`` (netCDF) as the run goes (a temporary file when
        None) and returns it as an :class:`xarray.Dataset` (in memory).
        """
        from .history import HistoryWriter, open_history

        sim = self.sim
        st = self.state
        timers = self.model.timers
        if max_steps is not None and (isinstance(max_steps, (bool, np.bool_)) or not isinstance(
                max_steps, (int, np.integer)) or max_steps < 1):
            raise ValueError(f"run: max_steps = {max_steps!r} must be a whole number >= 1")
        if out is not None and not isinstance(out, (str, os.PathLike)):
            raise ValueError(f"run: out must be a file path (str or os.PathLike), got {out!r}")
        t_end = schedule.t_end
        fixed = sim.scene.dt_fixed
        if fixed is not None and schedule.every < fixed * (1 - 1e-9):
            log.warning("dt_fixed = %.4g s is longer than the output interval %.4g s: every "
                        "step is cut to the record times; record less often for steps of "
                        "dt_fixed", fixed, schedule.every)
        tmp = None
        if out is None:
            import tempfile

            fd, tmp = tempfile.mkstemp(suffix=".nc", prefix="sphframe-")
            os.close(fd)
            out = tmp
        path = os.path.abspath(os.fspath(out))
        # after a restart from this file, or a run of this simulation that ended in it at
        # the current step (a notebook's second leg): the records go on, none is wiped
        append = path == self.resumed_from or (path == self._continues.get(st.step)
                                                and _ends_at(path, st))
        try:
            writer = HistoryWriter(out, sim, mode="a" if append else "w")
        except BaseException:
            if tmp is not None:
                _remove_history(tmp)                # no step, no file
            raise
        sim.out_path = os.fspath(out)
        self.model.set_threads()
        bar = _Progress(t_end, progress)
        steps = 0
        ended = kept = False        # the run reached its end; its temporary history is named
        try:
            # Ctrl-C and SIGTERM wait for the end of the step or the record they come
            # in (checkpoint), so that they cannot be lost inside netCDF's or numba's C
            with stepping():
                t0 = time.perf_counter()
                if not append:
                    writer.write(sim.diagnostics())
                # the step of the last record (a restart's is in the file already)
                written = st.step
                self.resumed_from = None
                timers["output"] += time.perf_counter() - t0
                checkpoint()
                targets = _Targets(schedule, st)
                for next_out in targets:
                    while st.t < next_out * (1 - 1e-12):
                        next_out = targets.merged(next_out)
                        try:
                            self.step(next_out)
                        except SimulationDiverged as exc:
                            log.info("run stopped: %s", exc)      # the exception carries it
                            # the state is the last good step: keep it in full (unless
                            # it was just recorded: the times must stay increasing), then stop
                            if st.step != written:
                                writer.write(sim.diagnostics())
                            writer.set_attr("stopped", str(exc))
                            kept = True                 # the diagnosis names the history
                            raise exc.with_history(out) from None
                        steps += 1
                        checkpoint()
                        if steps == 1 and (max_steps is None or max_steps > LONG_RUN_STEPS):
                            _say_long_run(st, t_end)
                        bar.update(st)
                        if max_steps is not None and steps >= max_steps:
                            break
                    t0 = time.perf_counter()
                    writer.write(sim.diagnostics())
                    written = st.step
                    timers["output"] += time.perf_counter() - t0
                    checkpoint()
                    if max_steps is not None and steps >= max_steps:
                        break
            ended = True
        finally:
            bar.close()
            writer.close()
            if tmp is not None and not (ended or kept):
                # a run without a history file of its own that failed: a temporary with no
                # step in it goes; one with steps is the run so far, and is named
                if steps == 0:
                    _remove_history(tmp)
                else:
                    log.warning("the run ended early; its %d steps so far are in %s", steps,
                                tmp)
        if tmp is None:
            self._continues = {st.step: path}
        log.info("reached t = %g s in %d steps%s", st.t, steps,
                 "" if tmp is not None else f"; history in {out}")
        ds = open_history(out).load()
        ds.close()
        if tmp is not None:
            os.unlink(tmp)
        return ds


def _ends_at(path, st) -> bool:
    """Whether the history ``path`` ends with the record of ``st``'s step and time (and
    was not rewritten by another simulation since this one's run ended in it)."""
    from .history import HistoryError, open_history

    try:
        with open_history(path) as ds:
            return (ds.sizes.get("time", 0) > 0 and int(ds.step.values[-1]) == st.step
                    and float(ds.time.values[-1]) == st.t)
    except (HistoryError, OSError, ValueError, KeyError):
        return False


def _solve_suggestion(scene, st) -> str:
    """What to change after an elliptic solve lost conditioning."""
    from .guards import stretched

    text = "reduce dt (cfl or dt_max) or refine dx"
    scale = stretched(scene, st.dt_reason)
    return f"lower dt_scale ({scale:g}) to 1 or less; {text}" if scale > 1.0 else text


#: a record time closer than this fraction of the step to the one after it is merged into
#: that one (the step between them would be a sliver, see :class:`_Targets`)
SLIVER = 0.05


class _Targets:
    """The record times of ``schedule`` for a run of ``st``, one at a time. A record
    followed by another less than :data:`SLIVER` of the current step ``st.dt`` later is
    merged into that one (:meth:`merged`, asked before every step: the step between the two
    would be a sliver, whose pressure is the divergence left by the last projection divided
    by that tiny step; a Laplace drop's jump read -17 Pa for 1 Pa, a t_end 3.5e-8 s past a
    record time), so the run records once, at the later time. A leg that is itself a
    sliver (a restart to a time a fraction of a step on) cannot be merged and is warned
    of."""

    def __init__(self, schedule, st):
        self._it = iter(schedule)
        self._st = st
        self._next = next(self._it, None)
        t = self._next
        if t is not None and st.dt > 0.0 and t - st.t < SLIVER * st.dt:
            log.warning("the run goes to t = %.10g s, %.3g of a step past t = %.10g s: its "
                        "one step is a sliver, whose pressure is dominated by the "
                        "divergence cleaning; run at least a step further", t,
                        (t - st.t) / st.dt, st.t)

    def __iter__(self):
        while self._next is not None:
            t, self._next = self._next, next(self._it, None)
            yield t

    def merged(self, t):
        """``t``, or the record after it when that one is a sliver later (then taken off
        the list)."""
        st = self._st
        while (self._next is not None and st.dt > 0.0
               and self._next - t < SLIVER * st.dt):
            log.info("record at t = %.10g s merged into t = %.10g s (%.3g of a step later)",
                     t, self._next, (self._next - t) / st.dt)
            t, self._next = self._next, next(self._it, None)
        return t


def _remove_history(path) -> None:
    """Remove a history file and any records folder beside it."""
    import shutil

    from .history import records_dir

    shutil.rmtree(records_dir(path), ignore_errors=True)
    try:
        os.unlink(path)
    except OSError:
        pass


#: a run whose first step says it needs more steps than this is announced
LONG_RUN_STEPS = 10_000_000


def _say_long_run(st, t_end):
    """A warning when the first step's size makes the run to ``t_end`` take more than
    :data:`LONG_RUN_STEPS` steps (a radius of a nanometre, a plugin limit of 1e-12 s): it
    would otherwise run for days in silence."""
    if not st.dt > 0.0:
        return
    n = (t_end - st.t) / st.dt
    if n > LONG_RUN_STEPS:
        log.warning("at dt = %.3g s (limited by %s) reaching t = %.4g s takes about %.2g "
                    "steps; check the scene's scales, or stop the run and set t_end lower",
                    st.dt, st.dt_reason, t_end, n)


class _Progress:
    """A tqdm bar on a terminal, silent otherwise."""

    def __init__(self, t_end, enabled):
        import sys

        if enabled is None:
            enabled = sys.stderr.isatty()
        self.bar = None
        if enabled:
            try:
                from tqdm import tqdm

                self.bar = tqdm(total=t_end, unit="s(sim)", dynamic_ncols=True,
                                bar_format="{l_bar}{bar}| {n:.4g}/{total:.4g} s [{elapsed}<"
                                           "{remaining}] {postfix}")
            except ImportError:
                self.bar = None
        self._last = 0.0

    def update(self, st):
        if self.bar is None:
            return
        self.bar.update(st.t - self._last)
        self._last = st.t
        if st.step % 10 == 0:
            self.bar.set_postfix_str(f"step {st.step} dt {st.dt:.3g} ({st.dt_reason})")

    def close(self):
        if self.bar is not None:
            self.bar.close()
