"""Particle state: a struct of arrays holding exactly the fields the scene declared.

Fluid particles are stored first (``0 .. n_fluid-1``) and re-sorted by cell for locality;
boundary particles (walls) follow and never move. Every per-particle array has length
``n`` (fluid + boundary) so that kernels can index a neighbour ``j`` of any kind.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class FieldSpec:
    """A per-particle array a plugin needs.

    ``shape`` is the shape per particle (``()`` scalar, ``(2,)`` vector); ``saved`` puts it
    in the history; ``units`` and ``long_name`` become its netCDF attributes.
    """

    name: str
    shape: tuple = ()
    dtype: str = "f8"
    units: str = "1"
    long_name: str = ""
    saved: bool = False
    fill: float = 0.0
    owner: str = ""


VOLUME_POTENTIAL = FieldSpec("volume_potential", (), units="kg m-1",
                             long_name="potential of the volume-relaxation displacement",
                             owner="core")

CORE_FIELDS = (
    FieldSpec("x", (2,), units="m", long_name="particle position", saved=True, owner="core"),
    FieldSpec("v", (2,), units="m s-1", long_name="particle velocity", saved=True, owner="core"),
    FieldSpec("p", (), units="Pa", long_name="pressure", saved=True, owner="core"),
    FieldSpec("rho", (), units="kg m-3", long_name="density", owner="core"),
    FieldSpec("phase", (), dtype="i8", long_name="phase index", owner="core"),
    FieldSpec("vol", (), units="m2", long_name="particle volume 1/psi", owner="core"),
    FieldSpec("acc", (2,), units="m s-2", long_name="acceleration from forces", owner="core"),
    FieldSpec("dr", (2,), units="m", long_name="shifting displacement", owner="core"),
)


@dataclass
class ParticleState:
    """Arrays of one simulation plus time-stepping scalars.

    Fields are reached as attributes (``state.v``) or by name (``state["colour"]``);
    ``has(name)`` says whether a field was declared. ``ids`` maps storage slots of fluid
    particles to their stable particle numbers (storage is re-sorted during the run).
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
    info: dict = field(default_factory=dict)
    ids: np.ndarray | None = None

    @property
    def n(self) -> int:
        return self.n_fluid + self.n_boundary

    def allocate(self, spec: FieldSpec) -> np.ndarray:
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
