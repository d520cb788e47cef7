"""Cubic spline kernel of the paper (eq. 6) in two or three dimensions.

``W(r, h) = A_d * w(q)`` with ``q = r / h`` and

* ``w = 2/3 - q^2 + q^3 / 2``  for ``0 <= q < 1``
* ``w = (2 - q)^3 / 6``        for ``1 <= q < 2``
* ``w = 0``                    for ``q >= 2``

The normalisation ``A_d`` makes ``int W dV = 1`` in ``d`` dimensions: ``A_2 = 15 / (7 pi
h^2)`` (the paper's), ``A_3 = 3 / (2 pi h^3)``. (With ``int_0^1 w q^(d-1) dq +
int_1^2 w q^(d-1) dq`` = 7/40 in 2D and 1/6 in 3D, times the sphere's surface ``2 pi`` or
``4 pi``: ``A_2 = 1 / (2 pi 7/40 h^2)``, ``A_3 = 1 / (4 pi / 6 h^3)``.)

The smoothing length is ``h = 1.6 dx`` (``H_FACTOR``) in every dimension, the support
radius ``2 h``. Besides ``W`` the solver needs ``F(r) = (dW/dr) / r`` (so that
``grad_i W_ij = F_ij r_ij`` with ``r_ij = x_i - x_j``); both are evaluated branch-free.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

H_FACTOR = 1.6
SUPPORT = 2.0
#: the space dimensions the kernel is normalised for
DIMENSIONS = (2, 3)


def smoothing_length(dx: float) -> float:
    """The smoothing length ``h = 1.6 dx`` used throughout (paper section 2)."""
    return H_FACTOR * dx


def normalisation(h: float, dim: int = 2) -> float:
    """``A_d``: ``15 / (7 pi h^2)`` in 2D, ``3 / (2 pi h^3)`` in 3D."""
    if dim == 2:
        return 15.0 / (7.0 * math.pi * h * h)
    if dim == 3:
        return 3.0 / (2.0 * math.pi * h * h * h)
    raise ValueError(f"kernel: dim must be 2 or 3, got {dim!r}")


@nb.njit(cache=True, inline="always")
def w_and_f_scaled(r, h, a):
    """``(W, F)`` at distance ``r`` with the normalisation ``a`` (:func:`normalisation`)."""
    q = r / h
    t = max(2.0 - q, 0.0)          # (2 - q)+, zero outside the support
    s = max(1.0 - q, 0.0)          # (1 - q)+, zero beyond q = 1
    # (2-q)^3/6 - 4 (1-q)^3/6 equals 2/3 - q^2 + q^3/2 on [0, 1).
    w = a * (t * t * t - 4.0 * s * s * s) / 6.0
    # derivative: -(2-q)^2/2 + 2 (1-q)^2, divided by h for d/dr
    dwdr = a * (-0.5 * t * t + 2.0 * s * s) / h
    # F = dW/dr / r; dW/dr ~ -2 a q / h near 0 so F tends to -2a/h^2 (finite)
    f = dwdr / r if r > 1e-12 * h else -2.0 * a / (h * h)
    return w, f


@nb.njit(cache=True, inline="always")
def w_and_f(r, h):
    """Return the 2D ``(W, F)`` at distance ``r`` with ``F = (dW/dr)/r``; zero beyond
    ``2h``."""
    return w_and_f_scaled(r, h, 15.0 / (7.0 * math.pi * h * h))


@nb.njit(cache=True)
def _kernel_values(r, h, a):
    n = r.shape[0]
    w = np.empty(n)
    f = np.empty(n)
    for k in range(n):
        w[k], f[k] = w_and_f_scaled(r[k], h, a)
    return w, f


def kernel_values(r, h, dim=2):
    """Vectorised ``W`` and ``F`` for an array of distances (used in tests and setup)."""
    return _kernel_values(np.asarray(r, dtype=float), float(h), normalisation(h, dim))


def w0(h: float, dim: int = 2) -> float:
    """Kernel value at zero distance, ``A_d * 2/3``; the self term of number density."""
    return normalisation(h, dim) * 2.0 / 3.0
