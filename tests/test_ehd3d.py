"""The ``ehd`` plugin in 3D: the potential, field and force against analytic solutions on
the six sides of a cube, the stress kernels against their formula, and the early
deformation and surface flow of a drop with the signs of Taylor's theory."""

import numpy as np
import pytest

from sphframe import Box, Fluid, Scene, Simulation, Sphere
from sphframe.cases import get
from sphframe.cases.ehd_drop3d import taylor3d
from sphframe.plugins import EHD, Periodic, Walls
from sphframe.plugins._ehd_kernels import maxwell_stress, stress_force, stress_index

L = 1.0


@pytest.mark.parametrize("dim", [2, 3])
def test_stress_kernels_are_the_maxwell_stress_and_its_divergence(dim):
    rng = np.random.default_rng(3)
    n = 7
    e = rng.normal(size=(n, dim))
    eps = rng.uniform(0.5, 2.0, n)
    a, b, idx = stress_index(dim)
    t = np.zeros((n, len(a)))
    maxwell_stress(eps, e, n, a, b, t)
    full = eps[:, None, None] * (e[:, :, None] * e[:, None, :]
                                 - 0.5 * (e * e).sum(axis=1)[:, None, None] * np.eye(dim))
    assert np.allclose(t, full[:, a, b], rtol=1e-14, atol=0)
    # div T from a gradient of the stored components: sum_b dT_ab / dx_b
    g = rng.normal(size=(n, len(a), dim))
    f = np.zeros((n, dim))
    stress_force(g, n, idx, f)
    expect = np.array([[sum(g[i, idx[p, q], q] for q in range(dim)) for p in range(dim)]
                       for i in range(n)])
    assert np.allclose(f, expect, rtol=1e-14, atol=0)


def test_uniform_medium_between_front_and_back_electrodes():
    """Electrodes on the z sides of a cube, insulating elsewhere: phi linear in z, E
    uniform along -z, no force."""
    sc = Scene(domain=Box(L, L, L), dx=L / 12, fluids=[Fluid("a", rho=2.0, eps=3.0, sigma=0.5)],
               physics=[EHD(potential={"back": -1.0, "front": 2.0})], boundaries=[Walls()],
               shifting=False, dt_max=1e-3)
    sim = Simulation(sc)
    st = sim.state
    nf = st.n_fluid
    assert np.abs(st["phi"][:nf] - (-1.0 + 3.0 * st.x[:nf, 2])).max() < 1e-7
    e = st["E"][:nf]
    assert e.shape == (nf, 3)
    assert np.abs(e[:, 2] + 3.0).max() < 1e-6 and np.abs(e[:, :2]).max() < 1e-6
    acc = np.zeros((nf, 3))
    sim.pm.hook.sph_forces(state=st, nbrs=sim.nbrs, acc=acc)
    assert np.abs(acc).max() < 1e-6 * 3.0 * 9.0 / (2.0 * st.dx)


@pytest.mark.parametrize("eps", [(1.0, 1.0), (0.5, 3.0)])
def test_force_over_a_planar_interface_in_3d_is_the_maxwell_stress_jump(eps):
    """Two layers periodic in x and z, electrodes top and bottom: the potential is the
    series solution (path mean), the charge per unit area is the jump of eps E_n and the
    force per unit area is the jump of T_yy = eps E_y^2 / 2, as in 2D."""
    nx, s_bot, s_top = 16, 1.0, 10.0
    sc = Scene(domain=Box(L, L, L), dx=L / nx,
               fluids=[Fluid("top", rho=1.0, eps=eps[1], sigma=s_top),
                       Fluid("bottom", rho=1.0, eps=eps[0], sigma=s_bot,
                             region=Box(L, L / 2, L))],
               physics=[EHD(potential={"bottom": 0.0, "top": 1.0}, mean="path")],
               boundaries=[Walls(bottom="no-slip", top="no-slip"), Periodic("x", "z")],
               shifting=False, dt_max=1e-3)
    sim = Simulation(sc)
    st = sim.state
    nf = st.n_fluid
    y = st.x[:nf, 1]
    flux = 1.0 / (0.5 / s_bot + 0.5 / s_top)
    exact = np.where(y < 0.5, flux * y / s_bot, flux * (0.5 / s_bot + (y - 0.5) / s_top))
    assert np.abs(st["phi"][:nf] - exact).max() < 1e-6
    q_total = float((st["q"][:nf] * st.vol[:nf]).sum()) / L**2
    assert q_total == pytest.approx(flux * (eps[0] - eps[1] / 10.0), rel=0.01)
    acc = np.zeros((nf, 3))
    sim.pm.hook.sph_forces(state=st, nbrs=sim.nbrs, acc=acc)
    f = st["electric_force"][:nf]
    jump = 0.5 * (eps[1] * (flux / s_top) ** 2 - eps[0] * (flux / s_bot) ** 2)
    # the summed jump carries the lattice's partition of unity, V sum W = 1.00x (3D)
    assert float((f[:, 1] * st.vol[:nf]).sum()) / L**2 == pytest.approx(jump, rel=0.01)
    assert np.abs(f[:, [0, 2]]).max() < 1e-6 * abs(jump) / st.dx


def test_field_inside_a_sphere_is_uniform_and_3E0_over_2_plus_R():
    """A sphere of conductivity ratio R = 3 in a uniform field: E_in = 3 E0 / (2 + R)
    (Taylor 1966), uniform over its core."""
    r, R = 0.01, 3.0
    side = 8 * r
    sc = Scene(domain=Box(side, side, side), dx=r / 4,
               fluids=[Fluid("bulk", rho=1000.0, eps=1.0, sigma=1.0),
                       Fluid("drop", rho=1000.0, eps=0.5, sigma=R,
                             region=Sphere((side / 2,) * 3, r))],
               physics=[EHD(potential={"bottom": 0.0, "top": side})], boundaries=[Walls()],
               shifting=False, dt_max=1e-3)
    sim = Simulation(sc)
    st = sim.state
    nf = st.n_fluid
    d = st.x[:nf] - side / 2
    core = np.sqrt((d * d).sum(axis=1)) < 0.5 * r
    e = st["E"][:nf][core]
    assert np.std(e[:, 1]) / abs(np.mean(e[:, 1])) < 0.02
    assert np.abs(e[:, [0, 2]]).max() < 0.02 * abs(np.mean(e[:, 1]))
    # measured +4.4 % at r = 4 dx, +2.9 % at 6 dx (first order in dx; the 8r box adds 0.2 %)
    assert -np.mean(e[:, 1]) == pytest.approx(3.0 / (2.0 + R), rel=0.05)


@pytest.mark.parametrize("S, R", [(0.5, 3.0), (1.0, 0.1)])
def test_3d_drop_deforms_and_flows_with_the_signs_of_taylor(S, R):
    """The first steps of a drop at r = 4 dx: prolate and flowing to the poles for R > S,
    oblate and flowing to the equator for R < S; the volume kept."""
    case = get("ehd-drop-3d")
    scene = case.scene(16, S=S, R=R, ca_e=0.1, box_over_r=4.0)
    sim = Simulation(scene, threads=1)
    ds = sim.run(t_end=0.01, output_every=0.005)
    d = float(ds["field_deformation"].values[-1])
    ref = taylor3d(S, R, 0.1)
    assert np.sign(d) == np.sign(ref) and abs(d) > 0.02 * abs(ref)
    assert np.sign(float(ds["surface_flow"].values[-1])) == np.sign(R - S)
    _, _, extra = case.evaluate(ds, scene)
    assert abs(extra["volume_change"]) < 0.01


def test_taylor3d_limits():
    # lambda = 1: the paper's eq. 27 under Taylor's 9/16
    S, R, ca = 0.7, 2.5, 0.3
    assert taylor3d(S, R, ca) == pytest.approx(
        9 * ca * (R * R + 1 - 3.5 * S + 1.5 * R) / (16 * (2 + R) ** 2), rel=1e-14)
    # a perfect dielectric pair, any lambda: 9 Ca (R - 1)^2 / (16 (R + 2)^2)
    for lam in (0.1, 1.0, 10.0):
        assert taylor3d(3.0, 3.0, ca, lam) == pytest.approx(9 * ca * 4 / (16 * 25), rel=1e-14)


def test_electrode_on_a_z_side_of_a_2d_scene_is_rejected():
    with pytest.raises(ValueError, match="potential side 'front' exists in 3D only"):
        Scene(domain=Box(L, L), dx=L / 10, fluids=[Fluid("a", rho=1.0, eps=1.0, sigma=1.0)],
              physics=[EHD(potential={"bottom": 0.0, "front": 1.0})], boundaries=[Walls()])


def test_validation_set_rows_and_which_rows_the_ratio_judges(monkeypatch):
    """``validate`` lists every case with the issue's keys; the near-neutral (2.2, 2) is
    judged by its sign only, not in the worst ratio (runs cut to a few steps)."""
    case = get("ehd-drop-3d")
    monkeypatch.setattr(type(case), "t_end", lambda self, scene: 0.004)
    monkeypatch.setattr(type(case), "output_every", lambda self, scene: 0.002)
    res = case.validate(12, cases=[(0.5, 3.0, 0.1), (2.2, 2.0, 1.0)], box_over_r=4.0,
                        threads=1)
    rows = res.extra["cases"]
    assert [(r["S"], r["R"]) for r in rows] == [(0.5, 3.0), (2.2, 2.0)]
    for r in rows:
        assert {"S", "R", "lambda", "ca_e", "D_N", "D_T", "sign_ok",
                "circulation_ok"} <= set(r)
        assert r["D_T"] == pytest.approx(taylor3d(r["S"], r["R"], r["ca_e"]), rel=1e-12)
    assert res.value == pytest.approx(rows[0]["D_N"] / rows[0]["D_T"], rel=1e-12)
    assert res.metric == "worst D_N / D_T"
    assert "all_circulations_right" in res.extra and "max_volume_change" in res.extra
    # below the default resolution the ratio is reported, not judged
    assert res.passed is None and res.reference_kind == "report"


def test_3d_drop_runs_at_its_swept_time_step_factor_and_the_option_replaces_it():
    """The case's default factor on the stability limits is the swept 1.5 (README: D_N
    within 0.8 % of the 0.5x runs'); ``--dt-scale`` replaces it, and a run records it."""
    from sphframe.cases import set_stepping, stepping_extra

    case = get("ehd-drop-3d")
    scene = case.scene(12, box_over_r=4.0)
    assert scene.dt_scale == 1.5
    sim = Simulation(scene, threads=1)
    sim.step()
    limit = sim.state.dt / 1.5
    assert stepping_extra(sim)["dt_scale"] == 1.5
    one = set_stepping(case.scene(12, box_over_r=4.0), dt_scale=1.0)
    sim1 = Simulation(one, threads=1)
    sim1.step()
    assert sim1.state.dt == pytest.approx(limit, rel=1e-12)
    assert "dt_scale" not in stepping_extra(sim1)
