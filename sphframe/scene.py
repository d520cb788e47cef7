"""What is simulated: domain, fluids, physics, boundaries. Validated at construction."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from . import registry
from .geometry import (
    AXES,
    MIN_PARTICLES_ACROSS,
    SIDES,
    Box,
    Shape,
    lattice,
    lattice_counts,
    sides_for,
)
from .kernel import H_FACTOR

#: the most fluid particles a scene may have: about 250 GB of state at 5 kB a particle,
#: beyond any one machine (a finer dx ended in numpy's MemoryError, naming no dx)
MAX_PARTICLES = 50_000_000

#: what a boundary plugin claims a side as (hook ``sph_sides``)
SIDE_KINDS = ("wall", "periodic")


def check_number(owner: str, name: str, value, *, lo=None, hi=None, lo_open=False,
                 allow_none=False):
    """Raise ``ValueError`` naming ``owner.name``, its value and the allowed range."""
    if value is None and allow_none:
        return value
    rng = _range_text(lo, hi, lo_open)
    if isinstance(value, (bool, np.bool_, str, bytes)):
        # float() would take True as 1 and "1000" as 1000.0: a flag or a string where a
        # number belongs is a mistake in the caller's data
        raise ValueError(f"{owner}: {name} must be a number {rng}, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{owner}: {name} must be a number {rng}, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{owner}: {name} must be finite {rng}, got {value!r}")
    if lo is not None and (v < lo or (lo_open and v == lo)):
        raise ValueError(f"{owner}: {name} = {value!r} is out of range {rng}")
    if hi is not None and v > hi:
        raise ValueError(f"{owner}: {name} = {value!r} is out of range {rng}")
    return v


def check_flag(owner: str, name: str, value) -> bool:
    """A true/false option: ``ValueError`` naming ``owner.name`` for anything else (a
    string such as ``"no"`` would otherwise read as true)."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise ValueError(f"{owner}: {name} must be True or False, got {value!r}")


def _range_text(lo, hi, lo_open):
    left = "(" if lo_open or lo is None else "["       # an infinite end is open
    a = "-inf" if lo is None else f"{lo:g}"
    b = "inf" if hi is None else f"{hi:g}"
    return f"{left}{a}, {b}{']' if hi is not None else ')'}"


@dataclass
class Fluid:
    """One phase: its material properties and the region it fills initially.

    ``rho`` density (kg m-3, > 0), ``mu`` dynamic viscosity (Pa s, >= 0), ``region`` a
    :class:`~sphframe.geometry.Shape` or None for the fluid that fills whatever the other
    fluids leave (exactly one fluid has ``region=None``). ``eps`` permittivity (F m-1) and
    ``sigma`` conductivity (S m-1) are read by the ``ehd`` plugin.
    """

    name: str
    rho: float
    mu: float = 0.0
    region: Shape | None = None
    eps: float | None = None
    sigma: float | None = None

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name.strip():
            raise ValueError(f"Fluid: name must be a non-empty string (it labels the phase in "
                             f"the history), got {self.name!r}")
        owner = f"Fluid '{self.name}'"
        self.rho = check_number(owner, "rho", self.rho, lo=0.0, lo_open=True)
        self.mu = check_number(owner, "mu", self.mu, lo=0.0)
        self.eps = check_number(owner, "eps", self.eps, lo=0.0, lo_open=True, allow_none=True)
        self.sigma = check_number(owner, "sigma", self.sigma, lo=0.0, lo_open=True,
                                  allow_none=True)
        if self.region is not None and not isinstance(self.region, Shape):
            raise ValueError(f"{owner}: region must be a Shape (Box, Circle, Ellipse, ~shape) "
                             f"or None, got {type(self.region).__name__}")


@dataclass
class Scene:
    """A complete description of a run.

    Parameters
    ----------
    domain : Box
        The fluid domain; its dimension is the scene's (``Box(w, h)``: 2D,
        ``Box(w, h, d)``: 3D, with the sides ``back``/``front`` at z- and z+).
    dx : float
        Initial particle spacing (m); at least 8 particles across each side.
    fluids : list of Fluid
        The phases; their ``region`` decides which particles they own.
    physics : list
        Plugins by name (``"viscosity"``) or as configured instances
        (``Gravity(g=(0, -9.81))``).
    boundaries : list
        Boundary plugins; every side of the domain must be claimed exactly once
        (``Walls(...)``, ``Periodic("x")``).
    shifting : bool or plugin
        Particle shifting (paper eq. 18, alpha = 0.05), on by default.
    initial_velocity : callable, optional
        ``f(x) -> v`` on the (n, dim) array of fluid positions.
    pressure_reference : str, optional
        A side whose adjacent fluid layer sets the pressure zero. A closed or periodic box
        fixes pressure only up to a constant; this is the gauge (the paper's "Dirichlet
        pressure at the top"). None: zero volume-weighted mean.
    cfl : float
        Courant number in ``dt = cfl h / |v|max`` (paper: 0.25), in (0, 1].
    dt_max : float, optional
        Upper bound on the time step (s).
    dt_min : float, optional
        A step shorter than this stops the run (``SimulationDiverged``); default a millionth
        of the first step.
    dt_scale : float
        Factor on every stability limit (CFL, force and the plugins' limits; not
        ``dt_max``), in (0, 4]; 1 by default. A stability sweep runs 0.5, 1 and 1.5.
    dt_fixed : float, optional
        Use this time step whatever the stability limits say (time-step studies; the
        guards still watch the run). Each record time is landed on: the last two steps
        before it share what remains (so no step is a sliver), and a step longer than the
        output interval is that interval; for a uniform step choose ``output_every`` a
        multiple of ``dt_fixed``. The history's ``dt`` holds the steps taken.
    max_kinetic_energy : float, optional
        Kinetic energy (J m-1 in 2D, per unit depth; J in 3D) above which the run stops.
    volume_relaxation_time : float, optional
        Time constant ``tau`` (s, > 0) of the volume relaxation: a position correction
        (solved with the pressure equation's matrix) that moves particles so that their
        number-density error decays as ``exp(-t / tau)``, each step removing the fraction
        ``1 - exp(-dt / tau)`` of it; pressure and velocity are left alone. A rate, so a
        time-step study or a comparison between schemes sees the same relaxation in
        physical time. None (default): no relaxation, the paper's divergence-free
        projection. Without it particle volumes drift slowly where forces concentrate (a
        drop's area loses about 1 % per capillary time).
    volume_relaxation : float
        The older, per-step form: the fraction in [0, 1] of the number-density error
        removed each step (0: off). Its effect in physical time scales with ``1/dt``, so it
        changes with the resolution, the CFL number and the scheme; kept so that scenes
        written for it run unchanged. At most one of the two may be given.
    scheme : str, optional
        The time-stepping scheme, by name (``sphframe list`` names them; default
        ``balanced``). ``Simulation(scene, scheme=...)`` overrides it.
    corrector_cap_ratio : float or None
        ``balanced`` and ``ipc2``: a pair of fluids whose density ratio exceeds this (> 1;
        default 10) has the pressure corrector's coefficient of its heavy particle capped
        at that particle's own ``1/rho_i`` (``BalancedScheme.acceleration_pairs``). The
        cap keeps a light drop at density ratio 1000 held by surface tension at rest
        (uncapped its pressure jump climbs from 1.12 to 1.29 gamma / r within 0.01 s,
        capped it stays at 1.05-1.07) and, applied in every step, costs a bubble rising
        at that ratio 5-7 % of its peak speed (Hysing's test case 2, the case
        ``hysing2``, at nx 20 / 40 / 80), which ``corrector_cap_viscous_number`` spares;
        None: never capped. The README's section "Density ratio 1000: the corrector cap"
        says when that is the better choice.
    corrector_cap_viscous_number : float or None
        The cap spares, step by step, the particles of a fluid whose viscous number
        ``nu dt / dx^2`` reaches this (>= 0; default 0.01): its viscosity then damps the
        mode the cap removes (``BalancedScheme.cap_exemptions`` has the measurements).
        None: the cap applies whatever the viscosity.
    """

    domain: Box
    dx: float
    fluids: list
    physics: list = field(default_factory=list)
    boundaries: list = field(default_factory=list)
    shifting: object = True
    initial_velocity: Callable | None = None
    pressure_reference: str | None = None
    cfl: float = 0.25
    dt_max: float | None = None
    volume_relaxation: float = 0.0
    dt_min: float | None = None
    dt_fixed: float | None = None
    dt_scale: float = 1.0
    max_kinetic_energy: float | None = None
    name: str = "scene"
    meta: dict = field(default_factory=dict)
    volume_relaxation_time: float | None = None
    scheme: str | None = None
    corrector_cap_ratio: float | None = 10.0
    corrector_cap_viscous_number: float | None = 0.01

    def __post_init__(self):
        if not isinstance(self.domain, Box):
            raise ValueError(f"Scene: domain must be a Box, got {type(self.domain).__name__}")
        for name in ("fluids", "physics", "boundaries"):
            if not isinstance(getattr(self, name), (list, tuple)):
                raise ValueError(f"Scene: {name} must be a list, got {getattr(self, name)!r}")
        if not isinstance(self.meta, dict):
            raise ValueError(f"Scene: meta must be a dict, got {self.meta!r}")
        for f in self.fluids:
            if not isinstance(f, Fluid):
                raise ValueError(f"Scene: fluids must be Fluid(...) entries, got {f!r}")
        self.dx = check_number("Scene", "dx", self.dx, lo=0.0, lo_open=True)
        counts = lattice_counts(self.domain, self.dx)
        if min(counts) < MIN_PARTICLES_ACROSS:
            raise ValueError(
                f"Scene: dx = {self.dx:g} leaves {' x '.join(map(str, counts))} particles; "
                f"at least {MIN_PARTICLES_ACROSS} across each side are needed "
                f"(dx <= {min(self.domain.size) / MIN_PARTICLES_ACROSS:g})")
        total = math.prod(counts)
        if total > MAX_PARTICLES:
            # the lattice alone would not fit (numpy's allocation error names no dx)
            smallest = (float(np.prod(self.domain.size)) / MAX_PARTICLES) ** (1.0 / len(counts))
            raise ValueError(
                f"Scene: dx = {self.dx:g} gives {' x '.join(map(str, counts))} = {total:.3g} "
                f"fluid particles, out of range (at most {MAX_PARTICLES:.0e}, about 5 kB "
                f"each); take dx >= {smallest:.3g}")
        self.cfl = check_number("Scene", "cfl", self.cfl, lo=0.0, hi=1.0, lo_open=True)
        self.dt_max = check_number("Scene", "dt_max", self.dt_max, lo=0.0, lo_open=True,
                                   allow_none=True)
        self.dt_min = check_number("Scene", "dt_min", self.dt_min, lo=0.0, lo_open=True,
                                   allow_none=True)
        self.dt_scale = check_number("Scene", "dt_scale", self.dt_scale, lo=0.0, hi=4.0,
                                     lo_open=True)
        self.dt_fixed = check_number("Scene", "dt_fixed", self.dt_fixed, lo=0.0, lo_open=True,
                                     allow_none=True)
        if self.dt_min is not None and self.dt_max is not None and self.dt_min > self.dt_max:
            raise ValueError(f"Scene: dt_min = {self.dt_min:g} s is above dt_max = "
                             f"{self.dt_max:g} s: no step could be taken; dt_min must be "
                             f"<= dt_max")
        if self.dt_min is not None and self.dt_fixed is not None and (
                self.dt_fixed < self.dt_min):
            raise ValueError(f"Scene: dt_fixed = {self.dt_fixed:g} s is below dt_min = "
                             f"{self.dt_min:g} s, which would stop the run at its first "
                             f"step; dt_fixed must be >= dt_min")
        self.max_kinetic_energy = check_number("Scene", "max_kinetic_energy",
                                               self.max_kinetic_energy, lo=0.0, lo_open=True,
                                               allow_none=True)
        self.volume_relaxation = check_number("Scene", "volume_relaxation",
                                              self.volume_relaxation, lo=0.0, hi=1.0)
        self.volume_relaxation_time = check_number("Scene", "volume_relaxation_time",
                                                   self.volume_relaxation_time, lo=0.0,
                                                   lo_open=True, allow_none=True)
        if self.volume_relaxation_time is not None and self.volume_relaxation > 0.0:
            raise ValueError(f"Scene: give volume_relaxation_time (s, a rate) or "
                             f"volume_relaxation (a fraction per step), not both; got "
                             f"{self.volume_relaxation_time!r} and {self.volume_relaxation!r}")
        self.corrector_cap_ratio = check_number("Scene", "corrector_cap_ratio",
                                                self.corrector_cap_ratio, lo=1.0,
                                                lo_open=True, allow_none=True)
        self.corrector_cap_viscous_number = check_number(
            "Scene", "corrector_cap_viscous_number", self.corrector_cap_viscous_number,
            lo=0.0, allow_none=True)
        if self.scheme is not None:
            from .schemes import check_name

            self.scheme = check_name(self.scheme, "Scene: scheme")
        self._check_fluids()
        if self.pressure_reference is not None and self.pressure_reference not in self.sides:
            raise ValueError(f"Scene: pressure_reference must be one of {self.sides} or None, "
                             f"got {self.pressure_reference!r}")
        if self.initial_velocity is not None and not callable(self.initial_velocity):
            raise ValueError("Scene: initial_velocity must be a function f(x) -> v")
        self.plugins = self._resolve_plugins()
        self._check_dimensions()
        self._check_sides()
        if self.pressure_reference is not None and \
                self.side_kinds.get(self.pressure_reference) == "periodic":
            raise ValueError(f"Scene: pressure_reference = {self.pressure_reference!r} is a "
                             f"periodic side (no wall to hold the pressure at); choose a wall "
                             f"side, or None for a zero-mean pressure")
        pm = registry.build_manager(self.plugins)
        pm.hook.sph_validate(scene=self)
        self._check_boundary_conditions(pm)

    @property
    def h(self) -> float:
        return H_FACTOR * self.dx

    @property
    def dim(self) -> int:
        """The space dimension: the domain's (2 or 3)."""
        return self.domain.dim

    @property
    def sides(self) -> tuple[str, ...]:
        """The domain's sides (four in 2D, six in 3D: :mod:`sphframe.geometry`)."""
        return sides_for(self.dim)

    @property
    def counts(self) -> tuple[int, ...]:
        return lattice_counts(self.domain, self.dx)

    def _check_fluids(self):
        if not self.fluids:
            raise ValueError("Scene: fluids is empty; give at least one Fluid")
        names = [f.name for f in self.fluids]
        if len(set(names)) != len(names):
            raise ValueError(f"Scene: fluid names must be unique, got {names}")
        bulk = [f.name for f in self.fluids if f.region is None]
        if len(bulk) != 1:
            raise ValueError(f"Scene: exactly one fluid must have region=None (the one filling "
                             f"the rest of the domain); got {len(bulk)}: {bulk}")
        lo, hi = self.domain.lo, self.domain.hi
        box = " x ".join(f"[{a:g}, {b:g}]" for a, b in zip(lo, hi))
        for f in self.fluids:
            if f.region is None:
                continue
            rdim = f.region.dim
            if rdim is not None and rdim != self.dim:
                raise ValueError(f"Fluid '{f.name}': region {f.region} is a {rdim}D shape in a "
                                 f"{self.dim}D domain (2D: Box, Circle, Ellipse; 3D: Box, "
                                 f"Sphere, Ellipsoid, Cylinder)")
            b = f.region.bounds()
            if b is not None and (np.any(b[1] <= lo) or np.any(b[0] >= hi)):
                raise ValueError(f"Fluid '{f.name}': region {f.region} lies outside the domain "
                                 f"{box}")
            if b is not None and (np.any(b[0] < lo - 1e-12) or np.any(b[1] > hi + 1e-12)):
                raise ValueError(f"Fluid '{f.name}': region {f.region} reaches outside the domain "
                                 f"{box}")
        self.phases(lattice(self.domain, self.dx))

    def phases(self, x) -> np.ndarray:
        """The fluid index of each position in ``x``: the region that holds it, else the
        bulk (the fluid with ``region=None``). Regions must not overlap, and every fluid
        must hold a particle of the lattice ``x``; otherwise ``ValueError``."""
        fl = self.fluids
        bulk = next(k for k, f in enumerate(fl) if f.region is None)
        phase = np.full(x.shape[0], -1, dtype=np.int64)
        for k, f in enumerate(fl):
            if f.region is None:
                continue
            inside = np.asarray(f.region.contains(x), dtype=bool)
            both = inside & (phase >= 0)
            if both.any():
                other = fl[int(phase[np.argmax(both)])].name
                raise ValueError(
                    f"Fluid '{f.name}': its region overlaps that of Fluid '{other}' "
                    f"({int(both.sum())} particles in both); regions must be disjoint (a "
                    f"fluid inside another: give the outer one region=outer & ~inner)")
            phase[inside] = k
        phase[phase < 0] = bulk
        for k, f in enumerate(fl):
            if not np.any(phase == k):
                raise ValueError(f"Fluid '{f.name}': its region holds no particle at dx = "
                                 f"{self.dx:g}; enlarge the region or refine dx")
        return phase

    def _resolve_plugins(self):
        plugins = [registry.resolve(p) for p in self.physics]
        plugins += [registry.resolve(p) for p in self.boundaries]
        names = [registry.plugin_name(p) for p in plugins]
        if self.shifting is True:
            if "shifting" not in names:
                plugins.append(registry.resolve("shifting"))
        elif self.shifting not in (False, None):
            plugins.append(registry.resolve(self.shifting))
        return plugins

    def _check_dimensions(self):
        """Every plugin supports the domain's dimension (its ``dimensions``; 2D only when
        it does not say)."""
        for p in self.plugins:
            dims = tuple(getattr(p, "dimensions", (2,)))
            if self.dim not in dims:
                raise ValueError(f"{registry.plugin_name(p)}: {self.dim}D is not supported "
                                 f"yet (the plugin supports "
                                 f"{' and '.join(f'{d}D' for d in dims)} only)")

    def _check_sides(self):
        owner: dict[str, str] = {}
        kinds: dict[str, str] = {}
        # plugin by plugin (each through a manager of its own): a plugin given twice is a
        # side claimed twice before it is a name used twice
        claims = [(registry.plugin_name(p),
                   registry.build_manager([p]).hook.sph_sides(scene=self))
                  for p in self.plugins]
        for name, answers in claims:
            claimed = {k: v for a in answers for k, v in (a or {}).items()}
            for s, kind in (claimed or {}).items():
                if s not in self.sides:
                    extra = (f" (side '{s}' exists in 3D only)" if s in SIDES else "")
                    raise ValueError(f"{name}: claims side {s!r}; the sides of this "
                                     f"{self.dim}D domain are {list(self.sides)}{extra}")
                if kind not in SIDE_KINDS:
                    raise ValueError(f"{name}: side '{s}' claimed as {kind!r}; a side is one "
                                     f"of {list(SIDE_KINDS)}")
                if s in owner:
                    raise ValueError(f"Scene: side '{s}' has two boundary conditions: "
                                     f"{owner[s]} and {name}")
                owner[s] = name
                kinds[s] = kind
        #: side -> name of the boundary plugin that claims it
        self.side_owner = owner
        #: side -> "wall" or "periodic"
        self.side_kinds = kinds
        missing = [s for s in self.sides if s not in owner]
        if missing:
            axes = "/".join(f"'{a}'" for a in AXES[: self.dim])
            raise ValueError(f"Scene: no boundary condition on side(s) {missing}; add "
                             f"Walls(...) for them or Periodic({axes})")

    def _check_boundary_conditions(self, pm):
        """The fields' wall conditions: on wall sides only, each (field, side) stated once;
        kept as ``self.field_conditions`` (field -> {side: condition}) for the build."""
        from .boundary import CONDITIONS

        stated: dict[str, dict] = {}
        by: dict[tuple, str] = {}
        for name, conds in registry.call_each(pm, "sph_boundary_conditions", scene=self):
            if not conds:
                continue
            if not isinstance(conds, dict):
                raise ValueError(f"{name}: sph_boundary_conditions must return "
                                 f"{{field: {{side: condition}}}}, got {conds!r}")
            for fname, sides in conds.items():
                for s, cond in (sides or {}).items():
                    if s not in self.sides:
                        raise ValueError(f"{name}: boundary condition of '{fname}' on side "
                                         f"{s!r}; sides are {list(self.sides)}")
                    kind = self.side_kinds.get(s)
                    if kind == "periodic":
                        raise ValueError(f"{name}: boundary condition of '{fname}' given on "
                                         f"side '{s}', which is periodic; a boundary value "
                                         f"needs a wall there")
                    if kind != "wall":
                        raise ValueError(f"{name}: boundary condition of '{fname}' given on "
                                         f"side '{s}', which has no wall (its boundary is "
                                         f"{self.side_owner.get(s)!r})")
                    if not isinstance(cond, CONDITIONS):
                        raise ValueError(f"{name}: the condition of '{fname}' on side '{s}' "
                                         f"must be Dirichlet, Neumann or Slip from "
                                         f"sphframe.boundary, got {cond!r}")
                    if (fname, s) in by:
                        raise ValueError(f"Scene: field '{fname}' has two conditions on side "
                                         f"'{s}': from {by[(fname, s)]} and {name}")
                    by[(fname, s)] = name
                    stated.setdefault(fname, {})[s] = cond
        #: field -> {side: condition} as the plugins stated them
        self.field_conditions = stated
        #: field -> the plugin that states its conditions
        self.condition_owner = {f: by[(f, next(iter(c)))] for f, c in stated.items()}

    def plugin(self, name: str):
        """The scene's plugin instance called ``name`` (None when absent)."""
        for p in self.plugins:
            if registry.plugin_name(p) == name:
                return p
        return None

    @property
    def dispersed(self):
        """Per fluid (in ``fluids`` order): True for a dispersed phase (a fluid with a
        region: drop, bubble), False for the bulk."""
        return np.array([f.region is not None for f in self.fluids])

    @property
    def plugin_names(self) -> list[str]:
        return [registry.plugin_name(p) for p in self.plugins]
