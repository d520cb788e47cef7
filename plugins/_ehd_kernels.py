"""Pointwise numba kernels of the ``ehd`` plugin: the Maxwell stress, its divergence from
the stress gradient, and the electric force. The pair sums (the potential solve, the
field, the charge, the stress gradient) are the public operators of
:mod:`sphframe.operators`."""

from __future__ import annotations

import numba as nb


@nb.njit(parallel=True, cache=True)
def maxwell_stress(eps, e, n_fluid, t):
    """``t[i] = (T_xx, T_xy, T_yy)`` of the Maxwell stress ``T = eps (E E - |E|^2 I / 2)``
    (eq. 14-15)."""
    for i in nb.prange(n_fluid):
        ex = e[i, 0]
        ey = e[i, 1]
        h = 0.5 * (ex * ex + ey * ey)
        t[i, 0] = eps[i] * (ex * ex - h)
        t[i, 1] = eps[i] * ex * ey
        t[i, 2] = eps[i] * (ey * ey - h)


@nb.njit(parallel=True, cache=True)
def stress_force(grad_t, n_fluid, force):
    """``force_i = div T_i`` from the corrected gradients of the stress components
    (``grad_t[i, c, l] = d T_c / d x_l`` for ``c`` in ``(xx, xy, yy)``).

    In the continuum this is eq. 17, ``q E - |E|^2 grad(eps) / 2``; discretely the two
    differ where the fields jump. Eq. 17 multiplies a smeared surface charge by a field
    whose normal part jumps across the same band (by ``sigma_out / sigma_in``), so the
    traction depends on where in the band the charge happens to sit; the divergence form
    has no such product, and over a band across a planar interface its summed force is
    the jump of ``T`` between the band's edges whatever the smearing in between (test).
    Measured on the drop in a field (``ehd-drop``, r = 6 dx), D_N / D_F: 1.45 (eq. 17)
    against 0.99 (this form) for (S, R) = (0.5, 0.05), the case where the tangential
    stress drives the deformation; see the plugin's docstring for the whole set."""
    for i in nb.prange(n_fluid):
        force[i, 0] = grad_t[i, 0, 0] + grad_t[i, 1, 1]
        force[i, 1] = grad_t[i, 1, 0] + grad_t[i, 2, 1]


@nb.njit(parallel=True, cache=True)
def electric_acceleration(e, q, grad_eps, rho, n_fluid, acc, force):
    """Add ``(q E - |E|^2 grad(eps) / 2) / rho`` (eq. 17) into ``acc``; keep the force
    density in ``force`` (N m-3)."""
    for i in nb.prange(n_fluid):
        ex = e[i, 0]
        ey = e[i, 1]
        half_e2 = 0.5 * (ex * ex + ey * ey)
        fx = q[i] * ex - half_e2 * grad_eps[i, 0]
        fy = q[i] * ey - half_e2 * grad_eps[i, 1]
        force[i, 0] = fx
        force[i, 1] = fy
        acc[i, 0] += fx / rho[i]
        acc[i, 1] += fy / rho[i]


@nb.njit(parallel=True, cache=True)
def add_force_density(force, rho, n_fluid, acc):
    """``acc_i += force_i / rho_i``."""
    for i in nb.prange(n_fluid):
        acc[i, 0] += force[i, 0] / rho[i]
        acc[i, 1] += force[i, 1] / rho[i]
