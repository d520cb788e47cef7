"""Particle state: a struct of arrays holding exactly the fields the scene declared.

Fluid particles are stored first (``0 .. n_fluid-1``) and re-sorted by cell for locality;
boundary particles (walls) follow and never move. Every per-particle array has length
``n`` (fluid + boundary) so that kernels can index a neighbour ``j`` of any kind.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, replace

import numpy as np


@dataclass(frozen=True)
class FieldSpec:
    """A per-particle array a plugin needs.

    ``shape`` is the shape per particle: ``()`` scalar, ``("dim",)`` a vector of the
    scene's dimension (the string :data:`DIM` stands for 2 or 3 and is resolved when the
    field is allocated: ``state.specs`` holds whole numbers), ``("dim", "dim")`` a tensor;
    a fixed ``(2,)`` stays two components in 3D too;
    ``saved`` puts it in the history, under ``history_name`` when given (else ``name``);
    ``units`` and ``long_name`` become its netCDF attributes; ``owner`` names the declaring
    party in error messages.
    """

    name: str
    shape: tuple = ()
    dtype: str = "f8"
    units: str = "1"
    long_name: str = ""
    saved: bool = False
    fill: float = 0.0
    owner: str = ""
    history_name: str = ""

    @property
    def stored_as(self) -> str:
        """The variable name of the field in a history file."""
        return self.history_name or self.name


#: the placeholder for the space dimension in a :class:`FieldSpec` shape
DIM = "dim"

#: a name a history variable may have (a saved field's or a diagnostic's)
VARIABLE_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*")

#: the history's own variables and dimensions, which no field or diagnostic may take
RECORD_NAMES = frozenset({"time", "step", "dt", "particle", "spatial", "spatial_label",
                          "phase", "wall_particle", "wall_position"})


def resolve_shape(shape, dim: int) -> tuple:
    """``shape`` with every :data:`DIM` replaced by ``dim``."""
    return tuple(dim if s == DIM else int(s) for s in shape)


VOLUME_POTENTIAL = FieldSpec("volume_potential", (), units="kg m-1",
                             long_name="potential of the volume-relaxation displacement",
                             owner="core")

CORE_FIELDS = (
    FieldSpec("x", (DIM,), units="m", long_name="particle position", saved=True, owner="core",
              history_name="position"),
    FieldSpec("v", (DIM,), units="m s-1", long_name="particle velocity", saved=True, owner="core",
              history_name="velocity"),
    FieldSpec("p", (), units="Pa", long_name="pressure", saved=True, owner="core",
              history_name="pressure"),
    FieldSpec("rho", (), units="kg m-3", long_name="density", owner="core"),
    FieldSpec("phase", (), dtype="i8", long_name="phase index", owner="core"),
    FieldSpec("vol", (), units="m2", long_name="particle volume 1/psi", owner="core"),
    FieldSpec("acc", (DIM,), units="m s-2", long_name="acceleration from forces", owner="core"),
    FieldSpec("dr", (DIM,), units="m", long_name="shifting displacement", owner="core"),
)

#: the geometry of the boundary particles, declared by the core when a boundary plugin
#: supplies particles: each one's inward normal and wall plane ``n . x_plane`` of its own
#: side (the side it lies deepest behind)
WALL_FIELDS = (
    FieldSpec("wall_normal", (DIM,), units="1", long_name="inward normal of the particle's wall "
              "side", owner="core"),
    FieldSpec("wall_offset", (), units="m", long_name="wall plane offset n . x_plane",
              owner="core"),
)


@dataclass(frozen=True)
class QuantitySpec:
    """A quantity the core computes from the particle geometry, on request.

    ``shape`` names the axes (``"fluid"``: one row per fluid particle, ``"dim"``: the
    space dimension, ``"pairs"``: one entry per neighbour pair of the lists it belongs to).
    """

    name: str
    shape: tuple
    units: str
    long_name: str
    when: str


#: every core quantity a plugin (or a scheme) may name in its ``requires``; only requested
#: ones are computed (see :meth:`ParticleState.quantity`)
QUANTITIES = {q.name: q for q in (
    QuantitySpec("correction_all", ("fluid", "dim", "dim"), "1",
                 "B_i = (-sum_j V_j F_ij r_ij r_ij)^-1 over all neighbours (walls included): "
                 "the correction of eq. 7", "every geometry (x^n and x*)"),
    QuantitySpec("correction_fluid", ("fluid", "dim", "dim"), "1",
                 "the same over fluid neighbours only (the projection's corrector uses it)",
                 "every geometry (x^n and x*)"),
    QuantitySpec("moment_trace", ("fluid",), "1",
                 "tr a_i with a_i = B_i^-1 over all neighbours (dim on a full lattice in the "
                 "continuum; 1.98 on the h = 1.6 dx square lattice)",
                 "every geometry (x^n and x*)"),
    QuantitySpec("number_density", ("fluid",), "m-2",
                 "psi_i = W(0) + sum_j W_ij (volumes are 1/psi)",
                 "every geometry (always computed)"),
    QuantitySpec("projection_coefficients", ("pairs",), "m3 kg-1",
                 "the pressure equation's per-pair 1/rho_ij of the step's projection, on the "
                 "neighbour lists of the projection's positions",
                 "after the step's pressure solve (sph_after_step; not in the paper scheme's "
                 "first step before its solve)"),
)}


@dataclass
class ParticleState:
    """Arrays of one simulation plus time-stepping scalars.

    Fields are reached as attributes (``state.v``) or by name (``state["colour"]``);
    ``has(name)`` says whether a field was declared. Core quantities (:data:`QUANTITIES`)
    are read with ``quantity(name)`` and exist only when requested. ``boundary(name)`` is
    the resolved boundary condition of a field (:mod:`sphframe.boundary`). ``ids`` maps
    storage slots of fluid particles to their stable particle numbers (storage is re-sorted
    during the run). ``dt_reason`` names the limit that set the last step and ``dt_hint``
    what to change when that limit collapses.
    """

    n_fluid: int
    n_boundary: int
    dx: float
    h: float
    specs: dict = field(default_factory=dict)
    arrays: dict = field(default_factory=dict)
    t: float = 0.0
    step: int = 0
    dt: float = 0.0
    dt_reason: str = ""
    dt_hint: str = ""
    ids: np.ndarray | None = None
    #: the space dimension the fields' ``"dim"`` axes take (the scene's, from its domain)
    space_dim: int = 2
    _quantities: dict = field(default_factory=dict, repr=False)
    _boundary: dict = field(default_factory=dict, repr=False)

    @property
    def dim(self) -> int:
        """The space dimension (the second axis of ``x``)."""
        return self.arrays["x"].shape[1]

    def quantity(self, name: str) -> np.ndarray:
        """The core quantity ``name`` (:data:`QUANTITIES`) at the current geometry.

        ``KeyError`` naming what to do when no plugin or scheme of the simulation asked
        for it (a plugin asks by listing the name in its ``requires``)."""
        try:
            return self._quantities[name]
        except KeyError:
            if name not in QUANTITIES:
                raise KeyError(f"'{name}' is not a core quantity; core quantities: "
                               f"{sorted(QUANTITIES)}") from None
            raise KeyError(f"core quantity '{name}' was not requested in this simulation: "
                           f"a plugin that reads it names it in its requires (requested: "
                           f"{sorted(self._quantities) or 'none'})") from None

    def has_quantity(self, name: str) -> bool:
        return name in self._quantities

    def boundary(self, name: str):
        """The boundary condition of field ``name`` resolved to the boundary particles
        (a :class:`sphframe.boundary.BoundaryCondition`), or None when no plugin states
        one (every wall is then zero-flux for it)."""
        if name not in self.arrays:
            raise KeyError(f"no field '{name}' in this simulation; declared fields: "
                           f"{sorted(self.arrays)}")
        return self._boundary.get(name)

    @property
    def n(self) -> int:
        return self.n_fluid + self.n_boundary

    def allocate(self, spec: FieldSpec) -> np.ndarray:
        shape = resolve_shape(spec.shape, self.space_dim)
        if shape != tuple(spec.shape):
            spec = replace(spec, shape=shape)
        if spec.name in self.specs:
            old = self.specs[spec.name]
            if (old.shape, old.dtype) != (spec.shape, spec.dtype):
                raise ValueError(
                    f"field '{spec.name}' declared twice with different shapes/dtypes "
                    f"(by {old.owner or '?'} and {spec.owner or '?'})")
            return self.arrays[spec.name]
        arr = np.full((self.n, *spec.shape), spec.fill, dtype=spec.dtype)
        self.specs[spec.name] = spec
        self.arrays[spec.name] = arr
        return arr

    def has(self, name: str) -> bool:
        return name in self.arrays

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.arrays[name]
        except KeyError:
            raise KeyError(f"no field '{name}' in this simulation; declared fields: "
                           f"{sorted(self.arrays)}") from None

    def __getattr__(self, name: str):
        arrays = self.__dict__.get("arrays")
        if arrays is not None and name in arrays:
            return arrays[name]
        raise AttributeError(name)

    @property
    def fluid(self) -> slice:
        return slice(0, self.n_fluid)

    def reorder_fluid(self, perm: np.ndarray) -> None:
        """Permute the fluid slots (``perm`` lists old slots in their new order)."""
        nf = self.n_fluid
        for arr in self.arrays.values():
            arr[:nf] = arr[:nf][perm]
        self.ids[:] = self.ids[perm]

    def fluid_by_id(self, name: str) -> np.ndarray:
        """Fluid entries of a field in stable particle order (as saved in the history)."""
        arr = self.arrays[name][: self.n_fluid]
        out = np.empty_like(arr)
        out[self.ids] = arr
        return out
