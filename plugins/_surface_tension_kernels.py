"""Colour function, interface normals, curvature and the CSF force (paper eq. 12-13); the
colour, its gradient and the curvature's spreading are the public operators.

Vectors are ``(n, dim)``, 2D or 3D; the pair kernel :func:`curvature` specialises on the
type of ``rz`` as the core's do (:mod:`sphframe.pairs`: a 1D array of z separations in 3D,
``NO_Z`` in 2D)."""

from __future__ import annotations

import functools
import math

import numba as nb
import numpy as np


@nb.njit(parallel=True, cache=True)
def unit_normals(grad, n_fluid, eps, normal, valid):
    """Unit normals ``grad C / |grad C|`` where ``|grad C| > eps``; ``valid`` marks them."""
    dim = grad.shape[1]
    for i in nb.prange(n_fluid):
        ax = grad[i, 0]
        ay = grad[i, 1]
        m2 = ax * ax + ay * ay
        if dim == 3:
            m2 += grad[i, 2] * grad[i, 2]
        m = math.sqrt(m2)
        if m > eps:
            for k in range(dim):
                normal[i, k] = grad[i, k] / m
            valid[i] = 1
        else:
            for k in range(dim):
                normal[i, k] = 0.0
            valid[i] = 0


@nb.njit(parallel=True, cache=True)
def _curvature3(offsets, j, rx, ry, rz, f, vol, normal, valid, n_fluid, kappa):
    """:func:`curvature` in 3D: ``-sum_ab B_ab G_ab`` with ``G_ab = sum_j V_j F_ij
    (n_ja - n_ia) r_b`` and ``B`` the inverse of the valid neighbours' 3x3 moment matrix
    (the isotropic ``3 / tr M`` where it is near singular)."""
    n = offsets.shape[0] - 1
    for i in nb.prange(n):
        if valid[i] == 0:
            kappa[i] = 0.0
            continue
        gxx = gxy = gxz = gyx = gyy = gyz = gzx = gzy = gzz = 0.0
        mxx = mxy = mxz = myy = myz = mzz = 0.0
        nix = normal[i, 0]
        niy = normal[i, 1]
        niz = normal[i, 2]
        for k in range(offsets[i], offsets[i + 1]):
            jj = j[k]
            if jj >= n_fluid or valid[jj] == 0:
                continue
            c = vol[jj] * f[k]
            x = rx[k]
            y = ry[k]
            z = rz[k]
            du = c * (normal[jj, 0] - nix)
            dv = c * (normal[jj, 1] - niy)
            dw = c * (normal[jj, 2] - niz)
            gxx += du * x
            gxy += du * y
            gxz += du * z
            gyx += dv * x
            gyy += dv * y
            gyz += dv * z
            gzx += dw * x
            gzy += dw * y
            gzz += dw * z
            mxx -= c * x * x
            mxy -= c * x * y
            mxz -= c * x * z
            myy -= c * y * y
            myz -= c * y * z
            mzz -= c * z * z
        c00 = myy * mzz - myz * myz
        c01 = mxz * myz - mxy * mzz
        c02 = mxy * myz - mxz * myy
        det = mxx * c00 + mxy * c01 + mxz * c02
        tr = mxx + myy + mzz
        if tr <= 0.0 or det <= 1e-6 * tr * tr * tr:
            # too few aligned neighbours for a tensor: isotropic normalisation
            kappa[i] = -(gxx + gyy + gzz) * 3.0 / tr if tr > 0.0 else 0.0
            continue
        inv = 1.0 / det
        c11 = mxx * mzz - mxz * mxz
        c12 = mxy * mxz - mxx * myz
        c22 = mxx * myy - mxy * mxy
        kappa[i] = -inv * (gxx * c00 + gyy * c11 + gzz * c22 + (gxy + gyx) * c01
                           + (gxz + gzx) * c02 + (gyz + gzy) * c12)


@nb.njit(cache=True)
def curvature(offsets, j, rx, ry, rz, f, vol, normal, valid, n_fluid, kappa):
    """``kappa = -div n`` from neighbours with reliable normals only.

    The divergence is corrected with the moment matrix of those neighbours, so it is exact
    for a linear normal field even where the band of valid normals truncates the support
    (Morris 2000 restricts the sum the same way). In 3D (``rz`` given) the moments and the
    gradient are 3x3; ``-div n`` is the sum of the two principal curvatures. (A dispatcher:
    each dimension's loop is a parallel kernel of its own, so that numba's 3D version has
    a parallel loop to run.)
    """
    if rz.ndim == 1:
        _curvature3(offsets, j, rx, ry, rz, f, vol, normal, valid, n_fluid, kappa)
    else:
        _curvature2(offsets, j, rx, ry, f, vol, normal, valid, n_fluid, kappa)


@nb.njit(parallel=True, cache=True)
def _curvature2(offsets, j, rx, ry, f, vol, normal, valid, n_fluid, kappa):
    """:func:`curvature` in 2D."""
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
def curvature_at_interface(offsets, j, w, w0, kappa, colour, weight, n_fluid, out, fitted):
    """The curvature of the interface (the ``C = 1/2`` level) near each particle: a
    weighted linear fit ``kappa_j ~ a + b (C_j - 1/2)`` over the particle and its fluid
    neighbours with a reliable curvature (weights ``W_ij weight_j``, ``weight`` = ``|grad
    C|`` where the normal is reliable, 0 elsewhere), ``out_i = a``. Across the band each
    level set of C has its own curvature (a sphere's 2 / rho); the fit reads the one of
    the interface, so that every particle of the band carries the same value along a
    normal. Where the colours of the weighted neighbours hardly differ (the fit is
    degenerate) or do not reach both sides of ``C = 1/2`` the weighted mean, and
    ``fitted`` 0 (1 where fitted); 0 where no neighbour has a reliable curvature."""
    for i in nb.prange(n_fluid):
        a = w0 * weight[i]
        u = colour[i] - 0.5
        s0 = a
        s1 = a * u
        s2 = a * u * u
        t0 = a * kappa[i]
        t1 = a * u * kappa[i]
        ulo = u if a > 0.0 else 1.0
        uhi = u if a > 0.0 else -1.0
        for k in range(offsets[i], offsets[i + 1]):
            jj = j[k]
            if jj >= n_fluid:
                continue
            a = w[k] * weight[jj]
            if a == 0.0:
                continue
            u = colour[jj] - 0.5
            s0 += a
            s1 += a * u
            s2 += a * u * u
            t0 += a * kappa[jj]
            t1 += a * u * kappa[jj]
            ulo = min(ulo, u)
            uhi = max(uhi, u)
        if s0 <= 0.0:
            out[i] = 0.0
            continue
        det = s0 * s2 - s1 * s1
        if not (ulo < 0.0 < uhi) or det <= 1e-3 * s0 * s2:
            out[i] = t0 / s0
            fitted[i] = 0
        else:
            out[i] = (t0 * s2 - t1 * s1) / det
            fitted[i] = 1


@nb.njit(parallel=True, cache=True)
def extend_fitted(offsets, j, w, kappa_fit, fitted, n_fluid, out):
    """A particle whose neighbourhood does not reach the interface (``fitted`` 0) takes
    the kernel-weighted mean of its fitted neighbours' interface curvature, if it has
    any; ``out`` is a copy of ``kappa_fit`` elsewhere."""
    for i in nb.prange(n_fluid):
        if fitted[i] == 1:
            out[i] = kappa_fit[i]
            continue
        num = 0.0
        den = 0.0
        for k in range(offsets[i], offsets[i + 1]):
            jj = j[k]
            if jj < n_fluid and fitted[jj] == 1:
                num += w[k] * kappa_fit[jj]
                den += w[k]
        out[i] = num / den if den > 0.0 else kappa_fit[i]


@nb.njit(parallel=True, cache=True)
def normal_weights(grad, valid, n_fluid, out):
    """``|grad C|`` where the normal is reliable, 0 elsewhere: the weights of the
    curvature's spreading over the band (a Shepard interpolation of the reliable values).

    Particles in the fringe of the band, whose own normal is unreliable, then still carry
    their share of the force, so the integrated CSF force across the interface is the full
    ``gamma kappa``; the weighting also damps the fringe's curvature noise.
    """
    three = grad.shape[1] == 3
    for i in nb.prange(n_fluid):
        if valid[i] == 0:
            out[i] = 0.0
            continue
        m2 = grad[i, 0] ** 2 + grad[i, 1] ** 2
        if three:
            m2 += grad[i, 2] ** 2
        out[i] = math.sqrt(m2)


@nb.njit(parallel=True, cache=True)
def csf_acceleration(gamma, kappa, grad, rho_ref, n_query, acc):
    """``acc_i += gamma kappa_i grad C_i / rho_ref`` (eq. 12 with delta_s n = grad C)."""
    for i in nb.prange(n_query):
        s = gamma * kappa[i] / rho_ref[i]
        for k in range(acc.shape[1]):
            acc[i, k] += s * grad[i, k]


def _trapezoids(f, x):
    """The trapezoid rule's area of each interval of ``x`` under ``f`` (along ``f``'s last
    axis; written out because ``np.trapezoid`` needs numpy 2)."""
    return 0.5 * (f[..., 1:] + f[..., :-1]) * np.diff(x)


@functools.lru_cache(maxsize=8)
def planar_depth_table(dim, n=2001):
    """The depth below a planar interface, in units of ``h``, as a function of the
    smoothed colour: ``u[k]`` for ``C - 1/2 = 0.5 k / (n - 1)``.

    Across a planar interface on a continuum the Shepard colour at depth ``t`` (measured
    into the dispersed fluid) is ``C(t) = 1/2 + int_0^t W1``, with ``W1`` the kernel
    integrated over the ``dim - 1`` directions along the interface; the table inverts
    that profile (``u`` rises from 0 at ``C = 1/2`` to the support's 2 at ``C = 1``).
    It depends on the dimension only (depths are in units of ``h``), so it is computed
    once per ``(dim, n)`` and shared, read-only."""
    from sphframe.kernel import SUPPORT, kernel_values
    x = np.linspace(0.0, SUPPORT, 4001)                # depth / h, h = 1
    if dim == 2:                                       # W1(x) = 2 int_0^inf W(sqrt(x^2+y^2)) dy
        y = np.linspace(0.0, SUPPORT, 4001)
        r = np.sqrt(x[:, None] ** 2 + y[None, :] ** 2)
        w = kernel_values(r.ravel(), 1.0, 2)[0].reshape(r.shape)
        w1 = 2.0 * _trapezoids(w, y).sum(axis=1)
    else:                                              # W1(x) = 2 pi int_|x|^2 W(r) r dr
        r = np.linspace(0.0, SUPPORT, 4001)
        wr = kernel_values(r, 1.0, 3)[0] * r
        cum = np.concatenate(([0.0], np.cumsum(_trapezoids(wr, r))))
        w1 = 2.0 * np.pi * (cum[-1] - np.interp(x, r, cum))
    prof = np.concatenate(([0.0], np.cumsum(_trapezoids(w1, x))))
    prof *= 0.5 / prof[-1]                             # C - 1/2, exactly 1/2 at the support
    table = np.interp(np.linspace(0.0, 0.5, n), prof, x)
    table.setflags(write=False)
    return table


@nb.njit(parallel=True, cache=True)
def curvature_to_interface(kappa, valid, colour, depth, h, dim, limit, n_fluid):
    """Carry each reliable curvature along its normal to the interface, the ``C = 1/2``
    level: ``kappa_0 = kappa / (1 + kappa t / (dim - 1))`` with ``t`` the particle's depth
    below the interface read from its colour (``depth``: :func:`planar_depth_table`, in
    units of ``h``; negative outside the dispersed fluid). A sphere's level sets at depth
    ``t`` have ``kappa = 2 / (r - t)``, so this returns ``2 / r`` on every one of them (a
    cylinder's the same with ``dim - 1 = 1``). ``|kappa t / (dim - 1)|`` is capped at
    ``limit`` where a level set's radius is comparable with its depth."""
    m = depth.shape[0] - 1
    d1 = dim - 1.0
    for i in nb.prange(n_fluid):
        if valid[i] == 0:
            continue
        u = colour[i] - 0.5
        s = 1.0 if u >= 0.0 else -1.0
        a = min(abs(u), 0.5) * 2.0 * m
        k0 = min(int(a), m - 1)
        fr = a - k0
        t = s * h * (depth[k0] + fr * (depth[k0 + 1] - depth[k0]))
        x = kappa[i] * t / d1
        x = min(max(x, -limit), limit)
        kappa[i] = kappa[i] / (1.0 + x)
