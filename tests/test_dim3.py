"""Three dimensions: the same operators, neighbour search and plugins as in 2D, checked
in both dimensions (kernel normalisation, polynomial reproduction, pair symmetry), the
3D walls and periodicity, and the two 3D cases at low resolution."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy import integrate

from sphframe import Box, Circle, Cylinder, Ellipsoid, Fluid, Scene, Simulation, Sphere, cases
from sphframe import operators as op
from sphframe.build import build, lattice_volume
from sphframe.kernel import SUPPORT, kernel_values, normalisation, w0
from sphframe.plugins import Gravity, Periodic, SurfaceTension, Walls

REQ = ("correction_all", "correction_fluid", "moment_trace")


def box_model(dim, n=10, jitter=0.0, seed=1, boundaries=None):
    """A closed box (walls on every side) of ``n`` particles across in ``dim``
    dimensions, with the correction quantities; positions jittered by up to
    ``jitter * dx``; returns ``(state, neighbour lists)`` at those positions."""
    size = (1.0,) * dim
    sc = Scene(domain=Box(size), dx=1.0 / n, fluids=[Fluid("f", rho=1.0, mu=1.0)],
               physics=["viscosity"], boundaries=boundaries or [Walls()], shifting=False)
    m = build(sc)
    m.request(REQ)
    st = m.state
    if jitter:
        rng = np.random.default_rng(seed)
        st.x[: st.n_fluid] += rng.uniform(-jitter, jitter, (st.n_fluid, dim)) * st.dx
    return st, m.geometry()


def interior(st, supports=1.0):
    """Fluid particles at least ``supports`` kernel supports from every wall."""
    x = st.x[: st.n_fluid]
    m = supports * SUPPORT * st.h
    return np.all((x > m) & (x < 1.0 - m), axis=1)


# ---- kernel --------------------------------------------------------------------------

@pytest.mark.parametrize("dim", [2, 3])
def test_kernel_integrates_to_one(dim):
    """int W dV = 1: the radial integral with the sphere's surface (2 pi r, 4 pi r^2),
    and the lattice sum dx^d (W(0) + sum_j W_ij) on a full lattice (1 within the
    quadrature error of the h = 1.6 dx lattice: 0.30 % in 2D as test_kernel measures,
    0.22 % in 3D; bound 0.4 %)."""
    h = 0.3
    surface = (lambda r: 2 * math.pi * r) if dim == 2 else (lambda r: 4 * math.pi * r * r)
    val, _ = integrate.quad(lambda r: kernel_values(np.array([r]), h, dim)[0][0] * surface(r),
                            0.0, SUPPORT * h, points=[h], epsabs=1e-13)
    assert val == pytest.approx(1.0, abs=1e-10)
    dx = h / 1.6
    assert dx**dim / lattice_volume(dx, h, dim) == pytest.approx(1.0, abs=4e-3)
    assert w0(h, dim) == pytest.approx(normalisation(h, dim) * 2.0 / 3.0, rel=1e-15)


def test_3d_normalisation_is_the_cubic_splines():
    h = 0.7
    assert normalisation(h, 3) == pytest.approx(3.0 / (2.0 * math.pi * h**3), rel=1e-15)
    assert normalisation(h, 2) == 15.0 / (7.0 * math.pi * h * h)
    with pytest.raises(ValueError, match="dim must be 2 or 3"):
        normalisation(h, 4)


# ---- neighbour lists -----------------------------------------------------------------

def brute_pairs(x, nq, h, period):
    """``(i, j, r_ij)`` of every pair within 2h by the O(N^2) search (minimum image on
    axes with ``period > 0``), sorted by ``(i, j)``."""
    d = x[:nq, None, :] - x[None, :, :]
    for k, p in enumerate(period):
        if p > 0:
            d[..., k] -= p * np.round(d[..., k] / p)
    r2 = (d * d).sum(axis=2)
    r2[np.arange(nq), np.arange(nq)] = np.inf
    i, j = np.nonzero(r2 < (SUPPORT * h) ** 2)
    return i, j, d[i, j]


@pytest.mark.parametrize("dim,periodic", [(2, False), (3, False), (3, True)])
def test_neighbour_lists_equal_the_brute_force_search_and_are_symmetric(dim, periodic):
    """Every pair within 2h (minimum image on periodic axes), each once, with r_ij, and
    W, F the same seen from either end (r_ji = -r_ij)."""
    bnd = [Periodic(*"xyz"[:dim])] if periodic else None
    st, nb = box_model(dim, n=10, jitter=0.3, boundaries=bnd)
    nf = st.n_fluid
    bi, bj, br = brute_pairs(st.x.copy(), nf, st.h,
                             np.full(dim, 1.0) if periodic else np.zeros(dim))
    rows = np.repeat(np.arange(nf), np.diff(nb.offsets))
    cols = nb.j.astype(np.int64)
    order = np.lexsort((cols, rows))
    np.testing.assert_array_equal(rows[order], bi)
    np.testing.assert_array_equal(cols[order], bj)
    r = np.column_stack([nb.rx, nb.ry] + ([nb.rz] if dim == 3 else []))
    np.testing.assert_allclose(r[order], br, atol=1e-13)
    # the partner of each fluid-fluid pair: (j, i) in the sorted lists
    key = rows[order] * st.n + cols[order]
    fluid = cols[order] < nf
    partner = np.searchsorted(key, cols[order][fluid] * st.n + rows[order][fluid])
    k, kk = order[fluid], order[partner]
    np.testing.assert_array_equal(r[kk], -r[k])
    np.testing.assert_array_equal(nb.w[kk], nb.w[k])
    np.testing.assert_array_equal(nb.f[kk], nb.f[k])
    if dim == 2:
        assert nb.rz.shape == (0, 0)


# ---- operators: polynomial reproduction ------------------------------------------------

def linear(x, dim):
    c = np.array([0.7, -1.3, 0.4])[:dim]
    return 0.25 + x @ c, c


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("jitter", [0.0, 0.25])
def test_corrected_gradient_reproduces_linear_fields_everywhere(dim, jitter):
    """Eq. 7 with the fluid-only tensor is exact for a linear field at every fluid
    particle, next to the walls too, on a jittered distribution; the divergence of a
    linear vector field is its trace."""
    st, nb = box_model(dim, jitter=jitter)
    phi, c = linear(st.x, dim)
    g = op.gradient(st, nb, phi)
    assert g.shape == (st.n_fluid, dim)
    np.testing.assert_allclose(g, np.broadcast_to(c, g.shape), atol=1e-10)
    a = np.arange(1.0, dim * dim + 1).reshape(dim, dim) / 7.0
    u = st.x @ a.T
    np.testing.assert_allclose(op.divergence(st, nb, u, over="fluid"), np.trace(a),
                               atol=1e-10)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("m", [2, 3, 6])
def test_gradient_of_several_components_is_each_components_own(dim, m):
    """A field of m components (3D with three or more: one pass over the pairs for all)
    gives each component's gradient bit for bit, with and without pair weights and a
    sign, and reproduces linear components."""
    st, nb = box_model(dim, jitter=0.25)
    rng = np.random.default_rng(3)
    u = rng.normal(size=(st.n, m))
    w = rng.uniform(0.5, 2.0, nb.n_pairs)
    for weights, sign in ((None, 1.0), (w, -1.0)):
        g = op.gradient(st, nb, u, weights=weights, sign=sign)
        assert g.shape == (st.n_fluid, m, dim)
        for c in range(m):
            one = op.gradient(st, nb, np.ascontiguousarray(u[:, c]), weights=weights,
                              sign=sign)
            assert np.array_equal(g[:, c], one)
    coef = rng.normal(size=(m, dim))
    g = op.gradient(st, nb, st.x @ coef.T)
    np.testing.assert_allclose(g, np.broadcast_to(coef, g.shape), atol=1e-10)


def _wall_kinds(dim, kind):
    sides = {"left": kind, "right": kind, "bottom": kind, "top": "no-slip"}
    if dim == 3:
        sides.update(back=kind, front=kind)
    vel = {"top": (1.0, 0.0, 0.5)[:dim]}
    return [Walls(**sides, velocity=vel)]


@pytest.mark.parametrize("dim", [2, 3])
def test_velocity_laplacian_in_one_pass_is_each_components_own(dim):
    """The viscous Laplacian of a velocity (all components in one pass over the pairs)
    equals each component's own Laplacian bit for bit next to no-slip walls, one of them
    moving, with a per-pair coefficient and a per-particle divisor; the stiffness it
    returns from the same pass is :func:`laplacian_rate`'s."""
    st, nb = box_model(dim, jitter=0.25, boundaries=_wall_kinds(dim, "no-slip"))
    rng = np.random.default_rng(4)
    u = rng.normal(size=(st.n, dim))
    coef = rng.uniform(0.5, 2.0, nb.n_pairs)
    div = rng.uniform(1.0, 3.0, st.n_fluid)
    bc = st.boundary("v")
    rate = np.full(st.n_fluid, np.nan)
    lap = op.laplacian(st, nb, u, coef=coef, bc=bc, divide=div, rate=rate)
    assert np.any(bc.value != 0.0)
    # the stiffness from the same pass is laplacian_rate's, bit for bit
    assert np.array_equal(rate, op.laplacian_rate(st, nb, coef=coef, bc=bc, divide=div))
    for c in range(dim):
        one_bc = dataclasses.replace(bc, value=np.ascontiguousarray(bc.value[:, c:c + 1]))
        one = op.laplacian(st, nb, np.ascontiguousarray(u[:, c]), coef=coef, bc=one_bc,
                           divide=div)
        assert np.array_equal(lap[:, c], one)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("mean", ["harmonic", "arithmetic", "defined"])
def test_laplacian_with_the_mean_taken_in_the_pass_equals_the_pair_array(dim, mean):
    """``values=`` (the pair coefficient as a mean of per-particle values, taken in the
    pass) gives the Laplacian and the stiffness of ``coef=pair_mean(values)`` bit for bit,
    for a velocity (one pass) and for a scalar (through the pair array); both at once
    is refused."""
    st, nb = box_model(dim, jitter=0.25, boundaries=_wall_kinds(dim, "no-slip"))
    rng = np.random.default_rng(6)
    mu = rng.uniform(0.5, 3.0, st.n)
    mu[rng.random(st.n) < 0.2] = 0.0
    bc = st.boundary("v")
    mu_ij = op.pair_mean(st, nb, mu, mean=mean)
    u = rng.normal(size=(st.n, dim))
    r1 = np.empty(st.n_fluid)
    r2 = np.empty(st.n_fluid)
    a = op.laplacian(st, nb, u, values=mu, mean=mean, bc=bc, divide=mu[:st.n_fluid] + 1.0,
                     rate=r1)
    b = op.laplacian(st, nb, u, coef=mu_ij, bc=bc, divide=mu[:st.n_fluid] + 1.0, rate=r2)
    assert np.array_equal(a, b) and np.array_equal(r1, r2)
    phi = rng.normal(size=st.n)
    assert np.array_equal(op.laplacian(st, nb, phi, values=mu, mean=mean),
                          op.laplacian(st, nb, phi, coef=mu_ij))
    with pytest.raises(ValueError, match="coef or values, not both"):
        op.laplacian(st, nb, u, coef=mu_ij, values=mu)
    with pytest.raises(ValueError, match="mean must be 'harmonic'"):
        op.laplacian(st, nb, u, values=mu, mean="path")


def test_the_one_pass_arguments_are_checked_naming_them():
    """A wrong-sized ``rate``, ``values``, interfacial array or assembly ``work`` is
    refused with its name and the size it needs, before any kernel writes past an end."""
    from sphframe.poisson import assemble

    st, nb = box_model(2)
    nf = st.n_fluid
    u = np.zeros((st.n, 2))
    with pytest.raises(ValueError, match=f"rate must have at least {nf} rows"):
        op.laplacian(st, nb, u, rate=np.empty(nf - 1))
    with pytest.raises(ValueError, match=f"values needs one value per particle \\({st.n}"):
        op.laplacian(st, nb, u, values=np.ones(nf))
    ones_p = np.ones(nb.n_pairs)
    phi = np.ones(st.n)
    with pytest.raises(ValueError, match="phi needs one value per particle"):
        op.interfacial_terms(st, nb, phi[:5], phi, ones_p, ones_p, np.zeros(nf),
                             np.zeros((nf, 2)))
    with pytest.raises(ValueError, match="per-pair array needs"):
        op.interfacial_terms(st, nb, phi, phi, ones_p[:3], ones_p, np.zeros(nf),
                             np.zeros((nf, 2)))
    with pytest.raises(ValueError, match="acc must have at least"):
        op.interfacial_terms(st, nb, phi, phi, ones_p, ones_p, np.zeros(nf),
                             np.zeros((nf, 3)))
    with pytest.raises(TypeError, match="work must be a dict"):
        assemble(nb, st.vol, None, nf, pair_coef=ones_p, work=[])


@pytest.mark.parametrize("dim", [2, 3])
def test_free_slip_walls_leave_a_tangential_shear_alone_and_resist_a_normal_one(dim):
    """Next to free-slip walls the viscous Laplacian of a uniform velocity along x is zero
    wherever x is tangential (the bottom and top walls), and a uniform velocity into the
    side walls is resisted there (the mirror reverses the normal component)."""
    st, nb = box_model(dim, n=12, boundaries=[Walls(left="free-slip", right="free-slip",
                                                     bottom="free-slip", top="free-slip",
                                                     **({"back": "free-slip", "front": "free-slip"}
                                                        if dim == 3 else {}))])
    bc = st.boundary("v")
    x = st.x[: st.n_fluid]
    u = np.zeros((st.n, dim))
    u[:, 0] = 1.0
    lap = op.laplacian(st, nb, u, bc=bc)
    sides = np.abs(x[:, 0] - 0.5) > 0.5 - SUPPORT * st.h
    np.testing.assert_allclose(lap[~sides], 0.0, atol=1e-9)
    near_left = x[:, 0] < st.dx
    assert np.all(lap[near_left, 0] < -1.0)
    np.testing.assert_allclose(lap[:, 1:], 0.0, atol=1e-9)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("mean", ["defined", "arithmetic", "harmonic"])
def test_interfacial_terms_in_one_pass_equal_the_operators_one_by_one(dim, mean):
    """The projection's interfacial potential terms (pair mean, pair Laplacian of the
    potential's field, corrected gradient) from one pass over the pairs equal the three
    operators applied one after another, bit for bit, with the corrector's own
    coefficients and with the pressure equation's; a path mean is left to the caller."""
    st, nb = box_model(dim, jitter=0.25)
    nf = st.n_fluid
    rng = np.random.default_rng(5)
    phi = rng.normal(size=st.n)
    phi[rng.random(st.n) < 0.3] = 0.0               # "no value here" for the defined mean
    c = rng.normal(size=st.n)
    coef = rng.uniform(0.5, 2.0, nb.n_pairs)
    for acc_coef in (coef, rng.uniform(0.5, 2.0, nb.n_pairs)):
        src0 = rng.normal(size=nf)
        acc0 = rng.normal(size=(nf, dim))
        src, acc = src0.copy(), acc0.copy()
        assert op.interfacial_terms(st, nb, phi, c, coef, acc_coef, src, acc, mean=mean)
        phi_ij = op.pair_mean(st, nb, phi, mean=mean)
        ref_src = src0 + op.laplacian(st, nb, c, coef=phi_ij * coef, norm="pair")
        ref_acc = acc0 + op.gradient(st, nb, c, weights=phi_ij * acc_coef)
        assert np.array_equal(src, ref_src)
        assert np.array_equal(acc, ref_acc)
    assert not op.interfacial_terms(st, nb, phi, c, coef, coef, src, acc,
                                    mean="path_inverse")
    with pytest.raises(ValueError, match="mean must be one of"):
        op.interfacial_terms(st, nb, phi, c, coef, coef, src, acc, mean="median")


@pytest.mark.parametrize("dim", [2, 3])
def test_laplacian_of_quadratics_on_a_lattice(dim):
    """On the regular lattice away from walls the moment tensor is isotropic: every
    Laplacian form reproduces a general quadratic (cross terms included) to round-off
    with ``trace``, and within eq. 9's half-corrected bias with ``eq9``:
    ``|4d / (d + tr a) * tr a / (2d) - 1| = |tr a - d| / (d + tr a)``."""
    st, nb = box_model(dim, n=12)
    xc = st.x - 0.5
    hess = np.array([[2.0, 0.5, -0.3], [0.5, 4.0, 0.2], [-0.3, 0.2, 1.0]])[:dim, :dim]
    phi = 0.5 * np.einsum("ik,kl,il->i", xc, hess, xc)
    inner = interior(st)
    tr_a = st.quantity("moment_trace")[inner]
    lap_t = op.laplacian(st, nb, phi, norm="trace")[inner]
    np.testing.assert_allclose(lap_t, np.trace(hess), rtol=1e-9)
    lap_9 = op.laplacian(st, nb, phi, norm="eq9")[inner]
    bias = np.abs(tr_a - dim) / (dim + tr_a)
    np.testing.assert_allclose(np.abs(lap_9 / np.trace(hess) - 1.0), bias, atol=1e-9)
    # the h = 1.6 dx lattice's moment trace is within 1 % of d
    assert np.all(np.abs(tr_a - dim) < 0.01 * dim)


@pytest.mark.parametrize("dim", [2, 3])
def test_shepard_and_number_density(dim):
    """Shepard interpolation reproduces a constant everywhere and the number density of a
    full lattice (walls complete the support) is the lattice's 1 / V."""
    st, nb = box_model(dim)
    nf = st.n_fluid
    np.testing.assert_allclose(op.shepard(st, nb, np.full(st.n, 2.5)), 2.5, rtol=1e-14)
    np.testing.assert_allclose(1.0 / st.vol[:nf], 1.0 / lattice_volume(st.dx, st.h, dim),
                               rtol=1e-12)


def test_3d_correction_tensor_inverts_the_moments():
    """B_i a_i = I on a jittered 3D distribution (B from the 3x3 inverse)."""
    st, nb = box_model(3, jitter=0.3)
    b = st.quantity("correction_all")
    nf = st.n_fluid
    r = np.column_stack([nb.rx, nb.ry, nb.rz])
    a = np.zeros((nf, 3, 3))
    rows = np.repeat(np.arange(nf), np.diff(nb.offsets))
    c = -st.vol[nb.j] * nb.f
    np.add.at(a, rows, c[:, None, None] * r[:, :, None] * r[:, None, :])
    np.testing.assert_allclose(np.einsum("ikl,ilm->ikm", b, a),
                               np.broadcast_to(np.eye(3), a.shape), atol=1e-10)
    np.testing.assert_allclose(st.quantity("moment_trace"), np.trace(a, axis1=1, axis2=2),
                               rtol=1e-12)


# ---- geometry, walls, periodicity ------------------------------------------------------

def test_box_forms_and_3d_shapes():
    assert Box(1.0, 2.0).dim == 2 and Box(1.0, 2.0, 3.0).dim == 3
    assert Box((1.0, 2.0, 3.0)) == Box(1.0, 2.0, 3.0)
    np.testing.assert_array_equal(Box(1, 2, 3, origin=(1, 0, 0)).hi, [2.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="Box depth must be a positive"):
        Box(1.0, 1.0, -1.0)
    with pytest.raises(ValueError, match="origin must be 3 finite numbers"):
        Box(1.0, 1.0, 1.0, origin=(0.0, 0.0))
    x = np.array([[0.5, 0.5, 0.5], [0.5, 0.5, 0.9], [0.9, 0.5, 0.5]])
    np.testing.assert_array_equal(Sphere((0.5, 0.5, 0.5), 0.3).contains(x), [1, 0, 0])
    np.testing.assert_array_equal(Ellipsoid((0.5, 0.5, 0.5), (0.5, 0.1, 0.1)).contains(x),
                                  [1, 0, 1])
    np.testing.assert_array_equal(Cylinder((0.5, 0.5, 0.5), 0.2, axis="z").contains(x),
                                  [1, 1, 0])
    np.testing.assert_array_equal(
        (Cylinder((0.5, 0.5, 0.5), 0.2, "z", length=0.6) & ~Sphere((0.5, 0.5, 0.5), 0.1))
        .contains(x), [0, 0, 0])


def test_a_region_of_the_wrong_dimension_is_refused():
    with pytest.raises(ValueError, match="region .* is a 3D shape in a 2D domain"):
        Scene(domain=Box(1.0, 1.0), dx=0.1, boundaries=[Walls()],
              fluids=[Fluid("a", rho=1.0), Fluid("b", rho=1.0,
                                                 region=Sphere((0.5, 0.5, 0.5), 0.2))])


def test_3d_walls_on_six_sides():
    """Four layers behind each of the six sides (edges and corners filled), each particle
    owned by the side it lies deepest behind, with that side's inward normal; the fluid
    next to a wall has a complete support (psi of the full lattice)."""
    st, nb = box_model(3, n=8)
    n, layers = 8, 4
    assert st.n_boundary == (n + 2 * layers) ** 3 - n**3
    nf = st.n_fluid
    normal = st["wall_normal"][nf:]
    xb = st.x[nf:]
    for axis in range(3):
        lo = xb[:, axis] < 0
        hi = xb[:, axis] > 1
        deepest_lo = lo & np.all(-xb[:, axis:axis + 1] >= np.maximum(
            -xb, xb - 1) - 1e-12, axis=1)
        assert np.all(normal[deepest_lo & (normal[:, axis] != 0), axis] == 1.0)
        assert np.any(normal[lo, axis] == 1.0) and np.any(normal[hi, axis] == -1.0)
    np.testing.assert_allclose(1.0 / st.vol[:nf], 1.0 / lattice_volume(st.dx, st.h, 3),
                               rtol=1e-12)


def test_sides_and_periodicity_in_3d():
    fl = [Fluid("f", rho=1.0, mu=1.0)]
    sc = Scene(domain=Box(1.0, 1.0, 1.0), dx=0.1, fluids=fl, physics=["viscosity"],
               boundaries=[Periodic("z"), Walls(left="no-slip", right="no-slip",
                                               bottom="free-slip", top="no-slip")])
    assert sc.side_kinds == {"left": "wall", "right": "wall", "bottom": "wall",
                             "top": "wall", "back": "periodic", "front": "periodic"}
    m = build(sc)
    np.testing.assert_array_equal(m.space.period, [0.0, 0.0, 1.0])
    with pytest.raises(ValueError, match=r"no boundary condition on side\(s\) \['back', "
                                         r"'front'\]"):
        Scene(domain=Box(1.0, 1.0, 1.0), dx=0.1, fluids=fl,
              boundaries=[Walls(left="no-slip", right="no-slip", bottom="no-slip",
                                top="no-slip")])
    with pytest.raises(ValueError, match="walls: claims side 'front'.* exists in 3D only"):
        Scene(domain=Box(1.0, 1.0), dx=0.1, fluids=fl,
              boundaries=[Walls(left="no-slip", right="no-slip", bottom="no-slip",
                                top="no-slip", front="no-slip")])


def test_a_2d_only_plugin_is_refused_in_3d_naming_the_plugin():
    """A plugin that does not declare ``dimensions`` is taken as 2D only."""
    from sphframe import Plugin

    class Flat(Plugin):
        name = "flat"

    with pytest.raises(ValueError, match="^flat: 3D is not supported yet"):
        Scene(domain=Box(1.0, 1.0, 1.0), dx=0.1, fluids=[Fluid("f", rho=1.0)],
              physics=[Flat()], boundaries=[Walls()])


def test_gravity_takes_the_scene_dimension():
    sc = Scene(domain=Box(1.0, 1.0, 1.0), dx=0.1, fluids=[Fluid("f", rho=1.0)],
               physics=["gravity"], boundaries=[Walls()])
    np.testing.assert_array_equal(sc.plugin("gravity").g, [0.0, -9.81, 0.0])
    with pytest.raises(ValueError, match="gravity: g = .* has 2 components in a 3D scene"):
        Scene(domain=Box(1.0, 1.0, 1.0), dx=0.1, fluids=[Fluid("f", rho=1.0)],
              physics=[Gravity((0.0, -1.0))], boundaries=[Walls()])


# ---- the 3D cases at low resolution ----------------------------------------------------

def test_hydrostatic_3d_is_exact_to_round_off():
    """A cube at rest under gravity keeps the hydrostatic pressure and no flow (1 s, the
    case's own run, at the lowest resolution); the case's tolerance."""
    c = cases.get("hydrostatic-3d")
    res = c.validate(8, threads=1)
    assert res.passed, res.to_dict()
    assert res.value < 1e-6 and res.extra["max_speed_over_sqrt_gH"] < 1e-6


def test_abc_flow_decays_at_the_rate_of_its_discrete_laplacian():
    """The ABC flow at 12^3 to t = 0.5, without shifting: the kinetic energy decays at
    ``2 nu lambda`` in the limit dt -> 0, where ``lambda`` is the discrete viscous
    operator's Rayleigh quotient on the initial field (the continuum's 1 becomes the
    kernel-smoothed value at 12 particles per wavelength, computed here, about 0.95).

    The step is first order in dt (the projection's splitting), so the excess decay
    rate halves with the Courant number: the runs at CFL 0.1 and 0.05 must show a ratio
    of excesses in [1.6, 2.4] (first order) and their Richardson extrapolation
    ``2 r(0.05) - r(0.1)`` must be within 2 % of ``2 nu lambda`` (what is left is the
    second-order remainder and the particles' drift from the lattice). A 2D constant
    kept in 3D (the viscous row factor ``4 / tr a`` instead of ``6 / tr a``: a third
    off) or a missing z term fails it."""
    from sphframe.cases import set_stepping

    c = cases.get("abc-flow")
    rates = {}
    lam = None
    for cfl in (0.1, 0.05):
        sc = set_stepping(c.scene(12, shifting=False), cfl=cfl)
        sim = Simulation(sc, threads=1)
        if lam is None:
            st = sim.state
            nb = sim.model.current_geometry()
            lap = op.laplacian(st, nb, st.v, coef=np.ones(nb.n_pairs))
            v0 = st.v[: st.n_fluid]
            lam = -float((lap * v0).sum() / (v0 * v0).sum())
            assert 0.8 < lam < 1.0
        ds = sim.run(t_end=0.5, output_every=0.125)
        value, _, extra = c.evaluate(ds, sc)
        assert value < 0.02
        rates[cfl] = extra["ke_decay_rate"]
    exact = 2 * 0.1 * lam
    ratio = (rates[0.1] - exact) / (rates[0.05] - exact)
    assert 1.6 <= ratio <= 2.4, rates
    assert 2 * rates[0.05] - rates[0.1] == pytest.approx(exact, rel=0.02)


@pytest.mark.parametrize("scheme", ["balanced", "ipc2"])
def test_every_projection_scheme_keeps_the_3d_hydrostatic_state(scheme):
    """Both flux-form schemes balance gravity exactly in the cube (a few steps); the
    2D constants (a divergence of two components, eq. 9's 2 + tr a) would not."""
    sc = cases.get("hydrostatic-3d").scene(8)
    sim = Simulation(sc, threads=1, scheme=scheme)
    for _ in range(5):
        sim.step()
    st = sim.state
    nf = st.n_fluid
    y = st.x[:nf, 1]
    pe = 1000.0 * 9.81 * (1.0 - y)
    err = (st.p[:nf] - st.p[:nf].mean()) - (pe - pe.mean())
    assert np.abs(err).max() / (1000.0 * 9.81) < 1e-6
    assert np.abs(st.v[:nf]).max() < 1e-6


def test_paper_scheme_3d_constants_match_its_2d_behaviour():
    """The paper scheme (eq. 9 Laplacian, per-particle coefficients) is not exactly
    balanced in a box, in 2D either; with its 3D constants (6 / (3 + tr a), a divergence
    of three components) the cube's spurious speed after 5 steps is the square's within
    10 % (0.0131 m/s both at 8 particles across); with the 2D ones it was 7 times it."""
    speeds = []
    for name in ("hydrostatic", "hydrostatic-3d"):
        sim = Simulation(cases.get(name).scene(8), threads=1, scheme="paper")
        for _ in range(5):
            sim.step()
        speeds.append(float(np.abs(sim.state.v[: sim.state.n_fluid]).max()))
    assert speeds[1] == pytest.approx(speeds[0], rel=0.10)


def test_3d_history_has_three_spatial_components_and_restarts(tmp_path):
    """The history of a 3D run: ``spatial`` = (x, y, z) on the vector fields; a restart
    from it continues like the uninterrupted run, to the pressure solve's tolerance
    (rtol 1e-8; the restart sets its AMG hierarchy up afresh), as in 2D."""
    c = cases.get("abc-flow")
    full = Simulation(c.scene(10), threads=1).run(0.5, 0.1, out=tmp_path / "full.nc")
    assert full.position.dims == ("time", "particle", "spatial")
    assert [str(s) for s in full.spatial_label.values] == ["x", "y", "z"]
    assert full.velocity.shape[1:] == (1000, 3)
    part = tmp_path / "part.nc"
    Simulation(c.scene(10), threads=1).run(0.3, 0.1, out=part)
    resumed = Simulation(c.scene(10), threads=1).restart(part)
    assert resumed.state.t == pytest.approx(0.3)
    ds = resumed.run(0.5, 0.1, out=part)
    np.testing.assert_allclose(ds.time.values, full.time.values, atol=1e-12)
    assert np.abs(ds.velocity.values[-1] - full.velocity.values[-1]).max() < 1e-8
    assert np.abs(ds.position.values[-1] - full.position.values[-1]).max() < 1e-8


def test_curvature_of_a_sphere():
    """The 3D analogue of test_multiphase's circle: kappa r = 2 (the two principal
    curvatures) where the force acts (|grad C|-weighted over the band), within the
    circle's 3 % (here r = 9 dx, the circle's 12 dx); the band integrates to the
    sphere's area (sum V |grad C| / (4 pi r^2) ~ 1; at r = 6 dx it falls 3.5 % short,
    converging: 0.992 at 9 dx)."""
    from sphframe import Sphere

    r = 0.3
    sc = Scene(domain=Box(1.0, 1.0, 1.0), dx=1 / 30,
               fluids=[Fluid("b", rho=1.0, mu=0.1),
                       Fluid("d", rho=1.0, mu=0.1, region=Sphere((0.5, 0.5, 0.5), r))],
               physics=["viscosity", "surface_tension"], boundaries=[Walls()])
    st = Simulation(sc, threads=1).state
    nf = st.n_fluid
    grad = st["colour_gradient"][:nf]
    assert grad.shape == (nf, 3)
    g = np.sqrt((grad * grad).sum(axis=1)) * st.vol[:nf]
    k = st["curvature"][:nf]
    assert (k * g).sum() / g.sum() * r / 2 == pytest.approx(1.0, abs=0.03)
    assert g[k != 0].sum() / (4 * np.pi * r * r) == pytest.approx(1.0, abs=0.03)


def test_small_3d_laplace_drop_holds_the_3d_jump():
    """A sphere at rest (laplace-3d at its least resolution, r = 6 dx, 8 steps): the
    pressure jump is the 3D Young-Laplace ``2 gamma / r`` within 10 % (the test tells
    the 3D law from the 2D one, ``gamma / r``, half as large; convergence is the case's
    own, judged at r = 8 dx with 2 %), it holds from step to step, and the flow stays a
    spurious current (Ca = mu |v|max / gamma below 0.01)."""
    c = cases.get("laplace-3d")
    sc = c.scene(24)
    sim = Simulation(sc, threads=1)
    st = sim.state
    nf = st.n_fluid
    r, h = sc.meta["r"], sc.h
    jumps = []
    for _ in range(8):
        sim.step()
        d = np.sqrt(((st.x[:nf] - 2 * r) ** 2).sum(axis=1))
        p = st.p[:nf]
        jumps.append(p[d < r - 3 * h].mean() - p[d > r + 3 * h].mean())
    assert jumps[-1] == pytest.approx(2 * sc.meta["gamma"] / r, rel=0.10)
    assert abs(jumps[-1] - jumps[-4]) < 1e-3 * abs(jumps[-1])
    ca = sc.meta["mu"] * np.sqrt((st.v[:nf] ** 2).sum(axis=1).max()) / sc.meta["gamma"]
    assert ca < 0.01


@pytest.mark.parametrize("z_sides", ["periodic", "free-slip"])
def test_3d_couette_with_moving_walls(z_sides):
    """Plane Couette flow from rest in 3D: moving no-slip walls at y = 0, H (3-vector
    velocities), periodic in x, and in z periodic or closed by free-slip walls (which a
    flow along them with no z gradient does not feel). The analytic transient within the
    2D case's tolerance (2 % of U, sphframe/cases/validation.csv), to t = 0.5 H^2 / nu.

    With free-slip z walls the bound holds beyond one support (2h) from them: the wall
    particles along the edges where a z wall meets a moving wall take the condition of
    the side they lie deepest behind (sphframe.boundary), so about half of them see a
    zero-flux x velocity instead of the moving wall's; next to those edges the error of
    the first record (t = 0.025, the steepest profile) is 2.3 % of U (measured), and it
    decays with the transient."""
    from sphframe.cases.couette import couette_series

    H, U, nu, dx = 1.0, 1.0, 0.5, 0.1
    walls = dict(bottom="no-slip", top="no-slip",
                 velocity={"bottom": (-U / 2, 0.0, 0.0), "top": (U / 2, 0.0, 0.0)})
    if z_sides == "periodic":
        bnd = [Periodic("x", "z"), Walls(**walls)]
    else:
        bnd = [Periodic("x"), Walls(back="free-slip", front="free-slip", **walls)]
    sc = Scene(domain=Box(1.0, H, 1.0), dx=dx, fluids=[Fluid("f", rho=1.0, mu=nu)],
               physics=["viscosity"], boundaries=bnd)
    ds = Simulation(sc, threads=1).run(0.25 * H * H / nu, 0.025)
    errs = []
    for k in range(1, ds.sizes["time"]):
        x = ds.position.values[k]
        away = np.ones(x.shape[0], dtype=bool)
        if z_sides == "free-slip":
            away = (x[:, 2] > SUPPORT * sc.h) & (x[:, 2] < 1.0 - SUPPORT * sc.h)
        u = ds.velocity.values[k, :, 0]
        err = np.abs(u - couette_series(x[:, 1], float(ds.time[k]), H, U, nu)) / U
        errs.append(err[away].max())
    assert max(errs) < 0.02
    assert np.abs(ds.velocity.values[-1, :, 1:]).max() < 0.02 * U


def test_extensive_diagnostics_carry_the_dimensions_units(tmp_path):
    """Energies are per unit depth in 2D (J m-1) and plain in 3D (J): kinetic, total,
    gravitational, surface and viscous ones, and the per-particle ``viscous_loss``; a
    sphere's surface energy is gamma times its area (4 pi r^2) to the band's few per cent
    at r = 6 dx (as the band of test_curvature_of_a_sphere)."""
    from sphframe.plugin import extensive_unit

    assert extensive_unit("J", 2) == "J m-1" and extensive_unit("J", 3) == "J"
    assert extensive_unit("J K-1", 2) == "J m-1 K-1"
    with pytest.raises(ValueError, match="dim must be 2 or 3"):
        extensive_unit("J", 1)
    names = ("kinetic_energy", "energy_total", "gravitational_energy", "surface_energy",
             "viscous_dissipation")
    r, gamma = 0.3, 0.5
    for dim, box, region, unit in (
            (2, Box(1.0, 1.0), Circle((0.5, 0.5), r), "J m-1"),
            (3, Box(1.0, 1.0, 1.0), Sphere((0.5, 0.5, 0.5), r), "J")):
        sc = Scene(domain=box, dx=1 / 20,
                   fluids=[Fluid("b", rho=1.0, mu=0.1),
                           Fluid("d", rho=1.0, mu=0.1, region=region)],
                   physics=["viscosity", "gravity", SurfaceTension(gamma=gamma)],
                   boundaries=[Walls()])
        ds = Simulation(sc, threads=1).run(1e-3, 1e-3, out=tmp_path / f"e{dim}.nc")
        for name in names:
            assert ds[name].attrs["units"] == unit, (dim, name)
        assert ds.viscous_loss.attrs["units"] == unit
        size = 2 * math.pi * r if dim == 2 else 4 * math.pi * r * r
        assert float(ds.surface_energy[0]) / (gamma * size) == pytest.approx(1.0, abs=0.05)
