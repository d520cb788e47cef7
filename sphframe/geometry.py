"""Shapes for domains and fluid regions, the particle lattice, and wall layers.

The space dimension is that of the domain: ``Box(width, height)`` is a rectangle (2D),
``Box(width, height, depth)`` (or ``Box((lx, ly, lz))``) a cuboid (3D). Regions are
shapes of the same dimension: ``Circle``/``Ellipse`` in 2D, ``Sphere``/``Ellipsoid``/
``Cylinder`` in 3D, a ``Box`` in either, combined with ``~ | &``.

The sides of the domain are ``left``/``right`` (x-, x+), ``bottom``/``top`` (y-, y+) and,
in 3D, ``back``/``front`` (z-, z+: with x to the right and y up, z points out of the
page, towards the viewer).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

#: every side a domain can have, in a fixed order (a side's index in it is stored with
#: the boundary particles); a 2D domain has the first four (:func:`sides_for`)
SIDES = ("left", "right", "bottom", "top", "back", "front")
#: side name -> (axis, +1 for the high end / -1 for the low end)
SIDE_AXIS = {"left": (0, -1), "right": (0, 1), "bottom": (1, -1), "top": (1, 1),
             "back": (2, -1), "front": (2, 1)}
AXES = "xyz"


def sides_for(dim: int) -> tuple[str, ...]:
    """The sides of a ``dim``-dimensional domain (four in 2D, six in 3D)."""
    return SIDES[: 2 * dim]


class Shape:
    """A region of space; combine with ``~a`` (complement), ``a | b`` and ``a & b``.

    ``dim`` is the dimension the shape lives in (None for combinations that do not fix
    it themselves)."""

    dim: int | None = None

    def contains(self, x: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def bounds(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Axis-aligned bounding box ``(lo, hi)``, or None when unbounded."""
        return None

    def __invert__(self) -> Shape:
        return _Not(self)

    def __or__(self, other: Shape) -> Shape:
        return _Union(self, _shape_operand(self, "|", other))

    def __and__(self, other: Shape) -> Shape:
        return _Intersection(self, _shape_operand(self, "&", other))


def _shape_operand(shape, op, other):
    if not isinstance(other, Shape):
        raise ValueError(f"{type(shape).__name__} {op} {other!r}: both sides must be shapes "
                        f"(Box, Circle, Ellipse, Sphere, Ellipsoid, Cylinder or their "
                        f"combinations), got {type(other).__name__}")
    return other


def _vector(owner, name, value, dim=None):
    try:
        v = np.array([float(c) for c in value])
    except (TypeError, ValueError):
        raise ValueError(f"{owner}: {name} must be a sequence of numbers, got {value!r}") \
            from None
    if v.ndim != 1 or v.shape[0] not in (2, 3) or (dim is not None and v.shape[0] != dim) \
            or not np.all(np.isfinite(v)):
        want = f"{dim} finite numbers" if dim else "2 or 3 finite numbers"
        raise ValueError(f"{owner}: {name} must be {want}, got {value!r}")
    return tuple(v.tolist())


def _real(v) -> bool:
    """A real number (a numpy scalar too), not a flag."""
    return isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_))


def _positive(owner, name, v):
    if not (_real(v) and math.isfinite(v) and v > 0):
        raise ValueError(f"{owner} {name} must be a positive finite number, got {v!r}")
    return float(v)


@dataclass(frozen=True)
class Box(Shape):
    """Axis-aligned box with its lower corner at ``origin``: ``Box(width, height)`` (2D),
    ``Box(width, height, depth)`` (3D), or ``Box((lx, ly[, lz]))``; ``origin`` defaults to
    zero and must have the box's dimension."""

    width: float
    height: float | None = None
    depth: float | None = None
    origin: tuple | None = None

    def __post_init__(self):
        w = self.width
        if isinstance(w, (tuple, list, np.ndarray)):
            if self.height is not None or self.depth is not None:
                raise ValueError(f"Box: give the sizes as a tuple or as numbers, not both; "
                                 f"got {w!r} and {self.height!r}, {self.depth!r}")
            size = list(w)
            if len(size) not in (2, 3):
                raise ValueError(f"Box: the size tuple must have 2 or 3 entries, got {w!r}")
            object.__setattr__(self, "width", size[0])
            object.__setattr__(self, "height", size[1])
            object.__setattr__(self, "depth", size[2] if len(size) == 3 else None)
        if self.height is None:
            raise ValueError("Box: give at least width and height (and depth in 3D)")
        for name in ("width", "height", "depth"):
            v = getattr(self, name)
            if name == "depth" and v is None:
                continue
            object.__setattr__(self, name, _positive("Box", name, v))
        dim = 2 if self.depth is None else 3
        origin = (0.0,) * dim if self.origin is None else _vector("Box", "origin",
                                                                   self.origin, dim)
        object.__setattr__(self, "origin", origin)

    @property
    def dim(self) -> int:
        return 2 if self.depth is None else 3

    @property
    def size(self) -> np.ndarray:
        s = [self.width, self.height] + ([self.depth] if self.depth is not None else [])
        return np.array(s, dtype=float)

    @property
    def lo(self) -> np.ndarray:
        return np.asarray(self.origin, dtype=float)

    @property
    def hi(self) -> np.ndarray:
        return self.lo + self.size

    def contains(self, x):
        return np.all((x >= self.lo) & (x <= self.hi), axis=1)

    def bounds(self):
        return self.lo, self.hi


class _Ball(Shape):
    """Points within ``radius`` of ``center``, in the center's dimension."""

    def contains(self, x):
        c = np.asarray(self.center, dtype=float)
        return np.sum((x - c) ** 2, axis=1) <= self.radius**2

    def bounds(self):
        c = np.asarray(self.center, dtype=float)
        return c - self.radius, c + self.radius


@dataclass(frozen=True)
class Circle(_Ball):
    """Disc of ``radius`` around ``center`` (2D)."""

    center: tuple
    radius: float
    dim = 2

    def __post_init__(self):
        object.__setattr__(self, "center", _vector("Circle", "center", self.center, 2))
        r = self.radius
        if not (_real(r) and r > 0 and math.isfinite(r)):
            raise ValueError(f"Circle radius must be positive, got {self.radius!r}")
        object.__setattr__(self, "radius", float(r))


@dataclass(frozen=True)
class Ellipse(Shape):
    """Ellipse with semi-axes ``a`` (along ``angle``) and ``b``; ``angle`` in radians (2D)."""

    center: tuple
    a: float
    b: float
    angle: float = 0.0
    dim = 2

    def __post_init__(self):
        object.__setattr__(self, "center", _vector("Ellipse", "center", self.center, 2))
        ok = [_real(v) and v > 0 and math.isfinite(v) for v in (self.a, self.b)]
        if not all(ok):
            raise ValueError(f"Ellipse semi-axes must be positive, got a={self.a!r}, b={self.b!r}")
        object.__setattr__(self, "a", float(self.a))
        object.__setattr__(self, "b", float(self.b))
        if not (_real(self.angle) and math.isfinite(self.angle)):
            raise ValueError(f"Ellipse angle must be a finite number of radians, got "
                             f"{self.angle!r}")
        object.__setattr__(self, "angle", float(self.angle))

    def contains(self, x):
        c = np.asarray(self.center, dtype=float)
        d = x - c
        ca, sa = math.cos(self.angle), math.sin(self.angle)
        u = d[:, 0] * ca + d[:, 1] * sa
        v = -d[:, 0] * sa + d[:, 1] * ca
        return (u / self.a) ** 2 + (v / self.b) ** 2 <= 1.0

    def bounds(self):
        c = np.asarray(self.center, dtype=float)
        r = max(self.a, self.b)
        return c - r, c + r


@dataclass(frozen=True)
class Sphere(_Ball):
    """Ball of ``radius`` around ``center`` (3D)."""

    center: tuple
    radius: float
    dim = 3

    def __post_init__(self):
        object.__setattr__(self, "center", _vector("Sphere", "center", self.center, 3))
        object.__setattr__(self, "radius", _positive("Sphere", "radius", self.radius))


@dataclass(frozen=True)
class Ellipsoid(Shape):
    """Axis-aligned ellipsoid with semi-axes ``(a, b, c)`` along x, y, z (3D)."""

    center: tuple
    axes: tuple

    dim = 3

    def __post_init__(self):
        object.__setattr__(self, "center", _vector("Ellipsoid", "center", self.center, 3))
        ax = _vector("Ellipsoid", "axes", self.axes, 3)
        for name, v in zip("abc", ax):
            _positive("Ellipsoid", f"semi-axis {name}", v)
        object.__setattr__(self, "axes", ax)

    def contains(self, x):
        c = np.asarray(self.center, dtype=float)
        return np.sum(((x - c) / np.asarray(self.axes)) ** 2, axis=1) <= 1.0

    def bounds(self):
        c = np.asarray(self.center, dtype=float)
        return c - np.asarray(self.axes), c + np.asarray(self.axes)


@dataclass(frozen=True)
class Cylinder(Shape):
    """Circular cylinder of ``radius`` around the line through ``center`` along ``axis``
    (``"x"``, ``"y"`` or ``"z"``), of ``length`` centred on ``center`` (None: unbounded
    along its axis) (3D)."""

    center: tuple
    radius: float
    axis: str = "z"
    length: float | None = None

    dim = 3

    def __post_init__(self):
        object.__setattr__(self, "center", _vector("Cylinder", "center", self.center, 3))
        object.__setattr__(self, "radius", _positive("Cylinder", "radius", self.radius))
        if self.axis not in ("x", "y", "z"):
            raise ValueError(f"Cylinder: axis must be 'x', 'y' or 'z', got {self.axis!r}")
        if self.length is not None:
            object.__setattr__(self, "length", _positive("Cylinder", "length", self.length))

    def contains(self, x):
        k = AXES.index(self.axis)
        d = x - np.asarray(self.center, dtype=float)
        r2 = np.sum(d**2, axis=1) - d[:, k] ** 2
        inside = r2 <= self.radius**2
        if self.length is not None:
            inside &= np.abs(d[:, k]) <= 0.5 * self.length
        return inside

    def bounds(self):
        if self.length is None:
            return None
        k = AXES.index(self.axis)
        c = np.asarray(self.center, dtype=float)
        half = np.full(3, float(self.radius))
        half[k] = 0.5 * self.length
        return c - half, c + half


def _common_dim(*shapes):
    dims = {s.dim for s in shapes if s.dim is not None}
    if len(dims) > 1:
        raise ValueError(f"shapes of different dimensions combined: {shapes}")
    return dims.pop() if dims else None


@dataclass(frozen=True)
class _Not(Shape):
    inner: Shape

    @property
    def dim(self):
        return self.inner.dim

    def contains(self, x):
        return ~self.inner.contains(x)


@dataclass(frozen=True)
class _Union(Shape):
    a: Shape
    b: Shape

    def __post_init__(self):
        _common_dim(self.a, self.b)

    @property
    def dim(self):
        return _common_dim(self.a, self.b)

    def contains(self, x):
        return self.a.contains(x) | self.b.contains(x)

    def bounds(self):
        ba, bb = self.a.bounds(), self.b.bounds()
        if ba is None or bb is None:
            return None
        return np.minimum(ba[0], bb[0]), np.maximum(ba[1], bb[1])


@dataclass(frozen=True)
class _Intersection(Shape):
    a: Shape
    b: Shape

    def __post_init__(self):
        _common_dim(self.a, self.b)

    @property
    def dim(self):
        return _common_dim(self.a, self.b)

    def contains(self, x):
        return self.a.contains(x) & self.b.contains(x)

    def bounds(self):
        ba, bb = self.a.bounds(), self.b.bounds()
        if ba is None or bb is None:
            return ba or bb
        return np.maximum(ba[0], bb[0]), np.minimum(ba[1], bb[1])


#: the fewest particles across any side of a domain (a scene refuses fewer)
MIN_PARTICLES_ACROSS = 8


def _divides(domain: Box, dx: float) -> bool:
    return all(abs(round(float(L) / dx) * dx - float(L)) <= 1e-6 * float(L)
               for L in domain.size)


def _suggest_dx(domain: Box, dx: float, axis_length: float,
                min_count: int = MIN_PARTICLES_ACROSS):
    """The largest spacing at most ``dx`` that divides every side of ``domain`` with at
    least ``min_count`` particles on each (searched among ``axis_length / m``), or None."""
    shortest = float(min(domain.size))
    first = max(int(math.ceil(axis_length / dx - 1e-9)), 1)
    for m in range(first, first + 2000):
        cand = axis_length / m
        if shortest / cand >= min_count - 1e-9 and _divides(domain, cand):
            return cand
    return None


def lattice_counts(domain: Box, dx: float) -> tuple[int, ...]:
    """Particles along each axis; the domain must hold a whole number of ``dx``."""
    counts = []
    for axis, length in zip(AXES, domain.size):
        length = float(length)
        n = int(round(length / dx))
        if abs(n * dx - length) > 1e-6 * length:
            good = _suggest_dx(domain, dx, length)
            hint = (f"choose dx = {good:.6g} (it divides every side, with at least "
                    f"{MIN_PARTICLES_ACROSS} particles on each)" if good is not None else
                    f"choose a dx that divides every side ({axis}: dx = "
                    f"{length / max(n, 1):.6g}, n = {max(n, 1)})")
            raise ValueError(f"dx = {dx:.6g} does not divide the domain's {axis}-length "
                             f"{length:.6g}: {hint}")
        counts.append(n)
    return tuple(counts)


def _grid(ranges):
    """Integer lattice indices (m, dim) over the half-open ``ranges``, x fastest."""
    axes = [np.arange(a, b) for a, b in ranges]
    mesh = np.meshgrid(*axes[::-1], indexing="ij")
    return np.column_stack([m.ravel() for m in mesh[::-1]])


def lattice(domain: Box, dx: float) -> np.ndarray:
    """Cell-centred cubic lattice filling ``domain``: points at ``origin + (i + 1/2) dx``
    (x varies fastest, then y, then z)."""
    counts = lattice_counts(domain, dx)
    idx = _grid([(0, n) for n in counts])
    return domain.lo + (idx + 0.5) * dx


def wall_layers(h: float, dx: float) -> int:
    """Number of dummy layers that fill the ``2h`` support next to a wall."""
    return int(math.ceil(2.0 * h / dx - 1e-9))


def wall_particles(domain: Box, dx: float, n_layers: int, wall_sides: set[str]):
    """Dummy particles beyond each side in ``wall_sides`` (edges and corners where walls
    meet).

    Returns positions (m, dim) and for each particle the index in :data:`SIDES` of the
    side it lies deepest behind (ties in :data:`SIDES` order).
    """
    counts = lattice_counts(domain, dx)
    dim = len(counts)
    sides = sides_for(dim)
    has = {s: (s in wall_sides) for s in sides}
    ranges = []
    for k, n in enumerate(counts):
        lo_s, hi_s = sides[2 * k], sides[2 * k + 1]
        ranges.append((-n_layers if has[lo_s] else 0, n + n_layers if has[hi_s] else n))
    idx = _grid(ranges)
    outside = np.zeros(idx.shape[0], dtype=bool)
    for k, n in enumerate(counts):
        outside |= (idx[:, k] < 0) | (idx[:, k] >= n)
    idx = idx[outside]
    depth = np.empty((idx.shape[0], len(sides)))
    for k, n in enumerate(counts):
        depth[:, 2 * k] = -idx[:, k]                # low side: layers below 0
        depth[:, 2 * k + 1] = idx[:, k] - (n - 1)   # high side
    for k, s in enumerate(sides):
        if not has[s]:
            depth[:, k] = -np.inf
    side_index = np.argmax(depth, axis=1)
    x = domain.lo + (idx + 0.5) * dx
    return x, side_index
