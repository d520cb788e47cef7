"""Sparse SPH elliptic operators and their solver (AMG-preconditioned CG).

One assembly serves every elliptic problem of the framework: the pressure Poisson equation
(eq. 21, coefficient ``beta = 1/rho``) and the electric potential (eq. 14-17 leaky
dielectric, ``beta = sigma``). For ``div(beta grad phi) = b`` on the fluid particles,

    L_i(phi) = 2 sum_j V_j beta_ij F_ij (phi_i - phi_j),   beta_ij = 2 b_i b_j / (b_i + b_j)

(harmonic mean; for ``beta = 1/rho`` this is ``2/(rho_i + rho_j)``). Row ``i`` is multiplied
by ``-V_i`` so the matrix is exactly symmetric, with positive diagonal, non-positive
off-diagonals and zero row sums (an M-matrix): CG with classical AMG applies.
Boundary neighbours either drop out (homogeneous Neumann in flux form) or, flagged
Dirichlet, move their known value to the right-hand side.
"""

from __future__ import annotations

import time

import numba as nb
import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import cg
from threadpoolctl import threadpool_limits


@nb.njit(cache=True)
def _row_counts(offsets, j, n_fluid, counts):
    n = offsets.shape[0] - 1
    for i in range(n):
        c = 1
        for k in range(offsets[i], offsets[i + 1]):
            if j[k] < n_fluid:
                c += 1
        counts[i] = c


@nb.njit(parallel=True, cache=True)
def interface_distance(offsets, j, rx, ry, rho, n_fluid, r_close, dist):
    """Distance from each fluid particle near a density interface to the interface
    (``inf`` for particles with no neighbour of another density).

    Interface points are the midpoints of close pairs (``|r_ij| < r_close``) of fluid
    particles of different density, gathered over the particle's own pairs and its fluid
    neighbours' pairs; the distance is to the nearest one. Every particle gets its own
    distance to one common set of points, so the fractions that
    :func:`interface_inverse_density` derives from it are consistent between pairs. On a
    lattice cut by a plane between two rows every such midpoint lies on the plane and
    the distance is exact; on a curved interface the points are about ``dx / 2`` apart
    along it and the distance is off by at most about ``dx / 16``.
    """
    n = offsets.shape[0] - 1
    rc2 = r_close * r_close
    # 1: owns a close pair across the interface; 2: another density within the support
    mark = np.zeros(n, dtype=np.int8)
    for i in nb.prange(n):
        ri = rho[i]
        m = 0
        for k in range(offsets[i], offsets[i + 1]):
            ll = j[k]
            if ll >= n_fluid or rho[ll] == ri:
                continue
            m = 2
            if rx[k] * rx[k] + ry[k] * ry[k] < rc2:
                m = 1
                break
        mark[i] = m
    for i in nb.prange(n):
        best = np.inf
        if mark[i] == 0:
            dist[i] = best
            continue
        ri = rho[i]
        if mark[i] == 1:
            # own close pairs: x_i - midpoint = r_il / 2
            for k in range(offsets[i], offsets[i + 1]):
                ll = j[k]
                if ll >= n_fluid or rho[ll] == ri:
                    continue
                d2 = rx[k] * rx[k] + ry[k] * ry[k]
                if d2 < rc2:
                    best = min(best, 0.25 * d2)
        # neighbours' close pairs: x_i - midpoint = r_ik + r_kl / 2
        for k in range(offsets[i], offsets[i + 1]):
            kk = j[k]
            if kk >= n_fluid or mark[kk] != 1:
                continue
            rk = rho[kk]
            for q in range(offsets[kk], offsets[kk + 1]):
                ll = j[q]
                if ll >= n_fluid or rho[ll] == rk:
                    continue
                d2 = rx[q] * rx[q] + ry[q] * ry[q]
                if d2 >= rc2:
                    continue
                ex = rx[k] + 0.5 * rx[q]
                ey = ry[k] + 0.5 * ry[q]
                best = min(best, ex * ex + ey * ey)
        dist[i] = np.sqrt(best)


@nb.njit(parallel=True, cache=True)
def interface_inverse_density(offsets, j, rho, rho_s, dist, n_fluid, out):
    """Per-pair ``1/rho_ij`` for fluid pairs, with ``rho_ij`` the density averaged along the
    segment ``i -> j``.

    For a pair of one density this is ``1/rho``. Across a density interface the interface
    sits at the fraction ``s = d_i / (d_i + d_j)`` of the segment from ``i``, with ``d`` the
    particles' distances to the interface (:func:`interface_distance`), and
    ``rho_ij = s rho_i + (1 - s) rho_j``: the exact path average for a planar interface.
    Because every pair takes its fraction from the same interface, the pair differences
    of a pressure whose slope jumps with the density (fluids at rest under gravity) are
    those of one pressure field, which is then an exact discrete solution. It is symmetric
    (``s_ji = 1 - s_ij``). Where a distance is missing (``inf``) the interface is placed
    where the smoothed density ``rho_s`` crosses the mean of the two densities. Boundary
    pairs get ``1/rho_i``.
    """
    n = offsets.shape[0] - 1
    for i in nb.prange(n):
        ri = rho[i]
        for k in range(offsets[i], offsets[i + 1]):
            jj = j[k]
            if jj >= n_fluid:
                out[k] = 1.0 / ri
                continue
            rj = rho[jj]
            if rj == ri:
                out[k] = 1.0 / ri
                continue
            sfrac = 0.5
            dsum = dist[i] + dist[jj]
            if np.isfinite(dsum) and dsum > 0.0:
                sfrac = dist[i] / dsum
            else:
                d = rho_s[jj] - rho_s[i]
                if d != 0.0:
                    sfrac = (0.5 * (ri + rj) - rho_s[i]) / d
                    sfrac = min(max(sfrac, 0.0), 1.0)
            out[k] = 1.0 / (sfrac * ri + (1.0 - sfrac) * rj)


@nb.njit(parallel=True, cache=True)
def cap_heavy_pairs(offsets, j, rho, inv_rho_pair, ratio, out):
    """``out = inv_rho_pair``, but at most ``1/rho_i`` where ``rho_i > ratio * rho_j``."""
    n = offsets.shape[0] - 1
    for i in nb.prange(n):
        ri = rho[i]
        lim = 1.0 / ri
        for k in range(offsets[i], offsets[i + 1]):
            c = inv_rho_pair[k]
            if ri > ratio * rho[j[k]] and c > lim:
                c = lim
            out[k] = c


@nb.njit(parallel=True, cache=True)
def harmonic_pair_coefficients(offsets, j, beta, n_fluid, out):
    """Per-pair harmonic mean ``2 b_i b_j / (b_i + b_j)`` (boundary pairs: ``b_i``)."""
    n = offsets.shape[0] - 1
    for i in nb.prange(n):
        bi = beta[i]
        for k in range(offsets[i], offsets[i + 1]):
            jj = j[k]
            if jj >= n_fluid:
                out[k] = bi
            else:
                bj = beta[jj]
                out[k] = 2.0 * bi * bj / (bi + bj) if bi + bj != 0.0 else 0.0


@nb.njit(parallel=True, cache=True)
def _fill(offsets, j, f, vol, cpair, n_fluid, dirichlet, bvalue, pin, indptr, indices, data,
          rhs):
    n = offsets.shape[0] - 1
    for i in nb.prange(n):
        pos = indptr[i]
        indices[pos] = i
        diag = 0.0
        acc = 0.0
        vi = vol[i]
        q = pos + 1
        for k in range(offsets[i], offsets[i + 1]):
            jj = j[k]
            if jj < n_fluid:
                c = 2.0 * vi * vol[jj] * cpair[k] * f[k]     # negative
                indices[q] = jj
                data[q] = 0.0 if (i == pin or jj == pin) else c
                q += 1
                diag -= c
            elif dirichlet[jj]:
                c = 2.0 * vi * vol[jj] * cpair[k] * f[k]
                diag -= c
                acc -= c * bvalue[jj]
        data[pos] = diag
        rhs[i] = acc


def assemble(nbrs, vol, beta, n_fluid, dirichlet=None, bvalue=None, pin=-1, pair_coef=None):
    """Matrix ``A = -V L`` over fluid rows and the Dirichlet contribution to the RHS.

    ``beta`` is the per-particle coefficient (harmonic mean between particles); or pass
    ``pair_coef``, one coefficient per neighbour pair (e.g. from
    :func:`interface_inverse_density`), and ``beta=None``.

    ``dirichlet``/``bvalue`` are per-particle arrays (only boundary entries are read);
    omit them for a pure-Neumann problem. ``pin >= 0`` removes the constant null space of
    a pure-Neumann problem: row and column ``pin`` keep only their diagonal (``phi_pin =
    0``), which leaves the solution of a compatible right-hand side unchanged up to that
    constant while the matrix stays symmetric positive definite.
    """
    n_all = vol.shape[0]
    if pair_coef is None:
        pair_coef = np.empty(nbrs.n_pairs)
        harmonic_pair_coefficients(nbrs.offsets, nbrs.j, beta, n_fluid, pair_coef)
    if dirichlet is None:
        dirichlet = np.zeros(n_all, dtype=np.bool_)
        bvalue = np.zeros(n_all)
    counts = np.empty(n_fluid, dtype=np.int64)
    _row_counts(nbrs.offsets, nbrs.j, n_fluid, counts)
    indptr = np.zeros(n_fluid + 1, dtype=np.int64)
    np.cumsum(counts, out=indptr[1:])
    nnz = int(indptr[-1])
    indices = np.empty(nnz, dtype=np.int64)
    data = np.empty(nnz)
    rhs = np.empty(n_fluid)
    _fill(nbrs.offsets, nbrs.j, nbrs.f, vol, pair_coef, n_fluid, dirichlet, bvalue, pin,
          indptr, indices, data, rhs)
    a = sp.csr_matrix((data, indices.astype(np.int32), indptr.astype(np.int32)),
                      shape=(n_fluid, n_fluid))
    a.has_canonical_format = False
    a.sort_indices()
    return a, rhs


@nb.njit(parallel=True, cache=True)
def flux_divergence(offsets, j, rx, ry, f, vol, u, n_fluid, out):
    """Velocity divergence for the PPE source with the Neumann condition in flux form.

    Boundary particles carry their prescribed (wall) velocity and enter with weight 2:
    the one-sided Laplacian near a wall sees twice the first moment of the missing
    support, so doubling the wall flux makes ``dp/dn = rho (u* - u_wall).n / dt`` hold and
    a hydrostatic pressure is an exact discrete solution.
    """
    n = offsets.shape[0] - 1
    for i in nb.prange(n):
        s = 0.0
        ux = u[i, 0]
        uy = u[i, 1]
        for k in range(offsets[i], offsets[i + 1]):
            jj = j[k]
            c = vol[jj] * f[k] * ((u[jj, 0] - ux) * rx[k] + (u[jj, 1] - uy) * ry[k])
            if jj >= n_fluid:
                c *= 2.0
            s += c
        out[i] = s


@nb.njit(parallel=True, cache=True)
def pressure_acceleration(offsets, j, rx, ry, f, vol, inv_rho_pair, p, binv_fluid, n_fluid,
                          out):
    """``-(1/rho) grad p`` with the corrected gradient over fluid neighbours (eq. 7, 22).

    Each pair's pressure difference is divided by the pair's path-averaged density
    (:func:`interface_inverse_density`) rather than by ``rho_i``: the light phase does not
    feel the heavy phase's pressure gradient at large density ratios, and the operator is
    the one of the pressure equation. For one density it is the corrected gradient / rho.
    """
    n = offsets.shape[0] - 1
    for i in nb.prange(n):
        gx = 0.0
        gy = 0.0
        pi = p[i]
        for k in range(offsets[i], offsets[i + 1]):
            jj = j[k]
            if jj >= n_fluid:
                continue
            c = vol[jj] * (p[jj] - pi) * f[k] * inv_rho_pair[k]
            gx += c * rx[k]
            gy += c * ry[k]
        out[i, 0] = -(binv_fluid[i, 0, 0] * gx + binv_fluid[i, 0, 1] * gy)
        out[i, 1] = -(binv_fluid[i, 1, 0] * gx + binv_fluid[i, 1, 1] * gy)


class SolveFailed(RuntimeError):
    """An elliptic solve stopped above its tolerance."""

    def __init__(self, name, iterations, residual, rtol):
        super().__init__(f"{name} solve did not converge: relative residual {residual:.3e} "
                         f"after {iterations} iterations (rtol {rtol:.1e})")
        self.name = name
        self.iterations = iterations
        self.residual = residual


class AMGSolver:
    """CG preconditioned by classical (Ruge-Stuben) AMG, warm-started.

    The AMG hierarchy is reused across steps while the particle order is unchanged; it is
    rebuilt when the iteration count exceeds both ``rebuild_factor`` times and 6 more than
    the count right after the last rebuild (warm-started counts wobble by a few), or after
    ``invalidate()`` (called when particles are re-sorted).
    For a pure-Neumann problem pass ``pin`` (the row pinned by :func:`assemble`): the
    right-hand side is projected onto the range of the singular operator (zero sum) and
    its pinned entry zeroed; the constant is left to the caller's gauge.
    """

    def __init__(self, name="pressure", rtol=1e-8, maxiter=1000, rebuild_factor=1.5):
        self.name = name
        self.rtol = float(rtol)
        self.maxiter = int(maxiter)
        self.rebuild_factor = float(rebuild_factor)
        self.ml = None
        self.m = None
        self.base_iters = None
        self.stats = {"setup_s": 0.0, "solve_s": 0.0, "iterations": 0, "solves": 0,
                      "rebuilds": 0, "last_iterations": 0, "last_residual": 0.0}

    def invalidate(self) -> None:
        self.ml = None

    def _setup(self, a):
        import logging

        import pyamg

        logging.getLogger("sphframe").debug("%s: AMG setup for %d unknowns", self.name,
                                            a.shape[0])
        t0 = time.perf_counter()
        self.ml = pyamg.ruge_stuben_solver(a, max_coarse=50)
        self.m = self.ml.aspreconditioner(cycle="V")
        self.stats["setup_s"] += time.perf_counter() - t0
        self.stats["rebuilds"] += 1
        self.base_iters = None

    def solve(self, a, b, x0=None, pin=-1):
        if pin >= 0:
            b = b - b.mean()
            b[pin] = 0.0
        bnorm = float(np.linalg.norm(b))
        if bnorm == 0.0:
            return np.zeros_like(b)
        if self.ml is None or self.ml.levels[0].A.shape != a.shape:
            self._setup(a)
        with threadpool_limits(limits=1, user_api="blas"):
            x, it, res = self._cg(a, b, x0)
            if self.base_iters is None:
                self.base_iters = max(it, 4)
            elif (it > self.rebuild_factor * self.base_iters and it > self.base_iters + 6) \
                    or res > self.rtol:
                self._setup(a)
                x, it2, res = self._cg(a, b, x)
                it += it2
                self.base_iters = max(it2, 4)
        self.stats["iterations"] += it
        self.stats["solves"] += 1
        self.stats["last_iterations"] = it
        self.stats["last_residual"] = res
        if not np.isfinite(res) or res > max(10 * self.rtol, 1e-6):
            raise SolveFailed(self.name, it, res, self.rtol)
        return x

    def _cg(self, a, b, x0):
        t0 = time.perf_counter()
        count = [0]

        def cb(_xk):
            count[0] += 1

        x, _info = cg(a, b, x0=x0, rtol=self.rtol, atol=0.0, maxiter=self.maxiter, M=self.m,
                      callback=cb)
        r = b - a @ x
        res = float(np.linalg.norm(r) / np.linalg.norm(b))
        self.stats["solve_s"] += time.perf_counter() - t0
        return x, count[0], res
