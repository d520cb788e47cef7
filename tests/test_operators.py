"""SPH operators (eq. 7-9, 13) on regular and jittered lattices.

Clouds are ``n x n`` lattices ``(i + 1/2) dx`` on the unit square plus seeded uniform jitter
of up to ``jitter * dx``. Open boxes have free edges (truncated supports); "interior"
particles are farther than two supports (4h) from every edge, so that both their own
support and their neighbours' volumes are complete.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sphframe import pairs as op
from sphframe.kernel import w0

# the clouds are not simulations: these tests call the pair kernels behind
# sphframe.operators directly, with the tensors of their choice


def grad(c, phi, binv=None, n_limit=None):
    out = np.empty((c.n, 1, 2))
    nb = c.nbrs
    op.gradient(nb.offsets, nb.j, nb.rx, nb.ry, nb.rz, nb.f, c.vol,
                c.b_all if binv is None else binv, phi.reshape(-1, 1),
                c.n if n_limit is None else n_limit, op.NONE, 1.0, out)
    return out[:, 0]


def div(c, u):
    g = np.empty((c.n, 2, 2))
    nb = c.nbrs
    op.gradient(nb.offsets, nb.j, nb.rx, nb.ry, nb.rz, nb.f, c.vol, c.b_all, u, c.n, op.NONE,
                1.0, g)
    return g[:, 0, 0] + g[:, 1, 1]


def lap(c, phi):
    out = np.empty((c.n, 1))
    nb = c.nbrs
    op.laplacian(nb.offsets, nb.j, nb.rx, nb.ry, nb.rz, nb.f, c.vol, c.x, op.NONE,
                 phi.reshape(-1, 1), c.n, op.NONE_KIND, op.NONE_2D, op.NONE_2D, op.NONE, 0.0,
                 op.NORM_EQ9, c.tr_a, op.NONE, op.NONE_3D, op.NONE, out, op.NONE, op.NONE, 0)
    return out[:, 0]


def centred_quadratic(x):
    """``X^2 + 2 Y^2 + XY/2`` about the box centre; its Laplacian is 6."""
    X, Y = x[:, 0] - 0.5, x[:, 1] - 0.5
    return X**2 + 2 * Y**2 + 0.5 * X * Y


def rel_lap_errors(c, mask):
    e = (lap(c, centred_quadratic(c.x))[mask] - 6.0) / 6.0
    return np.abs(e).max(), np.sqrt(np.mean(e**2))


# ---- number density and volumes --------------------------------------------------------

def test_number_density_on_a_full_lattice(make_cloud):
    c = make_cloud(24)
    m = c.interior(1.0)
    assert m.sum() > 100
    # psi dx^2 equals the lattice sum of the kernel (test_kernel: 1.002975...)
    np.testing.assert_allclose(c.psi[m] * c.dx**2, 1.0029750803, rtol=1e-9)
    # a truncated support at the free edge has a smaller number density (measured: 0.51 of
    # the full value in the corner, 0.71 along an edge)
    corner = np.argmin(c.x.sum(axis=1))
    edge = np.argmin(np.abs(c.x[:, 0] - 0.5 * c.dx) + np.abs(c.x[:, 1] - 0.5 - 0.5 * c.dx))
    assert 0.45 < c.psi[corner] / c.psi[m][0] < 0.55
    assert 0.65 < c.psi[edge] / c.psi[m][0] < 0.75


def test_tensors_on_a_full_lattice_are_isotropic(make_cloud):
    c = make_cloud(24)
    m = c.interior()
    # a = B^-1 is (tr a / 2) I on a square lattice; measured tr a = 1.98066
    np.testing.assert_allclose(c.tr_a[m], 1.9806621691850, rtol=1e-9)
    a = np.linalg.inv(c.b_all[m])
    np.testing.assert_allclose(a[:, 0, 1], 0.0, atol=1e-12)
    np.testing.assert_allclose(a[:, 0, 0], a[:, 1, 1], rtol=1e-12)
    np.testing.assert_allclose(c.b_all[m], c.b_fluid[m], rtol=0, atol=0)


# ---- corrected gradient and divergence: exact for linear fields --------------------------

@pytest.mark.parametrize("jitter", [0.0, 0.1, 0.3])
def test_gradient_exact_for_linear_fields_everywhere(make_cloud, jitter):
    c = make_cloud(20, jitter=jitter, seed=11)
    phi = 1.5 + 2.0 * c.x[:, 0] - 3.0 * c.x[:, 1]
    g = grad(c, phi)
    # every particle, including the corners and edges of the free boundary
    np.testing.assert_allclose(g, np.broadcast_to([2.0, -3.0], g.shape), rtol=0, atol=1e-10)


def test_gradient_without_correction_is_wrong_at_the_edge(make_cloud):
    # the identity tensor in place of B: the plain SPH gradient loses half the support at a
    # free edge -- the correction is what makes the linear exactness above non-trivial
    c = make_cloud(20)
    phi = c.x[:, 0].copy()
    g = grad(c, phi, binv=np.broadcast_to(np.eye(2), (c.n, 2, 2)).copy())
    edge = c.x[:, 0] < c.dx
    assert np.all(np.abs(g[edge, 0] - 1.0) > 0.3)


def test_fluid_only_gradient_with_fluid_tensor(make_cloud):
    # particles with x > 0.6 play the boundary: fluid rows use only fluid neighbours
    from conftest import build_cloud, lattice_points

    x = lattice_points(20, jitter=0.2, seed=12)
    fluid = x[:, 0] <= 0.6
    x = np.concatenate([x[fluid], x[~fluid]])
    nf = int(fluid.sum())
    c = build_cloud(x, 1 / 20, n_fluid=nf)
    phi = -0.5 + 4.0 * c.x[:, 0] + 0.25 * c.x[:, 1]
    g = grad(c, phi, binv=c.b_fluid, n_limit=nf)
    np.testing.assert_allclose(g[:nf], np.broadcast_to([4.0, 0.25], (nf, 2)), atol=1e-10)
    # the all-neighbour tensor with fluid-only sums is not consistent next to the cut
    g_bad = grad(c, phi, binv=c.b_all, n_limit=nf)
    near_cut = c.x[:nf, 0] > 0.6 - c.dx
    assert np.abs(g_bad[:nf][near_cut] - [4.0, 0.25]).max() > 0.1


@pytest.mark.parametrize("jitter", [0.0, 0.2])
def test_divergence_exact_for_linear_vector_fields(make_cloud, jitter):
    c = make_cloud(20, jitter=jitter, seed=13)
    M = np.array([[1.25, -0.5], [3.0, -2.0]])
    u = np.array([0.3, -0.7]) + c.x @ M.T
    d = div(c, u)
    np.testing.assert_allclose(d, np.trace(M), rtol=0, atol=1e-10)


@settings(max_examples=25, deadline=None, database=None)
@given(a=st.floats(-100, 100), bx=st.floats(-100, 100), by=st.floats(-100, 100),
       seed=st.integers(0, 2**31 - 1), jitter=st.floats(0.0, 0.4),
       n=st.integers(10, 16))
def test_gradient_linear_exactness_property(a, bx, by, seed, jitter, n):
    from conftest import build_cloud, lattice_points

    c = build_cloud(lattice_points(n, jitter=jitter, seed=seed), 1.0 / n)
    phi = a + bx * c.x[:, 0] + by * c.x[:, 1]
    g = grad(c, phi)
    tol = 1e-10 * (1.0 + abs(a) + abs(bx) + abs(by))
    assert np.abs(g[:, 0] - bx).max() < tol
    assert np.abs(g[:, 1] - by).max() < tol
    u = np.column_stack([phi, a - by * c.x[:, 0] + bx * c.x[:, 1]])
    assert np.abs(div(c, u) - 2 * bx).max() < 2 * tol


# ---- Laplacian (eq. 9) --------------------------------------------------------------------

def test_laplacian_of_constant_and_linear_fields(make_cloud):
    c = make_cloud(24, jitter=0.0)
    assert np.all(lap(c, np.full(c.n, 3.0)) == 0.0)
    m = c.interior()
    out = lap(c, 2.0 + c.x[:, 0] - 4.0 * c.x[:, 1])
    assert np.abs(out[m]).max() < 1e-10          # symmetric full stencils


def test_laplacian_of_quadratic_on_regular_lattice(make_cloud):
    # measured 4.86e-3, independent of dx: the lattice moment tr a = 1.98066 != 2 leaves
    # a resolution-independent bias (h/dx is fixed)
    for n in (24, 48):
        c = make_cloud(n)
        emax, _ = rel_lap_errors(c, c.interior())
        assert emax < 1e-2
        assert emax == pytest.approx(4.858e-3, rel=1e-3)


def test_trace_correction_halves_the_regular_lattice_error(make_cloud):
    c = make_cloud(24)
    m = c.interior()
    corrected = lap(c, centred_quadratic(c.x))
    classic = corrected * (2.0 + c.tr_a) / 4.0        # 2 sum_j V_j (f_i - f_j) F_ij
    e_corr = np.abs(corrected[m] - 6).max()
    e_classic = np.abs(classic[m] - 6).max()
    assert e_corr < 0.55 * e_classic


def test_laplacian_of_periodic_wave_converges_on_regular_lattice(make_cloud):
    errs = []
    for n in (20, 40):
        c = make_cloud(n, periodic=True)
        phi = np.sin(2 * np.pi * c.x[:, 0]) * np.sin(2 * np.pi * c.x[:, 1])
        exact = -8 * np.pi**2 * phi
        errs.append(np.abs(lap(c, phi) - exact).max() / np.abs(exact).max())
    # measured 4.3e-2 and 1.5e-2
    assert errs[0] < 0.05
    assert errs[1] < 0.02
    assert errs[1] < 0.5 * errs[0]


def test_laplacian_of_quadratic_on_jittered_lattice(make_cloud):
    """Measured at n = 24, 8 seeds, interior particles (relative to the exact 6):

    ======  =========  =========
    jitter  max error  rms error
    ======  =========  =========
    0.02    0.061      0.014
    0.05    0.146      0.034
    0.10    0.297      0.069
    ======  =========  =========

    The error is first order in the jitter amplitude (the uncorrected first moment
    ``sum_j V_j F_ij r_ij`` times the gradient of the field).
    """
    rows = []
    for jitter in (0.02, 0.05, 0.1):
        worst = [0.0, 0.0]
        for seed in range(8):
            c = make_cloud(24, jitter=jitter, seed=seed)
            emax, erms = rel_lap_errors(c, c.interior())
            worst = [max(worst[0], emax), max(worst[1], erms)]
        rows.append(worst)
    rows = np.array(rows)
    assert rows[2, 1] < 0.10              # rms below 10 % at jitter 0.1 dx
    assert rows[2, 0] < 0.40              # max below 40 %
    assert rows[0, 1] < 0.02
    assert np.all(np.diff(rows[:, 0]) > 0) and np.all(np.diff(rows[:, 1]) > 0)


# ---- Shepard smoothing ------------------------------------------------------------------

def test_shepard_reproduces_constants_everywhere(make_cloud):
    c = make_cloud(16, jitter=0.3, seed=14)
    out = np.empty(c.n)
    nb = c.nbrs
    op.shepard(nb.offsets, nb.j, nb.w, w0(c.h), np.full(c.n, -2.5), c.n, op.NONE, out)
    np.testing.assert_allclose(out, -2.5, rtol=1e-14)
    # and a step field stays within its bounds (a convex combination)
    step = np.where(c.x[:, 0] < 0.5, 1.0, 0.0)
    op.shepard(nb.offsets, nb.j, nb.w, w0(c.h), step, c.n, op.NONE, out)
    assert out.min() >= 0.0 and out.max() <= 1.0
    assert 0.0 < out[np.abs(c.x[:, 0] - 0.5) < c.dx].min() < 1.0
