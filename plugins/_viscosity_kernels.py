"""The pointwise kernel of the ``viscosity`` plugin (its pair sums are the public
operators of :mod:`sphframe.operators`)."""

from __future__ import annotations

import numba as nb


@nb.njit(parallel=True, cache=True)
def transpose_stress(grad_v, grad_mu, rho, acc):
    """``acc_i = (1/rho_i) (grad v_i)^T . grad mu_i``: the part of
    ``div(mu (grad v + grad v^T))`` that ``mu_ij``-weighted Laplacians miss where ``mu``
    varies (the other part, ``mu grad(div v)``, vanishes in incompressible flow).

    ``grad_v[i, k, l] = d v_k / d x_l`` and ``grad_mu`` are corrected gradients (eq. 7)
    over fluid neighbours. The term lives where ``grad mu`` does, at interfaces between
    fluids of different viscosity: there ``d v_n / d x_m`` is continuous while
    ``d mu / dn`` is a smoothed delta, so the product is well defined. Without it the
    viscous normal stress ``2 mu dv_n/dn`` enters the interface balance with half its
    jump.
    """
    n, dim = acc.shape
    for i in nb.prange(n):
        s = 1.0 / rho[i]
        for m in range(dim):
            # component m: sum_k (d v_k / d x_m) (d mu / d x_k)
            t = 0.0
            for k in range(dim):
                t += grad_v[i, k, m] * grad_mu[i, k]
            acc[i, m] = s * t


@nb.njit(parallel=True, cache=True)
def series_weights(offsets, j, mu, n_fluid, out):
    """``out[k] = 2 mu_i / (mu_i + mu_j)`` (1 where both are 0, and for boundary pairs):
    with these pair weights the corrected gradient of ``mu`` is ``2 B_i sum_j V_j
    (mu_ij - mu_i) F_ij r_ij`` for the harmonic ``mu_ij`` of the Laplacian, the gradient
    of the viscosity the Laplacian itself sees between the particles (``mu_ij`` is the
    value midway); equal to the plain corrected gradient to ``O(h |grad mu|^2 / mu)``
    where ``mu`` is smooth."""
    n = offsets.shape[0] - 1
    for i in nb.prange(n):
        mi = mu[i]
        for k in range(offsets[i], offsets[i + 1]):
            jj = j[k]
            s = mi + mu[jj] if jj < n_fluid else 0.0
            out[k] = 2.0 * mi / s if s > 0.0 else 1.0
