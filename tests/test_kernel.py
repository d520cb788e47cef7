"""Cubic spline kernel of eq. 6: W = A w(q), A = 15 / (7 pi h^2), h = 1.6 dx."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sphframe.kernel import H_FACTOR, SUPPORT, kernel_values, smoothing_length, w0

HS = [0.05, 1.0, 3.7]


def W(r, h):
    return kernel_values(np.atleast_1d(np.asarray(r, dtype=float)), h)[0]


def F(r, h):
    return kernel_values(np.atleast_1d(np.asarray(r, dtype=float)), h)[1]


def dwdr(r, h):
    """dW/dr from the kernel's F = (dW/dr)/r."""
    r = np.atleast_1d(np.asarray(r, dtype=float))
    return F(r, h) * r


def reference_w(q, h):
    """Eq. 6 written out piece by piece (independent of the branch-free implementation)."""
    a = 15.0 / (7.0 * math.pi * h * h)
    q = np.asarray(q, dtype=float)
    return a * np.where(q < 1, 2 / 3 - q**2 + q**3 / 2,
                        np.where(q < 2, (2 - q) ** 3 / 6, 0.0))


def test_constants():
    assert H_FACTOR == 1.6
    assert SUPPORT == 2.0
    assert smoothing_length(0.01) == pytest.approx(0.016, rel=1e-15)


@pytest.mark.parametrize("h", HS)
def test_normalised_to_one_over_the_plane(h):
    # 2 pi r W(r) is a polynomial of degree 4 on [0, h] and on [h, 2h]: Gauss-Legendre
    # with 8 nodes per piece is exact, so the only error left is round-off.
    xg, wg = np.polynomial.legendre.leggauss(8)
    total = 0.0
    for a, b in ((0.0, h), (h, 2 * h)):
        r = 0.5 * (b - a) * xg + 0.5 * (a + b)
        total += 0.5 * (b - a) * np.sum(wg * 2 * np.pi * r * W(r, h))
    assert abs(total - 1.0) < 1e-6
    # and a plain midpoint rule over a fine grid agrees (no piece is missing)
    r = (np.arange(200000) + 0.5) * (2.5 * h / 200000)
    assert abs(np.sum(2 * np.pi * r * W(r, h)) * (2.5 * h / 200000) - 1.0) < 1e-6


@pytest.mark.parametrize("h", HS)
def test_value_at_zero_is_w0(h):
    assert W(0.0, h)[0] == pytest.approx(w0(h), rel=1e-14)
    assert w0(h) == pytest.approx(10.0 / (7.0 * math.pi * h * h), rel=1e-14)


@pytest.mark.parametrize("h", HS)
def test_matches_eq6_piecewise(h):
    q = np.linspace(0.0, 3.0, 601)
    np.testing.assert_allclose(W(q * h, h), reference_w(q, h), rtol=1e-12,
                               atol=1e-14 / h**2)


@pytest.mark.parametrize("h", HS)
@pytest.mark.parametrize("qk", [1.0, 2.0])
def test_w_and_derivative_continuous_at_knots(h, qk):
    eps = 1e-9
    lo, hi = (qk - eps) * h, (qk + eps) * h
    scale_w = w0(h)
    scale_d = w0(h) / h
    assert abs(W(lo, h)[0] - W(hi, h)[0]) < 1e-7 * scale_w
    assert abs(dwdr(lo, h)[0] - dwdr(hi, h)[0]) < 1e-7 * scale_d
    # the values at the knots themselves: w(1) = 1/6, w'(1) = -1/2; w(2) = w'(2) = 0
    a = 15.0 / (7.0 * math.pi * h * h)
    exp_w, exp_d = (a / 6.0, -a / (2.0 * h)) if qk == 1.0 else (0.0, 0.0)
    assert W(qk * h, h)[0] == pytest.approx(exp_w, rel=1e-12, abs=1e-15 * scale_w)
    assert dwdr(qk * h, h)[0] == pytest.approx(exp_d, rel=1e-12, abs=1e-15 * scale_d)


@pytest.mark.parametrize("h", HS)
def test_zero_beyond_support(h):
    r = np.array([2.0, 2.000001, 2.5, 10.0, 1e6]) * h
    w, f = kernel_values(r, h)
    assert np.all(w == 0.0)
    assert np.all(f == 0.0)
    # and strictly positive, strictly decreasing inside
    r = np.linspace(0.0, 1.999, 400) * h
    w, f = kernel_values(r, h)
    assert np.all(w > 0)
    assert np.all(np.diff(w) < 0)
    assert np.all(f[1:] < 0)


@pytest.mark.parametrize("h", HS)
def test_f_is_derivative_over_r(h):
    # central differences away from the knots (where the second derivative jumps)
    q = np.concatenate([np.linspace(0.05, 0.95, 19), np.linspace(1.05, 1.95, 19)])
    r = q * h
    d = 1e-6 * h
    fd = (W(r + d, h) - W(r - d, h)) / (2 * d)
    np.testing.assert_allclose(F(r, h) * r, fd, rtol=1e-6, atol=1e-9 * w0(h) / h)


@pytest.mark.parametrize("h", HS)
def test_f_finite_at_zero(h):
    # F = (dW/dr)/r tends to -2A/h^2 (the r -> 0 limit is finite; no division by zero)
    a = 15.0 / (7.0 * math.pi * h * h)
    f0 = F(0.0, h)[0]
    assert np.isfinite(f0)
    assert f0 == pytest.approx(-2.0 * a / h**2, rel=1e-14)
    assert F(1e-6 * h, h)[0] == pytest.approx(f0, rel=1e-5)


def lattice_sum(dx):
    h = smoothing_length(dx)
    m = int(math.ceil(SUPPORT * h / dx)) + 2
    ix, iy = np.meshgrid(np.arange(-m, m + 1), np.arange(-m, m + 1))
    r = np.hypot(ix, iy).ravel() * dx
    r = r[r > 0]
    w, _ = kernel_values(r, h)
    return dx * dx * (w0(h) + w.sum())


def test_lattice_sum_close_to_one():
    # measured: dx^2 (W0 + sum W) = 1.002975 for h = 1.6 dx (the quadrature error of a
    # square lattice; independent of dx because h/dx is fixed)
    s = lattice_sum(0.1)
    assert abs(s - 1.0) < 4e-3
    assert s == pytest.approx(1.0029750803, abs=1e-9)
    assert lattice_sum(0.013) == pytest.approx(s, rel=1e-12)


def test_gradient_antisymmetry_on_pairs(make_cloud, pairs_of):
    # grad_i W_ij = F_ij r_ij must equal -grad_j W_ji = -F_ji r_ji pair by pair
    c = make_cloud(14, jitter=0.3, seed=3, periodic=True)
    nb = c.nbrs
    pairs = pairs_of(nb)
    assert len(pairs) > 20 * c.n
    for (i, j), k in pairs.items():
        kk = pairs[(j, i)]
        gi = nb.f[k] * np.array([nb.rx[k], nb.ry[k]])
        gj = nb.f[kk] * np.array([nb.rx[kk], nb.ry[kk]])
        np.testing.assert_allclose(gi, -gj, rtol=0, atol=1e-12 * abs(w0(c.h)) / c.h)
        assert nb.w[k] == nb.w[kk]
