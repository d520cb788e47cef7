"""PPE assembly ``A = -V L`` with ``L_i(phi) = 2 sum_j V_j beta_ij F_ij (phi_i - phi_j)`` and
its AMG-preconditioned CG solver, against manufactured solutions."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from particle_sets import dirichlet_box

from sphframe.poisson import AMGSolver, SolveFailed, assemble


def wave(x):
    return np.sin(2 * np.pi * x[:, 0]) * np.sin(2 * np.pi * x[:, 1])


def lap_wave(x):
    return -8 * np.pi**2 * wave(x)


def offdiag(a):
    o = sp.csr_matrix(a, copy=True)
    o.setdiag(0.0)
    o.eliminate_zeros()
    return o


@pytest.mark.parametrize("n, tol", [(20, 0.06), (30, 0.035), (40, 0.025)])
def test_operator_approximates_laplacian_periodic(make_cloud, n, tol):
    # measured 4.8e-2, 2.7e-2, 1.9e-2: a factor-2 slip in the coefficient gives ~1 (or 0.5)
    c = make_cloud(n, periodic=True)
    a, rhs = assemble(c.nbrs, c.vol, np.ones(c.n), c.n)
    approx = (a @ wave(c.x)) / (-c.vol)
    exact = lap_wave(c.x)
    assert np.abs(approx - exact).max() / np.abs(exact).max() < tol
    assert np.all(rhs == 0.0)                       # pure Neumann: nothing moves to the RHS


def test_assemble_without_coefficients_names_them(make_cloud):
    # neither per-particle nor per-pair coefficients: a ValueError naming both arguments,
    # not a typing error from inside the numba kernel
    c = make_cloud(10, periodic=True)
    with pytest.raises(ValueError, match="give beta .* or pair_coef"):
        assemble(c.nbrs, c.vol, None, c.n)


def test_operator_scales_with_beta(make_cloud):
    c = make_cloud(20, periodic=True)
    a1, _ = assemble(c.nbrs, c.vol, np.ones(c.n), c.n)
    a3, _ = assemble(c.nbrs, c.vol, np.full(c.n, 3.0), c.n)
    assert abs(a3 - 3.0 * a1).max() < 1e-12 * abs(a1).max()


def test_entries_follow_the_formula(make_cloud, pairs_of):
    c = make_cloud(16, jitter=0.2, seed=21, periodic=True)
    rng = np.random.default_rng(0)
    beta = rng.uniform(0.5, 2.0, c.n)
    a, _ = assemble(c.nbrs, c.vol, beta, c.n)
    a = a.tocsr()
    nb = c.nbrs
    for (i, j), k in list(pairs_of(nb).items())[::37]:
        bij = 2 * beta[i] * beta[j] / (beta[i] + beta[j])
        assert a[i, j] == pytest.approx(2 * c.vol[i] * c.vol[j] * bij * nb.f[k], rel=1e-12)


@pytest.mark.parametrize("jitter", [0.0, 0.2])
def test_matrix_is_a_symmetric_m_matrix_with_zero_row_sums(make_cloud, jitter):
    c = make_cloud(24, jitter=jitter, seed=22, periodic=True)
    a, _ = assemble(c.nbrs, c.vol, np.ones(c.n), c.n)
    scale = abs(a).max()
    assert abs(a - a.T).max() <= 1e-12 * scale
    assert np.abs(np.asarray(a.sum(axis=1)).ravel()).max() <= 1e-12 * scale
    assert np.all(a.diagonal() > 0)
    o = offdiag(a)
    assert o.nnz > 10 * c.n
    assert o.data.max() <= 0.0
    # the sparsity pattern is the neighbour graph plus the diagonal
    assert a.nnz == c.nbrs.n_pairs + c.n
    assert a.has_sorted_indices


def test_variable_beta_harmonic_mean_keeps_symmetry(make_cloud, pairs_of):
    c = make_cloud(24, jitter=0.1, seed=23, periodic=True)
    beta = np.where(c.x[:, 0] < 0.5, 1.0, 1.0 / 1000.0)    # e.g. 1/rho for water and air
    a, _ = assemble(c.nbrs, c.vol, beta, c.n)
    scale = abs(a).max()
    assert abs(a - a.T).max() <= 1e-12 * scale
    assert np.abs(np.asarray(a.sum(axis=1)).ravel()).max() <= 1e-12 * scale
    assert offdiag(a).data.max() <= 0.0
    # an interface pair carries 2 b_i b_j / (b_i + b_j), dominated by the small value
    ij = next((i, j) for (i, j) in pairs_of(c.nbrs) if beta[i] != beta[j])
    k = pairs_of(c.nbrs)[ij]
    hm = 2 * 1.0 * 1e-3 / (1.0 + 1e-3)
    assert a[ij] == pytest.approx(2 * c.vol[ij[0]] * c.vol[ij[1]] * hm * c.nbrs.f[k], rel=1e-12)


def test_pin_keeps_symmetry_and_isolates_the_pinned_row(make_cloud):
    c = make_cloud(14, jitter=0.1, seed=24, periodic=True)
    a0, _ = assemble(c.nbrs, c.vol, np.ones(c.n), c.n)
    a, _ = assemble(c.nbrs, c.vol, np.ones(c.n), c.n, pin=7)
    assert abs(a - a.T).max() == 0.0
    row = a.getrow(7).toarray().ravel()
    col = a.getcol(7).toarray().ravel()
    assert np.count_nonzero(row) == 1 and row[7] > 0
    assert np.count_nonzero(col) == 1
    assert a[7, 7] == a0[7, 7]
    # every other entry is unchanged
    d = (a - a0).tocoo()
    touched = (d.row == 7) | (d.col == 7) | (d.data == 0)
    assert np.all(touched)
    # positive definite now: the smallest eigenvalue is positive
    lam = np.linalg.eigvalsh(a.toarray())
    assert lam.min() > 0


@pytest.mark.parametrize("jitter", [0.0, 0.1])
def test_solve_recovers_manufactured_solution_up_to_a_constant(make_cloud, jitter):
    # measured: max error 2.8e-2 (regular) and 3.0e-2 (jitter 0.1) at n = 30
    c = make_cloud(30, jitter=jitter, seed=25, periodic=True)
    a, _ = assemble(c.nbrs, c.vol, np.ones(c.n), c.n, pin=0)
    rhs = -c.vol * lap_wave(c.x)
    solver = AMGSolver("test", rtol=1e-10)
    phi = solver.solve(a, rhs, pin=0)
    assert phi[0] == 0.0                       # the gauge of the pinned row
    err = (phi - phi.mean()) - (wave(c.x) - wave(c.x).mean())
    assert np.abs(err).max() < 0.04
    assert solver.stats["solves"] == 1 and solver.stats["rebuilds"] == 1
    assert 0 < solver.stats["last_iterations"] < 50
    assert solver.stats["last_residual"] <= 1e-9
    # the caller's right-hand side is not modified by the projection onto the range
    np.testing.assert_array_equal(rhs, -c.vol * lap_wave(c.x))


def test_solve_projects_an_incompatible_rhs(make_cloud):
    # a constant added to the RHS is outside the range of the Neumann operator: it is
    # projected out, so the solution is unchanged
    c = make_cloud(20, periodic=True)
    a, _ = assemble(c.nbrs, c.vol, np.ones(c.n), c.n, pin=0)
    rhs = -c.vol * lap_wave(c.x)
    p1 = AMGSolver(rtol=1e-10).solve(a, rhs, pin=0)
    p2 = AMGSolver(rtol=1e-10).solve(a, rhs + 0.3 * c.vol, pin=0)
    np.testing.assert_allclose(p1, p2, atol=1e-8)


def test_zero_rhs_gives_zero_and_warm_start_reuses_hierarchy(make_cloud):
    c = make_cloud(20, jitter=0.1, seed=26, periodic=True)
    a, _ = assemble(c.nbrs, c.vol, np.ones(c.n), c.n, pin=0)
    s = AMGSolver(rtol=1e-10)
    assert np.all(s.solve(a, np.zeros(c.n), pin=0) == 0.0)
    rhs = -c.vol * lap_wave(c.x)
    p = s.solve(a, rhs, pin=0)
    it_cold = s.stats["last_iterations"]
    p2 = s.solve(a, rhs, x0=p, pin=0)
    assert s.stats["rebuilds"] == 1                  # hierarchy kept
    assert s.stats["last_iterations"] < it_cold       # a converged guess needs (almost) none
    np.testing.assert_allclose(p2, p, atol=1e-8)


def test_solver_reports_failure():
    # an indefinite matrix: CG cannot converge, and the solver must say so
    a = sp.csr_matrix(np.diag(np.r_[np.ones(60), -np.ones(60)]) + 0.01)
    b = np.linspace(1.0, 2.0, 120)
    s = AMGSolver("pressure", rtol=1e-12, maxiter=2)
    with pytest.raises(SolveFailed, match="pressure solve did not converge") as e:
        s.solve(a, b)
    assert e.value.name == "pressure"
    assert e.value.residual > 1e-6


def test_dirichlet_reproduces_linear_solution():
    x, nf, nb, vol, dirichlet = dirichlet_box(20)
    phi = 1.0 + 2.0 * x[:, 0] - 3.0 * x[:, 1]
    a, rhs = assemble(nb, vol, np.ones(x.shape[0]), nf, dirichlet=dirichlet, bvalue=phi)
    assert abs(a - a.T).max() <= 1e-12 * abs(a).max()
    assert np.any(rhs != 0.0)
    rowsum = np.asarray(a.sum(axis=1)).ravel()
    # rows next to the boundary keep their boundary coupling on the diagonal: SPD
    assert rowsum.min() > -1e-12 * abs(a).max() and rowsum.max() > 0
    sol = AMGSolver(rtol=1e-12).solve(a, rhs)          # no pin needed
    np.testing.assert_allclose(sol, phi[:nf], rtol=0, atol=1e-9)


def test_dirichlet_quadratic_solution():
    # lap phi = 6; measured max error 4.9e-3 (the lattice moment bias of the operator)
    x, nf, nb, vol, dirichlet = dirichlet_box(20)
    phi = x[:, 0] ** 2 + 2 * x[:, 1] ** 2
    a, rhs = assemble(nb, vol, np.ones(x.shape[0]), nf, dirichlet=dirichlet, bvalue=phi)
    sol = AMGSolver(rtol=1e-12).solve(a, rhs - vol[:nf] * 6.0)
    assert np.abs(sol - phi[:nf]).max() < 1e-2


def test_neumann_boundary_neighbours_drop_out():
    # without the Dirichlet flag the same boundary particles contribute nothing
    x, nf, nb, vol, dirichlet = dirichlet_box(20)
    a_n, rhs_n = assemble(nb, vol, np.ones(x.shape[0]), nf)
    assert np.all(rhs_n == 0.0)
    assert np.abs(np.asarray(a_n.sum(axis=1)).ravel()).max() <= 1e-12 * abs(a_n).max()
    a_d, _ = assemble(nb, vol, np.ones(x.shape[0]), nf, dirichlet=dirichlet,
                      bvalue=np.zeros(x.shape[0]))
    assert abs(offdiag(a_n) - offdiag(a_d)).max() == 0.0
    assert np.all(a_d.diagonal() >= a_n.diagonal())


def test_sparsified_keeps_symmetry_and_row_sums(make_cloud):
    from sphframe.poisson import sparsified

    c = make_cloud(20, jitter=0.2, seed=27, periodic=True)
    a, _ = assemble(c.nbrs, c.vol, np.ones(c.n), c.n)
    s = sparsified(a, 0.02)
    assert s.nnz < 0.6 * a.nnz                    # the weak far pairs are gone
    assert abs(s - s.T).max() <= 1e-14 * abs(a).max()
    rs_a = np.asarray(a.sum(axis=1)).ravel()
    rs_s = np.asarray(s.sum(axis=1)).ravel()
    np.testing.assert_allclose(rs_s, rs_a, rtol=0, atol=1e-12 * abs(a).max())
    # the kept entries are the strong ones (or a row's strongest), unchanged off the
    # diagonal
    d = np.abs(a.diagonal())
    c_ = s.tocoo()
    off = c_.row != c_.col
    strongest = np.abs(a - sp.diags(a.diagonal())).max(axis=1).toarray().ravel()
    kept = c_.data[off]
    assert np.all((np.abs(kept) > 0.02 * np.sqrt(d[c_.row[off]] * d[c_.col[off]]))
                  | (np.abs(kept) >= strongest[c_.row[off]])
                  | (np.abs(kept) >= strongest[c_.col[off]]))


def test_sparsified_keeps_a_coupling_of_a_particle_cut_off_by_a_contrast(make_cloud):
    # a particle whose coefficient is 1000 times below its neighbours' (a light particle
    # cut off among heavy ones in a break-up at density ratio 1000) has only couplings
    # that are weak against sqrt(a_ii a_jj); dropping them all, with its row sum zero,
    # left a zero diagonal and the smoother divided by it (a ZeroDivisionError from the
    # preconditioned CG in bubble-breakup)
    from sphframe.poisson import sparsified

    c = make_cloud(20, jitter=0.1, seed=3, periodic=True)
    beta = np.ones(c.n)
    beta[210] = 1e-3
    a, _ = assemble(c.nbrs, c.vol, beta, c.n, pin=0)
    s = sparsified(a, 0.02)
    d = np.abs(a.diagonal())
    row = a.getrow(210).tocoo()
    weak = np.abs(row.data[row.col != 210]) <= 0.02 * np.sqrt(d[210] * d[row.col[row.col != 210]])
    assert weak.all()                               # the case the rule must survive
    assert s.diagonal()[1:].min() > 0.0             # row 0 is the pinned one
    assert abs(s - s.T).max() <= 1e-14 * abs(a).max()
    rng = np.random.default_rng(5)
    rhs = rng.standard_normal(c.n)
    phi = AMGSolver(rtol=1e-10).solve(a, rhs.copy(), pin=0)
    b = rhs - rhs.mean()
    b[0] = 0.0
    assert np.linalg.norm(a @ phi - b) <= 1e-9 * np.linalg.norm(b)


def test_refresh_and_permute_keep_the_solution(make_cloud):
    # a solver whose hierarchy was built for one numbering and refreshed for a permuted one
    # solves the permuted system to its tolerance
    c = make_cloud(24, jitter=0.1, seed=28, periodic=True)
    a, _ = assemble(c.nbrs, c.vol, np.ones(c.n), c.n, pin=0)
    rhs = -c.vol * lap_wave(c.x)
    s = AMGSolver(rtol=1e-10)
    p = s.solve(a, rhs, pin=0)
    perm = np.r_[0, 1 + np.random.default_rng(3).permutation(c.n - 1)]   # keep the pin
    ap = a[perm][:, perm].tocsr()
    s.permute(perm)
    p2 = s.solve(ap, rhs[perm], pin=0)
    assert s.stats["rebuilds"] == 1 and s.stats["refreshes"] == 1
    assert s.stats["last_residual"] <= 1e-10
    np.testing.assert_allclose(p2, p[perm], atol=1e-8 * np.abs(p).max())


def test_the_v_cycle_holds_one_copy_of_its_operators(make_cloud):
    # after a setup and after a refresh the V-cycle's finest operator is the sparsified
    # matrix of the solve that built it, and pyamg's own copies are gone (only the
    # flattened arrays the V-cycle reads stay); a level that is not stored is refused
    from sphframe.poisson import sparsified

    c = make_cloud(20, jitter=0.1, seed=5, periodic=True)
    a, _ = assemble(c.nbrs, c.vol, np.ones(c.n), c.n, pin=0)
    rhs = -c.vol * lap_wave(c.x)
    s = AMGSolver(rtol=1e-10)
    s.solve(a, rhs, pin=0)
    assert abs(s.level_matrix(0) - sparsified(a, s.drop)).max() == 0.0
    assert all(lv.A is None for lv in s.ml.levels)
    a2 = (a * 1.5).tocsr()
    s._refresh(a2)
    assert abs(s.level_matrix(0) - sparsified(a2, s.drop)).max() == 0.0
    assert all(lv.A is None for lv in s.ml.levels)
    p = s.solve(a2, rhs, pin=0)
    assert s.stats["last_residual"] <= 1e-10 and np.all(np.isfinite(p))
    nlev = s.m[0]
    with pytest.raises(ValueError, match=rf"k must be in \[0, {nlev - 2}\]"):
        s.level_matrix(nlev - 1)
    with pytest.raises(ValueError, match="no AMG hierarchy yet"):
        AMGSolver().level_matrix(0)


def test_hierarchy_decisions_do_not_depend_on_the_clock(make_cloud, monkeypatch):
    # the refresh and re-setup decisions count iterations, so a solver on a slow or loaded
    # machine takes the same decisions and returns the same bits (with decisions timed
    # in seconds, two runs of one scene differed in the fourth digit)
    import sphframe.poisson as poisson

    def drifting_solves():
        base = make_cloud(20, jitter=0.1, seed=8, periodic=True)
        rng = np.random.default_rng(4)
        s = AMGSolver(rtol=1e-8)
        out = []
        x = None
        for k in range(40):
            beta = 1.0 + 0.4 * k / 40.0 * (base.x[:, 0] > 0.5)      # a drifting contrast
            a, _ = assemble(base.nbrs, base.vol, beta, base.n, pin=0)
            rhs = rng.standard_normal(base.n)
            x = s.solve(a, rhs, x0=x, pin=0)
            out.append(x.copy())
        return np.array(out), dict(s.stats)

    x_fast, st_fast = drifting_solves()
    clock = [0.0]

    def slow_clock():                      # every reading 0.3 s after the last one
        clock[0] += 0.3
        return clock[0]

    monkeypatch.setattr(poisson.time, "perf_counter", slow_clock)
    x_slow, st_slow = drifting_solves()
    assert st_fast["refreshes"] + st_fast["rebuilds"] > 1        # decisions were taken
    assert (st_slow["refreshes"], st_slow["rebuilds"]) == (st_fast["refreshes"],
                                                           st_fast["rebuilds"])
    assert st_slow["iterations"] == st_fast["iterations"]
    assert np.array_equal(x_slow, x_fast)


def test_threaded_solve_converges_like_the_serial_one():
    """Above PAR_MIN rows and with two threads the V-cycle smooths in blocks (hybrid
    Gauss-Seidel, deterministic for a thread count) and the products and dots run on the
    threads: the solve reaches the same tolerance in about as many iterations and agrees
    with the one-thread solve to the tolerance; with one thread it is the serial code."""
    import numba

    from sphframe.poisson import PAR_MIN

    m = 90                                           # 8100 unknowns > PAR_MIN
    assert m * m > PAR_MIN
    t = sp.diags([-1.0, 2.0, -1.0], [-1, 0, 1], shape=(m, m))
    a = sp.csr_matrix(sp.kronsum(t, t))             # 2D Dirichlet Laplacian, SPD
    x = np.linspace(0.0, 1.0, m * m)
    rhs = a @ np.sin(3.0 * x) + 0.1
    before = numba.get_num_threads()
    out = {}
    try:
        for nt in (1, min(2, numba.config.NUMBA_NUM_THREADS)):
            numba.set_num_threads(nt)
            s = AMGSolver(rtol=1e-10)
            out[nt] = (s.solve(a, rhs), s.stats["last_iterations"])
    finally:
        numba.set_num_threads(before)
    (x1, it1), (x2, it2) = out[1], out[max(out)]
    for sol in (x1, x2):
        assert np.linalg.norm(a @ sol - rhs) <= 1e-10 * np.linalg.norm(rhs) * 1.01
    assert abs(it2 - it1) <= max(2, it1 // 5)
    np.testing.assert_allclose(x2, x1, rtol=0, atol=1e-8 * np.abs(x1).max())


def test_paired_solve_equals_two_solves_in_sequence(make_cloud):
    # the volume relaxation's potential is solved beside the pressure in one CG run; each
    # column must come out bit for bit as its own solve, with the same counts
    c = make_cloud(24, jitter=0.1, seed=31, periodic=True)
    a, _ = assemble(c.nbrs, c.vol, np.ones(c.n), c.n, pin=0)
    b1 = -c.vol * lap_wave(c.x)
    b2 = -c.vol * np.cos(2 * np.pi * c.x[:, 0])
    g1 = 0.01 * np.sin(3 * c.x[:, 1])
    seq, seq_other = AMGSolver("p", rtol=1e-10), AMGSolver("v", rtol=1e-6)
    x1 = seq.solve(a, b1, x0=g1, pin=0)
    seq_other.share(seq, a)
    x2 = seq_other.solve(a, b2, pin=0)
    fused, fused_other = AMGSolver("p", rtol=1e-10), AMGSolver("v", rtol=1e-6)
    y1, y2 = fused.solve_pair(a, b1, g1, fused_other, b2, None, pin=0)
    np.testing.assert_array_equal(y1, x1)
    np.testing.assert_array_equal(y2, x2)
    for s, t in ((seq, fused), (seq_other, fused_other)):
        assert s.stats["last_iterations"] == t.stats["last_iterations"] > 0
        assert s.stats["rebuilds"] == t.stats["rebuilds"]
    # the looser column stopped earlier and was left alone while the other went on
    assert fused_other.stats["last_iterations"] < fused.stats["last_iterations"]


def test_paired_solve_returns_the_second_failure_and_raises_the_first(make_cloud):
    a = sp.csr_matrix(np.diag(np.r_[np.ones(60), -np.ones(60)]) + 0.01)
    b = np.linspace(1.0, 2.0, 120)
    s, v = AMGSolver("pressure", rtol=1e-12, maxiter=2), AMGSolver("volume", rtol=1e-12,
                                                                     maxiter=2)
    with pytest.raises(SolveFailed, match="pressure solve did not converge"):
        s.solve_pair(a, b, None, v, b, None)
    # the second solver may not iterate (maxiter 0), so it cannot converge: its failure
    # comes back in place of its solution, the first's solution is kept
    c = make_cloud(20, jitter=0.1, seed=32, periodic=True)
    m, _ = assemble(c.nbrs, c.vol, np.ones(c.n), c.n, pin=0)
    rhs = -c.vol * lap_wave(c.x)
    s, v = AMGSolver("pressure", rtol=1e-10), AMGSolver("volume", rtol=1e-12, maxiter=0)
    x, y = s.solve_pair(m, rhs, None, v, rhs, None, pin=0)
    np.testing.assert_allclose(x, AMGSolver(rtol=1e-10).solve(m, rhs, pin=0), atol=1e-8)
    assert isinstance(y, SolveFailed) and y.name == "volume"
