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

