"""``Simulation``: a run of a scene, the facade over the three parts of the engine.

* :mod:`sphframe.build` turns the scene into a model (plugin manager, particle state,
  boundary particles, neighbour space);
* a scheme of :mod:`sphframe.schemes` advances the model by one step (what one step does
  is in one module per scheme: :mod:`sphframe.schemes.balanced` for today's);
* :mod:`sphframe.runner` owns time: the output schedule, guards and rollback, restart,
  timers and progress.
"""

from __future__ import annotations

import math
import os

from .build import build, check_threads, lattice_volume
from .plugin import extensive_unit
from .registry import call_each
from .runner import OutputSchedule, Runner
from .schemes import check_name, make_scheme
from .schemes.base import DIAGNOSTIC_META as _SCHEME_META
from .state import RECORD_NAMES, VARIABLE_NAME

__all__ = ["Simulation", "lattice_volume"]

#: units of the core diagnostics as in 3D; the extensive ones (:data:`EXTENSIVE`) are per
#: unit depth in 2D (:func:`sphframe.plugin.extensive_unit`)
DIAGNOSTIC_META = {
    "kinetic_energy": ("J", "kinetic energy"),
    "max_speed": ("m s-1", "largest fluid particle speed"),
    "mean_abs_divergence": ("s-1", "mean |div v| after the projection"),
    "energy_total": ("J", "kinetic energy plus the plugins' *_energy and "
                              "*_dissipation diagnostics (the energy budget)"),
    **_SCHEME_META,
}
#: the extensive core diagnostics and what their long names add in 2D
EXTENSIVE = {"kinetic_energy": " per unit depth", "energy_total": ""}


def _describe(f) -> str | None:
    """A callable as text for the history: its qualified name, or its repr for a
    configured object (a case's velocity field with its parameters)."""
    if f is None:
        return None
    name = getattr(f, "__qualname__", None)
    if name is not None and not name.endswith("<lambda>"):
        return f"{getattr(f, '__module__', '?')}.{name}"
    return repr(f) if name is None else f"a lambda in {getattr(f, '__module__', '?')}"


class Simulation:
    """A run of a :class:`~sphframe.scene.Scene`.

    Builds a fresh pluggy manager with the core and exactly the scene's plugins, allocates
    the fields they declare, and advances the scheme's step.

    ``threads``: numba threads (default: all above ``parallel_threshold`` fluid particles,
    one below). ``scheme``: the time-stepping scheme by name (default ``Scene.scheme``,
    else ``balanced``; see :mod:`sphframe.schemes`); :attr:`scheme_name` says which runs.
    """

    resort_every = 20
    #: below this many fluid particles the kernels run on one thread by default: a
    #: parallel region costs more than it saves there, and on a busy machine each one
    #: can wait a scheduler slice (milliseconds) for its second thread
    parallel_threshold = 20000
    #: Verlet skin of the neighbour candidates, in units of ``h``: the cell search runs
    #: again only once a particle has moved ``skin / 2`` (see :mod:`sphframe.neighbours`)
    neighbour_skin = 0.5
    #: when the neighbour candidates are searched again: ``"max"`` (a particle moved half
    #: the skin) or ``"relative"`` (two possible neighbours moved the skin relative to
    #: each other; fewer searches in smooth flows, other last bits: see
    #: :mod:`sphframe.neighbours`)
    neighbour_trigger = "max"

    def __init__(self, scene, *, threads: int | None = None, scheme: str | None = None):
        from .scene import Scene

        if not isinstance(scene, Scene):
            raise ValueError(f"Simulation: scene must be a Scene (e.g. "
                             f"sphframe.cases.get('laplace').scene(40)), got {scene!r}")
        check_threads(threads)
        self.scene = scene
        if scheme is not None:
            check_name(scheme, "Simulation: scheme")
        self._scheme = make_scheme(scheme if scheme is not None else scene.scheme)
        #: the name of the scheme that advances this simulation
        self.scheme_name = self._scheme.name
        self.model = build(scene, fields=self._scheme.fields(scene), threads=threads,
                           parallel_threshold=self.parallel_threshold,
                           resort_every=self.resort_every,
                           neighbour_skin=self.neighbour_skin,
                           neighbour_trigger=self.neighbour_trigger, scheme=self._scheme)
        self._scheme.attach(self.model)
        self._runner = Runner(self, self._scheme)
        self._diag_meta = {}
        self._scheme.prime()

    # ---- the parts, as attributes ------------------------------------------------------
    @property
    def state(self):
        return self.model.state

    @property
    def pm(self):
        return self.model.pm

    @property
    def nbrs(self):
        return self.model.nbrs

    @property
    def space(self):
        return self.model.space

    @property
    def timers(self) -> dict:
        return self.model.timers

    @property
    def threads(self) -> int:
        return self.model.threads

    @property
    def scheme(self):
        """The scheme object (see :mod:`sphframe.schemes.base`)."""
        return self._scheme

    @property
    def ppe(self):
        """The pressure solver of the scheme (its ``stats`` count iterations and setups)."""
        return self._scheme.ppe

    @property
    def dt_floor(self) -> float:
        return self._runner.dt_floor

    @dt_floor.setter
    def dt_floor(self, value):
        self._runner.dt_floor = float(value)

    # ---- description for the history ----------------------------------------------------
    def saved_fields(self) -> list[str]:
        return [n for n, s in self.state.specs.items() if s.saved]

    def plugin_attrs(self) -> dict:
        """Each plugin's settings by name (``sph_history_attrs``); a plugin that reports
        none (any object with hook implementations) is listed with ``{}``, so that a
        restart still sees it come or go."""
        from .registry import plugin_name

        out = {}
        for d in self.pm.hook.sph_history_attrs(scene=self.scene):
            out.update(d or {})
        for p in self.scene.plugins:
            out.setdefault(plugin_name(p), {})
        return out

    def scene_attrs(self) -> dict:
        sc = self.scene
        return {
            "name": sc.name, "dx": sc.dx, "h": sc.h, "cfl": sc.cfl,
            "domain": {"origin": list(sc.domain.origin), "width": sc.domain.width,
                       "height": sc.domain.height, "size": list(sc.domain.size)},
            "fluids": [{"name": f.name, "rho": f.rho, "mu": f.mu, "eps": f.eps,
                        "sigma": f.sigma, "region": repr(f.region)} for f in sc.fluids],
            "pressure_reference": sc.pressure_reference, "meta": sc.meta,
            "initial_velocity": _describe(sc.initial_velocity),
        }

    def scheme_attrs(self) -> dict:
        return {"name": self.scheme_name, **self._scheme.params()}

    def diagnostic_meta(self, key):
        if key in DIAGNOSTIC_META:
            unit, long_name = DIAGNOSTIC_META[key]
            if key in EXTENSIVE and self.state.dim == 2:
                return extensive_unit(unit, 2), long_name + EXTENSIVE[key]
            return unit, long_name
        return self._diag_meta.get(key, ("1", key.replace("_", " ")))

    # ---- stepping and running ----------------------------------------------------------
    def step(self, t_stop: float | None = None) -> None:
        """Advance one time step (towards the output time ``t_stop``, s, if given); raise
        :class:`~sphframe.guards.SimulationDiverged` if a guard trips, after rolling the
        state back to the last good step."""
        self._runner.step(t_stop)

    def diagnostics(self) -> dict:
        """Scalar diagnostics of the current state (core, scheme and plugins)."""
        st = self.state
        nbrs = self.model.current_geometry()
        nf = st.n_fluid
        v = st.v[:nf]
        sp2 = (v * v).sum(axis=1)
        mass = st.rho[:nf] * st.vol[:nf]
        out = {
            "kinetic_energy": 0.5 * float((mass * sp2).sum()),
            "max_speed": math.sqrt(float(sp2.max())),
        }
        out.update(self._scheme.diagnostics())
        budget = out["kinetic_energy"]
        owner = dict.fromkeys([*out, "energy_total"], "the core")
        fields = {self.state.specs[n].stored_as for n in self.saved_fields()}
        for who, d in call_each(self.pm, "sph_diagnostics", state=st, nbrs=nbrs):
            for k, val in (d or {}).items():
                if k in owner or k in fields or k in RECORD_NAMES:
                    by = owner.get(k, "a saved field" if k in fields else "the history")
                    raise ValueError(
                        f"sph_diagnostics: plugin '{who}' returns the diagnostic {k!r}, a "
                        f"name {by} already uses; give it a name of its own")
                if not isinstance(k, str) or not VARIABLE_NAME.fullmatch(k):
                    raise ValueError(
                        f"sph_diagnostics: plugin '{who}' returns the diagnostic {k!r}; a "
                        f"name is a letter followed by letters, digits or '_' (it becomes "
                        f"a netCDF variable)")
                owner[k] = f"plugin '{who}'"
                try:
                    if isinstance(val, tuple):
                        val, unit, long_name = val
                        self._diag_meta[k] = (unit, long_name)
                    out[k] = float(val)
                except (TypeError, ValueError):
                    raise ValueError(
                        f"sph_diagnostics: plugin '{who}' returns {k!r} = {val!r}, not a "
                        f"number; a plugin's diagnostics map names to numbers or to "
                        f"(number, unit, long_name)") from None
                if k.endswith(("_energy", "_dissipation")):
                    budget += out[k]
        out["energy_total"] = budget
        return out

    def restart(self, path: str | os.PathLike) -> Simulation:
        """Continue from the last record of the history file ``path``.

        The simulation must have been built from the same scene (same particles and
        phases). Positions, velocities, pressure and every saved field are taken from the
        last record, with its time and step; a following ``run(..., out=path)`` appends to
        the same file.
        """
        self._runner.restart(path)
        return self

    def run(self, t_end: float, output_every: float | None = None, out=None,
            progress: bool | None = None, max_steps: int | None = None):
        """Advance to ``t_end`` (s), recording every ``output_every`` (s) and at the end.

        Writes the history to ``out`` (netCDF) as the run goes when given, and returns it
        as an :class:`xarray.Dataset` (in memory). After :meth:`restart` from a file, the
        same ``out`` is appended to. ``max_steps`` stops the run after that many steps.
        """
        schedule = OutputSchedule(self.state.t, t_end, output_every)
        return self._runner.run(schedule, out=out, progress=progress, max_steps=max_steps)
