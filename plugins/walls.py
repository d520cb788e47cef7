"""``walls``: layers of fixed dummy particles beyond chosen sides of the domain.

Walls are geometry and the velocity's condition: per side ``"no-slip"`` or
``"free-slip"``, optionally a tangential wall velocity (a moving wall, e.g. for Couette
flow). Dummy particles fill the ``2h`` support (4 layers for ``h = 1.6 dx``); each carries
its side and its prescribed velocity, read by the pressure projection (Neumann condition in
flux form, see :func:`sphframe.poisson.flux_divergence`). The velocity's condition is
stated through ``sph_boundary_conditions`` (no-slip: ``Dirichlet(wall velocity)``,
free-slip: ``Slip(wall velocity)``); the viscous term applies it by mirroring pair by pair
(Morris et al. 1997: a linear profile extends exactly through the wall). Every other
field's conditions belong to the physics that owns the field (a temperature, a potential).
"""

from __future__ import annotations

import numpy as np

from sphframe.boundary import Dirichlet, Slip
from sphframe.geometry import SIDE_AXIS, SIDES, sides_for, wall_layers, wall_particles
from sphframe.hookspecs import hookimpl
from sphframe.plugin import Plugin

KINDS = {"no-slip": 0, "free-slip": 1}


#: a side not named in Walls(...) (None names a side without a wall)
_UNSET = object()


class Walls(Plugin):
    """Solid walls. ``Walls()`` puts no-slip walls on every side of the domain (four in
    2D, six in 3D).

    Parameters: ``left``, ``right`` (x), ``bottom``, ``top`` (y), ``back``, ``front`` (z,
    3D only) each ``"no-slip"``, ``"free-slip"`` or None (no wall there: another boundary
    must claim the side); ``velocity`` maps a side to its tangential wall velocity
    (``(u, v)`` in 2D, ``(u, v, w)`` in 3D) in m s-1.
    """

    name = "walls"
    dimensions = (2, 3)

    def __init__(self, left=_UNSET, right=_UNSET, bottom=_UNSET, top=_UNSET, velocity=None, *,
                 back=_UNSET, front=_UNSET):
        named = {"left": left, "right": right, "bottom": bottom, "top": top, "back": back,
                 "front": front}
        #: no side named: walls on every side of whatever domain the scene has
        self.everywhere = all(v is _UNSET for v in named.values())
        if not self.everywhere and all(v is None or v is _UNSET for v in named.values()):
            # Walls(left=None, right=None) reads as "walls but not there"; it names no wall
            none = ", ".join(f"{k}=None" for k, v in named.items() if v is None)
            raise ValueError(f"walls: {none} names no wall; name the sides that have one "
                             f"(e.g. Walls(bottom='no-slip', top='no-slip')), or give no "
                             f"side for walls all round")
        given = {k: (None if v is _UNSET else v) for k, v in named.items()}
        if self.everywhere:
            given = {s: "no-slip" for s in SIDES}
        for side, kind in given.items():
            if kind is not None and kind not in KINDS:
                raise ValueError(f"walls: {side} must be one of {list(KINDS)} or None, "
                                 f"got {kind!r}")
        self.kinds = {s: k for s, k in given.items() if k is not None}
        self.velocity = {}
        if velocity is not None and not isinstance(velocity, dict):
            raise ValueError(f"walls: velocity must map sides to (u, v) in m s-1, e.g. "
                             f"{{'top': (1.0, 0.0)}}; got {velocity!r}")
        for side, vel in (velocity or {}).items():
            if side not in self.kinds:
                raise ValueError(f"walls: velocity given for side '{side}', which has no wall; "
                                 f"walls are on {sorted(self.kinds)}")
            try:
                u = np.array([float(c) for c in vel])
                assert u.shape in ((2,), (3,)) and np.all(np.isfinite(u))
            except (TypeError, ValueError, AssertionError):
                raise ValueError(f"walls: velocity['{side}'] must be a finite 2-vector (2D) "
                                 f"or 3-vector (3D), got {vel!r}") from None
            if u.shape[0] == 2 and SIDE_AXIS[side][0] == 2:
                raise ValueError(f"walls: velocity['{side}'] must be a 3-vector: '{side}' "
                                 f"is a side of a 3D domain; got {vel!r}")
            axis, _ = SIDE_AXIS[side]
            if self.kinds[side] == "free-slip" and np.any(u != 0.0):
                # a free-slip wall transmits no shear: its motion along itself would be
                # accepted and have no effect
                raise ValueError(f"walls: velocity['{side}'] = {tuple(u.tolist())} on a "
                                 f"free-slip side moves nothing (a free-slip wall transmits "
                                 f"no shear); make '{side}' 'no-slip' for a moving wall")
            if u[axis] != 0.0:
                raise ValueError(f"walls: velocity['{side}'] = {tuple(u.tolist())} has a component "
                                 f"normal "
                                 f"to the wall; only tangential wall motion is supported")
            self.velocity[side] = u

    def params(self):
        kinds = self.kinds
        if self.everywhere:
            dim = getattr(self, "_dim", 2)
            kinds = {s: k for s, k in kinds.items() if s in sides_for(dim)}
        return {"sides": kinds,
                "velocity": {s: v.tolist() for s, v in self.velocity.items()}}

    def _kinds(self, scene):
        """The wall sides in ``scene`` (every side of its domain for ``Walls()``)."""
        if self.everywhere:
            return {s: k for s, k in self.kinds.items() if s in scene.sides}
        return self.kinds

    @hookimpl
    def sph_validate(self, scene):
        self._dim = scene.dim
        for s in self._kinds(scene):
            if s not in scene.sides:
                raise ValueError(f"walls: side '{s}' exists in 3D only; this scene's domain "
                                 f"is {scene.dim}D with sides {list(scene.sides)}")
        for s, u in self.velocity.items():
            if u.shape[0] != scene.dim:
                raise ValueError(f"walls: velocity['{s}'] has {u.shape[0]} components in a "
                                 f"{scene.dim}D scene; give {scene.dim}")

    @hookimpl
    def sph_sides(self, scene):
        return dict.fromkeys(self._kinds(scene), "wall")

    @hookimpl
    def sph_boundary_conditions(self, scene):
        cond = {"no-slip": Dirichlet, "free-slip": Slip}
        rest = (0.0,) * scene.dim
        return {"v": {s: cond[k](tuple(self.velocity.get(s, rest)))
                      for s, k in self._kinds(scene).items()}}

    @hookimpl
    def sph_boundary_particles(self, scene, dx, h):
        layers = wall_layers(h, dx)
        x, side_index = wall_particles(scene.domain, dx, layers, set(self._kinds(scene)))
        v = np.zeros((x.shape[0], scene.dim))
        for k, side in enumerate(SIDES):
            if side in self.velocity:
                v[side_index == k] = self.velocity[side]
        return {"x": x, "v": v, "side": side_index}
