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
