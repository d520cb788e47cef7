"""Interface diagnostics on particle data (arrays in, numbers out; no plugin needed).

All functions take fluid-particle arrays: positions ``x`` (n, 2), volumes ``vol``, a
boolean mask ``inside`` of the dispersed phase (drop/bubble) or its colour ``C``.
"""

from __future__ import annotations

import numpy as np


def area(vol, inside) -> float:
    """Area of the dispersed phase: sum of its particles' volumes (m2 per unit depth)."""
    return float(vol[inside].sum())


def colour_area(vol, colour) -> float:
    """Area from the smoothed colour function: ``sum_i V_i C_i``."""
    return float((vol * colour).sum())


def centroid(x, vol, inside) -> np.ndarray:
    w = vol[inside]
    return (x[inside] * w[:, None]).sum(axis=0) / w.sum()


def axes(x, vol, inside, period=None):
    """Major and minor diameters ``(A, B)`` and the major-axis angle (rad, from +x).

    From the second moments of the phase's particles: an ellipse of semi-axes ``a >= b``
    has moment eigenvalues ``a^2/4`` and ``b^2/4`` (area-weighted), so ``A = 4 sqrt(l1)``.
    """
    c = centroid(x, vol, inside)
    d = x[inside] - c
    w = vol[inside]
    m = np.einsum("i,ij,ik->jk", w, d, d) / w.sum()
    evals, evecs = np.linalg.eigh(m)
    lmin, lmax = max(evals[0], 0.0), max(evals[1], 0.0)
    major = evecs[:, 1]
    ang = float(np.arctan2(major[1], major[0]))
    if ang > np.pi / 2:
        ang -= np.pi
    elif ang <= -np.pi / 2:
        ang += np.pi
    return 4.0 * np.sqrt(lmax), 4.0 * np.sqrt(lmin), ang


def deformation(a, b) -> float:
    """``D = (A - B) / (A + B)`` (paper eq. 31 and 33)."""
    return float((a - b) / (a + b)) if a + b > 0 else 0.0


def pressure_jump(x, p, vol, inside, radius, band):
    """Mean pressure inside minus outside a drop of ``radius``, both sampled at least
    ``band`` away from the circle ``|x - centroid| = radius`` (volume-weighted means).

    Returns ``(dp, p_in, p_out)``; NaN where a region holds no particle.
    """
    c = centroid(x, vol, inside)
    r = np.hypot(x[:, 0] - c[0], x[:, 1] - c[1])
    sel_in = r < radius - band
    sel_out = r > radius + band
    if not np.any(sel_in) or not np.any(sel_out):
        return float("nan"), float("nan"), float("nan")
    pin = float((p[sel_in] * vol[sel_in]).sum() / vol[sel_in].sum())
    pout = float((p[sel_out] * vol[sel_out]).sum() / vol[sel_out].sum())
    return pin - pout, pin, pout


def capillary_number(mu, vmax, gamma) -> float:
    """Spurious-current measure ``Ca = mu |v|max / gamma``."""
    return float(mu * vmax / gamma) if gamma > 0 else float("nan")


def boundary_radius_spread(x, inside, center, sectors=36) -> float:
    """Coefficient of variation of the drop's outline radius ``R(theta)``: in each of
    ``sectors`` angular sectors around ``center`` the outermost particle of the phase.
    About ``dx / (2 r)`` for a lattice circle; 0.11 for a square."""
    d = x[inside] - center
    if d.shape[0] < sectors:
        return float("nan")
    r = np.hypot(d[:, 0], d[:, 1])
    k = ((np.arctan2(d[:, 1], d[:, 0]) + np.pi) / (2 * np.pi) * sectors).astype(int) % sectors
    rmax = np.zeros(sectors)
    np.maximum.at(rmax, k, r)
    rmax = rmax[rmax > 0]
    return float(rmax.std() / rmax.mean())
