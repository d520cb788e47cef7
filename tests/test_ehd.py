"""The ``ehd`` plugin: potential, field, charge and force against analytic solutions, the
drop's deformation sign and circulation, input checks, and its absence when not named."""

import numpy as np
import pytest

from sphframe import Box, Circle, Fluid, Scene, Simulation
from sphframe.cases.ehd_drop import ehd_drop_scene, feng
from sphframe.plugins import EHD, Periodic, Walls

L = 1.0


def layered(mean, nx=40, s_bot=1.0, s_top=10.0, periodic=True, eps=(1.0, 1.0),
            force="stress"):
    bnd = ([Walls(bottom="no-slip", top="no-slip"), Periodic("x")] if periodic
           else [Walls()])
    sc = Scene(domain=Box(L, L), dx=L / nx,
               fluids=[Fluid("top", rho=1.0, eps=eps[1], sigma=s_top),
                       Fluid("bottom", rho=1.0, eps=eps[0], sigma=s_bot, region=Box(L, L / 2))],
               physics=[EHD(potential={"bottom": 0.0, "top": 1.0}, mean=mean, force=force)],
               boundaries=bnd, shifting=False, dt_max=1e-3)
    sim = Simulation(sc)
    st = sim.state
    nf = st.n_fluid
    y = st.x[:nf, 1]
    flux = 1.0 / (0.5 / s_bot + 0.5 / s_top)          # series resistance, unit potential
    exact = np.where(y < 0.5, flux * y / s_bot, flux * (0.5 / s_bot + (y - 0.5) / s_top))
    return sim, exact, flux


def test_uniform_medium_potential_is_linear_and_force_vanishes():
    sc = Scene(domain=Box(L, L), dx=L / 40, fluids=[Fluid("a", rho=2.0, eps=3.0, sigma=0.5)],
               physics=[EHD(potential={"bottom": -1.0, "top": 2.0})], boundaries=[Walls()],
               shifting=False, dt_max=1e-3)
    sim = Simulation(sc)
    st = sim.state
    nf = st.n_fluid
    # insulating side walls, electrodes top and bottom: phi = -1 + 3 y exactly
    assert np.abs(st["phi"][:nf] - (-1.0 + 3.0 * st.x[:nf, 1])).max() < 1e-7
    e = st["E"][:nf]
    assert np.abs(e[:, 1] + 3.0).max() < 1e-6 and np.abs(e[:, 0]).max() < 1e-6
    # no free charge, no permittivity gradient: no force (scale eps E^2 / (rho dx) = 540)
    acc = np.zeros((nf, 2))
    sim.pm.hook.sph_forces(state=st, nbrs=sim.nbrs, acc=acc)
    assert np.abs(acc).max() < 1e-6 * 3.0 * 9.0 / (2.0 * st.dx)   # solver tolerance


def test_two_layers_path_mean_is_exact_and_charge_is_the_flux_jump():
    sim, exact, flux = layered("path")
    st = sim.state
    nf = st.n_fluid
    assert np.abs(st["phi"][:nf] - exact).max() < 1e-6
    y = st.x[:nf, 1]
    assert st["E"][:nf][y < 0.3, 1].mean() == pytest.approx(-flux, rel=1e-6)
    assert st["E"][:nf][y > 0.7, 1].mean() == pytest.approx(-flux / 10.0, rel=1e-6)
    # Gauss: the interface charge per unit width is the jump of eps E_n
    q_total = float((st["q"][:nf] * st.vol[:nf]).sum()) / L
    assert q_total == pytest.approx(flux * (1.0 - 0.1), rel=0.01)
    assert np.abs(st["q"][:nf][np.abs(y - 0.5) > 0.15]).max() < 1e-4


def test_interface_mean_matters_as_it_should():
    """Series (path) mean exact, harmonic (paper) close, arithmetic overstates the flux
    through the resistive layer."""
    errs = {}
    for mean in ("path", "harmonic", "arithmetic"):
        sim, exact, _ = layered(mean)
        nf = sim.state.n_fluid
        errs[mean] = np.abs(sim.state["phi"][:nf] - exact).max()
    assert errs["path"] < 1e-6
    assert 1e-4 < errs["harmonic"] < 0.01
    assert errs["arithmetic"] > 5 * errs["harmonic"]


@pytest.mark.parametrize("R", [0.1, 3.0])
def test_field_inside_a_drop_is_uniform_and_2E0_over_1_plus_R(R):
    r = 0.01
    side = 16 * r                     # far walls: confinement moves E_in by < 1 %
    sc = Scene(domain=Box(side, side), dx=r / 10,
               fluids=[Fluid("bulk", rho=1000.0, eps=1.0, sigma=1.0),
                       Fluid("drop", rho=1000.0, eps=0.5, sigma=R,
                             region=Circle((side / 2, side / 2), r))],
               physics=[EHD(potential={"bottom": 0.0, "top": side})], boundaries=[Walls()],
               shifting=False, dt_max=1e-3)
    sim = Simulation(sc)
    st = sim.state
    nf = st.n_fluid
    d = st.x[:nf] - side / 2
    core = np.hypot(d[:, 0], d[:, 1]) < 0.6 * r
    e = st["E"][:nf][core]
    assert np.std(e[:, 1]) / abs(np.mean(e[:, 1])) < 0.01
    assert np.abs(e[:, 0]).max() < 0.01 * abs(np.mean(e[:, 1]))
    assert -np.mean(e[:, 1]) == pytest.approx(2.0 / (1.0 + R), rel=0.04)


def test_laminate_mean_beats_harmonic_on_a_layer_and_inside_a_drop():
    """``mean="laminate"`` (series conductance across the interface, parallel along it):
    a planar layer in a normal field (measured max error 1.4e-3 against harmonic's 3.3e-3)
    and the uniform field inside a drop at r = 10 dx (measured 1.009 / 0.988 of 2 E0 / (1 +
    R) for R = 3 / 0.1, harmonic 1.018 / 1.021)."""
    errs = {}
    for mean in ("harmonic", "laminate"):
        sim, exact, _ = layered(mean)
        nf = sim.state.n_fluid
        errs[mean] = np.abs(sim.state["phi"][:nf] - exact).max()
    assert errs["laminate"] < 0.6 * errs["harmonic"]
    r = 0.01
    side = 16 * r
    for R in (0.1, 3.0):
        dev = {}
        for mean in ("harmonic", "laminate"):
            sc = Scene(domain=Box(side, side), dx=r / 10,
                       fluids=[Fluid("bulk", rho=1000.0, eps=1.0, sigma=1.0),
                               Fluid("drop", rho=1000.0, eps=0.5, sigma=R,
                                     region=Circle((side / 2, side / 2), r))],
                       physics=[EHD(potential={"bottom": 0.0, "top": side}, mean=mean)],
                       boundaries=[Walls()], shifting=False, dt_max=1e-3)
            st = Simulation(sc).state
            nf = st.n_fluid
            d = st.x[:nf] - side / 2
            core = np.hypot(d[:, 0], d[:, 1]) < 0.6 * r
            dev[mean] = -np.mean(st["E"][:nf][core][:, 1]) / (2.0 / (1.0 + R)) - 1.0
        assert abs(dev["laminate"]) < 0.015
        assert abs(dev["laminate"]) < abs(dev["harmonic"])


def test_laminate_pair_mean_needs_a_normal():
    from sphframe import operators as op
    sim, _, _ = layered("harmonic", nx=10)
    with pytest.raises(ValueError, match="mean='laminate' needs normal"):
        op.pair_mean(sim.state, sim.nbrs, sim.state["sigma"], mean="laminate")


@pytest.mark.parametrize("S, R, ca", [(0.5, 3.0, 0.2), (1.0, 0.1, 0.1)])
def test_drop_deforms_with_the_sign_of_theory_and_circulates_the_right_way(S, R, ca):
    sim = Simulation(ehd_drop_scene(32, S=S, R=R, ca_e=ca, box_over_r=8.0))
    ds = sim.run(t_end=0.06, output_every=0.03)
    d = float(ds["field_deformation"].values[-1])
    ref = feng(S, R, ca)
    assert np.sign(d) == np.sign(ref) and abs(d) > 0.2 * abs(ref)
    # R > S: surface flow from the equator to the poles, the top-right quadrant turns
    # counter-clockwise (positive); S > R: clockwise
    circ = float(ds["quadrant_circulation"].values[-1])
    assert np.sign(circ) == np.sign(R - S)
    a = ds["drop_area"].values
    assert abs(a[-1] / a[0] - 1.0) < 0.01


def test_scene_without_ehd_never_touches_the_potential(monkeypatch):
    from sphframe.cases.laplace import laplace_scene
    from sphframe.plugins import ehd

    def boom(*a, **k):
        raise AssertionError("potential solve called in a scene without ehd")

    monkeypatch.setattr(ehd.op.EllipticSolver, "solve", boom)
    monkeypatch.setattr(ehd.EHD, "sph_auxiliary", boom)
    sim = Simulation(laplace_scene(20))
    called = []
    sim.pm.add_hookcall_monitoring(
        lambda name, impls, kw: called.extend(type(i.plugin).__name__ for i in impls),
        lambda *a: None)
    sim.run(t_end=2e-3, output_every=1e-3)
    assert called and "EHD" not in called
    for f in ("phi", "E", "q", "eps", "sigma"):
        assert not sim.state.has(f)


def test_ehd_scene_calls_the_potential_solve_each_step():
    sim = Simulation(ehd_drop_scene(24, ca_e=0.1, box_over_r=8.0))
    solves = sim.pm.get_plugin(
        next(n for n, p in sim.pm.list_name_plugin() if type(p).__name__ == "EHD"))
    n0 = solves.solver.stats["solves"]
    sim.run(t_end=3e-3, output_every=3e-3)
    assert solves.solver.stats["solves"] - n0 == sim.state.step
    ds_vars = sim.saved_fields()
    assert {"phi", "E", "q"} <= set(ds_vars)
    ds = sim.run(t_end=4e-3, output_every=1e-3)
    for name in ("electric_potential", "electric_field", "free_charge_density"):
        assert np.all(np.isfinite(ds[name].values)) and ds[name].attrs["units"]


def fluids(eps=1.0, sigma=1.0):
    return [Fluid("bulk", rho=1.0, eps=eps, sigma=sigma),
            Fluid("drop", rho=1.0, eps=eps, sigma=sigma, region=Circle((0.5, 0.5), 0.2))]


@pytest.mark.parametrize("kwargs, match", [
    ({"potential": {}}, "at least one wall side"),
    ({"potential": None}, "needs a potential boundary"),
    ({"potential": {"middle": 1.0}}, "potential side must be one of"),
    ({"potential": {"top": float("nan")}}, r"potential\['top'\]"),
    ({"potential": {"top": 1.0}, "mean": "geometric"}, "mean must be one of"),
    ({"potential": {"top": 1.0}, "rtol": 0.5}, "rtol"),
])
def test_bad_plugin_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        EHD(**kwargs)


def test_potential_on_a_periodic_side_is_rejected():
    with pytest.raises(ValueError, match="periodic"):
        Scene(domain=Box(1, 1), dx=0.05, fluids=fluids(),
              physics=[EHD(potential={"left": 0.0, "right": 1.0})],
              boundaries=[Walls(bottom="no-slip", top="no-slip"), Periodic("x")])


def test_fluid_without_permittivity_is_rejected():
    fl = fluids()
    fl[1].eps = None
    with pytest.raises(ValueError, match="Fluid 'drop' has no eps"):
        Scene(domain=Box(1, 1), dx=0.05, fluids=fl,
              physics=[EHD(potential={"bottom": 0.0, "top": 1.0})], boundaries=[Walls()])


@pytest.mark.parametrize("prop", ["eps", "sigma"])
def test_non_positive_material_is_rejected(prop):
    with pytest.raises(ValueError, match=f"{prop}"):
        Fluid("a", rho=1.0, **{prop: 0.0})


@pytest.mark.parametrize("cases, extra, match", [
    ([[1.0, 2.0]], {}, "triples"),
    ([[0.5, 3.0, -1.0]], {}, r"ca_e = -1.0 is out of range"),
    ([], {}, "at least one"),
    ("abc", {}, "must be a list"),
    ([[0.5, 3.0, 0.1]], {"S": 1.0}, "give cases or S, not both")])
def test_validate_rejects_malformed_case_lists_before_running(cases, extra, match):
    from sphframe.cases import get

    with pytest.raises(ValueError, match=match):
        get("ehd-drop").validate(24, cases=cases, **extra)


def test_cases_is_not_a_parameter_of_one_run():
    from sphframe.cases import get

    with pytest.raises(ValueError, match="cases is a parameter of validate only"):
        get("ehd-drop").scene(24, cases=[[0.5, 3.0, 0.1]])


def test_accuracy_keeps_the_case_defaults_beside_given_parameters(tmp_path, monkeypatch):
    from sphframe.accuracy import accuracy_table
    from sphframe.cases import get

    case = get("ehd-drop")
    seen = []

    def fake(nx, threads=None, out=None, **params):
        seen.append(params)
        raise RuntimeError("stop")

    monkeypatch.setattr(case, "validate", fake)
    with pytest.raises(RuntimeError):
        accuracy_table(case, [24], prefix=str(tmp_path / "a"), params={"mean": "path"})
    assert seen == [{"S": 0.5, "R": 3.0, "ca_e": 0.1, "mean": "path"}]


@pytest.mark.parametrize("force", ["stress", "traction"])
@pytest.mark.parametrize("eps", [(1.0, 1.0), (2.0, 1.0), (0.5, 3.0)])
def test_force_over_a_planar_interface_is_the_maxwell_stress_jump(eps, force):
    """Summed over a column across a planar interface (periodic in x, electrodes top and
    bottom), the electric force per unit width is the jump of the Maxwell stress
    ``T_yy = eps E_y^2 / 2`` between the two layers (eq. 14-15): the divergence form gets
    it to the lattice's partition-of-unity error (``psi dx^2 = 1.003`` at h = 1.6 dx: the
    summed jump carries the factor ``V / dx^2``), and so does the traction form (each band
    particle's one-sided field is its layer's, and sigma E_n continuous gives the other
    side's); away from the interface the force vanishes."""
    sim, exact, flux = layered("path", eps=eps, force=force)
    st = sim.state
    nf = st.n_fluid
    acc = np.zeros((nf, 2))
    sim.pm.hook.sph_forces(state=st, nbrs=sim.nbrs, acc=acc)
    f = st["electric_force"][:nf]
    y = st.x[:nf, 1]
    e_bot, e_top = flux / 1.0, flux / 10.0
    jump = 0.5 * (eps[1] * e_top**2 - eps[0] * e_bot**2)
    assert float((f[:, 1] * st.vol[:nf]).sum()) / L == pytest.approx(jump, rel=5e-3)
    assert np.abs(f[:, 0]).max() < 1e-6 * abs(jump) / st.dx
    assert np.abs(f[np.abs(y - 0.5) > 0.15]).max() < 1e-5 * abs(jump) / st.dx


def test_force_kind_is_checked():
    with pytest.raises(ValueError, match="force must be .stress.*or .traction."):
        EHD(potential={"bottom": 0.0, "top": 1.0}, force="maxwell")
    # the case's --param force reaches the same check at scene construction
    from sphframe import cases

    for name in ("ehd-drop", "ehd-drop-3d"):
        with pytest.raises(ValueError, match="force must be .stress.*got 'nope'"):
            cases.get(name).scene(24, force="nope")


def test_the_circulation_reads_the_same_whichever_wall_pair_holds_the_electrodes():
    """The same drop with the field along y (bottom/top electrodes) and along x
    (left/right): the quadrant circulation is measured in the field's frame, so both read
    the same sign and size (it flipped sign with the field along x)."""
    from sphframe import Scene
    from sphframe.cases.ehd_drop import ehd_drop_scene
    from sphframe.plugins import EHD

    sc = ehd_drop_scene(24, S=0.5, R=3.0, ca_e=0.2, box_over_r=8.0)
    ehd = next(p for p in sc.physics if isinstance(p, EHD))
    v = ehd.potential["top"]
    turned = EHD(potential={"left": 0.0, "right": v}, mean=ehd.mean)
    sc2 = Scene(**{**{f: getattr(sc, f) for f in ("domain", "dx", "fluids", "boundaries",
                                                   "name", "meta", "dt_max")},
                   "physics": [turned if p is ehd else p for p in sc.physics]})
    circ = []
    for s in (sc, sc2):
        sim = Simulation(s, threads=1)
        for _ in range(15):
            sim.step()
        circ.append(sim.diagnostics()["quadrant_circulation"])
    assert circ[0] != 0.0 and circ[1] == pytest.approx(circ[0], rel=0.05)


def test_pair_force_over_a_planar_interface_is_the_stress_jump_however_the_charge_splits():
    """``force="pair"`` takes eq. 17's products across the interface pairs: with uniform
    fields E_A (below) and E_B (above; the tangential part continuous) and the surface
    charge D_n,B - D_n,A split unevenly between the two rows next to the interface, the
    force summed over a column is the Maxwell stress jump T_B . n - T_A . n, both
    components, to the lattice's partition-of-unity error (psi dx^2 = 1.003). Eq. 17 per
    particle (``product``) weighs each side's field by its share of the charge and errs."""
    from sphframe import operators as op
    from sphframe.plugins._ehd_kernels import electric_acceleration, pair_force

    sim, _, _ = layered("path", eps=(2.0, 1.0))
    st, nb = sim.state, sim.nbrs
    nf = st.n_fluid
    y = st.x[:nf, 1]
    eps = st["eps"]
    below = y < 0.5
    e_a, e_b = np.array([0.3, 1.0]), np.array([0.3, 2.5])          # E_t continuous
    e = np.where(below[:, None], e_a, e_b)
    sigma_s = 1.0 * e_b[1] - 2.0 * e_a[1]                          # D_n,B - D_n,A
    q = np.zeros(nf)
    row_a = below & (y > 0.5 - st.dx)
    row_b = ~below & (y < 0.5 + st.dx)
    q[row_a] = 0.8 * sigma_s * st.dx / st.vol[:nf][row_a]
    q[row_b] = 0.2 * sigma_s * st.dx / st.vol[:nf][row_b]

    def t_n(ep, ev):                      # T . n, n = +y
        return np.array([ep * ev[0] * ev[1], 0.5 * ep * (ev[1] ** 2 - ev[0] ** 2)])

    jump = t_n(1.0, e_b) - t_n(2.0, e_a)
    f = np.zeros((nf, 2))
    pair_force(nb.offsets, nb.j, nb.rx, nb.ry, nb.rz, nb.w, nb.f, st.vol,
               st.quantity("correction_fluid"), e, q, eps, st.phase, nf, f)
    total = (f * st.vol[:nf, None]).sum(axis=0) / L
    assert total == pytest.approx(jump, rel=5e-3)
    # away from the interface only q E acts, and q is zero there
    assert np.abs(f[np.abs(y - 0.5) > 0.15]).max() == 0.0
    g = op.gradient(st, nb, eps)
    fp = np.zeros((nf, 2))
    electric_acceleration(e, q, g, st.rho, nf, np.zeros((nf, 2)), fp)
    off = (fp * st.vol[:nf, None]).sum(axis=0) / L - jump
    assert np.abs(off).max() > 0.05 * np.abs(jump).max()


def test_pair_force_gets_the_near_neutral_drop_right_where_the_stress_form_fails():
    """(S, R, Ca_E) = (2.2, 2, 1), whose D is a small remainder of large normal stresses
    (R^2 + 1 - 3 S + R = 0.4), in the paper's 8 r box at r = 6 dx (nx 48), run to the
    case's steady window: the pair form reads D_N / D_F = 1.06 with the sign of Feng's D,
    where the stress form reads -0.15 (24 December, sixth session; README)."""
    from sphframe import cases

    res = cases.get("ehd-drop").validate(48, cases=[(2.2, 2.0, 1.0)], force="pair",
                                          box_over_r=8.0)
    row = res.extra["cases"][0]
    assert row["sign_ok"] and row["circulation_ok"]
    assert row["D_N"] / row["D_F"] == pytest.approx(1.0, abs=0.25)
    assert abs(row["area_change"]) < 0.01


def test_pair_force_is_the_stress_jump_in_3d_too():
    """The planar test in 3D (periodic in x and z, electrodes top and bottom): with uniform
    fields on the two sides and the charge split 80 / 20 between the rows next to the
    interface, the summed force is T_B . n - T_A . n, all three components (2.1871
    against 2.19 normal to it: the partition-of-unity error)."""
    from sphframe import Box as Box3
    from sphframe.plugins._ehd_kernels import pair_force

    n = 16
    sc = Scene(domain=Box3(L, L, L), dx=L / n,
               fluids=[Fluid("top", rho=1.0, eps=1.0, sigma=1.0),
                       Fluid("bottom", rho=1.0, eps=2.0, sigma=1.0,
                             region=Box3(L, L / 2, L))],
               physics=[EHD(potential={"bottom": 0.0, "top": 1.0}, force="pair")],
               boundaries=[Walls(bottom="no-slip", top="no-slip"), Periodic("x", "z")],
               shifting=False, dt_max=1e-3)
    sim = Simulation(sc)
    st, nb = sim.state, sim.nbrs
    nf = st.n_fluid
    y = st.x[:nf, 1]
    below = y < 0.5
    e_a, e_b = np.array([0.3, 1.0, -0.2]), np.array([0.3, 2.5, -0.2])
    e = np.where(below[:, None], e_a, e_b)
    sigma_s = 1.0 * e_b[1] - 2.0 * e_a[1]
    q = np.zeros(nf)
    row_a = below & (y > 0.5 - st.dx)
    row_b = ~below & (y < 0.5 + st.dx)
    area_per = st.dx * st.dx                       # interface area per particle of a row
    q[row_a] = 0.8 * sigma_s * area_per / st.vol[:nf][row_a]
    q[row_b] = 0.2 * sigma_s * area_per / st.vol[:nf][row_b]

    def t_n(ep, ev):                      # T . n, n = +y
        e2 = float(ev @ ev)
        return ep * (ev * ev[1] - 0.5 * e2 * np.array([0.0, 1.0, 0.0]))

    jump = t_n(1.0, e_b) - t_n(2.0, e_a)
    f = np.zeros((nf, 3))
    pair_force(nb.offsets, nb.j, nb.rx, nb.ry, nb.rz, nb.w, nb.f, st.vol,
               st.quantity("correction_fluid"), e, q, st["eps"], st.phase, nf, f)
    total = (f * st.vol[:nf, None]).sum(axis=0) / (L * L)
    assert total == pytest.approx(jump, rel=5e-3)


def test_the_case_density_sets_the_laplace_number_and_is_checked():
    """``--param rho=`` reaches both fluids, the Laplace number rho gamma r / mu^2 is in
    the scene's meta (the paper's 1000 kg m-3, the default: La = 10), and a bad density
    is refused by name."""
    from sphframe.cases import get

    case = get("ehd-drop")
    sc = case.scene(24, rho=200.0)
    assert {f.rho for f in sc.fluids} == {200.0}
    assert sc.meta["laplace_number"] == pytest.approx(2.0)
    assert case.scene(24).meta["laplace_number"] == pytest.approx(10.0)
    assert get("ehd-drop-3d").scene(12, rho=500.0).meta["laplace_number"] == pytest.approx(5.0)
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="rho"):
            case.scene(24, rho=bad)
    # the run: four viscous times rho r^2 / mu (0.4 s at the paper's density), but no
    # fewer than 15 visco-capillary times mu r / gamma (0.15 s) when the fluid is lighter
    assert case.t_end(case.scene(24)) == pytest.approx(0.4)
    assert case.t_end(case.scene(24, rho=200.0)) == pytest.approx(0.15)
    assert case.t_end(case.scene(24, rho=500.0)) == pytest.approx(0.2)


def test_traction_of_an_oblique_field_is_both_components_of_the_stress_jump():
    """A potential linear on each side of a planar interface with E_t continuous and
    sigma E_n continuous (set, not solved; insulated box): the summed force over the middle
    columns is ``T_B . n - T_A . n``, normal and tangential (the surface charge times E_t),
    and the normal part is what the projection gets as the interfacial potential."""
    sc = Scene(domain=Box(L, L), dx=L / 40,
               fluids=[Fluid("top", rho=1.0, eps=1.0, sigma=1.0),
                       Fluid("bottom", rho=1.0, eps=2.0, sigma=0.25, region=Box(L, L / 2))],
               physics=[EHD(potential={"bottom": 0.0, "top": 1.0}, force="traction")],
               boundaries=[Walls()], shifting=False, dt_max=1e-3)
    sim = Simulation(sc)
    st, nb = sim.state, sim.nbrs
    nf = st.n_fluid
    x, y = st.x[:nf, 0], st.x[:nf, 1]
    below = st.phase[:nf] == 1
    e_t, en_a = 0.4, 2.0
    en_b = 0.25 * en_a                                   # sigma_A E_n,A = sigma_B E_n,B
    st["phi"][:nf] = -(e_t * x + np.where(below, en_a, en_b) * (y - 0.5))
    acc = np.zeros((nf, 2))
    sim.pm.hook.sph_forces(state=st, nbrs=nb, acc=acc)
    f = st["electric_force"][:nf]
    mid = np.abs(x - 0.5) < 0.3
    width = np.unique(np.floor(x[mid] / st.dx)).size * st.dx     # 24 columns

    def t_n(ep, en):                                     # T . n, n = +y
        return np.array([ep * e_t * en, 0.5 * ep * (en ** 2 - e_t ** 2)])

    jump = t_n(1.0, en_b) - t_n(2.0, en_a)
    total = (f[mid] * st.vol[:nf][mid, None]).sum(axis=0) / width
    assert total == pytest.approx(jump, rel=5e-3)
    # the normal part alone is -t_n grad C: the potential handed to the projection
    ehd = next(p for p in sim.pm.get_plugins() if isinstance(p, EHD))
    (phi, col), = ehd.sph_interfacial_potentials(state=st, nbrs=nb)
    band = np.abs(y - 0.5) < 0.1
    assert np.allclose(-phi[:nf][band & mid], jump[1], rtol=1e-9)


def test_traction_needs_two_fluids():
    sc = dict(domain=Box(L, L), dx=L / 20, boundaries=[Walls()], shifting=False,
              physics=[EHD(potential={"bottom": 0.0, "top": 1.0}, force="traction")])
    with pytest.raises(ValueError, match="force='traction' takes the jump conditions between "
                                         "two fluids.*has 3"):
        Scene(fluids=[Fluid("a", rho=1.0, eps=1.0, sigma=1.0),
                      Fluid("b", rho=1.0, eps=2.0, sigma=1.0, region=Box(L, L / 3)),
                      Fluid("c", rho=1.0, eps=3.0, sigma=1.0, region=Circle((0.5, 0.8), 0.1))],
              **sc)


def test_traction_over_a_planar_interface_in_3d():
    """The planar normal-field test in 3D (periodic in x and z, electrodes top and bottom,
    the potential exact with the path mean): the summed force per unit area is the sharp
    jump ``(eps_B E_B^2 - eps_A E_A^2) / 2`` with ``sigma E_n`` continuous."""
    from sphframe import Box as Box3

    n = 16
    s_bot, s_top, eps = 1.0, 4.0, (2.0, 1.0)
    sc = Scene(domain=Box3(L, L, L), dx=L / n,
               fluids=[Fluid("top", rho=1.0, eps=eps[1], sigma=s_top),
                       Fluid("bottom", rho=1.0, eps=eps[0], sigma=s_bot,
                             region=Box3(L, L / 2, L))],
               physics=[EHD(potential={"bottom": 0.0, "top": 1.0}, force="traction",
                            mean="path")],
               boundaries=[Walls(bottom="no-slip", top="no-slip"), Periodic("x", "z")],
               shifting=False, dt_max=1e-3)
    sim = Simulation(sc)
    st = sim.state
    nf = st.n_fluid
    sim.pm.hook.sph_forces(state=st, nbrs=sim.nbrs, acc=np.zeros((nf, 3)))
    f = st["electric_force"][:nf]
    flux = 1.0 / (0.5 / s_bot + 0.5 / s_top)
    jump = 0.5 * (eps[1] * (flux / s_top) ** 2 - eps[0] * (flux / s_bot) ** 2)
    total = (f * st.vol[:nf, None]).sum(axis=0) / (L * L)
    assert total[1] == pytest.approx(jump, rel=5e-3)
    assert np.abs(total[[0, 2]]).max() < 1e-6 * abs(jump)


def test_traction_gets_the_sign_of_the_near_neutral_drop_where_the_stress_form_fails():
    """(S, R, Ca_E) = (2.2, 2, 1) in the paper's 8 r box at r = 6 dx (nx 48), to the case's
    steady window: the stress form reads D_N / D_F = -0.26 here; the traction form, whose
    normal traction is one side's field put through the jump conditions (so the large
    normal stresses of the two sides cannot err independently), reads 1.55 with Feng's
    sign and the circulation's (25 December; at r = 12 dx in the 16 r box: 1.09)."""
    from sphframe import cases

    res = cases.get("ehd-drop").validate(48, cases=[(2.2, 2.0, 1.0)], force="traction",
                                          mean="path", box_over_r=8.0)
    row = res.extra["cases"][0]
    assert row["sign_ok"] and row["circulation_ok"]
    assert 1.0 < row["D_N"] / row["D_F"] < 2.0
    assert abs(row["area_change"]) < 0.01
