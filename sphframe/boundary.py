"""Boundary conditions of fields on wall sides, stated by the plugins that own the fields.

A boundary plugin claims sides of the domain (hook ``sph_sides``: ``"wall"`` or
``"periodic"``) and supplies the wall particles' geometry; every physics states the
conditions of its own fields on the wall sides (hook ``sph_boundary_conditions``):

* :class:`Dirichlet` ``(value)``: the field's value on the wall plane (a temperature, an
  electrode's potential, a wall's velocity);
* :class:`Neumann` ``(flux)``: ``c dphi/dn = flux`` on the wall for the operator
  ``div(c grad phi)``, with ``n`` the normal out of the fluid: what the wall supplies per
  unit area (for heat, W m-2 into the fluid);
* :data:`INSULATED` (``Neumann(0)``): zero flux; a wall side a plugin does not name is
  insulated for its field;
* :class:`Slip` ``(value)``, vector fields only: the normal component takes the wall's
  (Dirichlet), the tangential components have zero flux (a free-slip wall). The
  Laplacian takes a Slip side as a mirror: the images of the particles in front of it
  (tangential velocity kept, normal part reversed relative to the wall's) stand in for
  its wall particles, so a tangential velocity varying along the wall keeps its
  curvature (:func:`sphframe.pairs._laplacian_rows`).

The core resolves the conditions to the boundary particles once, at the build
(:func:`resolve`), into a :class:`BoundaryCondition` per field that the operators of
:mod:`sphframe.operators` read (``state.boundary(name)``). A wall particle takes the
condition of the side it lies deepest behind (ties in the order left, right, bottom, top),
except that a flux side (Neumann, insulated) claims every particle behind its plane: at a
corner between an electrode and an insulating wall the corner particles drop out like the
insulating wall, so that a field linear across the electrode stays an exact discrete
solution (the truncation of the support is then the same on both sides of the electrode's
normal).

Values at a wall pair use the mirror through the wall plane, exact for a field linear
across it: with ``d_i`` the fluid particle's distance to the plane (at least ``floor dx``)
and ``d_b`` the wall particle's depth behind it, a Dirichlet pair sees
``phi_i - phi_b = (1 + d_b / d_i)(phi_i - phi_wall)`` and a Neumann pair
``c (phi_i - phi_b) = -(d_i + d_b) flux``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .geometry import SIDE_AXIS, SIDES

#: kinds of a boundary particle for one field (the operators' kernels branch on them)
DROP, DIRICHLET, NEUMANN, SLIP = 0, 1, 2, 3


@dataclass(frozen=True)
class Dirichlet:
    """The field's value on the wall (a number, or a ``dim``-vector for a vector field)."""

    value: object = 0.0


@dataclass(frozen=True)
class Neumann:
    """``c dphi/dn = flux`` on the wall, ``n`` out of the fluid (what enters the fluid)."""

    flux: object = 0.0


@dataclass(frozen=True)
class Slip:
    """Vector fields: the wall's normal component (Dirichlet), zero tangential flux."""

    value: object = 0.0


#: zero flux
INSULATED = Neumann(0.0)

CONDITIONS = (Dirichlet, Neumann, Slip)


@dataclass(frozen=True, eq=False)
class BoundaryCondition:
    """One field's condition resolved to the particles (arrays of length ``n``; only the
    boundary entries are read).

    ``kind``: :data:`DROP` (the pair drops out: zero flux), :data:`DIRICHLET`,
    :data:`NEUMANN` or :data:`SLIP`; ``value`` (n, m): the wall value or flux per component
    (``m = 1`` for a scalar field); ``normal`` (n, dim) and ``offset`` (n,): the inward
    normal and the plane ``n . x_plane`` of the side the particle takes its condition
    from; ``side``: that side's index in :data:`sphframe.geometry.SIDES` (-1 for fluid
    particles); ``stated``: side -> the condition as stated.
    """

    field: str
    kind: np.ndarray
    value: np.ndarray
    normal: np.ndarray
    offset: np.ndarray
    side: np.ndarray
    stated: dict

    def only(self, side: str) -> BoundaryCondition:
        """The same condition on ``side`` alone, every other wall particle dropped: the
        Laplacian with it minus the one without any condition is what that side's wall
        adds (its flux into each particle)."""
        k = SIDES.index(side)
        kind = np.where(self.side == k, self.kind, DROP).astype(np.int8)
        return BoundaryCondition(self.field, kind, self.value, self.normal, self.offset,
                                 self.side, {side: self.stated.get(side)})

    @property
    def sides(self) -> dict:
        return dict(self.stated)

    @cached_property
    def slip_planes(self):
        """``(normal (P, dim), offset (P,), value (P, m))``: the planes of the Slip sides
        (inward normal, ``n . x_plane``, the wall's velocity), one row per side."""
        sel = np.flatnonzero(self.kind == SLIP)
        dim = self.normal.shape[1]
        m = self.value.shape[1]
        if sel.size == 0:
            return np.zeros((0, dim)), np.zeros(0), np.zeros((0, m))
        _, first = np.unique(self.side[sel], return_index=True)
        rows = sel[np.sort(first)]
        return (np.ascontiguousarray(self.normal[rows]), np.ascontiguousarray(self.offset[rows]),
                np.ascontiguousarray(self.value[rows]))


def check_condition(owner: str, field: str, side: str, cond, components: int) -> None:
    """``ValueError`` naming the plugin, field and side for a malformed condition."""
    if not isinstance(cond, CONDITIONS):
        raise ValueError(f"{owner}: the condition of '{field}' on side '{side}' must be "
                         f"Dirichlet(value), Neumann(flux) or Slip(value) from "
                         f"sphframe.boundary, got {cond!r}")
    if isinstance(cond, Slip) and components < 2:
        raise ValueError(f"{owner}: Slip on side '{side}' needs a vector field; '{field}' "
                         f"is a scalar")
    raw = cond.flux if isinstance(cond, Neumann) else cond.value
    v = np.atleast_1d(np.asarray(raw, dtype=float)) if _numeric(raw) else None
    if v is None or v.ndim != 1 or v.shape[0] not in (1, components) \
            or not np.all(np.isfinite(v)):
        raise ValueError(f"{owner}: the condition of '{field}' on side '{side}' needs a "
                         f"finite number or {components}-vector, got {raw!r}")


def _numeric(raw) -> bool:
    try:
        np.asarray(raw, dtype=float)
        return True
    except (TypeError, ValueError):
        return False


def _components(spec) -> int:
    return int(np.prod(spec.shape)) if spec.shape else 1


def resolve(field_spec, stated: dict, x, n_fluid, domain, own_side,
            wall_sides) -> BoundaryCondition:
    """Resolve ``stated`` (side -> condition, wall sides only) for the boundary particles
    at ``x[n_fluid:]`` whose own (deepest) side indices are ``own_side`` (see the module
    docstring for the corner rule). Unstated sides of ``wall_sides`` are insulated."""
    n = x.shape[0]
    dim = x.shape[1]
    m = _components(field_spec)
    kind = np.zeros(n, dtype=np.int8)
    value = np.zeros((n, m))
    normal = np.zeros((n, dim))
    offset = np.zeros(n)
    side = np.full(n, -1, dtype=np.int8)
    lo, hi = domain.lo, domain.hi
    xb = x[n_fluid:]
    claim = np.asarray(own_side, dtype=np.int64).copy()
    # flux sides claim every particle behind their plane
    for k, s in enumerate(SIDES):
        cond = stated.get(s, INSULATED if s in wall_sides else None)
        if not isinstance(cond, Neumann):
            continue
        axis, sign = SIDE_AXIS[s]
        plane = hi[axis] if sign > 0 else lo[axis]
        behind = sign * (xb[:, axis] - plane) > 0.0
        claim[behind] = k
    for k, s in enumerate(SIDES):
        sel = np.flatnonzero(claim == k) + n_fluid
        if sel.size == 0:
            continue
        cond = stated.get(s, INSULATED)
        axis, sign = SIDE_AXIS[s]
        plane = hi[axis] if sign > 0 else lo[axis]
        nvec = np.zeros(dim)
        nvec[axis] = -sign                           # into the fluid
        normal[sel] = nvec
        offset[sel] = nvec[axis] * plane             # n . x_plane
        side[sel] = k
        if isinstance(cond, Dirichlet):
            kind[sel] = DIRICHLET
            value[sel] = np.broadcast_to(np.asarray(cond.value, dtype=float), (m,))
        elif isinstance(cond, Slip):
            kind[sel] = SLIP
            value[sel] = np.broadcast_to(np.asarray(cond.value, dtype=float), (m,))
        else:
            flux = np.broadcast_to(np.asarray(cond.flux, dtype=float), (m,))
            if np.any(flux != 0.0):
                kind[sel] = NEUMANN
                value[sel] = flux
            else:
                kind[sel] = DROP
    full = {s: stated.get(s, INSULATED) for s in SIDES if s in wall_sides}
    return BoundaryCondition(field_spec.name, kind, value, normal, offset, side, full)
