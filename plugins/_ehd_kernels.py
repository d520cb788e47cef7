"""Pointwise numba kernels of the ``ehd`` plugin: the Maxwell stress, its divergence from
the stress gradient, and the electric force. The pair sums (the potential solve, the
field, the charge, the stress gradient) are the public operators of
:mod:`sphframe.operators`."""

from __future__ import annotations

import numba as nb
import numpy as np

#: the stored components of the symmetric Maxwell stress, in order: ``(xx, xy, yy)`` in 2D,
#: ``(xx, xy, xz, yy, yz, zz)`` in 3D
STRESS_COMPONENTS = {2: ((0, 0), (0, 1), (1, 1)),
                     3: ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))}


def stress_index(dim):
    """``(a, b, idx)``: the component pairs of the stored stress as two arrays and the
    ``(dim, dim)`` map from a tensor index to its stored component."""
    comps = STRESS_COMPONENTS[dim]
    idx = np.empty((dim, dim), dtype=np.int64)
    for c, (a, b) in enumerate(comps):
        idx[a, b] = idx[b, a] = c
    return (np.array([a for a, _ in comps], dtype=np.int64),
            np.array([b for _, b in comps], dtype=np.int64), idx)


@nb.njit(parallel=True, cache=True)
def maxwell_stress(eps, e, n_fluid, comp_a, comp_b, t):
    """``t[i, c] = T_ab`` for the stored components ``c`` (``a = comp_a[c]``, ``b =
    comp_b[c]``) of the Maxwell stress ``T = eps (E E - |E|^2 I / 2)`` (eq. 14-15)."""
    dim = e.shape[1]
    for i in nb.prange(n_fluid):
        e2 = 0.0
        for a in range(dim):
            e2 += e[i, a] * e[i, a]
        for c in range(comp_a.shape[0]):
            a = comp_a[c]
            b = comp_b[c]
            v = e[i, a] * e[i, b]
            if a == b:
                v -= 0.5 * e2
            t[i, c] = eps[i] * v


@nb.njit(parallel=True, cache=True)
def stress_force(grad_t, n_fluid, idx, force):
    """``force_i = div T_i`` from the corrected gradients of the stored stress components
    (``grad_t[i, c, l] = d T_c / d x_l``; ``idx[a, b]``: the stored component of ``T_ab``).

    In the continuum this is eq. 17, ``q E - |E|^2 grad(eps) / 2``; discretely the two
    differ where the fields jump. Eq. 17 multiplies a smeared surface charge by a field
    whose normal part jumps across the same band (by ``sigma_out / sigma_in``), so the
    traction depends on where in the band the charge happens to sit; the divergence form
    has no such product, and over a band across a planar interface its summed force is
    the jump of ``T`` between the band's edges whatever the smearing in between (test).
    Measured on the drop in a field (``ehd-drop``, r = 6 dx), D_N / D_F: 1.45 (eq. 17)
    against 0.99 (this form) for (S, R) = (0.5, 0.05), the case where the tangential
    stress drives the deformation; see the plugin's docstring for the whole set."""
    dim = idx.shape[0]
    for i in nb.prange(n_fluid):
        for a in range(dim):
            f = 0.0
            for b in range(dim):
                f += grad_t[i, idx[a, b], b]
            force[i, a] = f


@nb.njit(parallel=True, cache=True)
def electric_acceleration(e, q, grad_eps, rho, n_fluid, acc, force):
    """Add ``(q E - |E|^2 grad(eps) / 2) / rho`` (eq. 17) into ``acc``; keep the force
    density in ``force`` (N m-3)."""
    dim = e.shape[1]
    for i in nb.prange(n_fluid):
        half_e2 = 0.0
        for a in range(dim):
            half_e2 += 0.5 * e[i, a] * e[i, a]
        for a in range(dim):
            f = q[i] * e[i, a] - half_e2 * grad_eps[i, a]
            force[i, a] = f
            acc[i, a] += f / rho[i]


@nb.njit(parallel=True, cache=True)
def add_force_density(force, rho, n_fluid, acc):
    """``acc_i += force_i / rho_i``."""
    dim = force.shape[1]
    for i in nb.prange(n_fluid):
        for a in range(dim):
            acc[i, a] += force[i, a] / rho[i]


@nb.njit(parallel=True, cache=True)
def pair_force(offsets, j, rx, ry, rz, w, f, vol, binv, e, q, eps, phase, n_fluid, force):
    """``force_i = q_i (E_i + Ebar_i) / 2 - B_i sum_j V_j (E_i . E_j)(eps_j - eps_i) F_ij
    r_ij / 2``, the sum over the neighbours ``j`` of another fluid (``phase_j != phase_i``:
    the pairs that cross the interface), ``Ebar_i`` the kernel-weighted mean field of those
    neighbours (``E_i`` where there are none) and ``B_i`` the fluid correction tensor.

    Eq. 17, ``q E - |E|^2 grad(eps) / 2``, with each product taken across the interface.
    At a planar interface with uniform fields ``E_A``, ``E_B`` on its two sides the charge
    then meets the mean ``(E_A + E_B) / 2`` wherever the band puts it, and the
    permittivity's jump meets ``E_A . E_B = E_t^2 + D_n^2 / (eps_A eps_B)``; over the band
    the two sum to ``sigma_s (E_A + E_B) / 2 - [eps] (E_t^2 + D_n^2 / (eps_A eps_B)) / 2``,
    the jump of the Maxwell stress ``[T] . n``, whatever the smearing. Per particle (eq.
    17 as ``product`` evaluates it) the charge meets its own side's field, so the traction
    depends on how the charge splits between the sides, and the permittivity's jump meets
    each side's own ``|E_i|^2``, whose mean over the two sides exceeds ``D_n^2 / (eps_A
    eps_B)`` (test: tests/test_ehd.py)."""
    three = rz.ndim == 1
    for i in nb.prange(n_fluid):
        sw = 0.0
        mx = 0.0
        my = 0.0
        mz = 0.0
        gx = 0.0
        gy = 0.0
        gz = 0.0
        pi = phase[i]
        for k in range(offsets[i], offsets[i + 1]):
            jj = j[k]
            if jj >= n_fluid or phase[jj] == pi:
                continue
            vw = vol[jj] * w[k]
            sw += vw
            mx += vw * e[jj, 0]
            my += vw * e[jj, 1]
            ee = e[i, 0] * e[jj, 0] + e[i, 1] * e[jj, 1]
            if three:
                mz += vw * e[jj, 2]
                ee += e[i, 2] * e[jj, 2]
            s = vol[jj] * (eps[jj] - eps[i]) * f[k] * ee
            gx += s * rx[k]
            gy += s * ry[k]
            if three:
                gz += s * rz[k]
        if sw > 0.0:
            mx /= sw
            my /= sw
            mz /= sw
        else:
            mx = e[i, 0]
            my = e[i, 1]
            mz = e[i, 2] if three else 0.0
        if three:
            cx = binv[i, 0, 0] * gx + binv[i, 0, 1] * gy + binv[i, 0, 2] * gz
            cy = binv[i, 1, 0] * gx + binv[i, 1, 1] * gy + binv[i, 1, 2] * gz
            cz = binv[i, 2, 0] * gx + binv[i, 2, 1] * gy + binv[i, 2, 2] * gz
        else:
            cx = binv[i, 0, 0] * gx + binv[i, 0, 1] * gy
            cy = binv[i, 1, 0] * gx + binv[i, 1, 1] * gy
            cz = 0.0
        hq = 0.5 * q[i]
        force[i, 0] = hq * (e[i, 0] + mx) - 0.5 * cx
        force[i, 1] = hq * (e[i, 1] + my) - 0.5 * cy
        if three:
            force[i, 2] = hq * (e[i, 2] + mz) - 0.5 * cz


# ---- force="traction": the sharp interface's traction, spread like CSF ---------------------

@nb.njit(cache=True, inline="always")
def _in_band(grad_c, i):
    """Whether particle ``i`` is in the interface band: a colour gradient not zero."""
    for a in range(grad_c.shape[1]):
        if grad_c[i, a] != 0.0:
            return True
    return False


@nb.njit(cache=True, inline="always")
def _solve_small(m00, m01, m02, m11, m12, m22, g0, g1, g2, three):
    """``x = M^-1 g`` for a symmetric 2x2 (``three`` False: the ``*2`` entries unused) or
    3x3 ``M`` by cofactors; ``ok`` False where ``M`` is near singular (its determinant
    below 1e-3 of that of ``M``'s mean diagonal times the identity)."""
    if three:
        c00 = m11 * m22 - m12 * m12
        c01 = m02 * m12 - m01 * m22
        c02 = m01 * m12 - m02 * m11
        c11 = m00 * m22 - m02 * m02
        c12 = m01 * m02 - m00 * m12
        c22 = m00 * m11 - m01 * m01
        det = m00 * c00 + m01 * c01 + m02 * c02
        tr = (m00 + m11 + m22) / 3.0
        if not abs(det) > 1e-3 * tr * tr * tr:
            return False, 0.0, 0.0, 0.0
        return (True, (c00 * g0 + c01 * g1 + c02 * g2) / det,
                (c01 * g0 + c11 * g1 + c12 * g2) / det, (c02 * g0 + c12 * g1 + c22 * g2) / det)
    det = m00 * m11 - m01 * m01
    tr = 0.5 * (m00 + m11)
    if not abs(det) > 1e-3 * tr * tr:
        return False, 0.0, 0.0, 0.0
    return True, (m11 * g0 - m01 * g1) / det, (m00 * g1 - m01 * g0) / det, 0.0


@nb.njit(parallel=True, cache=True)
def one_sided_field(offsets, j, rx, ry, rz, f, vol, phase, phi, n_fluid, grad_c, e_all, out):
    """``out_i = -grad phi`` at the band particles (``grad_c`` not zero: the colour
    gradient of the dispersed fluid) from the fluid neighbours of their own fluid only,
    corrected with the moment matrix of those neighbours, so that it is
    exact for a potential linear on that side whatever the other side does (the
    potential has a kink at the interface, and a gradient over both sides averages the
    two slopes). Off the band, and where the own-side neighbours are too few or too
    one-sided to span the space, ``out_i = e_all_i`` (the field over every neighbour)."""
    three = rz.ndim == 1
    dim = 3 if three else 2
    for i in nb.prange(n_fluid):
        ok = False
        x0 = x1 = x2 = 0.0
        if _in_band(grad_c, i):
            m00 = m01 = m02 = m11 = m12 = m22 = 0.0
            g0 = g1 = g2 = 0.0
            pi = phase[i]
            for k in range(offsets[i], offsets[i + 1]):
                jj = j[k]
                if jj >= n_fluid or phase[jj] != pi:
                    continue
                # r = x_i - x_j; the moment matrix of (x_j - x_i) against grad W
                s = vol[jj] * f[k]
                a = rx[k]
                b = ry[k]
                du = s * (phi[jj] - phi[i])
                m00 -= s * a * a
                m01 -= s * a * b
                m11 -= s * b * b
                g0 += du * a
                g1 += du * b
                if three:
                    c = rz[k]
                    m02 -= s * a * c
                    m12 -= s * b * c
                    m22 -= s * c * c
                    g2 += du * c
            ok, x0, x1, x2 = _solve_small(m00, m01, m02, m11, m12, m22, g0, g1, g2, three)
        if ok:
            out[i, 0] = -x0
            out[i, 1] = -x1
            if three:
                out[i, 2] = -x2
        else:
            for a in range(dim):
                out[i, a] = e_all[i, a]


@nb.njit(parallel=True, cache=True)
def carry_field(offsets, j, w, vol, has, n_fluid, grad_c, e, out, has_out):
    """Each band particle (``grad_c`` not zero) without a value (``has`` False) takes the
    kernel-weighted mean of the values ``e`` of its fluid neighbours that have one (and then
    has one); the rest keep theirs. Used to give the continuous fluid's band the dispersed
    fluid's field."""
    dim = e.shape[1]
    for i in nb.prange(n_fluid):
        for a in range(dim):
            out[i, a] = e[i, a]
        has_out[i] = has[i]
        if has[i] or not _in_band(grad_c, i):
            continue
        sw = 0.0
        s0 = s1 = s2 = 0.0
        for k in range(offsets[i], offsets[i + 1]):
            jj = j[k]
            if jj >= n_fluid or not has[jj]:
                continue
            vw = vol[jj] * w[k]
            sw += vw
            s0 += vw * e[jj, 0]
            s1 += vw * e[jj, 1]
            if dim == 3:
                s2 += vw * e[jj, 2]
        if sw > 0.0:
            out[i, 0] = s0 / sw
            out[i, 1] = s1 / sw
            if dim == 3:
                out[i, 2] = s2 / sw
            has_out[i] = True


@nb.njit(parallel=True, cache=True)
def interface_traction(e, inner, grad_c, n_fluid, eps_in, eps_out, sig_in, sig_out,
                       potential, tangential):
    """The traction of a sharp interface from one side's field ``e`` (the dispersed side's
    where ``inner``, else the continuous side's) and the jump conditions of the
    quasi-static leaky dielectric (``E_t`` continuous, ``sigma E_n`` continuous), with the
    outward normal ``n = -grad C / |grad C|`` (``C`` 1 in the dispersed fluid):

        t_n = (eps_out E_n,out^2 - eps_in E_n,in^2) / 2 - (eps_out - eps_in) E_t^2 / 2
        t_t = (eps_out E_n,out - eps_in E_n,in) E_t          (the surface charge times E_t)

    ``potential_i = -t_n`` (N m-2; ``t_n`` positive outwards), the interfacial potential
    of the normal part (its force density is ``potential grad C``), and ``tangential_i =
    t_t |grad C|`` (N m-3); the whole traction spread over the band is the force density
    ``tangential + potential grad C``. Both zero where ``grad C`` is."""
    dim = grad_c.shape[1]
    for i in nb.prange(n_fluid):
        g2 = 0.0
        for a in range(dim):
            g2 += grad_c[i, a] * grad_c[i, a]
        if g2 == 0.0:
            potential[i] = 0.0
            for a in range(dim):
                tangential[i, a] = 0.0
            continue
        gl = np.sqrt(g2)
        en = 0.0
        for a in range(dim):
            en -= e[i, a] * grad_c[i, a] / gl
        et2 = 0.0
        for a in range(dim):
            et = e[i, a] + en * grad_c[i, a] / gl
            et2 += et * et
        if inner[i]:
            en_in = en
            en_out = en * sig_in / sig_out
        else:
            en_out = en
            en_in = en * sig_out / sig_in
        tn = 0.5 * (eps_out * en_out * en_out - eps_in * en_in * en_in) \
            - 0.5 * (eps_out - eps_in) * et2
        potential[i] = -tn
        qs = eps_out * en_out - eps_in * en_in
        for a in range(dim):
            et = e[i, a] + en * grad_c[i, a] / gl
            tangential[i, a] = qs * et * gl
