"""Shapes for domains and fluid regions, the particle lattice, and wall layers."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

SIDES = ("left", "right", "bottom", "top")
#: side name -> (axis, +1 for the high end / -1 for the low end)
SIDE_AXIS = {"left": (0, -1), "right": (0, 1), "bottom": (1, -1), "top": (1, 1)}


class Shape:
    """A region of the plane; combine with ``~a`` (complement), ``a | b`` and ``a & b``."""

    def contains(self, x: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def bounds(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Axis-aligned bounding box ``(lo, hi)``, or None when unbounded."""
        return None

    def __invert__(self) -> Shape:
        return _Not(self)

    def __or__(self, other: Shape) -> Shape:
        return _Union(self, other)

    def __and__(self, other: Shape) -> Shape:
        return _Intersection(self, other)


@dataclass(frozen=True)
class Box(Shape):
    """Axis-aligned rectangle ``width x height`` with its lower-left corner at ``origin``."""

    width: float
    height: float
    origin: tuple = (0.0, 0.0)

    def __post_init__(self):
        for name in ("width", "height"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"Box {name} must be a positive finite number, got {v!r}")

    @property
    def lo(self) -> np.ndarray:
        return np.asarray(self.origin, dtype=float)

    @property
    def hi(self) -> np.ndarray:
        return self.lo + np.array([self.width, self.height], dtype=float)

    def contains(self, x):
        return np.all((x >= self.lo) & (x <= self.hi), axis=1)

    def bounds(self):
        return self.lo, self.hi


@dataclass(frozen=True)
class Circle(Shape):
    """Disc of ``radius`` around ``center``."""

    center: tuple
    radius: float

    def __post_init__(self):
        if not (self.radius > 0 and math.isfinite(self.radius)):
            raise ValueError(f"Circle radius must be positive, got {self.radius!r}")

    def contains(self, x):
        c = np.asarray(self.center, dtype=float)
        return np.sum((x - c) ** 2, axis=1) <= self.radius**2

    def bounds(self):
        c = np.asarray(self.center, dtype=float)
        return c - self.radius, c + self.radius


@dataclass(frozen=True)
class Ellipse(Shape):
    """Ellipse with semi-axes ``a`` (along ``angle``) and ``b``; ``angle`` in radians."""

    center: tuple
    a: float
    b: float
    angle: float = 0.0

    def __post_init__(self):
        if not (self.a > 0 and self.b > 0):
            raise ValueError(f"Ellipse semi-axes must be positive, got a={self.a!r}, b={self.b!r}")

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
class _Not(Shape):
    inner: Shape

    def contains(self, x):
        return ~self.inner.contains(x)


@dataclass(frozen=True)
class _Union(Shape):
    a: Shape
    b: Shape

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

    def contains(self, x):
        return self.a.contains(x) & self.b.contains(x)

    def bounds(self):
        ba, bb = self.a.bounds(), self.b.bounds()
        if ba is None or bb is None:
            return ba or bb
        return np.maximum(ba[0], bb[0]), np.minimum(ba[1], bb[1])


def lattice_counts(domain: Box, dx: float) -> tuple[int, int]:
    """Particles along x and y; the domain must hold a whole number of ``dx``."""
    counts = []
    for axis, length in (("x", domain.width), ("y", domain.height)):
        n = int(round(length / dx))
        if abs(n * dx - length) > 1e-6 * length:
            raise ValueError(
                f"dx = {dx:.6g} does not divide the domain's {axis}-length {length:.6g}: "
                f"choose dx = {length / max(n, 1):.6g} (n = {max(n, 1)})")
        counts.append(n)
    return counts[0], counts[1]


def lattice(domain: Box, dx: float) -> np.ndarray:
    """Cell-centred square lattice filling ``domain``: points at ``origin + (i + 1/2) dx``."""
    nx, ny = lattice_counts(domain, dx)
    ix, iy = np.meshgrid(np.arange(nx), np.arange(ny), indexing="xy")
    x = domain.lo[0] + (ix.ravel() + 0.5) * dx
    y = domain.lo[1] + (iy.ravel() + 0.5) * dx
    return np.column_stack([x, y])


def wall_layers(h: float, dx: float) -> int:
    """Number of dummy layers that fill the ``2h`` support next to a wall."""
    return int(math.ceil(2.0 * h / dx - 1e-9))


def wall_particles(domain: Box, dx: float, n_layers: int, wall_sides: set[str]):
    """Dummy particles beyond each side in ``wall_sides`` (corners where two walls meet).

    Returns positions (m, 2) and for each particle the side it belongs to (its deepest one).
    """
    nx, ny = lattice_counts(domain, dx)
    lo = domain.lo
    has = {s: (s in wall_sides) for s in SIDES}
    ix_lo = -n_layers if has["left"] else 0
    ix_hi = nx + n_layers if has["right"] else nx
    iy_lo = -n_layers if has["bottom"] else 0
    iy_hi = ny + n_layers if has["top"] else ny
    ix, iy = np.meshgrid(np.arange(ix_lo, ix_hi), np.arange(iy_lo, iy_hi), indexing="xy")
    ix, iy = ix.ravel(), iy.ravel()
    outside = (ix < 0) | (ix >= nx) | (iy < 0) | (iy >= ny)
    ix, iy = ix[outside], iy[outside]
    depth = np.column_stack([
        -ix,                # left: layers below 0
        ix - (nx - 1),      # right
        -iy,                # bottom
        iy - (ny - 1),      # top
    ]).astype(float)
    for k, s in enumerate(SIDES):
        if not has[s]:
            depth[:, k] = -np.inf
    side_index = np.argmax(depth, axis=1)
    x = np.column_stack([lo[0] + (ix + 0.5) * dx, lo[1] + (iy + 0.5) * dx])
    return x, side_index
