"""Property-based tests (hypothesis) of the kernel, the operators and the pressure solve.

Each property draws the particle spacing, the geometry and the field at random; the
tolerances are derived (consistency identities, to round-off) or measured (lattice
biases, stated next to them, with a margin).

Laplacian consistency on a lattice: for a quadratic ``f`` with Hessian ``H`` at a particle
with a full, point-symmetric support, ``f_i - f_j = grad f . r_ij - r_ij^T H r_ij / 2``; the
odd term cancels pair by pair and the even one gives the lattice moment
``-sum_j V_j F_ij r_ij (x) r_ij = a_i = (tr a_i / 2) I`` (isotropic on a square lattice).
Hence, exactly (to round-off), for any quadratic:

* eq. 9 (``operators.laplacian``): ``lap f_i = 2 tr a_i / (2 + tr a_i) tr H``;
* the PPE operator (``poisson.assemble``, classic form): ``(A f)_i / (-V_i) = tr a_i / 2
  tr H``.

With ``tr a = 1.98066`` (h = 1.6 dx) the biases are -0.486 % and -0.967 %, independent of
dx: the operators are exact on quadratics only up to that lattice quadrature bias. The
trace correction of eq. 9 halves it; the tolerances below are 0.55 % and 1.1 %.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import lattice_points
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from particle_sets import dirichlet_box

from sphframe import operators as op
from sphframe import pairs
from sphframe.kernel import H_FACTOR, SUPPORT, kernel_values, w0
from sphframe.neighbours import Neighbours, Space
from sphframe.poisson import AMGSolver, assemble

FAST = settings(max_examples=30, deadline=None, database=None)

spacing = st.floats(1e-3, 1e2)                   # dx (m): the properties are scale-free
# zero or at least 1e-6 in magnitude: a coefficient near 1e-308 makes the field's values
# subnormal, where no relative round-off bound holds (Hypothesis found by = 1.1e-308)
coef = st.one_of(st.just(0.0), st.floats(1e-6, 10.0), st.floats(-10.0, -1e-6))


# ---- helpers ---------------------------------------------------------------------------

def cloud(x, dx, n_fluid=None):
    """Neighbours (every particle a row), ``V = 1/psi``, tensors, for points anywhere."""
    h = H_FACTOR * dx
    x = np.ascontiguousarray(x, dtype=float)
    pad = 3 * SUPPORT * h
    space = Space(lo=x.min(axis=0) - pad, hi=x.max(axis=0) + pad, period=np.zeros(2))
    n = x.shape[0]
    nb = Neighbours(space, h).build(x, n)
    psi = np.empty(n)
    op.number_density(nb.offsets, nb.j, nb.w, w0(h), psi)
    vol = 1.0 / psi
    nf = n if n_fluid is None else n_fluid
    b_all = np.empty((n, 2, 2))
    b_fluid = np.empty((n, 2, 2))
    tr_a = np.empty(n)
    op.correction_tensors(nb.offsets, nb.j, nb.rx, nb.ry, nb.f, vol, nf, b_all, b_fluid, tr_a)
    return nb, vol, b_all, b_fluid, tr_a


def gradient(nb, vol, binv, phi, n_limit):
    out = np.empty((nb.n_query, 1, 2))
    pairs.gradient(nb.offsets, nb.j, nb.rx, nb.ry, nb.rz, nb.f, vol, binv, phi.reshape(-1, 1),
                   n_limit, pairs.NONE, 1.0, out)
    return out[:, 0]


def rotated_jittered_lattice(n, dx, jitter, seed, angle, origin):
    x = lattice_points(n, L=n * dx, jitter=jitter, seed=seed)
    c, s = math.cos(angle), math.sin(angle)
    return x @ np.array([[c, s], [-s, c]]) + np.asarray(origin) * n * dx


# ---- corrected gradient (eq. 7): exact for linear fields ---------------------------------

@FAST
@given(n=st.integers(9, 14), dx=spacing, jitter=st.floats(0.0, 0.3),
       seed=st.integers(0, 2**31 - 1), angle=st.floats(0.0, 2 * math.pi),
       origin=st.tuples(st.floats(-3, 3), st.floats(-3, 3)), a=coef, bx=coef, by=coef)
def test_corrected_gradient_exact_for_linear_fields(n, dx, jitter, seed, angle, origin, a, bx,
                                                    by):
    # every particle, also those on the free edges: B_i restores linear consistency
    # whatever the support looks like (scaled, rotated, shifted and jittered sets)
    x = rotated_jittered_lattice(n, dx, jitter, seed, angle, origin)
    nb, vol, b_all, _, _ = cloud(x, dx)
    phi = a + bx * x[:, 0] + by * x[:, 1]
    g = gradient(nb, vol, b_all, phi, x.shape[0])
    # round-off: f_j - f_i loses eps |phi|max, divided by the spacing, times a few
    scale = abs(bx) + abs(by) + (abs(a) + (abs(bx) + abs(by)) * np.abs(x).max()) / dx
    assert np.abs(g - [bx, by]).max() <= 1e-11 * scale


@FAST
@given(n=st.integers(12, 16), dx=spacing, jitter=st.floats(0.0, 0.3),
       seed=st.integers(0, 2**31 - 1), angle=st.floats(0.0, 2 * math.pi),
       cut=st.floats(0.35, 0.65), bx=coef, by=coef)
def test_fluid_only_gradient_exact_next_to_a_cut(n, dx, jitter, seed, angle, cut, bx, by):
    # particles beyond a line of random direction play the boundary; the fluid-only
    # tensor over fluid neighbours is exact on the fluid rows next to the cut
    x = lattice_points(n, L=n * dx, jitter=jitter, seed=seed)
    normal = np.array([math.cos(angle), math.sin(angle)])
    d = (x - 0.5 * n * dx) @ normal
    fluid = d <= (cut - 0.5) * n * dx
    assume(3 * n <= fluid.sum() <= n * n - 3 * n)
    x = np.concatenate([x[fluid], x[~fluid]])
    nf = int(fluid.sum())
    nb, vol, _, b_fluid, _ = cloud(x, dx, n_fluid=nf)
    phi = 1.0 + bx * x[:, 0] + by * x[:, 1]
    g = gradient(nb, vol, b_fluid, phi, nf)[:nf]
    scale = abs(bx) + abs(by) + (1.0 + (abs(bx) + abs(by)) * n * dx) / dx
    assert np.abs(g - [bx, by]).max() <= 1e-11 * scale


# ---- Laplacians of quadratics on a lattice ----------------------------------------------

def quadratic(x, c, b, hxx, hyy, hxy):
    X, Y = x[:, 0], x[:, 1]
    return c + b[0] * X + b[1] * Y + 0.5 * hxx * X**2 + 0.5 * hyy * Y**2 + hxy * X * Y


def laplacian_eq9(nb, vol, tr_a, phi):
    out = np.empty((nb.n_query, 1))
    n = vol.shape[0]
    pairs.laplacian(nb.offsets, nb.j, nb.rx, nb.ry, nb.rz, nb.f, vol, np.zeros((n, 2)),
                    pairs.NONE, phi.reshape(-1, 1), n, pairs.NONE_KIND, pairs.NONE_2D,
                    pairs.NONE_2D, pairs.NONE, 0.0, pairs.NORM_EQ9, tr_a, pairs.NONE,
                    pairs.NONE_3D, pairs.NONE, out, pairs.NONE, pairs.NONE, 0)
    return out[:, 0]


def laplacian_ppe(nb, vol, phi, beta=1.0):
    n = vol.shape[0]
    a, _ = assemble(nb, vol, np.full(n, beta), n)
    return (a @ phi) / (-vol)


def check_quadratic(values, exact, scale, rel_tol):
    """``values`` within ``rel_tol`` of the constant ``exact`` (plus round-off ``scale``)."""
    assert np.abs(values - exact).max() <= rel_tol * abs(exact) + 1e-8 * scale


def quadratic_case(n, dx, origin, c, bx, by, hxx, hyy, hxy):
    L = n * dx
    x = lattice_points(n, L=L) + np.asarray(origin) * L
    nb, vol, _, _, tr_a = cloud(x, dx)
    h = H_FACTOR * dx
    inner = np.all((x > x.min(axis=0) + 4 * h) & (x < x.max(axis=0) - 4 * h), axis=1)
    phi = quadratic(x, c, (bx, by), hxx, hyy, hxy)
    # round-off of the pair differences: eps |phi|max / h^2 (times the stencil sum)
    scale = (abs(c) + (abs(bx) + abs(by)) * np.abs(x).max()
             + (abs(hxx) + abs(hyy) + abs(hxy)) * np.abs(x).max() ** 2) / h**2
    return x, nb, vol, tr_a, inner, phi, hxx + hyy, scale


quadratics = dict(n=st.integers(20, 24), dx=spacing,
                  origin=st.tuples(st.floats(-2, 2), st.floats(-2, 2)), c=coef, bx=coef,
                  by=coef, hxx=coef, hyy=coef, hxy=coef)


@FAST
@given(**quadratics)
def test_eq9_laplacian_of_quadratics_on_a_lattice(n, dx, origin, c, bx, by, hxx, hyy, hxy):
    x, nb, vol, tr_a, inner, phi, lap, scale = quadratic_case(n, dx, origin, c, bx, by, hxx,
                                                              hyy, hxy)
    assume(abs(lap) > 0.1)
    assert inner.sum() >= 16
    got = laplacian_eq9(nb, vol, tr_a, phi)[inner]
    # the consistency identity of the module docstring, to round-off
    ident = 2.0 * tr_a[inner] / (2.0 + tr_a[inner]) * lap
    assert np.abs(got - ident).max() <= 1e-8 * scale
    # and the lattice bias it implies, measured 4.86e-3
    check_quadratic(got, lap, scale, 5.5e-3)


@FAST
@given(beta=st.floats(1e-3, 1e3), **quadratics)
def test_ppe_operator_of_quadratics_on_a_lattice(beta, n, dx, origin, c, bx, by, hxx, hyy,
                                                 hxy):
    x, nb, vol, tr_a, inner, phi, lap, scale = quadratic_case(n, dx, origin, c, bx, by, hxx,
                                                              hyy, hxy)
    assume(abs(lap) > 0.1)
    got = laplacian_ppe(nb, vol, phi, beta)[inner] / beta
    ident = 0.5 * tr_a[inner] * lap
    assert np.abs(got - ident).max() <= 1e-8 * scale
    check_quadratic(got, lap, scale, 1.1e-2)        # measured bias 9.67e-3


def test_quadratic_check_rejects_wrong_operators():
    # the tolerances above are tight enough to tell the operators apart: eq. 9 without its
    # trace correction (the classic form) misses the eq. 9 bound, a Laplacian without the
    # factor 2 or with the wrong sign misses both
    x, nb, vol, tr_a, inner, phi, lap, scale = quadratic_case(18, 0.1, (0.3, -0.2), 1.0, 2.0,
                                                              -1.0, 3.0, 5.0, 0.5)
    eq9 = laplacian_eq9(nb, vol, tr_a, phi)[inner]
    classic = eq9 * (2.0 + tr_a[inner]) / 4.0
    check_quadratic(eq9, lap, scale, 5.5e-3)
    check_quadratic(classic, lap, scale, 1.1e-2)
    for wrong, tol in ((classic, 5.5e-3), (0.5 * eq9, 1.1e-2), (-eq9, 1.1e-2)):
        with pytest.raises(AssertionError):
            check_quadratic(wrong, lap, scale, tol)


# ---- partition of unity of the kernel -----------------------------------------------------

def lattice_kernel_sum(h_over_dx, dx, offset):
    """``dx^2 sum_j W(|x - x_j|)`` over an infinite square lattice, at a point ``offset``
    (in units of dx) from a node."""
    h = h_over_dx * dx
    m = int(math.ceil(SUPPORT * h_over_dx)) + 2
    ix, iy = np.meshgrid(np.arange(-m, m + 1), np.arange(-m, m + 1))
    r = np.hypot(ix - offset[0], iy - offset[1]).ravel() * dx
    w, _ = kernel_values(r, h)
    return dx * dx * w.sum()


unit_offset = st.tuples(st.floats(0.0, 1.0), st.floats(0.0, 1.0))


@FAST
@given(dx=spacing, offset=unit_offset)
def test_kernel_sums_to_one_on_the_lattice_of_the_code(dx, offset):
    # h = 1.6 dx is the only ratio the code uses (kernel.H_FACTOR; the wall layers assume
    # it). Measured over a 26 x 26 grid of offsets: between -3.38e-3 and +2.98e-3
    s = lattice_kernel_sum(H_FACTOR, dx, offset)
    assert abs(s - 1.0) < 4e-3


@FAST
@given(h_over_dx=st.floats(1.0, 2.0), dx=spacing, offset=unit_offset)
def test_kernel_sums_to_one_for_other_smoothing_lengths(h_over_dx, dx, offset):
    # the cubic spline's partition of unity for h/dx in [1, 2]: measured at most 5.04e-3
    # (at h/dx = 1.07) over 101 ratios x 121 offsets
    s = lattice_kernel_sum(h_over_dx, dx, offset)
    assert abs(s - 1.0) < 6e-3


def test_kernel_sum_rejects_a_wrong_normalisation():
    # the 2-D normalisation 15 / (7 pi h^2) is what makes the sum one: the 1-D or 3-D
    # constants (2/(3h), 3/(2 pi h^3) relative to 15/(7 pi h^2)) give sums far from it
    s = lattice_kernel_sum(H_FACTOR, 0.1, (0.0, 0.0))
    h = H_FACTOR * 0.1
    a2 = 15.0 / (7.0 * math.pi * h * h)
    for wrong in (2.0 / (3.0 * h), 3.0 / (2.0 * math.pi * h**3)):
        assert abs(s * wrong / a2 - 1.0) > 0.1


@FAST
@given(dx=spacing, n=st.integers(14, 18))
def test_number_density_times_dx2_on_a_lattice(dx, n):
    # psi_i dx^2 at interior particles is the lattice sum at a node, for every spacing
    x = lattice_points(n, L=n * dx)
    nb, vol, _, _, _ = cloud(x, dx)
    h = H_FACTOR * dx
    inner = np.all((x > 2 * h) & (x < n * dx - 2 * h), axis=1)
    psi_dx2 = dx * dx / vol[inner]
    np.testing.assert_allclose(psi_dx2, lattice_kernel_sum(H_FACTOR, 1.0, (0.0, 0.0)),
                               rtol=1e-12)


# ---- the pressure equation with a manufactured solution ------------------------------------

_PROBLEMS = {}


def problem(n):
    if n not in _PROBLEMS:
        _PROBLEMS[n] = dirichlet_box(n)
    return _PROBLEMS[n]


def manufactured(x, c):
    """``phi = c0 sin(pi (X + c2)) sin(pi (Y + c3)) + c1 cos(pi c4 X) exp(c5 Y)`` and its
    Laplacian."""
    X, Y = x[:, 0], x[:, 1]
    s = np.sin(np.pi * (X + c[2])) * np.sin(np.pi * (Y + c[3]))
    e = np.cos(np.pi * c[4] * X) * np.exp(c[5] * Y)
    return c[0] * s + c[1] * e, -2 * np.pi**2 * c[0] * s + c[1] * (c[5]**2 - (np.pi * c[4])**2) * e


def solve_error(n, c):
    x, nf, nb, vol, dirichlet = problem(n)
    phi, lap = manufactured(x, c)
    a, rhs = assemble(nb, vol, np.ones(x.shape[0]), nf, dirichlet=dirichlet, bvalue=phi)
    sol = AMGSolver("manufactured", rtol=1e-12).solve(a, rhs - vol[:nf] * lap[:nf])
    scale = np.abs(phi).max() + np.abs(lap).max() / (2 * np.pi**2)
    return np.abs(sol - phi[:nf]).max() / scale


@settings(max_examples=20, deadline=None, database=None)
@given(amp=st.tuples(st.floats(-1, 1), st.floats(-1, 1)),
       phase=st.tuples(st.floats(0, 1), st.floats(0, 1)), k=st.floats(0.5, 1.5),
       grow=st.floats(-1, 1))
def test_dirichlet_pressure_equation_with_a_manufactured_solution(amp, phase, k, grow):
    # phi on the boundary particles, its analytic Laplacian as the source. Measured over
    # 300 random draws: relative error at most 0.021 at n = 12; from n = 12 to 24 it
    # falls to 0.29-0.62 of its value wherever it exceeds 2e-3 at n = 12 (289 draws); the
    # others sit at the floor the operator's lattice bias sets (at most 1.2e-3, and then
    # e24 at most 9.1e-4)
    assume(max(abs(amp[0]), abs(amp[1])) > 0.05)
    c = (*amp, *phase, k, grow)
    e12, e24 = solve_error(12, c), solve_error(24, c)
    assert e12 < 0.03
    assert e24 < max(0.75 * e12, 2e-3)
