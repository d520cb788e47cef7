"""Two-phase flow and CSF surface tension (paper section 5.1) at coarse resolution."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sphframe import Box, Circle, Fluid, Scene, Simulation, cases
from sphframe.cases.laplace import laplace_scene, window_mean
from sphframe.plugins import SurfaceTension, Walls


@pytest.fixture(scope="module")
def laplace40():
    return cases.get("laplace").validate(40)


def test_laplace_jump_at_nx40(laplace40):
    # convergence table (README): 1.4 % at nx = 40, 0.03 % at 60, 0.3 % at 100; the
    # case's tolerance at nx < 60 is 3 %, and the run must have reached a steady jump
    r = laplace40
    assert r.reference == pytest.approx(1.0)
    assert abs(r.value - 1.0) < 0.03, r.value
    assert r.passed
    assert r.steady is True, r.extra["dp_drift"]
    assert r.reference_kind == "theory"
    # spurious currents small: capillary number well below 1 %
    assert r.extra["capillary_number"] < 0.01
    assert abs(r.extra["area_change"]) < 0.005


def test_pressure_jump_linear_in_gamma():
    # paper Fig. 2 right: dp = gamma / r at r = 0.5 m for several gamma. At nx = 30 the
    # slope is a few % off 1 but the jumps are proportional to gamma.
    jumps = []
    gammas = np.array([1.0, 2.0, 4.0])
    case = cases.get("laplace")
    for g in gammas:
        sim, ds, _ = case.run(30, gamma=float(g), r=0.5)
        jumps.append(window_mean(ds, "pressure_jump")[0])
    jumps = np.array(jumps)
    slope, icept = np.polyfit(gammas / 0.5, jumps, 1)
    assert slope == pytest.approx(1.0, rel=0.10)
    assert abs(icept) < 0.02 * jumps.max()
    np.testing.assert_allclose(jumps / gammas, jumps[0] / gammas[0], rtol=0.01)


def test_square_drop_relaxes_to_circle_at_constant_area():
    # judged on its shape (outline radius spread at the end) and its area (validation
    # table): a square has 0.117, a lattice-filled circle at nx = 40 0.021
    r = cases.get("square-drop").validate(40)
    assert r.value == r.extra["final_radius_cv"]
    assert r.extra["initial_radius_cv"] > 0.1
    assert r.value < 0.03, r.value
    assert abs(r.extra["area_change"]) < 0.01, f"area changed by {r.extra['area_change']:.3%}"
    assert [c["metric"] for c in r.checks] == ["final_radius_cv", "area_change"]
    assert r.passed is (r.value <= 0.02 and abs(r.extra["area_change"]) <= 0.01)


def test_single_phase_scene_never_computes_colour():
    sc = Scene(domain=Box(1.0, 1.0), dx=0.1, fluids=[Fluid("w", rho=1.0, mu=0.1)],
               physics=["viscosity"], boundaries=[Walls()], dt_max=0.01)
    sim = Simulation(sc)
    calls = []
    sim.pm.add_hookcall_monitoring(
        lambda name, impls, kw: calls.append((name, [i.plugin_name for i in impls])),
        lambda outcome, name, impls, kw: None)
    sim.run(0.03)
    assert not sim.state.has("colour") and not sim.state.has("curvature")
    assert sim.pm.get_plugin("surface_tension") is None
    aux = [impls for name, impls in calls if name == "sph_auxiliary"]
    assert aux and all("surface_tension" not in i for i in aux)


def test_two_phase_scene_computes_colour_every_step():
    sc = laplace_scene(20)
    sim = Simulation(sc)
    calls = []
    sim.pm.add_hookcall_monitoring(
        lambda name, impls, kw: calls.append((name, [i.plugin_name for i in impls])),
        lambda outcome, name, impls, kw: None)
    ds = sim.run(0.01, 0.005)
    n_aux = sum(1 for name, impls in calls
                if name == "sph_auxiliary" and "surface_tension" in impls)
    assert n_aux == sim.state.step
    col = ds.colour.values[-1]
    ph = ds.phase.values
    # colour is 1 deep in the drop, 0 far outside, and in between at the interface
    x = ds.position.values[-1]
    rr = np.hypot(x[:, 0] - 0.02, x[:, 1] - 0.02)
    assert np.all(col[(ph == 1) & (rr < 0.003)] == pytest.approx(1.0))
    assert np.all(col[rr > 0.017] == pytest.approx(0.0))


def test_surface_tension_requires_two_fluids():
    from sphframe.plugins import SurfaceTension

    with pytest.raises(ValueError, match="surface_tension: the scene has one fluid"):
        Scene(domain=Box(1.0, 1.0), dx=0.1, fluids=[Fluid("w", rho=1.0)],
              physics=[SurfaceTension(0.1)], boundaries=[Walls()])
    with pytest.raises(ValueError, match="gamma"):
        SurfaceTension(-1.0)


def test_curvature_of_a_circle():
    # kappa * r close to 1 where the force acts (|grad C|-weighted over the band)
    r = 0.3
    sc = Scene(domain=Box(1.0, 1.0), dx=1 / 40,
               fluids=[Fluid("b", rho=1.0, mu=0.1),
                       Fluid("d", rho=1.0, mu=0.1, region=Circle((0.5, 0.5), r))],
               physics=["viscosity", "surface_tension"], boundaries=[Walls()])
    st = Simulation(sc).state
    nf = st.n_fluid
    g = np.hypot(*st["colour_gradient"][:nf].T) * st.vol[:nf]
    k = st["curvature"][:nf]
    assert (k * g).sum() / g.sum() * r == pytest.approx(1.0, abs=0.03)
    # the force band integrates to the whole jump: sum V |grad C| / (2 pi r) ~ 1
    assert g[k != 0].sum() / (2 * np.pi * r) == pytest.approx(1.0, abs=0.03)


def test_laplace_density_ratio_10_holds_the_jump():
    # a drop ten times lighter than the bulk: the balanced-force CSF and the pair-path
    # densities keep the jump (measured 1.013 Pa at nx = 40) and the heavy-phase pressure
    # clean; before them it read 0.966 -> 1.3 with a ring scatter of 2 Pa
    case = cases.get("laplace")
    sim, ds, _ = case.run(40, rho_ratio=10.0)
    dp, drift = window_mean(ds, "pressure_jump")
    assert dp == pytest.approx(1.0, abs=0.03)
    assert drift < 2e-3
    x = ds.position.values[-1]
    p = ds.pressure.values[-1]
    rr = np.hypot(x[:, 0] - 0.02, x[:, 1] - 0.02) / 0.01
    ring = (rr > 1.1) & (rr < 1.2)
    assert p[ring].std() < 0.1
    assert np.all(np.isfinite(ds.velocity.values))


def test_laplace_density_ratio_1000_stays_finite_and_holds_its_jump():
    # drop 1000 times lighter (rho 1), nx = 30, 1760 steps to t = 0.01 s: before the
    # corrector cap the run diverged by t ~ 0.02 s; measured dp 1.068 -> 1.085 (coarse:
    # the jump is 8 % high at this resolution), capillary number 3.5e-3 -> 5.3e-3
    sim = Simulation(laplace_scene(30, rho_ratio=1000.0))
    ds = sim.run(0.01, 0.002)
    assert np.all(np.isfinite(ds.velocity.values)) and np.all(np.isfinite(ds.pressure.values))
    dp = ds.pressure_jump.values[1:]
    assert np.all(np.abs(dp - 1.0) < 0.12), dp
    assert np.all(ds.capillary_number.values < 0.02)
    a = ds.drop_area.values
    assert abs(a[-1] / a[0] - 1.0) < 1e-3


@pytest.mark.parametrize("density_weighted", [True, False])
def test_csf_as_a_plain_force_also_builds_the_laplace_jump(density_weighted):
    """``balanced=False`` adds gamma kappa grad C / rho in sph_forces: the drop still
    acquires roughly the Laplace pressure (gamma / r = 1 Pa), only less exactly."""
    from sphframe import Box, Circle, Fluid, Scene, Simulation
    from sphframe.plugins import Interface, SurfaceTension, Walls

    r = 0.01
    sc = Scene(domain=Box(4 * r, 4 * r), dx=4 * r / 30,
               fluids=[Fluid("bulk", rho=1000.0, mu=0.1),
                       Fluid("drop", rho=1000.0, mu=0.1, region=Circle((2 * r, 2 * r), r))],
               physics=["viscosity", Interface(radius=r),
                        SurfaceTension(0.01, balanced=False,
                                       density_weighted=density_weighted)],
               boundaries=[Walls()], volume_relaxation=0.05)
    ds = Simulation(sc).run(t_end=0.05, output_every=0.025)
    assert ds.pressure_jump.values[-1] == pytest.approx(1.0, rel=0.15)


@pytest.mark.parametrize("full_stress", [True, False])
def test_viscous_normal_stress_jump_across_a_planar_interface(full_stress):
    """Extensional flow v = (e x, -e y) across the plane y = 1/2 between viscosities mu1
    (below) and mu2: the viscous force summed over a column through the interface is the
    jump of the normal viscous stress, 2 (mu2 - mu1) dv_y/dy = -2 e (mu2 - mu1) per unit
    width (paper eq. 11, tau = mu (grad v + grad v^T)). ``mu_ij``-weighted Laplacians alone
    (div(mu grad v)) give half of it; the transpose term supplies the rest."""
    from sphframe.plugins import Viscosity

    e, mu1, mu2 = 0.3, 1.0, 10.0
    sc = Scene(domain=Box(1.0, 1.0), dx=1.0 / 40,
               fluids=[Fluid("top", rho=1.0, mu=mu2),
                       Fluid("bottom", rho=1.0, mu=mu1, region=Box(1.0, 0.5))],
               physics=[Viscosity(full_stress=full_stress)], boundaries=[Walls()],
               shifting=False, dt_max=1e-3,
               initial_velocity=lambda x: np.c_[e * x[:, 0], -e * x[:, 1]])
    sim = Simulation(sc)
    st = sim.state
    nf = st.n_fluid
    acc = np.zeros((nf, 2))
    sim.pm.hook.sph_forces(state=st, nbrs=sim.nbrs, acc=acc)
    x = st.x[:nf]
    col = (np.abs(x[:, 0] - 0.5) < 0.2) & (np.abs(x[:, 1] - 0.5) < 0.3)
    width = 0.4
    fy = float((acc[col, 1] * st.rho[:nf][col] * st.vol[:nf][col]).sum()) / width
    jump = -2.0 * e * (mu2 - mu1)
    assert fy == pytest.approx(jump if full_stress else 0.5 * jump, rel=0.02)
    # away from the interface a linear field feels no viscous force
    far = col & (np.abs(x[:, 1] - 0.5) > 0.15)
    assert np.abs(acc[far]).max() < 1e-9 * e * mu2 / st.dx


def _jittered_shifts(scene, v_of_x, seed):
    """``(dr, x, h)``: the shifting displacement of one step (dt = 0.01) of ``scene``'s
    lattice jittered by 10 % of dx, the fluid moving at ``v_of_x(x)``."""
    sim = Simulation(scene, threads=1)
    st = sim.state
    nf = st.n_fluid
    rng = np.random.default_rng(seed)
    st.x[:nf] += 0.1 * st.dx * rng.uniform(-1, 1, (nf, 2))
    st.v[:nf] = v_of_x(st.x[:nf])
    nb = sim.model.geometry()
    dr = np.zeros((nf, 2))
    sim.model.hook.sph_displacement(state=st, nbrs=nb, dt=0.01, dr=dr)
    return dr, st.x[:nf].copy(), st.h


@pytest.mark.parametrize("mode", ["tangential", "off"])
def test_shifting_at_an_interface_keeps_its_place(mode):
    """A planar interface y = 1/2 through a jittered lattice: with
    ``Shifting(interface="tangential")`` no particle within 2h of it is shifted across it
    (its y displacement is zero), with ``"off"`` not at all; particles farther away are
    shifted exactly as with ``"free"``."""
    from sphframe.plugins import Shifting

    def shifts(interface):
        sc = Scene(domain=Box(1.0, 1.0), dx=1 / 20,
                   fluids=[Fluid("a", rho=1.0, mu=0.1),
                           Fluid("b", rho=1.0, mu=0.1, region=Box(1.0, 0.5, origin=(0.0, 0.5)))],
                   physics=["viscosity"], boundaries=[Walls()],
                   shifting=Shifting(interface=interface))
        # Xu's shift scales with |v|max
        dr, x, h = _jittered_shifts(sc, lambda x: np.ones_like(x), seed=3)
        return dr, np.abs(x[:, 1] - 0.5) < 2 * h

    free, near = shifts("free")
    dr, near_again = shifts(mode)
    assert np.array_equal(near, near_again) and near.any() and (~near).any()
    assert np.abs(free[near, 1]).max() > 1e-4          # free shifting moves across it
    assert np.allclose(dr[~near], free[~near], rtol=0, atol=1e-15)
    if mode == "off":
        assert np.abs(dr[near]).max() == 0.0
    else:
        # the normal, a sum over the other phase's neighbours, is y up to the jitter's
        # tilt (measured: the y shifts' mean is 4 % of the free ones', their largest 19 %)
        assert np.abs(dr[near, 1]).mean() < 0.1 * np.abs(free[near, 1]).mean()
        assert np.abs(dr[near, 0]).max() > 1e-4


def test_relative_speed_shifting_is_the_same_in_every_frame():
    """``Shifting(speed="relative")`` scales each displacement by the largest speed of a
    neighbour relative to the particle: on a jittered periodic arrangement in a shear
    ``u = G y`` the displacements do not change when a uniform velocity is added (the
    paper's ``"max"`` ones grow with it), and where the shear is zero (a uniform flow)
    nothing is shifted; with one fast particle it is the neighbours of that particle, not
    every particle, whose shift grows."""
    from sphframe.plugins import Periodic, Shifting

    def shifts(speed, v_of_x):
        sc = Scene(domain=Box(1.0, 1.0), dx=1 / 20, fluids=[Fluid("a", rho=1.0, mu=0.1)],
                   physics=["viscosity"], boundaries=[Periodic("x", "y")],
                   shifting=Shifting(speed=speed))
        dr, x, _ = _jittered_shifts(sc, v_of_x, seed=5)
        return dr, x

    def shear(x, u0=0.0):
        return np.c_[0.1 * np.sin(2 * np.pi * x[:, 1]) + u0, np.zeros(len(x))]

    rel0, _ = shifts("relative", shear)
    rel5, _ = shifts("relative", lambda x: shear(x, 5.0))
    max0, _ = shifts("max", shear)
    max5, _ = shifts("max", lambda x: shear(x, 5.0))
    assert np.abs(rel0).max() > 1e-6
    np.testing.assert_allclose(rel5, rel0, rtol=1e-9, atol=1e-15)
    assert np.abs(max5).max() > 10 * np.abs(max0).max()
    uniform, _ = shifts("relative", lambda x: np.tile([3.0, -1.0], (len(x), 1)))
    assert np.abs(uniform).max() == 0.0

    def spike(x):
        v = np.zeros_like(x)
        v[np.argmin(np.hypot(x[:, 0] - 0.5, x[:, 1] - 0.5))] = (1.0, 0.0)
        return v

    drs, x = shifts("relative", spike)
    far = np.hypot(x[:, 0] - 0.5, x[:, 1] - 0.5) > 0.25
    assert np.abs(drs[far]).max() == 0.0 and np.abs(drs[~far]).max() > 0.0
    drm, _ = shifts("max", spike)
    assert np.abs(drm[far]).max() > 0.0
    # walls count with their velocity: plates sliding at +-1 past fluid at rest shift only
    # the particles next to them; the default's parameters do not name the option (a
    # history written before it restarts)
    sc = Scene(domain=Box(1.0, 1.0), dx=1 / 20, fluids=[Fluid("a", rho=1.0, mu=0.1)],
               physics=["viscosity"],
               boundaries=[Periodic("x"), Walls(bottom="no-slip", top="no-slip",
                                                velocity={"bottom": (-1.0, 0.0),
                                                          "top": (1.0, 0.0)})],
               shifting=Shifting(speed="relative"))
    drw, x, h = _jittered_shifts(sc, np.zeros_like, seed=7)
    inner = np.minimum(x[:, 1], 1.0 - x[:, 1]) > 2.5 * h
    assert np.abs(drw[inner]).max() == 0.0 and np.abs(drw[~inner]).max() > 0.0
    assert "speed" not in Shifting().params()
    assert Shifting(speed="relative").params()["speed"] == "relative"


def test_the_tapered_xu_law_does_not_jump_when_a_neighbour_crosses_the_support():
    """``Shifting(taper=True)``: a particle with six neighbours inside the support and one
    just inside or just outside it (r = 2h (1 -+ 1e-6)). Xu's sum as printed jumps by that
    neighbour's whole term (and its share of the mean distance); the tapered one by a
    weight of order 1e-12. On a jittered lattice the tapered displacements point the way
    Xu's do, and its default alpha is 0.1 (named in the history only when set)."""
    from sphframe.pairs import NO_Z
    from sphframe.plugins import Periodic, Shifting
    from sphframe.plugins.shifting import shift_kernel

    rng = np.random.default_rng(3)
    h = 1.6
    rc = 2.0 * h
    inner = rng.uniform(-0.55, 0.55, (6, 2)) * rc

    def shift(edge, taper):
        # the pair list holds the neighbours within the support only
        sep = np.vstack([inner, [[edge * rc, 0.0]]]) if edge < 1.0 else inner
        dr = np.zeros((1, 2))
        shift_kernel(np.array([0, len(sep)]), np.arange(len(sep), dtype=np.uint32),
                     sep[:, 0].copy(), sep[:, 1].copy(), NO_Z, np.array([0.01]), 1e9,
                     rc if taper else 0.0, dr)
        return dr[0]

    for taper, small in ((False, False), (True, True)):
        a, b = shift(1.0 - 1e-6, taper), shift(1.0 + 1e-6, taper)
        jump = np.linalg.norm(a - b) / np.linalg.norm(a)
        assert (jump < 1e-9) if small else (jump > 1e-2), (taper, jump)

    def lattice(**kw):
        sc = Scene(domain=Box(1.0, 1.0), dx=1 / 20, fluids=[Fluid("a", rho=1.0, mu=0.1)],
                   physics=["viscosity"], boundaries=[Periodic("x", "y")],
                   shifting=Shifting(**kw))
        return _jittered_shifts(sc, lambda x: np.tile([1.0, 0.0], (len(x), 1)), seed=5)[0]

    # the tapered law's cap is smooth: below the cap always, and nearly nothing below it
    sep = inner.copy()
    for coef, near in ((1e-6, True), (1e3, False)):
        dr = np.zeros((1, 2))
        shift_kernel(np.array([0, len(sep)]), np.arange(len(sep), dtype=np.uint32),
                     sep[:, 0].copy(), sep[:, 1].copy(), NO_Z, np.array([coef]), 0.2, rc, dr)
        free = np.zeros((1, 2))
        shift_kernel(np.array([0, len(sep)]), np.arange(len(sep), dtype=np.uint32),
                     sep[:, 0].copy(), sep[:, 1].copy(), NO_Z, np.array([coef]), 1e30, rc,
                     free)
        m = np.linalg.norm(dr)
        assert m < 0.2 and (abs(m / np.linalg.norm(free) - 1.0) < 1e-3) == near, (coef, m)
    assert Shifting(taper=True).smooth_displacement and not Shifting().smooth_displacement
    assert not Shifting(taper=True, interface="tangential").smooth_displacement

    xu, tapered = lattice(), lattice(taper=True)
    cos = (xu * tapered).sum(axis=1) / (np.linalg.norm(xu, axis=1)
                                        * np.linalg.norm(tapered, axis=1))
    assert np.median(cos) > 0.9, np.median(cos)
    assert Shifting(taper=True).alpha == 0.1 and Shifting().alpha == 0.05
    assert "taper" not in Shifting().params()
    assert Shifting(taper=True).params()["taper"] is True


@pytest.mark.parametrize("kw, needle", [
    ({"speed": "fast"}, r"speed must be one of \['max', 'relative'\]"),
    ({"kind": "fickian", "speed": "relative"}, "speed is an option of kind='xu'"),
    ({"kind": "fickian", "taper": True}, "taper is an option of kind='xu'"),
    ({"taper": "yes"}, "taper must be True or False"),
])
def test_shifting_speed_is_checked(kw, needle):
    from sphframe.plugins import Shifting

    with pytest.raises(ValueError, match=needle):
        Shifting(**kw)


def _band_curvature(dim, r_dx, spread, to_interface=False):
    """(inner, outer): the mean curvature (over its lattice value, (dim - 1) / r) that
    ``surface_tension`` puts on the inner (0.75 < C < 0.95) and outer (0.05 < C < 0.25)
    parts of the band of a lattice circle or sphere at rest."""
    from sphframe import Sphere

    r = 0.01
    side = 4 * r
    centre = (side / 2,) * dim
    region = Sphere(centre, r) if dim == 3 else Circle(centre, r)
    sc = Scene(domain=Box(*(side,) * dim), dx=r / r_dx,
               fluids=[Fluid("b", rho=1.0, mu=0.1), Fluid("d", rho=1.0, mu=0.1, region=region)],
               physics=[SurfaceTension(1.0, spread=spread, to_interface=to_interface)],
               boundaries=[Walls()], shifting=False)
    st = Simulation(sc).state
    nf = st.n_fluid
    col = st["colour"][:nf]
    k = st["curvature"][:nf] * r / (dim - 1)
    return k[(col > 0.75) & (col < 0.95)].mean(), k[(col > 0.05) & (col < 0.25)].mean()


@pytest.mark.parametrize("dim, r_dx", [(2, 8.0), (3, 6.0)])
def test_interface_spreading_carries_the_interfaces_curvature_across_the_band(dim, r_dx):
    """The level sets of C inside a drop are more curved than its interface, those outside
    less (a sphere's 2 / rho), and `band` keeps much of that (measured inner / outer:
    1.086 / 0.958 in 2D at r = 8 dx, 1.144 / 0.940 in 3D at r = 6 dx), which the balanced
    projection integrates over the colour's rise into a jump above 2 gamma / r (laplace-3d
    +2.2 %). `interface` reads the interface's own curvature on both sides (1.011 / 1.022,
    1.025 / 1.032)."""
    inner, outer = _band_curvature(dim, r_dx, "band")
    assert inner / outer > 1.1
    inner, outer = _band_curvature(dim, r_dx, "interface")
    assert inner / outer == pytest.approx(1.0, abs=0.03)
    assert inner == pytest.approx(1.0, abs=0.05) and outer == pytest.approx(1.0, abs=0.05)


@pytest.mark.parametrize("dim, r_dx", [(2, 8.0), (3, 6.0)])
@pytest.mark.parametrize("spread", ["band", "fringe"])
def test_curvature_carried_to_the_interface_is_the_same_across_the_band(dim, r_dx, spread):
    """``to_interface=True`` carries each reliable curvature along its normal to the
    ``C = 1/2`` level (kappa / (1 + kappa t / (dim - 1)), t the depth read from C), so the
    band no longer grades from the inner level sets' curvature to the outer ones'
    (measured inner / outer: band 1.134 -> 0.963 in 2D at r = 8 dx, 1.216 -> 0.966 in 3D
    at r = 6 dx; fringe 1.207 -> 0.945, 1.366 -> 0.965), and both parts read the
    sphere's (circle's) own curvature within 5 % (0.988-1.047)."""
    inner, outer = _band_curvature(dim, r_dx, spread)
    assert inner / outer > 1.1
    inner, outer = _band_curvature(dim, r_dx, spread, to_interface=True)
    assert inner / outer == pytest.approx(1.0, abs=0.06)
    assert inner == pytest.approx(1.0, abs=0.05) and outer == pytest.approx(1.0, abs=0.05)


@pytest.mark.parametrize("dim, slope", [(2, 15.0 / (7.0 * math.pi)), (3, 0.7)])
def test_planar_depth_table_inverts_the_smoothed_step(dim, slope):
    """The depth below a planar interface as a function of the colour: 0 at C = 1/2, the
    support (2 h) at C = 1, monotone, and near C = 1/2 the inverse of the profile's
    slope, the kernel integrated over the interface's directions at zero depth (2D:
    2 A_2 h int_0^2 w dq = 15 / (7 pi); 3D: 2 pi A_3 h^2 int_0^2 w q dq = 0.7)."""
    from sphframe.plugins._surface_tension_kernels import planar_depth_table

    u = planar_depth_table(dim, n=2001)
    assert u[0] == 0.0 and u[-1] == pytest.approx(2.0)
    assert np.all(np.diff(u) > 0)
    dc = 0.5 / 2000
    assert u[4] / (4 * dc) == pytest.approx(1.0 / slope, rel=1e-3)
