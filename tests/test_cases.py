"""The four single-phase validation cases at their coarse default resolutions."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import sphframe
from sphframe import Box, Fluid, Scene, Simulation, cases
from sphframe.cases.poiseuille import poiseuille_series
from sphframe.plugins import Gravity, Periodic, Walls

#: the single-phase cases and their tolerances at the default resolution, as the
#: validation table (sphframe/cases/validation.csv) states them
TOLERANCES = {"couette": 0.02, "poiseuille": 0.03, "taylor-green": 0.06, "hydrostatic": 1e-6}
DEFAULT_NX = {"couette": 20, "poiseuille": 20, "taylor-green": 30, "hydrostatic": 20}


def test_case_registry():
    assert set(TOLERANCES) <= set(cases.names())
    with pytest.raises(ValueError, match="unknown case 'nope'; cases: couette"):
        cases.get("nope")


@pytest.mark.parametrize("name", list(TOLERANCES))
def test_case_parameters(name):
    c = cases.get(name)
    assert c.name == name
    assert c.default_nx == DEFAULT_NX[name]
    assert c.tolerance(c.default_nx) == TOLERANCES[name]
    with pytest.raises(ValueError, match=f"case {name}: nx = 5 is out of range"):
        c.check_nx(5)
    with pytest.raises(ValueError, match="nx must be a whole number"):
        c.check_nx(20.5)


def test_taylor_green_tolerance_tightens_with_resolution():
    c = cases.get("taylor-green")
    assert c.tolerance(39) == 0.06 and c.tolerance(40) == 0.04


@pytest.fixture(scope="module")
def results():
    """Each case validated once at its default resolution (about 1 s each)."""
    return {}


def validated(results, name):
    if name not in results:
        results[name] = cases.get(name).validate()
    return results[name]


@pytest.mark.parametrize("name", list(TOLERANCES))
def test_case_passes_at_default_resolution(results, name):
    r = validated(results, name)
    assert r.case == name and r.nx == DEFAULT_NX[name]
    assert r.tolerance == TOLERANCES[name]
    assert np.isfinite(r.value)
    assert r.rel_error <= r.tolerance, f"{name}: {r.metric} = {r.value:.4g} > {r.tolerance}"
    assert r.passed is True
    assert r.n_steps > 0 and r.n_particles > 0
    d = json.loads(r.to_json())
    assert d["case"] == name and d["passed"] is True and d["tolerance"] == r.tolerance


def test_couette_details(results):
    r = validated(results, "couette")
    assert r.n_particles == 10 * 20
    assert r.value < 5e-3                          # measured 1.7e-3
    assert r.extra["steady_error"] < 1e-3          # measured 9.3e-5
    assert r.extra["max_v_over_U"] < 1e-2          # measured 3.6e-4


def test_poiseuille_details(results):
    r = validated(results, "poiseuille")
    assert r.value < 0.015                         # measured 8.7e-3
    assert r.extra["u_max_exact"] == pytest.approx(1.0)


def test_taylor_green_details(results):
    r = validated(results, "taylor-green")
    assert r.n_particles == 30 * 30
    assert len(r.extra["l1_error_by_time"]) == 5
    assert r.extra["l1_error_by_time"][-1] == r.value
    # kinetic energy decays at 16 pi^2 nu / L^2 within 10 % (measured 4.6 %)
    assert r.extra["ke_decay_rate_exact"] == pytest.approx(16 * math.pi**2 * 0.01)
    assert r.extra["ke_rate_rel_error"] < 0.1


def test_hydrostatic_details(results):
    r = validated(results, "hydrostatic")
    c = cases.get("hydrostatic")
    # pressure error (up to the gauge constant) and spurious velocities at round-off
    assert r.value < 1e-6                          # measured 8e-10
    assert r.extra["max_speed_over_sqrt_gH"] < 1e-6
    assert r.extra["max_speed"] < 1e-6 * math.sqrt(c.g * c.H)


def test_hydrostatic_pressure_gauge_is_the_top_layer():
    c = cases.get("hydrostatic")
    sim, ds, _ = c.run()
    y = ds.position.values[-1, :, 1]
    p = ds.pressure.values[-1]
    dx = sim.scene.dx
    top = np.abs(y - c.H) < dx
    assert top.sum() == 20
    assert abs(p[top].mean()) < 1e-6 * c.rho * c.g * c.H
    # so p = rho g (H - dx/2 - y) exactly, not only up to a constant
    np.testing.assert_allclose(p, c.rho * c.g * (c.H - dx / 2 - y),
                               atol=1e-6 * c.rho * c.g * c.H)


def test_taylor_green_passes_at_its_coarsest_declared_resolution():
    c = cases.get("taylor-green")
    r = c.validate(c.resolutions[0])
    assert r.passed, f"L1 = {r.value:.4f} > {r.tolerance}"


def test_poiseuille_is_axis_symmetric(results):
    # the same channel turned by 90 degrees (periodic in y, walls left/right, force along
    # y) must give the same transient to round-off: catches axis-specific slips in the
    # walls, the periodic wrap and the neighbour search
    c = cases.get("poiseuille")
    nx = 20
    dx = c.L / nx
    scene = Scene(domain=Box(c.L, 10 * dx), dx=dx,
                  fluids=[Fluid("fluid", rho=c.rho, mu=c.mu)],
                  physics=["viscosity", Gravity((0.0, c.F))],
                  boundaries=[Periodic("y"), Walls(left="no-slip", right="no-slip")])
    ds = Simulation(scene).run(c.t_end(scene), c.output_every(scene))
    nu = c.mu / c.rho
    errs = []
    for k in range(1, ds.sizes["time"]):
        t = float(ds.time[k])
        x = ds.position.values[k, :, 0]
        v = ds.velocity.values[k, :, 1]
        errs.append(np.abs(v - poiseuille_series(x, t, c.L, c.F, nu)).max())
    ref = validated(results, "poiseuille").value
    assert max(errs) <= c.tolerance(nx)
    assert max(errs) == pytest.approx(ref, rel=1e-8, abs=1e-12)


@pytest.mark.parametrize("g, side", [((0.0, -9.81), "top"), ((-9.81, 0.0), "right"),
                                     ((9.81, 0.0), "left"), ((0.0, 9.81), "bottom")])
def test_hydrostatic_in_every_direction(g, side):
    # p = rho |g| (distance from the reference layer), velocities at round-off
    rho, dx = 1000.0, 0.05
    sc = Scene(domain=Box(1.0, 1.0), dx=dx, fluids=[Fluid("water", rho=rho, mu=1.0)],
               physics=["viscosity", Gravity(g)], boundaries=[Walls()],
               pressure_reference=side)
    ds = Simulation(sc).run(0.2)
    axis = 0 if g[0] != 0 else 1
    x = ds.position.values[-1, :, axis]
    down = np.sign(g[axis])                 # gravity points to -1 (low end) or +1
    depth = (1.0 - dx / 2 - x) if down < 0 else (x - dx / 2)
    scale = rho * 9.81
    assert np.abs(ds.pressure.values[-1] - scale * depth).max() < 1e-6 * scale
    assert np.abs(ds.velocity.values).max() < 1e-6 * np.sqrt(9.81)


def test_two_layer_hydrostatic_stays_at_rest():
    sc = Scene(domain=Box(1.0, 1.0), dx=0.05,
               fluids=[Fluid("light", rho=500.0, mu=1.0),
                       Fluid("heavy", rho=1000.0, mu=1.0, region=Box(1.0, 0.5))],
               physics=["viscosity", Gravity((0.0, -9.81))], boundaries=[Walls()],
               pressure_reference="top", shifting=False)
    ds = Simulation(sc).run(0.1)
    vmax = float(np.abs(ds.velocity.values).max())
    # the pair densities share one interface (sphframe.poisson.interface_distance), so
    # the hydrostatic pressure with its slope change is an exact discrete solution
    assert vmax < 1e-6 * np.sqrt(9.81), f"spurious velocity {vmax:.3g} m/s"


def test_bubble_rises_with_bounded_velocity_and_constant_area(tmp_path):
    # coarse bubble-rise (nx = 24, t* to 5): measured mean rise velocity 0.264 m/s over
    # t* 3-5 (paper, 240 x 480: 0.36 m/s), peak 0.32 m/s, area change 1.9e-3; at 8
    # particles per radius the bubble folds (circularity down to 0.67) and sheds a few
    # particles into its wake
    case = cases.get("bubble-rise")
    r = case.validate(24, out=tmp_path / "rise.nc")
    # a comparison with the paper's own simulation: reported, never passed
    assert r.reference_kind == "report" and r.passed is None and r.tolerance is None
    assert r.reference == 0.36 and r.sane is True
    assert r.extra["Re"] == pytest.approx(35.36, abs=0.01)
    assert r.extra["Bo"] == pytest.approx(10.20, abs=0.01)
    assert 0.1 < r.value < 0.5
    assert 0.0 < r.extra["max_rise_velocity"] < 0.6
    assert r.extra["centroid_rise_over_r"] > 2.0
    assert abs(r.extra["area_change"]) < 0.02
    ds = sphframe.open_history(tmp_path / "rise.nc")
    ts = ds.time.values / case.scene(24).meta["t_star_unit"]
    v = ds.drop_velocity_y.values
    # from rest the bubble accelerates upwards, slower than the inviscid 2D bound
    # (rho2 - rho1) g / (rho1 + rho2) = 0.82 g (buoyancy over mass plus added mass)
    k = int(np.argmin(np.abs(ts - 0.2)))
    assert 0.3 < v[k] / ds.time.values[k] < 0.82
    assert np.all(v[1:] > 0.0)
    # the centroid climbs monotonically; the shape starts round and deforms
    assert np.all(np.diff(ds.drop_centroid_y.values) > 0.0)
    c = ds.circularity.values
    assert c[0] > 0.98 and 0.5 < c.min() < 0.95
    # it does not shatter. At 8 particles per radius which pieces fold off is chaotic: the
    # least largest-piece fraction over the run reads 0.69 / 0.80 / 0.81 / 0.88 at dt_scale
    # 1 / 0.95 / 1.05 / 0.9 (0.85 / 0.85 / 0.85 / 0.77 before the free-slip pressure
    # pairs; 24 December, eighth session), so the bound sits below that spread
    assert ds.largest_piece_fraction.values.min() > 0.6
    ds.close()


@pytest.mark.hard
def test_bubble_breakup_at_density_ratio_1000_stays_finite_and_rises():
    # bubble-breakup, nx = 24 (960 particles, 180 steps) to t* = 1: the bubble, 1000 times
    # lighter than the bulk, accelerates upwards; measured v(t* = 1) 0.53 m/s, area
    # change 9e-4, circularity 0.995, one piece
    case = cases.get("bubble-breakup")
    sim, ds, _ = case.run(24, t_end=1.0)
    assert case.scene(24).meta["Re"] == pytest.approx(1000.0, rel=1e-3)
    assert case.scene(24).meta["Bo"] == pytest.approx(200.0)
    for name in ("velocity", "pressure", "position"):
        assert np.all(np.isfinite(ds[name].values)), name
    x = ds.position.values
    assert x[..., 0].min() > 0.0 and x[..., 0].max() < 6.0
    assert x[..., 1].min() > 0.0 and x[..., 1].max() < 10.0
    t = ds.time.values
    v = ds.drop_velocity_y.values
    # below the inviscid 2D bound (rho2 - rho1) g / (rho2 + rho1) ~ g, and well above 0
    assert np.all(v[1:] > 0.0) and np.all(v[1:] / t[1:] < 1.0)
    assert v[1] / t[1] > 0.4
    a = ds.drop_area.values
    assert abs(a[-1] / a[0] - 1.0) < 0.01
    assert int(ds.bubble_pieces.values.max()) == 1
    assert ds.circularity.values.min() > 0.95
    # no particle runs away: all stay below the velocity scale sqrt(g D) of the rise
    assert ds.max_speed.values.max() < math.sqrt(2.0)


def test_bubble_rise_geometry_is_the_paper_box():
    case = cases.get("bubble-rise")
    paper = case.scene(24)
    assert (paper.domain.width, paper.domain.height) == (1.5, 3.0)
    # the Hysing box moved to its own case, judged against the benchmark
    with pytest.raises(ValueError, match="geometry=hysing is now the case 'hysing'"):
        case.scene(24, geometry="hysing")
    with pytest.raises(ValueError, match="geometry must be 'paper'"):
        case.scene(24, geometry="square")
    with pytest.raises(ValueError, match="t_star_end"):
        case.scene(24, t_star_end=1.0)


def test_shifting_velocity_correction_keeps_taylor_green_accurate():
    """``Shifting(correct_velocity=True)`` carries v to the shifted positions (v += grad v
    . dr): Taylor-Green at nx = 30 stays as accurate as without it (measured 3.06 % against
    3.33 % at t = 0.5)."""
    from sphframe.plugins import Shifting

    c = cases.get("taylor-green")
    plain = c.validate(30).rel_error
    corrected = c.validate(30, shifting=Shifting(correct_velocity=True)).rel_error
    assert corrected < 1.1 * plain and corrected < 0.035


def test_laplace_refuses_a_resolution_whose_pressure_jump_cannot_be_sampled():
    # at nx = 20 (r = 5 dx) no particle lies farther than 3h inside the drop: every
    # record's pressure jump was NaN and the verdict null, with no reason given
    with pytest.raises(ValueError, match=r"case laplace: nx = 20 is out of range \[24, "):
        cases.get("laplace").run(20)
