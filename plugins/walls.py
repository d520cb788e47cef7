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
from sphframe.geometry import SIDE_AXIS, SIDES, wall_layers, wall_particles
from sphframe.hookspecs import hookimpl
from sphframe.plugin import Plugin

KINDS = {"no-slip": 0, "free-slip": 1}


class Walls(Plugin):
    """Solid walls. ``Walls()`` puts no-slip walls on all four sides.

    Parameters: ``left``, ``right``, ``bottom``, ``top`` each ``"no-slip"``, ``"free-slip"``
    or None (no wall there: another boundary must claim the side); ``velocity`` maps a side
    to its tangential wall velocity ``(u, v)`` in m s-1.
    """

    name = "walls"

    def __init__(self, left=None, right=None, bottom=None, top=None, velocity=None):
        given = {"left": left, "right": right, "bottom": bottom, "top": top}
        if all(v is None for v in given.values()):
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
                assert u.shape == (2,) and np.all(np.isfinite(u))
            except (TypeError, ValueError, AssertionError):
                raise ValueError(f"walls: velocity['{side}'] must be a finite 2-vector, "
                                 f"got {vel!r}") from None
            axis, _ = SIDE_AXIS[side]
            if u[axis] != 0.0:
                raise ValueError(f"walls: velocity['{side}'] = {tuple(u.tolist())} has a component "
                                 f"normal "
                                 f"to the wall; only tangential wall motion is supported")
            self.velocity[side] = u

    def params(self):
        return {"sides": self.kinds,
                "velocity": {s: v.tolist() for s, v in self.velocity.items()}}

    @hookimpl
    def sph_sides(self, scene):
        return dict.fromkeys(self.kinds, "wall")

    @hookimpl
    def sph_boundary_conditions(self, scene):
        cond = {"no-slip": Dirichlet, "free-slip": Slip}
        return {"v": {s: cond[k](tuple(self.velocity.get(s, (0.0, 0.0))))
                      for s, k in self.kinds.items()}}

    @hookimpl
    def sph_boundary_particles(self, scene, dx, h):
        layers = wall_layers(h, dx)
        x, side_index = wall_particles(scene.domain, dx, layers, set(self.kinds))
        v = np.zeros((x.shape[0], 2))
        for k, side in enumerate(SIDES):
            if side in self.velocity:
                v[side_index == k] = self.velocity[side]
        return {"x": x, "v": v, "side": side_index}
