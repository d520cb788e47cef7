"""The numba pair loops behind :mod:`sphframe.operators`: one kernel per operator.

Every kernel walks the CSR neighbour lists of :mod:`sphframe.neighbours` over whole arrays
(``offsets``, ``j``; per pair ``rx``, ``ry``, ``rz``, ``w``, ``f``). Conventions: ``r_ij = x_i -
x_j``, ``grad_i W_ij = F_ij r_ij`` with ``F = (dW/dr)/r < 0``, particle volume
``V_j = 1/psi_j``; only the fluid particles ``i < n_query`` are rows; a neighbour
``j >= n_fluid`` is a boundary (wall) particle. Fields with components are ``(n, m)``
arrays (``m = 1`` for a scalar, viewed so by the callers); the kernels loop over the
components outside the pair loop, so that each sum stays in a register.

The same kernels serve 2D and 3D, specialised by numba on the type of ``rz``: in 3D it
holds one z separation per pair (a 1D array), in 2D it is :data:`NO_Z`, an empty *2D*
array. Each kernel tests ``rz.ndim == 1`` (``three``); ``ndim`` is part of the array's
type, so numba compiles one version per dimension and prunes the z terms from the 2D one,
which then executes exactly the arithmetic (and the instructions) of the 2D-only code.

Plugins call the wrappers of :mod:`sphframe.operators`; these kernels are the low-level
layer (tests reach them directly with their own clouds).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from .boundary import DIRICHLET, DROP, NEUMANN, SLIP
from .kernel import SUPPORT, w_and_f_scaled

#: pair means of :func:`pair_mean` (see there)
HARMONIC, ARITHMETIC, PATH, PATH_INVERSE, DEFINED = 0, 1, 2, 3, 4
#: row normalisations of :func:`laplacian`: the pressure equation's plain pair sum
#: ``2 sum``; ``2d / tr a_i`` (exact for ``|x|^2`` on any neighbourhood); eq. 9's
#: ``4d / (d + tr a_i)`` (``8 / (2 + tr a_i)`` in 2D; see :func:`row_factor`)
NORM_PAIR, NORM_TRACE, NORM_EQ9 = 0, 1, 2


@nb.njit(cache=True, inline="always")
def row_factor(norm, tr_a, dim):
    """The factor ``g_i`` that turns ``S_i = sum_j V_j F_ij (u_i - u_j)`` into the
    Laplacian in ``dim`` dimensions, for the moment trace ``tr_a = tr a_i``.

    Derivation. With ``r = r_ij = x_i - x_j``, Taylor's expansion about ``x_i`` gives
    ``u_i - u_j = r . grad u - (1/2) r r : H`` (``H`` the Hessian), so

        S_i = m_i . grad u + (1/2) a_i : H,   a_i = -sum_j V_j F_ij r r,
        m_i = sum_j V_j F_ij r

    (the first moment ``m_i`` vanishes on a symmetric support). On a full support in
    the continuum ``a_i`` is the identity in any dimension: ``int -F r_k r_l dV =
    delta_kl / d int -W'(r) r dV = delta_kl / d (d int W dV) = delta_kl`` (integration
    by parts, ``int W = 1``), so ``tr a = d`` and ``S = lap u / 2``: the plain pair sum
    needs ``g = 2`` whatever the dimension (:data:`NORM_PAIR`).

    On a truncated or irregular support take ``a_i`` as isotropic with its own trace,
    ``a_i ~ (tr a_i / d) I``: then ``S = (tr a_i / (2 d)) lap u`` and ``g = 2 d / tr a_i``
    (:data:`NORM_TRACE`; ``4 / tr a`` in 2D), exact for ``|x|^2`` on any support.

    Eq. 9 of the paper, ``lap u (2 + a^kk) = 8 S`` in 2D, corrects by half as much: it
    replaces the ratio ``tr a / d`` by its mean with the continuum's 1,
    ``(1 + tr a / d) / 2``, i.e. ``g = 2 / ((1 + tr a / d) / 2) = 4 d / (d + tr a)``. The
    two constants follow from two conditions: ``g = 2`` at ``tr a = d`` (consistency on a
    full support: ``alpha + d = beta / 2`` for ``g = beta / (alpha + tr a)``) and the
    2D form's sensitivity to the trace, ``d ln(g tr a) / d tr a = 1 / (2 tr a)`` at ``tr
    a = d`` (half that of the plain sum: ``beta = 4 alpha``); hence ``alpha = d``,
    ``beta = 4 d``: ``(2 +, 8)`` in 2D, ``(3 +, 12)`` in 3D (:data:`NORM_EQ9`). Eq. 8
    (vectors) carries the same constants per component.
    """
    if norm == NORM_TRACE:
        return 2.0 * dim / tr_a
    if norm == NORM_EQ9:
        return 4.0 * dim / (dim + tr_a)
    return 2.0


@nb.njit(parallel=True, cache=True)
def number_density(offsets, j, w, w0, psi):
    """``psi_i = W(0) + sum_j W_ij`` for the query particles."""
    n = offsets.shape[0] - 1
    for i in nb.prange(n):
        s = w0
        for k in range(offsets[i], offsets[i + 1]):
            s += w[k]
        psi[i] = s


@nb.njit(cache=True, inline="always")
def _inv2(a, b, c, d):
    det = a * d - b * c
    if abs(det) < 1e-12:
        # degenerate neighbourhood (isolated particle): fall back to no correction
        return 1.0, 0.0, 0.0, 1.0
    inv = 1.0 / det
    return d * inv, -b * inv, -c * inv, a * inv


@nb.njit(cache=True, inline="always")
def _put_inv2(out, i, axx, axy, ayy):
    """``out[i]`` = the inverse of the symmetric moment matrix ``[[axx, axy], [axy, ayy]]``."""
    b00, b01, b10, b11 = _inv2(axx, axy, axy, ayy)
    out[i, 0, 0] = b00
    out[i, 0, 1] = b01
    out[i, 1, 0] = b10
    out[i, 1, 1] = b11


@nb.njit(cache=True, inline="always")
def _put_inv3(out, i, axx, axy, axz, ayy, ayz, azz):
    """``out[i]`` = the inverse of the symmetric 3x3 moment matrix (the identity when it is
    singular: an isolated particle gets no correction)."""
    c00 = ayy * azz - ayz * ayz
    c01 = axz * ayz - axy * azz
    c02 = axy * ayz - axz * ayy
    det = axx * c00 + axy * c01 + axz * c02
    if abs(det) < 1e-12:
        for a in range(3):
            for b in range(3):
                out[i, a, b] = 1.0 if a == b else 0.0
        return
    inv = 1.0 / det
    c11 = axx * azz - axz * axz
    c12 = axy * axz - axx * ayz
    c22 = axx * ayy - axy * axy
    out[i, 0, 0] = c00 * inv
    out[i, 0, 1] = c01 * inv
    out[i, 0, 2] = c02 * inv
    out[i, 1, 0] = c01 * inv
    out[i, 1, 1] = c11 * inv
    out[i, 1, 2] = c12 * inv
    out[i, 2, 0] = c02 * inv
    out[i, 2, 1] = c12 * inv
    out[i, 2, 2] = c22 * inv


@nb.njit(parallel=True, cache=True)
def correction(offsets, j, rx, ry, rz, f, vol, n_fluid, b_all, b_fluid, tr_all, want_all,
               want_fluid, want_trace):
    """Inverse moment matrices ``B = (-sum_j V_j F_ij r_ij r_ij)^-1`` over all neighbours
    (``b_all``) and over fluid neighbours (``b_fluid``), and ``tr a_i`` of the all-neighbour
    moments (``tr_all``); only the parts asked for (``want_*``) are computed and written.
    3D when ``rz`` holds the pairs' z separations (then the tensors are 3x3), 2D with
    :data:`NO_Z`."""
    n = offsets.shape[0] - 1
    three = rz.ndim == 1
    need_all = want_all or want_trace
    for i in nb.prange(n):
        axx = 0.0
        axy = 0.0
        ayy = 0.0
        fxx = 0.0
        fxy = 0.0
        fyy = 0.0
        axz = 0.0
        ayz = 0.0
        azz = 0.0
        fxz = 0.0
        fyz = 0.0
        fzz = 0.0
        for k in range(offsets[i], offsets[i + 1]):
            jj = j[k]
            c = -vol[jj] * f[k]
            xx = c * rx[k] * rx[k]
            xy = c * rx[k] * ry[k]
            yy = c * ry[k] * ry[k]
            if need_all:
                axx += xx
                axy += xy
                ayy += yy
            if want_fluid and jj < n_fluid:
                fxx += xx
                fxy += xy
                fyy += yy
            if three:
                xz = c * rx[k] * rz[k]
                yz = c * ry[k] * rz[k]
                zz = c * rz[k] * rz[k]
                if need_all:
                    axz += xz
                    ayz += yz
                    azz += zz
                if want_fluid and jj < n_fluid:
                    fxz += xz
                    fyz += yz
                    fzz += zz
        if want_trace:
            tr_all[i] = axx + ayy + azz if three else axx + ayy
        if want_all:
            if three:
                _put_inv3(b_all, i, axx, axy, axz, ayy, ayz, azz)
            else:
                _put_inv2(b_all, i, axx, axy, ayy)
        if want_fluid:
            if three:
                _put_inv3(b_fluid, i, fxx, fxy, fxz, fyy, fyz, fzz)
            else:
                _put_inv2(b_fluid, i, fxx, fxy, fyy)


@nb.njit(parallel=True, cache=True)
def gradient(offsets, j, rx, ry, rz, f, vol, binv, u, n_limit, weight, sign, out):
    """Corrected gradient (eq. 7) of each component of ``u`` (n, m):
    ``out[i, c] = sign B_i sum_j V_j w_ij (u_jc - u_ic) F_ij r_ij`` (``out`` (n_query, m,
    dim)), neighbours ``j >= n_limit`` skipped; ``weight`` is a per-pair factor ``w_ij``
    (length 0: none).

    Pass ``n_limit = n`` (all particles) with the all-neighbour tensor, or
    ``n_limit = n_fluid`` with the fluid-only tensor. With ``sign = -1`` and the pressure
    equation's ``1/rho_ij`` as weight it is the projection's ``-grad p / rho``: the
    pressure, the balanced forces and a plugin's gradient are one operator.
    """
    n = offsets.shape[0] - 1
    m = u.shape[1]
    weighted = weight.shape[0] > 0
    three = rz.ndim == 1
    if m == 2 or m == 3:
        # two or three components (a velocity; a pair of potentials): one pass, the sums
        # in registers (laplace-3d 32^3, three weighted components: 40 -> 24 ms; two: 28 ->
        # 21 ms; Laplace 200 x 200, two: 7.7 -> 5.5 ms)
        _gradient_small(offsets, j, rx, ry, rz, f, vol, binv, u, n_limit, weight, sign, out)
        return
    if m > 3 and three:
        # more in 3D: one pass over the pairs, the sums in ``out`` (1.5x faster for the
        # six stress components than one pass per component; in 2D as fast)
        _gradient_rows(offsets, j, rx, ry, rz, f, vol, binv, u, n_limit, weight, sign, out)
        return
    for i in nb.prange(n):
        for c in range(m):
            gx = 0.0
            gy = 0.0
            gz = 0.0
            ui = u[i, c]
            for k in range(offsets[i], offsets[i + 1]):
                jj = j[k]
                if jj >= n_limit:
                    continue
                q = vol[jj] * (u[jj, c] - ui) * f[k]
                if weighted:
                    q *= weight[k]
                gx += q * rx[k]
                gy += q * ry[k]
                if three:
                    gz += q * rz[k]
            _correct(binv, i, c, gx, gy, gz, sign, three, out)


@nb.njit(cache=True, inline="always")
def _correct(binv, i, c, gx, gy, gz, sign, three, out):
    """``out[i, c] = sign B_i g``."""
    if three:
        for a in range(3):
            out[i, c, a] = sign * (binv[i, a, 0] * gx + binv[i, a, 1] * gy
                                   + binv[i, a, 2] * gz)
    else:
        out[i, c, 0] = sign * (binv[i, 0, 0] * gx + binv[i, 0, 1] * gy)
        out[i, c, 1] = sign * (binv[i, 1, 0] * gx + binv[i, 1, 1] * gy)


@nb.njit(parallel=True, cache=True)
def _gradient_small(offsets, j, rx, ry, rz, f, vol, binv, u, n_limit, weight, sign, out):
    """:func:`gradient` of two or three components in one pass over each row's pairs, the
    sums held in registers. Each component's terms are those of the one-component loop in
    the same order, so the result is the same bit for bit."""
    n = offsets.shape[0] - 1
    m = u.shape[1]
    weighted = weight.shape[0] > 0
    three = rz.ndim == 1
    for i in nb.prange(n):
        ax = 0.0
        ay = 0.0
        az = 0.0
        bx = 0.0
        by = 0.0
        bz = 0.0
        cx = 0.0
        cy = 0.0
        cz = 0.0
        u0 = u[i, 0]
        u1 = u[i, 1]
        u2 = u[i, 2] if m == 3 else 0.0
        for k in range(offsets[i], offsets[i + 1]):
            jj = j[k]
            if jj >= n_limit:
                continue
            vj = vol[jj]
            fk = f[k]
            qa = vj * (u[jj, 0] - u0) * fk
            qb = vj * (u[jj, 1] - u1) * fk
            qc = vj * (u[jj, 2] - u2) * fk if m == 3 else 0.0
            if weighted:
                wk = weight[k]
                qa *= wk
                qb *= wk
                qc *= wk
            x = rx[k]
            y = ry[k]
            ax += qa * x
            ay += qa * y
            bx += qb * x
            by += qb * y
            if m == 3:
                cx += qc * x
                cy += qc * y
            if three:
                z = rz[k]
                az += qa * z
                bz += qb * z
                if m == 3:
                    cz += qc * z
        _correct(binv, i, 0, ax, ay, az, sign, three, out)
        _correct(binv, i, 1, bx, by, bz, sign, three, out)
        if m == 3:
            _correct(binv, i, 2, cx, cy, cz, sign, three, out)


@nb.njit(parallel=True, cache=True)
def _gradient_rows(offsets, j, rx, ry, rz, f, vol, binv, u, n_limit, weight, sign, out):
    """:func:`gradient` of several components in one pass over each row's pairs (the pair
    data read once, not once per component). Each component's sums run over the pairs in
    the same order as the one-component loop, accumulated in ``out[i]``, so the result is
    the same bit for bit."""
    n = offsets.shape[0] - 1
    m = u.shape[1]
    weighted = weight.shape[0] > 0
    three = rz.ndim == 1
    for i in nb.prange(n):
        acc = out[i]
        acc[:, :] = 0.0
        for k in range(offsets[i], offsets[i + 1]):
            jj = j[k]
            if jj >= n_limit:
                continue
            vj = vol[jj]
            fk = f[k]
            wk = weight[k] if weighted else 1.0
            x = rx[k]
            y = ry[k]
            z = rz[k] if three else 0.0
            for c in range(m):
                q = vj * (u[jj, c] - u[i, c]) * fk
                if weighted:
                    q *= wk
                acc[c, 0] += q * x
                acc[c, 1] += q * y
                if three:
                    acc[c, 2] += q * z
        for c in range(m):
            gz = acc[c, 2] if three else 0.0
            _correct(binv, i, c, acc[c, 0], acc[c, 1], gz, sign, three, out)


@nb.njit(cache=True, inline="always")
def wall_distances(x, i, b, normal, offset, floor):
    """``(d_i, d_b)``: the fluid particle's distance to the wall plane of boundary particle
    ``b`` (at least ``floor``) and ``b``'s depth behind it."""
    pi = 0.0
    pb = 0.0
    for a in range(normal.shape[1]):
        pi += normal[b, a] * x[i, a]
        pb += normal[b, a] * x[b, a]
    return max(pi - offset[b], floor), offset[b] - pb


@nb.njit(cache=True, inline="always")
def _slip_near(x, i, sn, so, reach):
    """The Slip planes (rows of ``sn``, ``so``) closer to particle ``i`` than ``reach``:
    ``(count, p0, p1, p2)``, the first three (a box's corner has at most three)."""
    na = 0
    p0 = -1
    p1 = -1
    p2 = -1
    for p in range(sn.shape[0]):
        d = -so[p]
        for a in range(sn.shape[1]):
            d += sn[p, a] * x[i, a]
        if d < reach and na < 3:
            if na == 0:
                p0 = p
            elif na == 1:
                p1 = p
            else:
                p2 = p
            na += 1
    return na, p0, p1, p2


@nb.njit(cache=True, inline="always")
def _slip_plane(mask, p0, p1, p2, t):
    """The ``t``-th plane (0, 1, 2) of the near planes if ``mask`` holds it, else -1."""
    if (mask >> t) & 1 == 0:
        return -1
    return p0 if t == 0 else (p1 if t == 1 else p2)


@nb.njit(cache=True, inline="always")
def _slip_image(x, b, sn, so, mask, p0, p1, p2):
    """The shift ``2 sum_p d_p n_p`` that takes particle ``b`` to its mirror image through
    the near planes of ``mask`` (``d_p``: ``b``'s distance to plane ``p``), or ``ok`` False
    if two of them are parallel (opposite walls: no such image)."""
    sx = 0.0
    sy = 0.0
    sz = 0.0
    three = sn.shape[1] == 3
    for t in range(3):
        p = _slip_plane(mask, p0, p1, p2, t)
        if p < 0:
            continue
        for t2 in range(t):
            q = _slip_plane(mask, p0, p1, p2, t2)
            if q >= 0:
                c = sn[p, 0] * sn[q, 0] + sn[p, 1] * sn[q, 1]
                if three:
                    c += sn[p, 2] * sn[q, 2]
                if abs(c) > 0.5:
                    return 0.0, 0.0, 0.0, False
        d = -so[p]
        for a in range(sn.shape[1]):
            d += sn[p, a] * x[b, a]
        sx += 2.0 * d * sn[p, 0]
        sy += 2.0 * d * sn[p, 1]
        if three:
            sz += 2.0 * d * sn[p, 2]
    return sx, sy, sz, True


@nb.njit(cache=True, inline="always")
def _slip_reflect(a0, a1, a2, sn, sv, mask, p0, p1, p2, moving):
    """The velocity ``(a0, a1, a2)`` reflected through the near planes of ``mask``: each
    plane reverses the normal part relative to its wall's velocity ``sv`` (``moving``
    1.0), or relative to zero (``moving`` 0.0: a flux)."""
    three = sn.shape[1] == 3
    for t in range(3):
        p = _slip_plane(mask, p0, p1, p2, t)
        if p < 0:
            continue
        d = (a0 - moving * sv[p, 0]) * sn[p, 0] + (a1 - moving * sv[p, 1]) * sn[p, 1]
        if three:
            d += (a2 - moving * sv[p, 2]) * sn[p, 2]
        a0 -= 2.0 * d * sn[p, 0]
        a1 -= 2.0 * d * sn[p, 1]
        if three:
            a2 -= 2.0 * d * sn[p, 2]
    return a0, a1, a2


@nb.njit(cache=True, inline="always")
def _slip_beyond(x, b, sn, so, na, p0, p1, p2):
    """Whether particle ``b`` lies behind one of the near Slip planes (its place is then
    the mirror images')."""
    for t in range(na):
        p = p0 if t == 0 else (p1 if t == 1 else p2)
        d = -so[p]
        for a in range(sn.shape[1]):
            d += sn[p, a] * x[b, a]
        if d < 0.0:
            return True
    return False


@nb.njit(cache=True, inline="always")
def _slip_f(rx, ry, rz, sx, sy, sz, r2max, h, ka):
    """``F`` of the pair separation ``r + s`` (0 beyond the support)."""
    ex = rx + sx
    ey = ry + sy
    ez = rz + sz
    r2 = ex * ex + ey * ey + ez * ez
    if r2 >= r2max:
        return 0.0
    return w_and_f_scaled(np.sqrt(r2), h, ka)[1]


@nb.njit(cache=True)
def laplacian(offsets, j, rx, ry, rz, f, vol, x, coef, u, n_fluid, kind, value, normal,
              offset, floor, norm, tr_a, divide, grad, row_coef, out, rate, values, mode):
    """:func:`laplacian_slip` without Slip planes."""
    laplacian_slip(offsets, j, rx, ry, rz, f, vol, x, coef, u, n_fluid, kind, value, normal,
                   offset, floor, norm, tr_a, divide, grad, row_coef, out, rate, values, mode,
                   (np.empty((0, x.shape[1])), np.empty(0), np.empty((0, u.shape[1])),
                    np.empty(0)))


@nb.njit(parallel=True, cache=True)
def laplacian_slip(offsets, j, rx, ry, rz, f, vol, x, coef, u, n_fluid, kind, value, normal,
                   offset, floor, norm, tr_a, divide, grad, row_coef, out, rate, values, mode,
                   slip):
    """``out[i, c] = g_i sum_j V_j c_ij F_ij (u_ic - u_jc)`` for each component of ``u``
    (n, m), with the per-pair coefficient ``coef`` (length 0: 1) and the row factor
    ``g_i``: 2 (``norm`` :data:`NORM_PAIR`), ``2d / tr a_i`` (:data:`NORM_TRACE`) or
    ``4d / (d + tr a_i)`` (:data:`NORM_EQ9`; :func:`row_factor`), divided by
    ``divide[i]`` when given; ``d`` is the dimension of ``x``.

    A boundary neighbour ``b`` enters by its condition (``kind``, ``value``, ``normal``,
    ``offset``; see :mod:`sphframe.boundary`; ``kind`` of length 0: every boundary pair
    drops out): Dirichlet as the mirror ``(1 + d_b / d_i)(u_i - value_b)``, Neumann with
    the known ``c (u_i - u_b) = -(d_i + d_b) value_b``; other boundary pairs (zero flux)
    drop out. ``d_i`` is at least ``floor``. Slip walls (``slip``, from
    :func:`sphframe.operators.laplacian`: the planes of the Slip sides) are mirrors: their
    particles drop out and the images of the particles in front of them stand in (see
    :func:`_slip_pass`); that form is the fused one's only (the consistent form, with
    ``grad``, keeps a Slip pair's normal difference alone and is refused by the wrapper).

    With ``grad`` (n_query, m, dim) given, the gradient of ``u`` at the rows (corrected, over
    fluid neighbours), each pair's difference loses its linear part, ``u_i - u_j - r_ij .
    grad u_i`` (for a Dirichlet or Neumann wall pair, the mirror's ``(d_i + d_b) n . grad
    u_i``; a zero-flux wall pair, which drops out of the sum, still gives up its linear
    part, so that the removed first moment is that of the whole support, walls included,
    zero on a lattice with its wall layers): the operator is then exact for linear fields
    on any particle distribution (first-order consistent), where the plain pair sum errs
    by the distribution's first moment times the gradient; it is no longer exactly
    conservative. ``rate`` (n_query,; length 0: none): for a field of two or three
    components without ``grad``, also :func:`laplacian_rate` of the same arguments (one
    pass; see :func:`_laplacian_rows`); not written otherwise. ``values`` (n,; length 0:
    none), for a field of two or three components without ``grad`` only: ``c_ij`` is
    :func:`pair_mean`'s ``mode`` (one of :data:`SIMPLE_MEANS`) of these per-particle
    values, evaluated in the pass (``coef`` is then not read). With ``row_coef``
    (n,) given (length 0: none), a fluid pair's linear part is weighted by the row's own
    coefficient ``c_i`` instead of ``c_ij``: the correction then removes the
    distribution's first moment ``sum_j V_j F_ij r_ij`` only (zero on a regular lattice),
    not the variation of ``c_ij`` across an interface, where ``grad u_i`` is one-sided.
    """
    n = offsets.shape[0] - 1
    m = u.shape[1]
    has_coef = coef.shape[0] > 0
    has_bc = kind.shape[0] > 0
    has_div = divide.shape[0] > 0
    has_grad = grad.shape[0] > 0
    has_row = row_coef.shape[0] > 0
    dim = x.shape[1]
    three = rz.ndim == 1
    if not has_grad and (m == 2 or m == 3):
        _laplacian_rows(offsets, j, f, vol, x, coef, u, n_fluid, kind, value, normal,
                        offset, floor, norm, tr_a, divide, out, rate, values, mode)
        if slip[0].shape[0] > 0:
            _slip_pass(offsets, j, rx, ry, rz, f, vol, x, coef, u, n_fluid, kind, value,
                       normal, offset, floor, norm, tr_a, divide, out, rate, values, mode,
                       slip)
        return
    for i in nb.prange(n):
        g = row_factor(norm, tr_a[i] if norm != NORM_PAIR else 0.0, dim)
        if has_div:
            g = g / divide[i]
        for c in range(m):
            s = 0.0
            ui = u[i, c]
            gx = grad[i, c, 0] if has_grad else 0.0
            gy = grad[i, c, 1] if has_grad else 0.0
            gz = grad[i, c, 2] if (has_grad and three) else 0.0
            for k in range(offsets[i], offsets[i + 1]):
                jj = j[k]
                ck = coef[k] if has_coef else 1.0
                if jj < n_fluid:
                    d = ui - u[jj, c]
                    if has_grad:
                        lin = gx * rx[k] + gy * ry[k]
                        if three:
                            lin += gz * rz[k]
                        if has_row:
                            s -= vol[jj] * row_coef[i] * f[k] * lin
                        else:
                            d -= lin
                else:
                    kb = kind[jj] if has_bc else DROP
                    if kb == DIRICHLET:
                        di, db = wall_distances(x, i, jj, normal, offset, floor)
                        beta = 1.0 + db / di
                        d = beta * (ui - value[jj, c])
                        if has_grad:
                            d0, _ = wall_distances(x, i, jj, normal, offset, -np.inf)
                            gn = gx * normal[jj, 0] + gy * normal[jj, 1]
                            if three:
                                gn += gz * normal[jj, 2]
                            d -= beta * d0 * gn
                    elif kb == SLIP:
                        di, db = wall_distances(x, i, jj, normal, offset, floor)
                        beta = 1.0 + db / di
                        en = 0.0
                        for a in range(m):
                            en += (u[i, a] - value[jj, a]) * normal[jj, a]
                        d = beta * en * normal[jj, c]
                    elif kb == NEUMANN:
                        di, db = wall_distances(x, i, jj, normal, offset, -np.inf)
                        s += vol[jj] * f[k] * (-(di + db) * value[jj, c])
                        if not has_grad:
                            continue
                        gn = gx * normal[jj, 0] + gy * normal[jj, 1]
                        if three:
                            gn += gz * normal[jj, 2]
                        d = -(di + db) * gn
                    else:
                        # zero flux: the pair drops out; with the linear part removed, the
                        # pair's first moment still counts, so that a full support (walls
                        # included: zero on a lattice) leaves the zero-flux sum alone
                        if has_grad:
                            cw = row_coef[i] if has_row else ck
                            lin = gx * rx[k] + gy * ry[k]
                            if three:
                                lin += gz * rz[k]
                            s -= vol[jj] * cw * f[k] * lin
                        continue
                s += vol[jj] * ck * f[k] * d
            out[i, c] = g * s


@nb.njit(cache=True, inline="always")
def _row_start(i, norm, tr_a, dim, divide, u, values):
    """A velocity row's factor ``g_i`` (over ``divide_i`` when given), its velocity and
    its own coefficient (``values_i``; 0 without values)."""
    g = row_factor(norm, tr_a[i] if norm != NORM_PAIR else 0.0, dim)
    if divide.shape[0] > 0:
        g = g / divide[i]
    u2 = u[i, 2] if u.shape[1] == 3 else 0.0
    return g, u[i, 0], u[i, 1], u2, values[i] if values.shape[0] > 0 else 0.0


@nb.njit(cache=True, inline="always")
def _pair_coefficient(k, jj, n_fluid, vi, values, mode, coef):
    """``c_ij`` of pair ``k``: the ``mode`` mean of ``values`` (a wall pair takes
    ``vi``), else ``coef[k]`` (1 without)."""
    if values.shape[0] > 0:
        return _simple_mean(vi, values[jj], mode) if jj < n_fluid else vi
    return coef[k] if coef.shape[0] > 0 else 1.0


@nb.njit(parallel=True, cache=True)
def _laplacian_rows(offsets, j, f, vol, x, coef, u, n_fluid, kind, value, normal, offset,
                    floor, norm, tr_a, divide, out, rate, values, mode):
    """:func:`laplacian` of a field of two or three components (a velocity) without the
    linear correction, in one pass over each row's pairs: the pair data is read once,
    not once per component (the viscous force at laplace-3d 32^3: 49 -> 19 ms; at Laplace
    200 x 200, 13 -> 4 ms). Each
    component's sum takes the same terms in the same order, each term evaluated as
    :func:`laplacian` does (``V_j c_ij F_ij`` first, then times the difference), so the
    result is the same bit for bit. With ``rate`` (n_query,) given (length 0: none) it also
    receives :func:`laplacian_rate` of the same arguments, summed in the same pass and
    order (the viscous time-step limit, read from the forces' own pass). With ``values``
    (n,) given (length 0: none) the pair coefficient is their ``mode`` mean, computed here
    as :func:`pair_mean` computes it (a wall pair takes ``values[i]``), instead of read
    from ``coef``: the viscosity's ``mu_ij`` is then never stored."""
    n = offsets.shape[0] - 1
    m = u.shape[1]
    has_rate = rate.shape[0] > 0
    has_bc = kind.shape[0] > 0
    dim = x.shape[1]
    for i in nb.prange(n):
        g, u0, u1, u2, vi = _row_start(i, norm, tr_a, dim, divide, u, values)
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        sr = 0.0
        for k in range(offsets[i], offsets[i + 1]):
            jj = j[k]
            ck = _pair_coefficient(k, jj, n_fluid, vi, values, mode, coef)
            if jj < n_fluid:
                q = vol[jj] * ck * f[k]
                sr -= q
                s0 += q * (u0 - u[jj, 0])
                s1 += q * (u1 - u[jj, 1])
                if m == 3:
                    s2 += q * (u2 - u[jj, 2])
                continue
            kb = kind[jj] if has_bc else DROP
            if kb == DIRICHLET:
                di, db = wall_distances(x, i, jj, normal, offset, floor)
                beta = 1.0 + db / di
                q = vol[jj] * ck * f[k]
                sr -= q * beta
                s0 += q * (beta * (u0 - value[jj, 0]))
                s1 += q * (beta * (u1 - value[jj, 1]))
                if m == 3:
                    s2 += q * (beta * (u2 - value[jj, 2]))
            elif kb == SLIP:
                di, db = wall_distances(x, i, jj, normal, offset, floor)
                beta = 1.0 + db / di
                en = 0.0
                for a in range(m):
                    en += (u[i, a] - value[jj, a]) * normal[jj, a]
                q = vol[jj] * ck * f[k]
                sr -= q * beta
                s0 += q * (beta * en * normal[jj, 0])
                s1 += q * (beta * en * normal[jj, 1])
                if m == 3:
                    s2 += q * (beta * en * normal[jj, 2])
            elif kb == NEUMANN:
                di, db = wall_distances(x, i, jj, normal, offset, -np.inf)
                q = vol[jj] * f[k]
                s0 += q * (-(di + db) * value[jj, 0])
                s1 += q * (-(di + db) * value[jj, 1])
                if m == 3:
                    s2 += q * (-(di + db) * value[jj, 2])
        out[i, 0] = g * s0
        out[i, 1] = g * s1
        if m == 3:
            out[i, 2] = g * s2
        if has_rate:
            rate[i] = g * sr


@nb.njit(parallel=True, cache=True)
def _slip_pass(offsets, j, rx, ry, rz, f, vol, x, coef, u, n_fluid, kind, value, normal,
               offset, floor, norm, tr_a, divide, out, rate, values, mode, slip):
    """The free-slip walls' part of :func:`_laplacian_rows` (same arguments, ``slip`` the
    planes of :func:`sphframe.operators._slip`), added to ``out`` (and ``rate``) after it,
    for the rows within the support of a Slip plane only: the pairs with a wall particle
    behind a Slip plane are taken back out (the first pass's own terms, subtracted), and
    the mirror images of the row's neighbours, of the wall particles in front of the
    planes and of the particle itself are added. The Slip walls are mirrors: an image
    carries its source's velocity with the normal part reversed relative to the wall's, so
    a tangential velocity varying along the wall keeps its curvature in the sum. Every
    image within the support comes from one of the row's own neighbours or the particle
    (an image is never closer than its source), so no search is needed; corners take the
    images through two or three planes. The image of a Dirichlet wall particle is that
    particle as the row's own image sees it (the mirrored wall value, extrapolated from
    the row's velocity); a flux particle's image carries the mirrored flux. Kept out of
    the first pass so that a scene without Slip walls runs that loop as it was (the
    images' bookkeeping in it cost the viscous pass a third of its time)."""
    n = offsets.shape[0] - 1
    m = u.shape[1]
    has_rate = rate.shape[0] > 0
    has_values = values.shape[0] > 0
    has_bc = kind.shape[0] > 0
    dim = x.shape[1]
    three = rz.ndim == 1
    sn, so, sv, geo = slip
    h = geo[0]
    ka = geo[1]
    r2max = (SUPPORT * h) ** 2
    for i in nb.prange(n):
        na, p0, p1, p2 = _slip_near(x, i, sn, so, SUPPORT * h)
        if na == 0:
            continue
        nmask = (1 << na) - 1
        g, u0, u1, u2, vi = _row_start(i, norm, tr_a, dim, divide, u, values)
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        sr = 0.0
        for k in range(offsets[i], offsets[i + 1]):
            jj = j[k]
            ck = _pair_coefficient(k, jj, n_fluid, vi, values, mode, coef)
            # what the partner's images need: its velocity (a fluid particle), the wall
            # value and beta (a Dirichlet one), the flux and its distance (Neumann)
            a0 = 0.0
            a1 = 0.0
            a2 = 0.0
            beta = 1.0
            flux = False
            if jj < n_fluid:
                a0 = u[jj, 0]
                a1 = u[jj, 1]
                a2 = u[jj, 2] if m == 3 else 0.0
            else:
                kb = kind[jj] if has_bc else DROP
                behind = _slip_beyond(x, jj, sn, so, na, p0, p1, p2)
                if kb == DIRICHLET or kb == SLIP:
                    di, db = wall_distances(x, i, jj, normal, offset, floor)
                    beta = 1.0 + db / di
                    q = vol[jj] * ck * f[k]
                    if behind:
                        # out again: the first pass's term of this pair
                        sr += q * beta
                        if kb == DIRICHLET:
                            s0 -= q * (beta * (u0 - value[jj, 0]))
                            s1 -= q * (beta * (u1 - value[jj, 1]))
                            if m == 3:
                                s2 -= q * (beta * (u2 - value[jj, 2]))
                        else:
                            en = 0.0
                            for c in range(m):
                                en += (u[i, c] - value[jj, c]) * normal[jj, c]
                            s0 -= q * (beta * en * normal[jj, 0])
                            s1 -= q * (beta * en * normal[jj, 1])
                            if m == 3:
                                s2 -= q * (beta * en * normal[jj, 2])
                        continue
                    a0 = value[jj, 0]
                    a1 = value[jj, 1]
                    a2 = value[jj, 2] if m == 3 else 0.0
                elif kb == NEUMANN:
                    di, db = wall_distances(x, i, jj, normal, offset, -np.inf)
                    q = vol[jj] * f[k]
                    if behind:
                        s0 -= q * (-(di + db) * value[jj, 0])
                        s1 -= q * (-(di + db) * value[jj, 1])
                        if m == 3:
                            s2 -= q * (-(di + db) * value[jj, 2])
                        continue
                    flux = True
                    beta = -(di + db)
                    a0 = value[jj, 0]
                    a1 = value[jj, 1]
                    a2 = value[jj, 2] if m == 3 else 0.0
                else:
                    continue
            rzk = rz[k] if three else 0.0
            for mask in range(1, nmask + 1):
                sx, sy, sz, ok = _slip_image(x, jj, sn, so, mask, p0, p1, p2)
                if not ok:
                    continue
                fg = _slip_f(rx[k], ry[k], rzk, sx, sy, sz, r2max, h, ka)
                if fg == 0.0:
                    continue
                if flux:
                    b0, b1, b2 = _slip_reflect(a0, a1, a2, sn, sv, mask, p0, p1, p2, 0.0)
                    q = vol[jj] * fg
                    s0 += q * (beta * b0)
                    s1 += q * (beta * b1)
                    if m == 3:
                        s2 += q * (beta * b2)
                    continue
                b0, b1, b2 = _slip_reflect(a0, a1, a2, sn, sv, mask, p0, p1, p2, 1.0)
                q = vol[jj] * ck * fg
                if jj < n_fluid:
                    sr -= q
                    s0 += q * (u0 - b0)
                    s1 += q * (u1 - b1)
                    if m == 3:
                        s2 += q * (u2 - b2)
                else:
                    sr -= q * beta
                    s0 += q * (beta * (u0 - b0))
                    s1 += q * (beta * (u1 - b1))
                    if m == 3:
                        s2 += q * (beta * (u2 - b2))
        # the particle's own images, with its own coefficient (a per-pair coef with Slip
        # planes is refused by the wrappers, which pass values instead)
        cs = vi if has_values else 1.0
        for mask in range(1, nmask + 1):
            sx, sy, sz, ok = _slip_image(x, i, sn, so, mask, p0, p1, p2)
            if not ok:
                continue
            fg = _slip_f(0.0, 0.0, 0.0, sx, sy, sz, r2max, h, ka)
            if fg == 0.0:
                continue
            b0, b1, b2 = _slip_reflect(u0, u1, u2, sn, sv, mask, p0, p1, p2, 1.0)
            q = vol[i] * cs * fg
            sr -= 2.0 * q
            s0 += q * (u0 - b0)
            s1 += q * (u1 - b1)
            if m == 3:
                s2 += q * (u2 - b2)
        out[i, 0] += g * s0
        out[i, 1] += g * s1
        if m == 3:
            out[i, 2] += g * s2
        if has_rate:
            rate[i] += g * sr


def laplacian_rate(offsets, j, rx, ry, rz, f, vol, x, coef, n_fluid, kind, normal, offset,
                   floor, norm, tr_a, divide, out, slip, values, mode):
    """:func:`_laplacian_rate_pairs`; with Slip planes in ``slip`` (a velocity's walls),
    the rate of :func:`_laplacian_rows` and :func:`_slip_pass` (the same sums, taken from
    their passes with a zero velocity; ``values`` and ``mode``: the per-particle coefficient
    and its mean, which the images need)."""
    if slip[0].shape[0] == 0:
        _laplacian_rate_pairs(offsets, j, f, vol, x, coef, n_fluid, kind, normal, offset,
                              floor, norm, tr_a, divide, out)
        return
    dim = x.shape[1]
    u = np.zeros((x.shape[0], dim))
    value = np.zeros((x.shape[0], dim))
    scratch = np.empty((out.shape[0], dim))
    _laplacian_rows(offsets, j, f, vol, x, coef, u, n_fluid, kind, value, normal, offset,
                    floor, norm, tr_a, divide, scratch, out, values, mode)
    _slip_pass(offsets, j, rx, ry, rz, f, vol, x, coef, u, n_fluid, kind, value, normal,
               offset, floor, norm, tr_a, divide, scratch, out, values, mode, slip)


@nb.njit(parallel=True, cache=True)
def _laplacian_rate_pairs(offsets, j, f, vol, x, coef, n_fluid, kind, normal, offset, floor,
                          norm, tr_a, divide, out):
    """``out[i]``: the magnitude of the diagonal of :func:`laplacian`'s operator at row
    ``i``, ``g_i / divide_i sum_j V_j c_ij |F_ij| beta_ij`` (``beta`` the mirror's
    ``1 + d_b / d_i`` of a Dirichlet or Slip wall pair, 1 for a fluid pair, 0 for a pair
    that drops out or a Neumann one, whose flux is known). The off-diagonal entries of a
    row sum to at most its diagonal, so by Gershgorin every eigenvalue of the operator lies
    in the disc of centre ``-out[i]`` and radius ``out[i]``, and a forward-Euler step of
    ``du/dt = L u`` is stable for ``dt <= 1 / max_i out[i]``."""
    n = offsets.shape[0] - 1
    has_coef = coef.shape[0] > 0
    has_bc = kind.shape[0] > 0
    has_div = divide.shape[0] > 0
    dim = x.shape[1]
    for i in nb.prange(n):
        g = row_factor(norm, tr_a[i] if norm != NORM_PAIR else 0.0, dim)
        if has_div:
            g = g / divide[i]
        s = 0.0
        for k in range(offsets[i], offsets[i + 1]):
            jj = j[k]
            ck = coef[k] if has_coef else 1.0
            if jj < n_fluid:
                s -= vol[jj] * ck * f[k]
                continue
            kb = kind[jj] if has_bc else DROP
            if kb == DIRICHLET or kb == SLIP:
                di, db = wall_distances(x, i, jj, normal, offset, floor)
                s -= vol[jj] * ck * f[k] * (1.0 + db / di)
        out[i] = g * s


@nb.njit(parallel=True, cache=True)
def shepard(offsets, j, w, w0, phi, n_limit, weight, out):
    """Kernel-smoothed field ``sum_j W_ij a_j phi_j / sum_j W_ij a_j`` over the particle
    itself (``W(0)``) and its neighbours ``j < n_limit`` (eq. 13 for the colour), with
    per-particle weights ``a`` (length 0: 1); 0 where the weights sum to zero."""
    n = offsets.shape[0] - 1
    weighted = weight.shape[0] > 0
    for i in nb.prange(n):
        if weighted:
            a = w0 * weight[i]
            num = a * phi[i]
            den = a
        else:
            num = w0 * phi[i]
            den = w0
        for k in range(offsets[i], offsets[i + 1]):
            jj = j[k]
            if jj < n_limit:
                if weighted:
                    a = w[k] * weight[jj]
                    num += a * phi[jj]
                    den += a
                else:
                    num += w[k] * phi[jj]
                    den += w[k]
        out[i] = num / den if den > 0.0 else 0.0


#: the means :func:`interfacial_terms` evaluates itself (they need no distance)
SIMPLE_MEANS = (HARMONIC, ARITHMETIC, DEFINED)


@nb.njit(cache=True, inline="always")
def _simple_mean(ai, aj, mode):
    """:func:`pair_mean`'s value of the pair ``(a_i, a_j)`` for :data:`HARMONIC`,
    :data:`ARITHMETIC` and :data:`DEFINED` (see there)."""
    if mode == HARMONIC:
        return 2.0 * ai * aj / (ai + aj) if ai + aj != 0.0 else 0.0
    if mode == ARITHMETIC:
        return 0.5 * (ai + aj)
    if ai == 0.0:
        return aj
    if aj == 0.0:
        return ai
    return 0.5 * (ai + aj)


@nb.njit(parallel=True, cache=True)
def interfacial_terms(offsets, j, rx, ry, rz, f, vol, binv, phi, c, n_fluid, mode, coef,
                      acc_coef, source, acc):
    """One interfacial potential ``(phi, c)`` applied with the projection's operators, in
    one pass over the pairs: ``source[i] += 2 sum_j V_j phi_ij coef_ij F_ij (c_i - c_j)``
    (the pressure equation's pair Laplacian of ``c``) and ``acc[i] += B_i sum_j V_j (c_j -
    c_i) F_ij r_ij w_ij`` (the corrected gradient over fluid neighbours, ``w_ij = phi_ij
    acc_coef_ij``, or ``phi_ij coef_ij`` when ``acc_coef`` is empty), with ``phi_ij``
    :func:`pair_mean`'s ``mode`` (one of :data:`SIMPLE_MEANS`); wall pairs drop out of
    both. Each term is evaluated as :func:`pair_mean`, :func:`laplacian` (``norm`` pair, no
    condition) and :func:`gradient` evaluate it, in the same order, so the result is theirs
    bit for bit, without the three pair arrays in between."""
    n = offsets.shape[0] - 1
    three = rz.ndim == 1
    own_acc = acc_coef.shape[0] > 0
    for i in nb.prange(n):
        ci = c[i]
        pi = phi[i]
        s = 0.0
        gx = 0.0
        gy = 0.0
        gz = 0.0
        for k in range(offsets[i], offsets[i + 1]):
            jj = j[k]
            if jj >= n_fluid:
                continue
            pij = _simple_mean(pi, phi[jj], mode)
            ws = pij * coef[k]
            vj = vol[jj]
            cj = c[jj]
            fk = f[k]
            s += vj * ws * fk * (ci - cj)
            q = vj * (cj - ci) * fk
            q *= pij * acc_coef[k] if own_acc else ws
            gx += q * rx[k]
            gy += q * ry[k]
            if three:
                gz += q * rz[k]
        source[i] += 2.0 * s
        if three:
            for a in range(3):
                acc[i, a] += binv[i, a, 0] * gx + binv[i, a, 1] * gy + binv[i, a, 2] * gz
        else:
            acc[i, 0] += binv[i, 0, 0] * gx + binv[i, 0, 1] * gy
            acc[i, 1] += binv[i, 1, 0] * gx + binv[i, 1, 1] * gy


@nb.njit(parallel=True, cache=True)
def pair_mean(offsets, j, a, n_fluid, mode, dist, smooth, out):
    """Per-pair mean ``a_ij`` of a per-particle value ``a``; boundary pairs get ``a_i``
    (:data:`PATH_INVERSE`: ``1/a_i``).

    ``mode``: :data:`HARMONIC` ``2 a_i a_j / (a_i + a_j)`` (0 where both are 0);
    :data:`ARITHMETIC`; :data:`PATH` the series mean ``1 / (s / a_i + (1 - s) / a_j)`` and
    :data:`PATH_INVERSE` the inverse of the path average ``1 / (s a_i + (1 - s) a_j)``,
    with the interface at the fraction ``s = d_i / (d_i + d_j)`` of the segment from
    ``i`` (``dist``: the particles' distances to the interface,
    :func:`interface_distance`); where a distance is missing, ``s`` is where the smoothed
    value ``smooth`` crosses the mean of the two (clipped to [0, 1]), or 1/2 without
    ``smooth`` (length 0); equal values give the value (its inverse); :data:`DEFINED` the
    mean of the two values, or the one that is not zero when the other is (zero meaning
    "no value here": Basilisk's rule for interfacial potentials at a face).
    """
    n = offsets.shape[0] - 1
    has_smooth = smooth.shape[0] > 0
    for i in nb.prange(n):
        ai = a[i]
        for k in range(offsets[i], offsets[i + 1]):
            jj = j[k]
            if jj >= n_fluid:
                out[k] = 1.0 / ai if mode == PATH_INVERSE else ai
                continue
            aj = a[jj]
            if mode == HARMONIC or mode == ARITHMETIC or mode == DEFINED:
                out[k] = _simple_mean(ai, aj, mode)
            elif aj == ai:
                out[k] = 1.0 / ai if mode == PATH_INVERSE else ai
            else:
                sfrac = 0.5
                dsum = dist[i] + dist[jj]
                if np.isfinite(dsum) and dsum > 0.0:
                    sfrac = dist[i] / dsum
                elif has_smooth:
                    d = smooth[jj] - smooth[i]
                    if d != 0.0:
                        sfrac = (0.5 * (ai + aj) - smooth[i]) / d
                        sfrac = min(max(sfrac, 0.0), 1.0)
                if mode == PATH_INVERSE:
                    out[k] = 1.0 / (sfrac * ai + (1.0 - sfrac) * aj)
                else:
                    out[k] = 1.0 / (sfrac / ai + (1.0 - sfrac) / aj)


@nb.njit(parallel=True, cache=True)
def laminate(offsets, j, rx, ry, rz, values, phase, grad_c, n_fluid, out):
    """Overwrite ``out`` (the series mean, harmonic) on the pairs that cross the interface
    (fluid pairs of two phases) with a direction-dependent coefficient whose pair-form
    Laplacian has the conductivity tensor of a sharp interface inside the band: the series
    (harmonic) mean ``c_h`` across it, the parallel (arithmetic) mean ``c_a`` along it.

    The pair form sums ``c_ij F r r``; with ``c = A + B cos^2(alpha)`` (``alpha`` between
    the pair and the interface normal, the mean of the two particles' ``grad C``) its
    normal and tangential moments over directions spread evenly are ``A + 3B/4`` and
    ``A + B/4`` in 2D (``<cos^4> / <cos^2> = 3/4``), ``A + 3B/5`` and ``A + B/5`` in 3D.
    So ``A = (3 c_a - c_h) / 2`` and ``B =
    2 (c_h - c_a)`` (2D), ``5 (c_h - c_a) / 2`` (3D), floored at ``c_h / 4`` so that
    the matrix stays an M-matrix for large contrasts (a value set before any run; above
    a contrast of about 10 the floor, not the moments, sets the normal coefficient)."""
    three = rz.ndim == 1
    bfac = 2.5 if three else 2.0
    for i in nb.prange(n_fluid):
        a = values[i]
        for k in range(offsets[i], offsets[i + 1]):
            jj = j[k]
            if jj >= n_fluid or phase[jj] == phase[i]:
                continue
            b = values[jj]
            ch = out[k]                     # the series mean (harmonic) given
            ca = 0.5 * (a + b)
            nx = grad_c[i, 0] + grad_c[jj, 0]
            ny = grad_c[i, 1] + grad_c[jj, 1]
            dot = nx * rx[k] + ny * ry[k]
            nn = nx * nx + ny * ny
            r2 = rx[k] * rx[k] + ry[k] * ry[k]
            if three:
                nz = grad_c[i, 2] + grad_c[jj, 2]
                dot += nz * rz[k]
                nn += nz * nz
                r2 += rz[k] * rz[k]
            if nn <= 0.0 or r2 <= 0.0:
                continue
            cos2 = dot * dot / (nn * r2)
            c = 0.5 * (3.0 * ca - ch) + bfac * (ch - ca) * cos2
            out[k] = max(c, 0.25 * ch)



@nb.njit(parallel=True, cache=True)
def interface_distance(offsets, j, rx, ry, rz, label, n_fluid, r_close, dist):
    """Distance from each fluid particle near an interface (between particles of different
    ``label``: a density, a phase index) to the interface (``inf`` for particles with no
    neighbour of another label).

    Interface points are the midpoints of close pairs (``|r_ij| < r_close``) of fluid
    particles of different label, gathered over the particle's own pairs and its fluid
    neighbours' pairs; the distance is to the nearest one. Every particle gets its own
    distance to one common set of points, so the fractions that :func:`pair_mean` derives
    from it are consistent between pairs. On a lattice cut by a plane between two rows every
    such midpoint lies on the plane and the distance is exact; on a curved interface the
    points are about ``dx / 2`` apart along it and the distance is off by at most about
    ``dx / 16``.
    """
    n = offsets.shape[0] - 1
    three = rz.ndim == 1
    rc2 = r_close * r_close
    # 1: owns a close pair across the interface; 2: another label within the support
    mark = np.zeros(n, dtype=np.int8)
    for i in nb.prange(n):
        ri = label[i]
        m = 0
        for k in range(offsets[i], offsets[i + 1]):
            ll = j[k]
            if ll >= n_fluid or label[ll] == ri:
                continue
            m = 2
            d2 = rx[k] * rx[k] + ry[k] * ry[k]
            if three:
                d2 += rz[k] * rz[k]
            if d2 < rc2:
                m = 1
                break
        mark[i] = m
    for i in nb.prange(n):
        best = np.inf
        if mark[i] == 0:
            dist[i] = best
            continue
        ri = label[i]
        if mark[i] == 1:
            # own close pairs: x_i - midpoint = r_il / 2
            for k in range(offsets[i], offsets[i + 1]):
                ll = j[k]
                if ll >= n_fluid or label[ll] == ri:
                    continue
                d2 = rx[k] * rx[k] + ry[k] * ry[k]
                if three:
                    d2 += rz[k] * rz[k]
                if d2 < rc2:
                    best = min(best, 0.25 * d2)
        # neighbours' close pairs: x_i - midpoint = r_ik + r_kl / 2
        for k in range(offsets[i], offsets[i + 1]):
            kk = j[k]
            if kk >= n_fluid or mark[kk] != 1:
                continue
            rk = label[kk]
            for q in range(offsets[kk], offsets[kk + 1]):
                ll = j[q]
                if ll >= n_fluid or label[ll] == rk:
                    continue
                d2 = rx[q] * rx[q] + ry[q] * ry[q]
                if three:
                    d2 += rz[q] * rz[q]
                if d2 >= rc2:
                    continue
                ex = rx[k] + 0.5 * rx[q]
                ey = ry[k] + 0.5 * ry[q]
                e2 = ex * ex + ey * ey
                if three:
                    ez = rz[k] + 0.5 * rz[q]
                    e2 += ez * ez
                best = min(best, e2)
        dist[i] = np.sqrt(best)


#: ``rz`` in 2D: the type (a 2D array) tells the kernels to compile without z terms
NO_Z = np.empty((0, 0))
#: a length-0 array: "not given" for the optional array arguments of the kernels
NONE = np.empty(0)
NONE_KIND = np.empty(0, dtype=np.int8)
NONE_2D = np.empty((0, 1))
NONE_3D = np.empty((0, 1, 2))
