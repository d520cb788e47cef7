"""Cubic spline kernel of the paper (eq. 6) in two dimensions.

``W(r, h) = A * w(q)`` with ``q = r / h``, ``A = 15 / (7 pi h^2)`` and

* ``w = 2/3 - q^2 + q^3 / 2``  for ``0 <= q < 1``
* ``w = (2 - q)^3 / 6``        for ``1 <= q < 2``
* ``w = 0``                    for ``q >= 2``

The smoothing length is ``h = 1.6 dx`` (``H_FACTOR``), the support radius ``2 h``.
Besides ``W`` the solver needs ``F(r) = (dW/dr) / r`` (so that ``grad_i W_ij = F_ij r_ij``
with ``r_ij = x_i - x_j``); both are evaluated branch-free.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

H_FACTOR = 1.6
SUPPORT = 2.0


def smoothing_length(dx: float) -> float:
    """The smoothing length ``h = 1.6 dx`` used throughout (paper section 2)."""
    return H_FACTOR * dx


@nb.njit(cache=True, inline="always")
def w_and_f(r, h):
    """Return ``(W, F)`` at distance ``r`` with ``F = (dW/dr)/r``; zero beyond ``2h``."""
    a = 15.0 / (7.0 * math.pi * h * h)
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


@nb.njit(cache=True)
def kernel_values(r, h):
    """Vectorised ``W`` and ``F`` for an array of distances (used in tests and setup)."""
    n = r.shape[0]
    w = np.empty(n)
    f = np.empty(n)
    for k in range(n):
        w[k], f[k] = w_and_f(r[k], h)
    return w, f


def w0(h: float) -> float:
    """Kernel value at zero distance, ``A * 2/3``; the self term of number density."""
    return 15.0 / (7.0 * math.pi * h * h) * 2.0 / 3.0
