"""Colour function, interface normals, curvature and the CSF force (paper eq. 12-13); the
colour, its gradient and the curvature's spreading are the public operators."""

from __future__ import annotations

import math

import numba as nb


@nb.njit(parallel=True, cache=True)
def unit_normals(grad, n_fluid, eps, normal, valid):
    """Unit normals ``grad C / |grad C|`` where ``|grad C| > eps``; ``valid`` marks them."""
    for i in nb.prange(n_fluid):
        ax = grad[i, 0]
        ay = grad[i, 1]
        m = math.sqrt(ax * ax + ay * ay)
        if m > eps:
            normal[i, 0] = ax / m
            normal[i, 1] = ay / m
            valid[i] = 1
        else:
            normal[i, 0] = 0.0
            normal[i, 1] = 0.0
            valid[i] = 0


@nb.njit(parallel=True, cache=True)
def curvature(offsets, j, rx, ry, f, vol, normal, valid, n_fluid, kappa):
    """``kappa = -div n`` from neighbours with reliable normals only.

    The divergence is corrected with the moment matrix of those neighbours, so it is exact
    for a linear normal field even where the band of valid normals truncates the support
    (Morris 2000 restricts the sum the same way).
    """
    n = offsets.shape[0] - 1
    for i in nb.prange(n):
        if valid[i] == 0:
            kappa[i] = 0.0
            continue
        gxx = 0.0
        gxy = 0.0
        gyx = 0.0
        gyy = 0.0
        mxx = 0.0
        mxy = 0.0
        myy = 0.0
        nix = normal[i, 0]
        niy = normal[i, 1]
        for k in range(offsets[i], offsets[i + 1]):
            jj = j[k]
            if jj >= n_fluid or valid[jj] == 0:
                continue
            c = vol[jj] * f[k]
            du = c * (normal[jj, 0] - nix)
            dv = c * (normal[jj, 1] - niy)
            gxx += du * rx[k]
            gxy += du * ry[k]
            gyx += dv * rx[k]
            gyy += dv * ry[k]
            mxx -= c * rx[k] * rx[k]
            mxy -= c * rx[k] * ry[k]
            myy -= c * ry[k] * ry[k]
        det = mxx * myy - mxy * mxy
        if det <= 1e-6 * (mxx + myy) ** 2 or det == 0.0:
            # too few aligned neighbours for a tensor: isotropic normalisation
            tr = mxx + myy
            kappa[i] = -(gxx + gyy) * 2.0 / tr if tr > 0.0 else 0.0
            continue
        inv = 1.0 / det
        b00 = myy * inv
        b01 = -mxy * inv
        b11 = mxx * inv
        kappa[i] = -(gxx * b00 + gxy * b01 + gyx * b01 + gyy * b11)


@nb.njit(parallel=True, cache=True)
def normal_weights(grad, valid, n_fluid, out):
    """``|grad C|`` where the normal is reliable, 0 elsewhere: the weights of the
    curvature's spreading over the band (a Shepard interpolation of the reliable values).

    Particles in the fringe of the band, whose own normal is unreliable, then still carry
    their share of the force, so the integrated CSF force across the interface is the full
    ``gamma kappa``; the weighting also damps the fringe's curvature noise.
    """
    for i in nb.prange(n_fluid):
        out[i] = math.sqrt(grad[i, 0] ** 2 + grad[i, 1] ** 2) if valid[i] != 0 else 0.0


@nb.njit(parallel=True, cache=True)
def csf_acceleration(gamma, kappa, grad, rho_ref, n_query, acc):
    """``acc_i += gamma kappa_i grad C_i / rho_ref`` (eq. 12 with delta_s n = grad C)."""
    for i in nb.prange(n_query):
        s = gamma * kappa[i] / rho_ref[i]
        acc[i, 0] += s * grad[i, 0]
        acc[i, 1] += s * grad[i, 1]
