"""Free-slip walls as mirrors: the viscous Laplacian of a velocity whose tangential part
varies along the wall keeps its interior accuracy up to the wall (the wall particles of a
Slip side drop out and the mirror images of the particles in front of it take their
place; before, a Slip wall pair kept only the normal difference and the first layer's
Laplacian was off by 18 % on average, not converging)."""

import numpy as np
import pytest

from sphframe import Box, Fluid, Scene, Simulation
from sphframe import operators as op
from sphframe.plugins import Periodic, Walls

PI = np.pi


def cells_2d(x):
    """A cellular flow that a free-slip box holds exactly (normal part odd, tangential part
    even about every side)."""
    u = np.sin(PI * x[:, 0]) * np.cos(PI * x[:, 1])
    v = -np.cos(PI * x[:, 0]) * np.sin(PI * x[:, 1])
    return np.stack([u, v], axis=1)


def cells_3d(x):
    X, Y, Z = (PI * x[:, k] for k in range(3))
    return np.stack([np.sin(X) * np.cos(Y) * np.cos(Z), np.cos(X) * np.sin(Y) * np.cos(Z),
                     -2.0 * np.cos(X) * np.cos(Y) * np.sin(Z)], axis=1)


def _laplacian_error(field, n, dim, walls):
    """Per-particle |L u - lap u| / |lap u|max and each particle's distance (in dx) to the
    nearest side, for the cellular field (lap u = -dim pi^2 u)."""
    box = Box(*([1.0] * dim))
    sc = Scene(domain=box, dx=1.0 / n, fluids=[Fluid("w", rho=1.0, mu=1.0)],
               physics=["viscosity"], boundaries=[walls], shifting=False,
               initial_velocity=field)
    sim = Simulation(sc, threads=1)
    st = sim.state
    nb = sim.model.geometry()
    nf = st.n_fluid
    lap = op.laplacian(st, nb, st.v, values=np.ones(st.n), mean="harmonic",
                       bc=st.boundary("v"))
    x = st.x[:nf]
    err = np.linalg.norm(lap + dim * PI**2 * field(x), axis=1) / (dim * PI**2)
    side = np.minimum(x, 1.0 - x).min(axis=1) * n
    return err, side, (sim, st, nb)


@pytest.mark.parametrize("dim, n, bound", [(2, 20, 1.5), (2, 40, 1.5), (3, 20, 1.8)])
def test_the_first_layer_at_a_free_slip_wall_is_as_accurate_as_the_interior(dim, n, bound):
    """(3D, n = 20: the face layer 1.3 %, edges 1.3 %, corners 0.3 % against 0.8 % inside;
    before, 22 %, 52 % and 87 %.)"""
    sides = {s: "free-slip" for s in ("left", "right", "bottom", "top")}
    if dim == 3:
        sides.update(back="free-slip", front="free-slip")
    err, side, _ = _laplacian_error(cells_2d if dim == 2 else cells_3d, n, dim, Walls(**sides))
    first, interior = err[side < 1.0].mean(), err[side > 3.0].mean()
    assert first < bound * interior, (first, interior)


def test_free_slip_error_converges_at_second_order():
    walls = Walls(left="free-slip", right="free-slip", bottom="free-slip", top="free-slip")
    e20, s20, _ = _laplacian_error(cells_2d, 20, 2, walls)
    e40, s40, _ = _laplacian_error(cells_2d, 40, 2, walls)
    assert e40[s40 < 1.0].mean() < 0.35 * e20[s20 < 1.0].mean()


def test_a_corner_of_free_slip_and_no_slip_sides_takes_the_no_slip_images():
    """A flow with no-slip floor and ceiling and free-slip sides (the Hysing box): next to
    the free-slip sides the Laplacian is as accurate as inside; in the corners it is no
    worse than twice the no-slip wall's own error (the floor's wall particles mirrored
    through the side with their condition)."""
    def flow(x):
        X, Y = PI * x[:, 0], PI * x[:, 1]
        return np.stack([PI * np.sin(X) * np.sin(2 * Y), -PI * np.cos(X) * np.sin(Y) ** 2],
                        axis=1)

    def lap(x):
        X, Y = PI * x[:, 0], PI * x[:, 1]
        return np.stack([-5 * PI**3 * np.sin(X) * np.sin(2 * Y),
                         PI**3 * np.cos(X) * (np.sin(Y) ** 2 - 2 * np.cos(2 * Y))], axis=1)

    walls = Walls(left="free-slip", right="free-slip", bottom="no-slip", top="no-slip")
    _, _, (sim, st, nb) = _laplacian_error(cells_2d, 20, 2, walls)
    st.v[: st.n_fluid] = flow(st.x[: st.n_fluid])
    got = op.laplacian(st, nb, st.v, values=np.ones(st.n), mean="harmonic",
                       bc=st.boundary("v"))
    x = st.x[: st.n_fluid]
    err = np.linalg.norm(got - lap(x), axis=1) / (5 * PI**3)
    ds = np.minimum(x[:, 0], 1 - x[:, 0]) * 20
    dn = np.minimum(x[:, 1], 1 - x[:, 1]) * 20
    interior = err[(ds > 3) & (dn > 3)].mean()
    assert err[(ds < 2) & (dn > 3)].mean() < 1.5 * interior
    assert err[(ds < 2) & (dn < 2)].mean() < 2.0 * err[(dn < 2) & (ds > 3)].mean()


def test_the_rate_of_a_free_slip_laplacian_is_that_of_its_pass():
    """Two fluids (mu 1 and 100) meeting at the free-slip sides: the rate alone equals the
    forces' pass, whose images take each particle's own mu; a per-pair coef is refused
    (the images need mu_i), and so is the consistent form."""
    walls = Walls(left="free-slip", right="free-slip", bottom="no-slip", top="free-slip")
    _, _, (sim, st, nb) = _laplacian_error(cells_2d, 16, 2, walls)
    bc = st.boundary("v")
    mu = np.where(st.x[:, 1] > 0.5, 100.0, 1.0)
    rate = np.zeros(st.n_fluid)
    op.laplacian(st, nb, st.v, values=mu, mean="harmonic", bc=bc, rate=rate)
    alone = op.laplacian_rate(st, nb, values=mu, mean="harmonic", bc=bc)
    np.testing.assert_allclose(alone, rate, rtol=1e-12)
    with pytest.raises(ValueError, match="'v' has a Slip wall .* consistent=False"):
        op.laplacian(st, nb, st.v, bc=bc, consistent=True)
    coef = op.pair_mean(st, nb, mu)
    with pytest.raises(ValueError, match="give values= and mean= instead of a per-pair coef"):
        op.laplacian(st, nb, st.v, coef=coef, bc=bc)
    with pytest.raises(ValueError, match="give values= and mean= instead of a per-pair coef"):
        op.laplacian_rate(st, nb, coef=coef, bc=bc)


@pytest.mark.parametrize("dim", [2, 3])
def test_a_corner_of_a_free_slip_side_and_a_no_slip_floor_is_exact_for_a_bilinear_flow(dim):
    """u = (x y, 0[, z y]): odd across the free-slip side(s), zero on the no-slip floor,
    harmonic. The floor's images must mirror the wall's value, not the particle's own
    velocity (that read 0.13 in the corner)."""
    if dim == 2:
        walls = Walls(left="free-slip", right="no-slip", bottom="no-slip", top="no-slip")

        def flow(x):
            return np.stack([x[:, 0] * x[:, 1], 0.0 * x[:, 0]], axis=1)
    else:
        walls = Walls(left="free-slip", back="free-slip", right="no-slip", front="no-slip",
                      bottom="no-slip", top="no-slip")

        def flow(x):
            return np.stack([x[:, 0] * x[:, 1], 0.0 * x[:, 0], x[:, 2] * x[:, 1]], axis=1)
    err, side, (sim, st, nb) = _laplacian_error(flow, 12, dim, walls)
    got = op.laplacian(st, nb, st.v, values=np.ones(st.n), mean="harmonic",
                       bc=st.boundary("v"))
    x = st.x[: st.n_fluid]
    corner = (x[:, 0] < 2.5 / 12) & (x[:, 1] < 2.5 / 12)
    if dim == 3:
        corner &= x[:, 2] < 2.5 / 12
    assert corner.any()
    assert np.abs(got[corner]).max() < 1e-10


def test_a_flux_side_under_a_free_slip_side_keeps_its_flux_at_the_corner():
    """A vector field with a given flux (0, 1) through the floor and a free-slip side: at
    u = 0 the first row's Laplacian is the flux alone, the same along the floor up to the
    corner (the mirror of a uniform flux is the flux); the corner lost a third of it."""
    from sphframe.boundary import NEUMANN, BoundaryCondition

    walls = Walls(left="free-slip", right="free-slip", bottom="no-slip", top="no-slip")
    _, _, (sim, st, nb) = _laplacian_error(cells_2d, 16, 2, walls)
    bc = st.boundary("v")
    below = st.x[:, 1] < 0.0
    below[: st.n_fluid] = False
    kind = bc.kind.copy()
    value = bc.value.copy()
    kind[below & (bc.kind != 3)] = NEUMANN
    value[below & (bc.kind != 3)] = (0.0, 1.0)
    flux = BoundaryCondition(bc.field, kind, value, bc.normal, bc.offset, bc.side, bc.stated)
    got = op.laplacian(st, nb, np.zeros_like(st.v), values=np.ones(st.n), mean="harmonic",
                       bc=flux)
    x = st.x[: st.n_fluid]
    row = np.abs(x[:, 1] - x[:, 1].min()) < 1e-9
    y = got[row, 1]
    assert np.ptp(y) < 1e-9 * np.abs(y).max()


def test_a_channel_with_free_slip_sides_is_the_periodic_one():
    """Flow along x between no-slip floor and ceiling, free-slip at z- and z+: the exact
    flow is u(y) alone, as with z periodic (it was 1.8 % faster at mid-depth before), with
    the same fixed step for both."""
    from sphframe.plugins import Gravity

    mids = []
    for bounds in ([Walls(bottom="no-slip", top="no-slip", back="free-slip", front="free-slip"),
                    Periodic("x")],
                   [Walls(bottom="no-slip", top="no-slip"), Periodic("x", "z")]):
        sc = Scene(domain=Box(1, 1, 1), dx=0.1, fluids=[Fluid("w", rho=1, mu=0.2)],
                   physics=["viscosity", Gravity(g=(1.0, 0.0, 0.0))], boundaries=bounds,
                   shifting=False)
        sc.dt_fixed = 0.005             # the same steps for both (the operators compared)
        sim = Simulation(sc, threads=1)
        sim.run(t_end=0.5, output_every=0.5)
        st = sim.state
        x, v = st.x[: st.n_fluid], st.v[: st.n_fluid]
        mid = np.abs(x[:, 1] - x[:, 1][np.argmin(np.abs(x[:, 1] - 0.5))]) < 1e-9
        mids.append(v[mid, 0])
    assert np.abs(mids[0] - mids[0].mean()).max() < 1e-4 * mids[0].mean()
    assert abs(mids[0].mean() / mids[1].mean() - 1.0) < 1e-4


@pytest.mark.parametrize("scheme", ["balanced", "ipc2", "paper"])
def test_a_uniform_flow_along_free_slip_walls_stays_uniform_with_no_pressure(scheme):
    """A uniform stream along a channel with free-slip walls is an exact solution with p
    = 0: a free-slip wall pair of the pressure equation takes the fluid's own tangential
    change over the step, not its difference to the wall's velocity. Before, the fluid
    sliding past the wall lattice off its columns made a spurious divergence, and the
    pressure read -0.19 Pa next to the wall (24 x 24, 0.1 m/s, water)."""
    side = 0.04
    sc = Scene(domain=Box(side, side), dx=side / 24, fluids=[Fluid("w", rho=1000.0, mu=0.01)],
               physics=["viscosity"],
               boundaries=[Walls(bottom="free-slip", top="free-slip"), Periodic("x")],
               initial_velocity=lambda x: np.tile([0.1, 0.0], (x.shape[0], 1)))
    h = Simulation(sc, threads=1, scheme=scheme).run(t_end=0.05, output_every=0.025,
                                                     progress=False)
    assert np.abs(h.pressure.values[-1]).max() < 1e-9
    v = h.velocity.values[-1]
    assert np.abs(v[:, 1]).max() < 1e-12
    assert np.abs(v[:, 0] - 0.1).max() < 1e-12


@pytest.mark.parametrize("scheme", ["balanced", "ipc2"])
@pytest.mark.parametrize("floor", ["no-slip", "free-slip"])
def test_a_tank_at_rest_with_free_slip_sides_stays_at_rest(scheme, floor):
    """Hydrostatic equilibrium with free-slip sides (Hysing's walls, and free-slip all
    round) is exact to round-off, corners included: at rest the free-slip pairs of the
    pressure equation are the no-slip ones. (Taking the normal part of a free-slip pair
    alone, tried first, made such a tank flow at 6e-3 to 9e-3 m/s near its corners.)"""
    from sphframe.plugins import Gravity

    sc = Scene(domain=Box(1.0, 2.0), dx=1 / 16, fluids=[Fluid("w", rho=1000.0, mu=10.0)],
               physics=["viscosity", Gravity()],
               boundaries=[Walls(left="free-slip", right="free-slip", bottom=floor, top=floor)],
               pressure_reference="top", dt_max=0.01)
    h = Simulation(sc, threads=1, scheme=scheme).run(t_end=0.3, output_every=0.3,
                                                     progress=False)
    assert np.abs(h.velocity.values[-1]).max() < 1e-8
