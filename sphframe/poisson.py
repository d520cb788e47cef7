"""Sparse SPH elliptic operators and their solver (AMG-preconditioned CG).

One assembly serves every elliptic problem of the framework: the pressure Poisson equation
(eq. 21, coefficient ``beta = 1/rho``) and the electric potential (eq. 14-17 leaky
dielectric, ``beta = sigma``). For ``div(beta grad phi) = b`` on the fluid particles,

    L_i(phi) = 2 sum_j V_j beta_ij F_ij (phi_i - phi_j),   beta_ij = 2 b_i b_j / (b_i + b_j)

(harmonic mean; for ``beta = 1/rho`` this is ``2/(rho_i + rho_j)``). Row ``i`` is multiplied
by ``-V_i`` so the matrix is exactly symmetric, with positive diagonal, non-positive
off-diagonals and zero row sums (an M-matrix): CG with classical AMG applies.
Boundary neighbours either drop out (homogeneous Neumann in flux form) or enter by their
field's condition (:mod:`sphframe.boundary`): a Dirichlet wall by the mirror through its
plane with the wall value on the right-hand side, a Neumann wall by its known flux.
"""

from __future__ import annotations

import math
import time

import numba as nb
import numpy as np
import scipy.sparse as sp

from .boundary import DIRICHLET, NEUMANN, SLIP
from .pairs import HARMONIC, NONE, NONE_2D, NONE_KIND, pair_mean, wall_distances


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
def cap_heavy_pairs(offsets, j, rho, inv_rho_pair, ratio, out, exempt):
    """``out = inv_rho_pair``, but at most ``1/rho_i`` where ``rho_i > ratio * rho_j``,
    except in the rows ``i`` with ``exempt[i]`` (``exempt`` empty: none)."""
    n = offsets.shape[0] - 1
    some = exempt.shape[0] > 0
    for i in nb.prange(n):
        ri = rho[i]
        lim = 1.0 / ri
        if some and exempt[i]:
            lim = np.inf
        for k in range(offsets[i], offsets[i + 1]):
            c = inv_rho_pair[k]
            if ri > ratio * rho[j[k]] and c > lim:
                c = lim
            out[k] = c


@nb.njit(parallel=True, cache=True)
def _fill(offsets, j, f, vol, x, cpair, n_fluid, kind, bvalue, normal, offset, floor, pin,
          indptr, indices, data, rhs):
    n = offsets.shape[0] - 1
    has_bc = kind.shape[0] > 0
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
            elif has_bc and kind[jj] == DIRICHLET:
                # the mirror through the wall plane (sphframe.boundary)
                di, db = wall_distances(x, i, jj, normal, offset, floor)
                c = 2.0 * vi * vol[jj] * (cpair[k] * (1.0 + db / di)) * f[k]
                diag -= c
                acc -= c * bvalue[jj, 0]
            elif has_bc and kind[jj] == NEUMANN:
                di, db = wall_distances(x, i, jj, normal, offset, 0.0)
                acc -= 2.0 * vi * vol[jj] * f[k] * (di + db) * bvalue[jj, 0]
        data[pos] = diag
        rhs[i] = acc


def _buffer(work, name, size, dtype):
    """``size`` entries of the buffer ``name`` in ``work`` (grown by a fifth when too
    small), or a new array without ``work``."""
    if work is None:
        return np.empty(size, dtype=dtype)
    if not isinstance(work, dict):
        raise TypeError(f"assemble: work must be a dict the caller keeps between calls (or "
                        f"None), got {type(work).__name__}")
    buf = work.get(name)
    if buf is None or buf.shape[0] < size:
        buf = work[name] = np.empty(int(size * 1.2) + 16, dtype=dtype)
    return buf[:size]


def assemble(nbrs, vol, beta, n_fluid, dirichlet=None, bvalue=None, pin=-1, pair_coef=None,
             bc=None, floor=0.0, x=None, work=None):
    """Matrix ``A = -V L`` over fluid rows and the boundary contribution to the RHS.

    ``beta`` is the per-particle coefficient (harmonic mean between particles); or pass
    ``pair_coef``, one coefficient per neighbour pair (e.g. the path-averaged ``1/rho_ij``
    of :func:`sphframe.pairs.pair_mean`), and ``beta=None``.

    ``bc`` is the unknown's :class:`~sphframe.boundary.BoundaryCondition` (None: every wall
    pair drops out, a pure-Neumann problem): a Dirichlet wall particle enters by the mirror
    through its wall plane (``floor``, m: the least distance of a fluid particle to the
    plane in it), its value moving to the right-hand side; a Neumann wall particle's known
    flux goes to the right-hand side (``x``: the particle positions, needed with ``bc``).
    Or, without a wall plane, ``dirichlet``/``bvalue`` (per-particle arrays; only boundary
    entries are read) flag boundary particles that carry a known value of their own.
    ``pin >= 0`` removes the constant null space of a
    pure-Neumann problem: row and column ``pin`` keep only their diagonal (``phi_pin =
    0``), which leaves the solution of a compatible right-hand side unchanged up to that
    constant while the matrix stays symmetric positive definite.

    ``work``: a dict the caller keeps between calls; the matrix's arrays are then views of
    buffers kept in it and reused (grown when too small), so that a step does not map and
    fault in fresh pages for them: at 262k unknowns (131 entries a row in 3D, 412 MB)
    that took 0.6 s a step on this machine, ten times the fill itself. The matrix of the
    previous call with the same ``work`` is then overwritten: keep it only until the next.
    """
    if pair_coef is None:
        if beta is None:
            raise ValueError("assemble: give beta (one coefficient per particle) or "
                             "pair_coef (one per neighbour pair); both are None")
        pair_coef = np.empty(nbrs.n_pairs)
        pair_mean(nbrs.offsets, nbrs.j, beta, n_fluid, HARMONIC, NONE, NONE, pair_coef)
    if dirichlet is not None:
        # known values at the particles: a Dirichlet condition without depth (no plane)
        n_all = vol.shape[0]
        kind = np.where(np.asarray(dirichlet, dtype=bool), DIRICHLET, 0).astype(np.int8)
        bv = np.asarray(bvalue, dtype=float).reshape(n_all, 1)
        normal, offset, x, floor = np.zeros((n_all, 1)), np.zeros(n_all), np.zeros((n_all, 1)), 1.0
    elif bc is None:
        kind, bv, normal, offset, x = NONE_KIND, NONE_2D, NONE_2D, NONE, NONE_2D
    else:
        if x is None:
            raise ValueError("assemble: a boundary condition needs the positions x")
        kind, bv, normal, offset = bc.kind, bc.value, bc.normal, bc.offset
    counts = _buffer(work, "counts", n_fluid, np.int32)
    _row_counts(nbrs.offsets, nbrs.j, n_fluid, counts)
    indptr = _buffer(work, "indptr", n_fluid + 1, np.int32)
    indptr[0] = 0
    np.cumsum(counts, out=indptr[1:])
    nnz = int(indptr[-1])
    indices = _buffer(work, "indices", nnz, np.int32)
    data = _buffer(work, "data", nnz, np.float64)
    rhs = _buffer(work, "rhs", n_fluid, np.float64)
    _fill(nbrs.offsets, nbrs.j, nbrs.f, vol, x, pair_coef, n_fluid, kind, bv, normal,
          offset, float(floor), pin, indptr, indices, data, rhs)
    # rows hold the diagonal first, then the neighbours in list order: not sorted by
    # column (CG and the AMG setup, which sorts its own copy, do not need it)
    a = sp.csr_matrix((data, indices, indptr), shape=(n_fluid, n_fluid))
    a.has_sorted_indices = False
    return a, rhs


@nb.njit(parallel=True, cache=True)
def flux_divergence(offsets, j, rx, ry, rz, f, vol, u, n_fluid, kind, normal, u_old, out):
    """Velocity divergence for the PPE source with the Neumann condition in flux form.

    Boundary particles carry their prescribed (wall) velocity and enter with weight 2:
    the one-sided Laplacian near a wall sees twice the first moment of the missing
    support, so doubling the wall flux makes ``dp/dn = rho (u* - u_wall).n / dt`` hold and
    a hydrostatic pressure is an exact discrete solution (the factor 2 is the ratio of the
    Laplacian's pair factor to the gradient's, the same in any dimension). ``rz``: the z
    separations in 3D (:data:`sphframe.pairs.NO_Z` in 2D).

    The wall pair's difference ``u_wall - u*_i`` stands for ``rho^-1 dt grad p``: its
    normal part is the Neumann condition, its tangential part the pressure gradient
    along the wall, which the one-sided Laplacian needs where the missing support is
    lopsided along the wall (at corners; on a lattice row off the wall particles'
    columns). Taking it as ``u_wall - u*`` assumes the fluid ends the step with the wall's
    tangential velocity: right at a no-slip wall, wrong where fluid slides along a
    free-slip one (a uniform stream of 0.1 m/s along a free-slip channel of water, 24 x 24
    particles, carried -0.19 Pa next to the wall and +0.09 Pa in the middle). For a
    free-slip wall particle (``kind == SLIP`` in the velocity's condition, ``normal`` its
    side's inward normal: the :class:`~sphframe.boundary.BoundaryCondition` arrays, empty
    without one) the tangential part is taken as ``u_old_i - u*_i``, the fluid particle's
    own change over the step (``u_old``: the fluid velocities at the step's start): the
    fluid keeps its tangential velocity there, as it does at rest and in a steady
    stream. At rest both forms are the same, so a hydrostatic tank stays exact with
    free-slip sides (corners included). Other wall pairs keep ``u_wall - u*_i`` with the
    same arithmetic as before.
    """
    n = offsets.shape[0] - 1
    three = rz.ndim == 1
    for i in nb.prange(n):
        s = 0.0
        ux = u[i, 0]
        uy = u[i, 1]
        uz = u[i, 2] if three else 0.0
        for k in range(offsets[i], offsets[i + 1]):
            jj = j[k]
            dux = u[jj, 0] - ux
            duy = u[jj, 1] - uy
            duz = (u[jj, 2] - uz) if three else 0.0
            if jj >= n_fluid and jj < kind.shape[0] and kind[jj] == SLIP:
                nx = normal[jj, 0]
                ny = normal[jj, 1]
                nz = normal[jj, 2] if three else 0.0
                dn = dux * nx + duy * ny + duz * nz
                tx = u_old[i, 0] - ux
                ty = u_old[i, 1] - uy
                tz = (u_old[i, 2] - uz) if three else 0.0
                tn = tx * nx + ty * ny + tz * nz
                dux = dn * nx + (tx - tn * nx)
                duy = dn * ny + (ty - tn * ny)
                duz = dn * nz + (tz - tn * nz)
            du = dux * rx[k] + duy * ry[k]
            if three:
                du += duz * rz[k]
            c = vol[jj] * f[k] * du
            if jj >= n_fluid:
                c *= 2.0
            s += c
        out[i] = s


class SolveFailed(RuntimeError):
    """An elliptic solve stopped above its tolerance; ``hint`` is the likely cause its
    owner gave (the run guards print it)."""

    def __init__(self, name, iterations, residual, rtol, hint=""):
        super().__init__(f"{name} solve did not converge: relative residual {residual:.3e} "
                         f"after {iterations} iterations (rtol {rtol:.1e})")
        self.name = name
        self.iterations = iterations
        self.residual = residual
        self.hint = hint


# The sparse loops index with unsigned integers: numba then skips the negative-index
# wraparound test on every access (measured: CSR product 0.39 -> 0.22 ms at 330k entries).
#: the least number of rows a sparse loop of the solvers splits over threads (below it the
#: threads' start costs more than they save); with one thread every loop is the serial one
PAR_MIN = 4096


@nb.njit(cache=True, inline="always")
def _parallel(n, nt):
    """Whether a solver loop over ``n`` rows runs on the ``nt`` threads (the count comes
    from Python: ``numba.get_num_threads()`` inside jitted code would stop numba from
    caching it)."""
    return n >= PAR_MIN and nt > 1


# The solver loops take their vectors as (m, n) arrays of one or two columns (m = 2: the
# pressure and the volume-relaxation potential, which share a matrix, solved together so
# that every pass over the matrix serves both). Each column sees exactly the arithmetic of
# a solve of its own, in the same order: a column's result does not depend on whether it
# was solved alone or beside another.


@nb.njit(cache=True, inline="always")
def _row_product(ptr, idx, val, x, i):
    """Row ``i`` of ``A x`` for the columns of ``x`` (m, n): ``(s0, s1)``, ``s1 = 0``
    for one column."""
    one = np.uint64(1)
    s0 = 0.0
    s1 = 0.0
    k = np.uint64(ptr[i])
    k1 = np.uint64(ptr[i + 1])
    if x.shape[0] == 2:
        while k < k1:
            v = val[k]
            j = np.uint64(idx[k])
            s0 += v * x[0, j]
            s1 += v * x[1, j]
            k += one
    else:
        while k < k1:
            s0 += val[k] * x[0, np.uint64(idx[k])]
            k += one
    return s0, s1


@nb.njit(cache=True, inline="always")
def _relax_row(ptr, idx, val, b, x, xold, i, lo, hi):
    """Gauss-Seidel update of row ``i`` (every column): columns of the matrix in
    ``[lo, hi)`` read ``x`` (the sweep's new values), the others ``xold`` (its start)."""
    one = np.uint64(1)
    two = x.shape[0] == 2
    s0 = b[0, i]
    s1 = b[1, i] if two else 0.0
    d = 0.0
    k = np.uint64(ptr[i])
    k1 = np.uint64(ptr[i + 1])
    base = np.uint64(lo)
    width = np.uint64(hi - lo)
    while k < k1:
        j = idx[k]
        v = val[k]
        if j == i:
            d += v
        elif np.uint64(j) - base < width:           # one unsigned test for lo <= j < hi
            s0 -= v * x[0, np.uint64(j)]
            if two:
                s1 -= v * x[1, np.uint64(j)]
        else:
            s0 -= v * xold[0, np.uint64(j)]
            if two:
                s1 -= v * xold[1, np.uint64(j)]
        k += one
    x[0, i] = s0 / d if d != 0.0 else 0.0
    if two:
        x[1, i] = s1 / d if d != 0.0 else 0.0


@nb.njit(cache=True, inline="always")
def _store_row(out, i, s0, s1):
    out[0, i] = s0
    if out.shape[0] == 2:
        out[1, i] = s1


@nb.njit(parallel=True, cache=True)
def _spmv_threads(ptr, idx, val, x, out):
    for i in nb.prange(ptr.shape[0] - 1):
        s0, s1 = _row_product(ptr, idx, val, x, i)
        _store_row(out, i, s0, s1)


@nb.njit(cache=True)
def _spmv(ptr, idx, val, x, out, nt=1):
    """``out = A x`` column by column (x, out: (m, n))."""
    if _parallel(ptr.shape[0] - 1, nt):
        _spmv_threads(ptr, idx, val, x, out)         # rows are independent: same bits
        return
    for i in range(ptr.shape[0] - 1):
        s0, s1 = _row_product(ptr, idx, val, x, i)
        _store_row(out, i, s0, s1)


@nb.njit(parallel=True, cache=True)
def _gauss_seidel_blocks(ptr, idx, val, b, x, forward, nblk, xold):
    """One Gauss-Seidel sweep in ``nblk`` blocks of rows at once (hybrid Gauss-Seidel):
    within a block the rows are swept in order with the block's new values, across blocks
    the values of the sweep's start are read, so the result does not depend on which
    thread runs first. The backward sweep is the forward one's transpose, block by block,
    so the V-cycle stays symmetric (a CG preconditioner). ``xold``: a work array shaped
    like ``x``, overwritten."""
    n = ptr.shape[0] - 1
    xold[:] = x
    for blk in nb.prange(nblk):
        lo = blk * n // nblk
        hi = (blk + 1) * n // nblk
        for t in range(hi - lo):
            _relax_row(ptr, idx, val, b, x, xold, lo + t if forward else hi - 1 - t, lo, hi)


@nb.njit(cache=True)
def _gauss_seidel(ptr, idx, val, b, x, forward, work, nt=1):
    """One sweep on ``A x = b``; ``work`` (shaped like ``x``) is scratch for the threaded
    sweep."""
    n = ptr.shape[0] - 1
    if _parallel(n, nt):
        _gauss_seidel_blocks(ptr, idx, val, b, x, forward, nt, work)
        return
    for t in range(n):                  # one block: every column reads the new values
        _relax_row(ptr, idx, val, b, x, x, t if forward else n - 1 - t, 0, n)


@nb.njit(parallel=True, cache=True)
def _axpy_threads(y, a, x, c):
    for i in nb.prange(y.shape[1]):
        y[c, i] += a * x[c, i]


@nb.njit(cache=True)
def _axpy(y, a, x, c, nt=1):
    """``y[c] += a x[c]`` (the vector updates of CG and the V-cycle, threaded like the
    products; elementwise, so the bits do not depend on the threads)."""
    if _parallel(y.shape[1], nt):
        _axpy_threads(y, a, x, c)
        return
    for i in range(y.shape[1]):
        y[c, i] += a * x[c, i]


@nb.njit(parallel=True, cache=True)
def _xpay_threads(y, a, x, c):
    for i in nb.prange(y.shape[1]):
        y[c, i] = x[c, i] + a * y[c, i]


@nb.njit(cache=True)
def _xpay(y, a, x, c, nt=1):
    """``y[c] = x[c] + a y[c]``."""
    if _parallel(y.shape[1], nt):
        _xpay_threads(y, a, x, c)
        return
    for i in range(y.shape[1]):
        y[c, i] = x[c, i] + a * y[c, i]


@nb.njit(parallel=True, cache=True)
def _copy_threads(y, x, c):
    for i in nb.prange(y.shape[1]):
        y[c, i] = x[c, i]


@nb.njit(cache=True)
def _copy(y, x, c, nt=1):
    """``y[c] = x[c]`` over ``y``'s length."""
    if _parallel(y.shape[1], nt):
        _copy_threads(y, x, c)
        return
    for i in range(y.shape[1]):
        y[c, i] = x[c, i]


@nb.njit(cache=True)
def _vcycle(r, z, nlev, vo, ap, ai, av, apo, aio, pp, pi, pv, ppo, pio, rp, ri, rv, rpo, rio,
            cinv, xs, bs, ws, nt=1):
    """``z = M r`` (r, z: (m, n)): one V-cycle, forward Gauss-Seidel down, backward up
    (symmetric); ``xs``, ``bs``, ``ws``: the hierarchy's scratch, (m, all levels)."""
    m = r.shape[0]
    n0 = vo[1] - vo[0]
    for c in range(m):
        _copy(bs[:, :n0], r, c, nt)
    for lv in range(nlev - 1):
        a0, a1 = vo[lv], vo[lv + 1]
        A = (ap[apo[lv]:apo[lv] + a1 - a0 + 1], ai[aio[lv]:aio[lv + 1]], av[aio[lv]:aio[lv + 1]])
        x = xs[:, a0:a1]
        b = bs[:, a0:a1]
        x[:] = 0.0
        w = ws[:, a0:a1]                # scratch of the sweep, then the residual
        _gauss_seidel(A[0], A[1], A[2], b, x, True, w, nt)
        _spmv(A[0], A[1], A[2], x, w, nt)
        for c in range(m):
            _xpay(w, -1.0, b, c, nt)        # w = b - w
        R = (rp[rpo[lv]:rpo[lv] + vo[lv + 2] - a1 + 1], ri[rio[lv]:rio[lv + 1]],
             rv[rio[lv]:rio[lv + 1]])
        _spmv(R[0], R[1], R[2], w, bs[:, a1:vo[lv + 2]], nt)
    c0, c1 = vo[nlev - 1], vo[nlev]
    nc = c1 - c0
    for c in range(m):
        for q in range(nc):
            s = 0.0
            for t in range(nc):
                s += cinv[q, t] * bs[c, c0 + t]
            xs[c, c0 + q] = s
    for lv in range(nlev - 2, -1, -1):
        a0, a1 = vo[lv], vo[lv + 1]
        P = (pp[ppo[lv]:ppo[lv] + a1 - a0 + 1], pi[pio[lv]:pio[lv + 1]], pv[pio[lv]:pio[lv + 1]])
        w = ws[:, a0:a1]
        _spmv(P[0], P[1], P[2], xs[:, a1:vo[lv + 2]], w, nt)
        x = xs[:, a0:a1]
        for c in range(m):
            _axpy(x, 1.0, w, c, nt)
        A = (ap[apo[lv]:apo[lv] + a1 - a0 + 1], ai[aio[lv]:aio[lv + 1]], av[aio[lv]:aio[lv + 1]])
        _gauss_seidel(A[0], A[1], A[2], bs[:, a0:a1], x, False, w, nt)   # w is free again
    for c in range(m):
        _copy(z, xs, c, nt)


@nb.njit(parallel=True, cache=True)
def _dot_threads(a, b):
    s = 0.0
    for i in nb.prange(a.shape[0]):
        s += a[i] * b[i]
    return s


@nb.njit(cache=True)
def _dot(a, b, nt=1):
    # a plain loop, not BLAS: a threaded BLAS dot spins up its threads on every call
    # (40k unknowns: 231 ms per solve instead of 45 ms on a busy machine)
    if _parallel(a.shape[0], nt):
        return _dot_threads(a, b)
    s = 0.0
    for i in range(a.shape[0]):
        s += a[i] * b[i]
    return s


@nb.njit(cache=True)
def _dots(a, b, nt=1):
    """The dot product of each column pair of ``a`` and ``b`` (m, n)."""
    out = np.empty(a.shape[0])
    for c in range(a.shape[0]):
        out[c] = _dot(a[c], b[c], nt)
    return out


@nb.njit(cache=True)
def _residual(ptr, idx, val, b, x, r, nt=1):
    """``r = b - A x`` (m, n); returns each column's ``|b|``."""
    _spmv(ptr, idx, val, x, r, nt)
    m, n = b.shape
    bn = np.empty(m)
    for c in range(m):
        _xpay(r, -1.0, b, c, nt)            # r = b - A x
        s = 0.0
        for i in range(n):                  # in order, whatever the threads
            s += b[c, i] * b[c, i]
        bn[c] = np.sqrt(s)
    return bn


@nb.njit(cache=True)
def _precondition(r, z, h, nt=1):
    """``z = M^-1 r`` (m, n): one V-cycle of the flattened hierarchy ``h``
    (:func:`_flatten`)."""
    nlev, vo, ap, ai, av, apo, aio, pp, pi, pv, ppo, pio, rp, ri, rv, rpo, rio, cinv, xs, bs, \
        ws = h
    m = r.shape[0]
    if xs.shape[0] < m:
        raise ValueError("V-cycle: the hierarchy's scratch has fewer columns than the vectors")
    _vcycle(r, z, nlev, vo, ap, ai, av, apo, aio, pp, pi, pv, ppo, pio, rp, ri, rv, rpo, rio,
            cinv, xs[:m], bs[:m], ws[:m], nt)


@nb.njit(cache=True)
def _pcg(ptr, idx, val, b, x, rtol, maxiter, h, nt=1):
    """Preconditioned CG on ``A x = b`` for each column of ``b`` (m, n) (``A`` CSR), from
    the guess in ``x`` (updated in place); column ``c`` stops at ``|r| <= rtol[c] |b|``
    or after ``maxiter[c]`` iterations and is then left alone while the others go on.
    Returns (iterations, true relative residual), one per column."""
    m, n = b.shape
    r = np.empty((m, n))
    z = np.empty((m, n))
    q = np.empty((m, n))
    p = np.zeros((m, n))
    bn = _residual(ptr, idx, val, b, x, r, nt)
    tol = rtol * bn
    rn = np.sqrt(_dots(r, r, nt))
    it = np.zeros(m, dtype=np.int64)
    active = (rn > tol) & (it < maxiter)
    rz = np.zeros(m)
    if active.any():
        _precondition(r, z, h, nt)
        p[:] = z
        rz = _dots(r, z, nt)
        while active.any():
            _spmv(ptr, idx, val, p, q, nt)
            pq = _dots(p, q, nt)
            for c in range(m):
                if not active[c]:
                    continue
                if not (pq[c] > 0.0):
                    active[c] = False       # not positive definite (or breakdown)
                    continue
                alpha = rz[c] / pq[c]
                _axpy(x, alpha, p, c, nt)
                _axpy(r, -alpha, q, c, nt)
                it[c] += 1
            rn = np.sqrt(_dots(r, r, nt))
            for c in range(m):
                if active[c] and (rn[c] <= tol[c] or not np.isfinite(rn[c])
                                  or it[c] >= maxiter[c]):
                    active[c] = False
            if not active.any():
                break
            _precondition(r, z, h, nt)
            rz_new = _dots(r, z, nt)
            for c in range(m):
                if not active[c]:
                    continue
                if not (rz[c] > 0.0 and np.isfinite(rz_new[c])):
                    active[c] = False       # the preconditioner broke down
                    continue
                beta = rz_new[c] / rz[c]
                rz[c] = rz_new[c]
                _xpay(p, beta, z, c, nt)
    _residual(ptr, idx, val, b, x, q, nt)
    return it, np.sqrt(_dots(q, q, nt)) / bn


@nb.njit(cache=True)
def _spmv1(ptr, idx, val, x, out, nt=1):
    _spmv(ptr, idx, val, x.reshape((1, x.shape[0])), out.reshape((1, out.shape[0])), nt)


@nb.njit(cache=True)
def _precondition1(r, z, h, nt=1):
    _precondition(r.reshape((1, r.shape[0])), z.reshape((1, z.shape[0])), h, nt)


@nb.njit(cache=True)
def _residual1(ptr, idx, val, b, x, r, nt=1):
    return _residual(ptr, idx, val, b.reshape((1, b.shape[0])), x.reshape((1, x.shape[0])),
                     r.reshape((1, r.shape[0])), nt)[0]


@nb.njit(cache=True)
def _pbicgstab(ptr, idx, val, b, x, rtol, maxiter, h, nt=1):
    """BiCGSTAB (van der Vorst 1992) on ``A x = b`` with the V-cycle as right
    preconditioner, for non-symmetric matrices; from the guess in ``x`` (updated in
    place), stops at ``|r| <= rtol |b|``. An iteration costs two V-cycles and two
    products. Returns (iterations, true relative residual)."""
    n = b.shape[0]
    r = np.empty(n)
    bn = _residual1(ptr, idx, val, b, x, r, nt)
    tol = rtol * bn
    rn = np.sqrt(_dot(r, r, nt))
    it = 0
    if rn > tol:
        r0 = r.copy()
        p = np.zeros(n)
        v = np.zeros(n)
        ph = np.empty(n)
        sh = np.empty(n)
        s = np.empty(n)
        t = np.empty(n)
        rho_old = 1.0
        alpha = 1.0
        omega = 1.0
        while it < maxiter:
            rho = _dot(r0, r, nt)
            if rho == 0.0 or omega == 0.0:
                break                                   # breakdown
            beta = (rho / rho_old) * (alpha / omega)
            for i in range(n):
                p[i] = r[i] + beta * (p[i] - omega * v[i])
            _precondition1(p, ph, h, nt)
            _spmv1(ptr, idx, val, ph, v, nt)
            rv0 = _dot(r0, v, nt)
            if rv0 == 0.0:
                break
            alpha = rho / rv0
            for i in range(n):
                s[i] = r[i] - alpha * v[i]
            it += 1
            sn = np.sqrt(_dot(s, s, nt))
            if sn <= tol or not np.isfinite(sn):
                for i in range(n):
                    x[i] += alpha * ph[i]
                break
            _precondition1(s, sh, h, nt)
            _spmv1(ptr, idx, val, sh, t, nt)
            tt = _dot(t, t, nt)
            omega = _dot(t, s, nt) / tt if tt > 0.0 else 0.0
            for i in range(n):
                x[i] += alpha * ph[i] + omega * sh[i]
                r[i] = s[i] - omega * t[i]
            rn = np.sqrt(_dot(r, r, nt))
            if rn <= tol or not np.isfinite(rn):
                break
            rho_old = rho
    _residual1(ptr, idx, val, b, x, r, nt)
    return it, np.sqrt(_dot(r, r, nt)) / bn


@nb.njit(cache=True)
def _sparsify(ptr, idx, val, drop, out_ptr, out_idx, out_val):
    n = ptr.shape[0] - 1
    # each row's |diagonal| and strongest off-diagonal coupling, in one pass. The strongest
    # is kept whatever its size: a row whose couplings are all weak against its
    # neighbours' diagonals (a light particle cut off among heavy ones at a density ratio
    # of 1000) would otherwise lose all of them and, its row sum being zero, its diagonal
    # with them (a zero pivot in the smoother)
    d = np.empty(n)
    strongest = np.empty(n)
    for i in range(n):
        di = 0.0
        si = 0.0
        for k in range(ptr[i], ptr[i + 1]):
            if idx[k] == i:
                di += val[k]
            else:
                si = max(si, abs(val[k]))
        d[i] = abs(di)
        strongest[i] = si
    q = 0
    out_ptr[0] = 0
    for i in range(n):
        lump = 0.0
        diag_at = -1
        di = d[i]
        si = strongest[i]
        for k in range(ptr[i], ptr[i + 1]):
            j = idx[k]
            v = val[k]
            if j == i:
                if diag_at >= 0:
                    out_val[diag_at] += v
                    continue
                diag_at = q
            else:
                # weak: below the row's strongest (the cheapest test, and the one that
                # fails most often, first), below drop sqrt(|a_ii a_jj|), below the
                # column's strongest
                av = abs(v)
                ju = np.uint32(j)
                if av < si and av <= drop * np.sqrt(di * d[ju]) and av < strongest[ju]:
                    lump += v
                    continue
            out_idx[q] = j
            out_val[q] = v
            q += 1
        if diag_at < 0 and lump != 0.0:
            out_idx[q] = i
            out_val[q] = 0.0
            diag_at = q
            q += 1
        if diag_at >= 0:
            out_val[diag_at] += lump
        out_ptr[i + 1] = q
    return q


def sparsified(a, drop, sort=True):
    """``a`` without its weak off-diagonal entries (``|a_ij| <= drop sqrt(|a_ii a_jj|)``,
    unless the entry is the strongest coupling of row ``i`` or of row ``j``), each dropped
    entry added to its row's diagonal: the row sums are kept, the pattern stays symmetric,
    an M-matrix stays one and no row is left without a coupling. The preconditioner is
    built on it."""
    a = a.tocsr()
    n = a.shape[0]
    ptr = np.empty(n + 1, dtype=np.int64)
    idx = np.empty(a.nnz + n, dtype=np.int32)
    val = np.empty(a.nnz + n)
    m = _sparsify(a.indptr, a.indices, a.data, float(drop), ptr, idx, val)
    out = sp.csr_matrix((val[:m], idx[:m], ptr), shape=a.shape)
    out.has_sorted_indices = False
    if sort:
        out.sort_indices()
    return out


@nb.njit(cache=True)
def scale_rows(indptr, data, d):
    """Multiply row ``i`` of a CSR matrix by ``d[i]`` in place."""
    for i in range(indptr.shape[0] - 1):
        for k in range(indptr[i], indptr[i + 1]):
            data[k] *= d[i]


@nb.njit(parallel=True, cache=True)
def row_pair_values(offsets, values, out):
    """``out[k] = values[i]`` for every pair ``k`` of row ``i``: a per-particle
    coefficient as a per-pair one."""
    n = offsets.shape[0] - 1
    for i in nb.prange(n):
        for k in range(offsets[i], offsets[i + 1]):
            out[k] = values[i]


class AMGSolver:
    """CG preconditioned by classical (Ruge-Stuben) AMG, warm-started.

    ``method="bicgstab"`` runs BiCGSTAB instead of CG, with the same V-cycle as right
    preconditioner, for a non-symmetric matrix (two V-cycles and two products per
    iteration); a pure-Neumann system then needs the left null vector of its operator
    (``solve(..., null=y)``) to project the right-hand side onto the range.

    The hierarchy (pyamg) is built on the matrix without its weak couplings
    (:func:`sparsified`, ``drop``; a pair-interaction stencil has ~33 entries per row, of
    which the weak far ones add little to the preconditioner but triple the smoothing
    cost); CG runs on the full matrix, so the solution is that of the full matrix to
    ``rtol``. The V-cycle (one forward Gauss-Seidel sweep down, one backward up, dense
    coarsest solve) and CG run in one numba call per solve.

    The coarsening (C/F splitting and interpolation) is reused across steps while the
    particle order is unchanged. As the matrix drifts from the one the operators were
    built from, the iteration count creeps up; the operators are then refreshed on the
    kept coarsening (:meth:`_refresh`, a third of a setup's cost) at the next solve, once
    the iterations beyond the count of the first solve after the last setup or refresh
    add up to more than a refresh costs, or when a count exceeds ``rebuild_factor``
    times that count plus 6. The coarsening itself is redone (a full setup) once the
    iterations beyond the count after the last full setup add up to the cost of a setup,
    when a solve does not converge within ``maxiter``, and after ``invalidate()``; when
    particles are re-sorted, :meth:`permute` carries the coarsening over to the new
    numbering. The costs are counted in iterations (:attr:`setup_iterations`,
    :attr:`refresh_iterations`), not in measured seconds: the decisions, and so the
    run's figures, do not depend on the machine's load (a time-based rule made two runs
    of one scene differ in the fourth digit).
    For a pure-Neumann problem pass ``pin`` (the row pinned by :func:`assemble`): the
    right-hand side is projected onto the range of the singular operator (zero sum) and
    its pinned entry zeroed; the constant is left to the caller's gauge.
    """

    #: cost of a full setup, and of a refresh of the operators, in iterations of the
    #: solve (measured 26-114 and 13-49 for 1.6k-26k unknowns on a loaded 2-core machine:
    #: a setup costs about three refreshes)
    setup_iterations = 40.0
    refresh_iterations = 13.0

    def __init__(self, name="pressure", rtol=1e-8, maxiter=1000, rebuild_factor=1.5,
                 drop=0.02, method="cg", hint=""):
        if method not in ("cg", "bicgstab"):
            raise ValueError(f"AMGSolver: method must be 'cg' or 'bicgstab', got {method!r}")
        self.method = method
        self.name = name
        self.hint = hint
        self.rtol = float(rtol)
        self.maxiter = int(maxiter)
        self.rebuild_factor = float(rebuild_factor)
        self.drop = float(drop)
        self.ml = None
        self.m = None
        self._setup_cost = self.setup_iterations
        self._refresh_cost = self.refresh_iterations
        self._setup_iters = None
        self._excess_setup_it = 0.0
        self._new_base()
        self.stats = {"setup_s": 0.0, "solve_s": 0.0, "iterations": 0, "solves": 0,
                      "rebuilds": 0, "refreshes": 0, "last_iterations": 0,
                      "last_residual": 0.0}

    def invalidate(self) -> None:
        self.ml = None

    def share(self, other: AMGSolver, a) -> None:
        """Precondition with ``other``'s hierarchy for its matrix ``a`` (set up now if
        ``other`` dropped it): no setup or refresh of its own unless a solve fails to
        converge."""
        if other._unknowns() != a.shape[0]:
            other._setup(a)
        self.ml, self.m = other.ml, other.m
        self._new_base()
        self._setup_iters = None
        self._excess_setup_it = 0.0
        self._setup_cost = self._refresh_cost = float("inf")

    def permute(self, perm) -> None:
        """The unknowns were renumbered (``new[i] = old[perm[i]]``): carry the coarsening
        over (rows of the finest interpolation permuted) and refresh the operators at the
        next solve, instead of a new setup."""
        if self.ml is None:
            return
        lv = self.ml.levels[0]
        if len(self.ml.levels) == 1 or lv.P.shape[0] != len(perm):
            self.ml = None
            return
        lv.P = lv.P.tocsr()[perm, :]
        lv.R = lv.P.T.tocsr()
        # the finest matrix itself is not permuted: the refresh at the next solve
        # replaces it with the new one
        self._refresh_due = True

    def _setup(self, a):
        import logging

        import pyamg

        logging.getLogger("sphframe").debug("%s: AMG setup for %d unknowns", self.name,
                                            a.shape[0])
        t0 = time.perf_counter()
        # the old hierarchy goes before the new one is built (a solver sharing it keeps
        # its own reference): the two are never held at once
        self.ml = self.m = None
        s = sparsified(a, self.drop) if self.drop > 0.0 else a.sorted_indices()
        self.ml = pyamg.ruge_stuben_solver(s, max_coarse=50)
        self.m = _flatten(self.ml)
        _drop_operators(self.ml)
        self.stats["setup_s"] += time.perf_counter() - t0
        self.stats["rebuilds"] += 1
        self._setup_cost = self.setup_iterations
        self._refresh_cost = self.refresh_iterations
        self._setup_iters = None
        self._excess_setup_it = 0.0
        self._new_base()

    def _refresh(self, a):
        """New operators on the kept coarsening: level 0 from ``a``, the coarser ones by
        the Galerkin products ``R A P`` with the kept interpolation."""
        t0 = time.perf_counter()
        levels = self.ml.levels
        self.m = None                   # the old operators go before the new ones are made
        levels[0].A = sparsified(a, self.drop, sort=False) if self.drop > 0.0 else a
        for lo, hi in zip(levels[:-1], levels[1:], strict=False):
            hi.A = (lo.R @ lo.A @ lo.P).tocsr()
        self.m = _flatten(self.ml)
        _drop_operators(self.ml)
        self.stats["setup_s"] += time.perf_counter() - t0
        self.stats["refreshes"] += 1
        self._new_base()

    def _unknowns(self):
        """The rows of the hierarchy's finest level (None without a hierarchy)."""
        return None if self.ml is None or self.m is None else int(self.m[1][1])

    def level_matrix(self, k=0):
        """Level ``k``'s operator of the V-cycle (0: the finest, the sparsified pressure
        matrix) as a SciPy CSR matrix, a copy; the coarsest level is solved densely and
        has none."""
        if self.m is None:
            raise ValueError(f"{self.name}: no AMG hierarchy yet (it is built at the first "
                             f"solve)")
        nlev, vo, ap, ai, av, apo, aio = self.m[:7]
        if not 0 <= k < nlev - 1:
            raise ValueError(f"level_matrix: k must be in [0, {nlev - 2}] (the stored levels of "
                             f"this {nlev}-level hierarchy), got {k}")
        n = int(vo[k + 1] - vo[k])
        return sp.csr_matrix((av[aio[k]:aio[k + 1]].copy(), ai[aio[k]:aio[k + 1]].copy(),
                              ap[apo[k]:apo[k] + n + 1].copy()), shape=(n, n))

    def _new_base(self):
        self.base_iters = None
        self._excess_it = 0.0
        self._refresh_due = False

    def solve(self, a, b, x0=None, pin=-1, null=None):
        """Solve ``a x = b`` from ``x0``. With ``pin >= 0`` (a pure-Neumann matrix pinned
        by :func:`assemble`) ``b`` is first projected onto the operator's range: made
        orthogonal to its left null vector ``null`` (default the constants, right for a
        symmetric operator), then its pinned entry zeroed."""
        b, bnorm = self._range(b, pin, null)
        if bnorm == 0.0:
            return np.zeros_like(b)
        self._ready(a)
        x, it, res = self._cg(a, b, x0)
        return self._finish(a, b, x, it, res)

    def solve_pair(self, a, b, x0, other: AMGSolver, b2, x02, pin=-1):
        """``self.solve(a, b, x0, pin)``, then ``other`` on the same symmetric matrix with
        this solver's hierarchy (:meth:`share`) for ``b2`` from ``x02``, in one CG run
        whose passes over the matrices serve both right-hand sides (each column's
        arithmetic is that of its own solve, so both results and both solvers' counts are
        those of the two solves in sequence; the CG time is booked to this solver).
        Returns ``(x, x2)``; a failure of this solve raises :class:`SolveFailed`, one of
        ``other``'s is returned in place of ``x2``."""
        b1, bn1 = self._range(b, pin, None)
        b2r, bn2 = other._range(b2, pin, None)
        if bn1 == 0.0 or bn2 == 0.0 or "cg" != self.method or "cg" != other.method:
            return self.solve(a, b, x0, pin), self._solve_shared(other, a, b2, x02, pin)
        self._ready(a)
        other.share(self, a)
        ml = self.ml
        if self.m[-1].shape[0] < 2:
            # scratch for two columns on every level (grown once; one-column solves use
            # its first row)
            tot = self.m[-1].shape[1]
            self.m = self.m[:-3] + tuple(np.zeros((2, tot)) for _ in range(3))
            other.m = self.m
        t0 = time.perf_counter()
        a = a.tocsr()
        bb = np.stack([b1, b2r])
        xx = np.zeros_like(bb)
        for k, guess in enumerate((x0, x02)):
            if guess is not None:
                xx[k] = guess
        its, ress = _pcg(a.indptr, a.indices, np.asarray(a.data, dtype=float), bb, xx,
                         np.array([self.rtol, other.rtol]),
                         np.array([self.maxiter, other.maxiter]), self.m,
                         nb.get_num_threads())
        self.stats["solve_s"] += time.perf_counter() - t0
        x = self._finish(a, b1, xx[0], int(its[0]), float(ress[0]))
        if self.ml is not ml:
            # this solve's bookkeeping set the hierarchy up anew (or dropped it): the
            # second solve, in sequence, would have used the new one
            return x, self._solve_shared(other, a, b2, x02, pin)
        try:
            return x, other._finish(a, b2r, xx[1], int(its[1]), float(ress[1]))
        except SolveFailed as exc:
            return x, exc

    def _solve_shared(self, other, a, b, x0, pin):
        other.share(self, a)
        try:
            return other.solve(a, b, x0=x0, pin=pin)
        except SolveFailed as exc:
            return exc

    @staticmethod
    def _range(b, pin, null):
        """``b`` projected onto the range of a pinned pure-Neumann operator (see
        :meth:`solve`), and its norm."""
        if pin >= 0:
            if null is None:
                b = b - b.mean()
            else:
                b = b - null * (_dot(null, b) / _dot(null, null))
            b[pin] = 0.0
        return b, math.sqrt(_dot(b, b))

    def _ready(self, a):
        """The hierarchy for ``a``: set up, or its operators refreshed, when due; a matrix
        the setup cannot take (non-finite or degenerate entries: absurd material values,
        a state gone bad) is a :class:`SolveFailed`."""
        try:
            if self._unknowns() != a.shape[0]:
                self._setup(a)
            elif self._refresh_due:
                self._refresh(a)
        except (np.linalg.LinAlgError, ZeroDivisionError, FloatingPointError) as exc:
            self.ml = None
            hint = f"its AMG setup failed: {exc}" + (f"; {self.hint}" if self.hint else "")
            raise SolveFailed(self.name, 0, float("nan"), self.rtol, hint) from exc

    def _finish(self, a, b, x, it, res):
        """After a CG run: a rebuild and a second run if it did not converge, the
        hierarchy's ageing, the counts; raises :class:`SolveFailed` on failure."""
        if res > self.rtol:
            # not converged within maxiter with the old hierarchy: rebuild and go on
            self._setup(a)
            x, it2, res = self._cg(a, b, x)
            it += it2
        else:
            if self._setup_iters is None:
                self._setup_iters = max(it, 1)
            # the coarsening ages too: a full setup once the iterations spent above the
            # count right after the last setup have cost as much as that setup
            self._excess_setup_it += max(it - self._setup_iters, 0)
            if self._excess_setup_it > self._setup_cost:
                self.ml = None
            elif self.base_iters is None:
                self.base_iters = max(it, 1)
            else:
                # the matrix drifts away from the one the operators were built from and
                # the count creeps up: refresh them once the iterations spent above the
                # count right after the last setup or refresh have cost as much as a
                # refresh
                self._excess_it += max(it - self.base_iters, 0)
                if self._excess_it > self._refresh_cost or it > self.rebuild_factor * max(
                        self.base_iters, 4) + 6:
                    self._refresh_due = True
        self.stats["iterations"] += it
        self.stats["solves"] += 1
        self.stats["last_iterations"] = it
        self.stats["last_residual"] = res
        if not np.isfinite(res) or res > max(10 * self.rtol, 1e-6):
            raise SolveFailed(self.name, it, res, self.rtol, self.hint)
        return x

    def _cg(self, a, b, x0):
        t0 = time.perf_counter()
        a = a.tocsr()
        x = np.zeros(b.shape[0]) if x0 is None else np.array(x0, dtype=float)
        args = (a.indptr, a.indices, np.asarray(a.data, dtype=float))
        b = np.ascontiguousarray(b, dtype=float)
        if self.method == "cg":
            it, res = _pcg(*args, b.reshape(1, -1), x.reshape(1, -1), np.array([self.rtol]),
                           np.array([self.maxiter]), self.m, nb.get_num_threads())
            it, res = it[0], res[0]
        else:
            it, res = _pbicgstab(*args, b, x, self.rtol, self.maxiter, self.m,
                                 nb.get_num_threads())
        self.stats["solve_s"] += time.perf_counter() - t0
        return x, int(it), float(res)


def _drop_operators(ml):
    """Drop the pyamg hierarchy's operators once :func:`_flatten` has copied them: the
    V-cycle reads the flattened arrays, and a refresh recomputes every operator from the
    new matrix and the kept interpolation, so the second copy only cost memory (245 bytes
    per particle at Taylor-Green nx 400). The interpolations stay (a refresh and
    :meth:`AMGSolver.permute` use them). With the old flattened arrays released before a
    setup or refresh builds the new ones, that run's peak fell from 4751 to 4330 bytes
    per particle (one thread, 23 steps, one refresh), bit for bit the same run."""
    for lv in ml.levels:
        lv.A = None


def _flatten(ml):
    """The pyamg hierarchy as concatenated arrays for :func:`_vcycle`."""
    levels = ml.levels
    nlev = len(levels)
    sizes = [lv.A.shape[0] for lv in levels]
    vo = np.zeros(nlev + 1, dtype=np.int64)
    vo[1:] = np.cumsum(sizes)

    def cat(mats):
        mats = [m.tocsr() for m in mats] or [sp.csr_matrix((0, 0))]
        ptr_off = np.zeros(len(mats) + 1, dtype=np.int64)
        idx_off = np.zeros(len(mats) + 1, dtype=np.int64)
        for k, m in enumerate(mats):
            ptr_off[k + 1] = ptr_off[k] + m.shape[0] + 1
            idx_off[k + 1] = idx_off[k] + m.nnz
        # ptr_off[k] .. ptr_off[k] + rows: level k's indptr (rows + 1 entries)
        ptr = np.concatenate([m.indptr.astype(np.int64) for m in mats])
        # column numbers fit in 32 bits (the rows' pointers stay 64-bit): a quarter less
        # memory traffic per entry in every V-cycle sweep than int64 indices
        idx = np.concatenate([m.indices.astype(np.int32) for m in mats])
        val = np.concatenate([np.asarray(m.data, dtype=float) for m in mats])
        return ptr, idx, val, ptr_off, idx_off

    ap, ai, av, apo, aio = cat([lv.A for lv in levels[:-1]])
    pp, pi, pv, ppo, pio = cat([lv.P for lv in levels[:-1]])
    rp, ri, rv, rpo, rio = cat([lv.R for lv in levels[:-1]])
    coarse = levels[-1].A.toarray()
    if not np.all(np.isfinite(coarse)):
        raise np.linalg.LinAlgError("the coarsest operator has non-finite entries")
    cinv = np.linalg.pinv(coarse)
    tot = int(vo[-1])
    # level k's indptr starts at ptr_off[k] (its rows follow from vo)
    return (nlev, vo, ap, ai, av, apo, aio, pp, pi, pv, ppo, pio, rp, ri, rv, rpo, rio, cinv,
            np.zeros((1, tot)), np.zeros((1, tot)), np.zeros((1, tot)))   # one column's scratch
