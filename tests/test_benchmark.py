"""The benchmark script runs and prints the fields issue 9 asks for (no timing asserted)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _bench(name):
    """A script of benchmarks/ as a module (the folder is not a package)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_throughput_json_lines_have_the_required_keys():
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    out = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "throughput.py"),
                          "--case", "taylor-green", "--nx", "20", "--steps", "3",
                          "--threads", "1", "--json"],
                         capture_output=True, text=True, env=env, check=True, timeout=600)
    rows = [json.loads(ln) for ln in out.stdout.splitlines() if ln.startswith("{")]
    assert len(rows) == 1
    r = rows[0]
    for key in ("case", "nx", "n_particles", "n_steps", "wall_s", "particle_steps_per_s",
                "threads", "l1_error"):
        assert key in r, key
    assert r["case"] == "taylor-green" and r["nx"] == 20 and r["n_particles"] == 400
    assert r["n_steps"] == 3 and r["threads"] == 1
    assert r["particle_steps_per_s"] > 0 and 0 <= r["l1_error"] < 0.1


@pytest.mark.parametrize("script, args, needle", [
    ("throughput", ["--cfl", "2"], "--cfl = 2.0 is out of range (0, 1]"),
    ("throughput", ["--steps", "0"], "--steps = 0"),
    ("throughput", ["--t-end", "0"], "--t-end = 0.0 is out of range"),
    ("throughput", ["--case", "bogus"], "unknown case 'bogus'"),
    ("throughput", ["--nx", "3"], "nx = 3 is out of range"),
    ("throughput", ["--threads", "0"], "--threads = 0"),
    ("throughput", ["--dt-scale", "5"], "--dt-scale = 5.0 is out of range"),
    ("projection_stability", ["--nx", "60"], "--nx = 60 is out of range [12, 48]"),
    ("projection_stability", ["--cap", "1"], "--cap = 1.0 is out of range (1, inf)"),
    ("projection_stability", ["--cap", "soft"], "--cap 'soft': a number > 1 or 'none'"),
    ("projection_stability", ["--dt", "0"], "--dt = 0.0 is out of range (0, 0.1] s"),
    ("projection_stability", ["--dt", "soon"], "--dt 'soon': a step in s or 'natural'"),
    ("projection_stability", ["--case", "bogus"], "--case: unknown case 'bogus'")])
def test_benchmarks_reject_bad_options_before_running(script, args, needle, capsys):
    # in this process (each script's own main), not a fresh interpreter per option: the
    # exit status and the message are the same, and an exception other than the usage
    # error would fail the test as a traceback does on the command line
    with pytest.raises(SystemExit) as exc:
        _bench(script).main(args)
    err = capsys.readouterr().err
    assert exc.value.code == 2 and needle in err, err


def test_time_to_accuracy_prints_one_json_line_per_scheme():
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    out = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "time_to_accuracy.py"),
                          "--case", "taylor-green", "--target-l1", "0.1", "--nx", "20",
                          "--cfl", "0.25", "--scheme", "balanced", "ipc2", "--json"],
                         capture_output=True, text=True, env=env, check=True, timeout=600)
    rows = [json.loads(ln) for ln in out.stdout.splitlines() if ln.startswith("{")]
    assert [r["scheme"] for r in rows] == ["balanced", "ipc2"]
    for r in rows:
        assert r["found"] is True
        for key in ("scheme", "nx", "cfl", "n_steps", "l1_error", "wall_s"):
            assert key in r, key
        assert r["nx"] == 20 and r["cfl"] == 0.25 and r["l1_error"] <= 0.1


def test_time_to_accuracy_rejects_other_cases():
    out = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "time_to_accuracy.py"),
                          "--case", "couette"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and "only taylor-green" in out.stderr


def test_csf_curvature_of_an_ellipse_converges_to_the_exact_one():
    """The restoring (cos 2 theta) part of the CSF curvature on an ellipse of aspect 1.69:
    0.70 / 0.89 / 0.94 / 0.98 / 1.01 of the exact one at r = 4 / 6 / 8 / 12 / 16 dx
    (benchmarks/csf_curvature.py, before the curvature was carried to the interface; with
    it 0.887 at 6 dx and 1.019 at 16 dx); at 16 dx within 5 %."""
    row = _bench("csf_curvature").curvature_p2(2, 16.0, 0.3)
    assert abs(row["k2_ratio"] - 1.0) < 0.05
    assert row["k0_r"] == pytest.approx(row["k0_exact_r"], rel=0.02)


def test_fringe_spreading_keeps_more_of_the_restoring_curvature():
    """At r = 6 dx the band-wide spreading keeps 0.887 (2D) / 0.869 (3D) of the ellipse's
    and spheroid's P2 curvature, ``spread="fringe"`` 0.954 / 0.941 (0.890 / 0.820 and
    0.971 / 0.902 without ``to_interface``)."""
    bench = _bench("csf_curvature")
    for dim in (2, 3):
        band = bench.curvature_p2(dim, 6.0, 0.3, spread="band")["k2_ratio"]
        fringe = bench.curvature_p2(dim, 6.0, 0.3, spread="fringe")["k2_ratio"]
        assert band < 0.92 and fringe > band + 0.05, (dim, band, fringe)


def test_a_continuously_strained_circle_has_its_exact_restoring_curvature_with_fringe():
    """A lattice circle strained onto an ellipse (``shape="strained"``, particles moved as
    a flow moves them, r = 6 dx, aspect 1.14): ``fringe`` reads 0.992 of the exact P2
    curvature, ``band`` 0.939 (1.011 and 0.943 without ``to_interface``), each within 3 %
    of 1 and 0.94."""
    bench = _bench("csf_curvature")
    fringe = bench.curvature_p2(2, 6.0, 0.065, spread="fringe", shape="strained")
    band = bench.curvature_p2(2, 6.0, 0.065, spread="band", shape="strained")
    assert fringe["k2_ratio"] == pytest.approx(1.0, abs=0.03)
    assert band["k2_ratio"] == pytest.approx(0.94, abs=0.03)


def test_ehd_traction_of_a_dielectric_drop_converges_to_the_sharp_one():
    """A perfect dielectric drop (S = R = 3) at rest in 2D: the P2 part of the normal
    electric traction is 0.51 / 0.71 / 0.96 of the sharp one at r = 4 / 6 / 12 dx
    (benchmarks/ehd_traction.py, stress form); at 12 dx within 10 %."""
    row = _bench("ehd_traction").traction(2, 12.0, 3.0, 3.0, "stress")
    assert abs(row["a2_ratio"] - 1.0) < 0.1
    assert row["a2_sharp"] == pytest.approx(0.5, rel=1e-12)


def test_the_running_traction_starts_from_the_static_one_and_follows_the_run():
    """``ehd_traction.py --run``: at t = 0 the running drop's fit is the static one's on
    the same lattice (the same field, the same force: to round-off), and each later record
    comes from the run, with D_N from the case's own diagnostic."""
    bench = _bench("ehd_traction")
    rest = bench.traction(2, 3.0, 2.2, 2.0, "stress", box_over_r=8.0)
    rows = bench.running(2, 3.0, 2.2, 2.0, 2.0, 0.01, box_over_r=8.0, rho=500.0, records=2)
    assert len(rows) == 3 and rows[0]["t"] == 0.0 and rows[0]["D_N"] == 0.0
    assert rows[0]["a2_ratio"] == pytest.approx(rest["a2_ratio"], rel=1e-9)
    assert rows[0]["a2_sharp"] == pytest.approx(rows[2]["a2_sharp"], rel=1e-12)
    assert rows[1]["t"] == pytest.approx(0.005) and rows[2]["t"] == pytest.approx(0.01)
    assert rows[2]["step"] > rows[1]["step"] > 0
    # the flow has moved the particles, so the fit has moved too, and D_N is no longer 0
    assert rows[2]["a2"] != rows[0]["a2"] and rows[2]["D_N"] != 0.0
    # without a density the run takes the case's own (the paper's 1000 kg m-3)
    default = bench.running(2, 3.0, 2.2, 2.0, 2.0, 0.002, box_over_r=8.0, records=1)
    assert [r["rho"] for r in default] == [1000.0, 1000.0]


def test_the_stokes_response_to_a_mode2_force_layer_is_the_exact_one():
    """A prescribed mode-2 normal force layer (width 0.2 a, r = 6 dx, periodic 8 a square,
    benchmarks/stokes_response.py): the steady SPH flow's cos 2 theta radial velocity at
    0.8, 1 and 1.2 a is that of the exact periodic Stokes solution of the same force
    (1.02 / 1.08 / 1.03 measured) within 10 %; the box and the spread keep the exact one
    below the sharp unbounded layer's F0 a / (6 mu)."""
    row = _bench("stokes_response").layer(6.0)
    assert all(abs(q - 1.0) < 0.1 for q in row["ratio_sph_exact"]), row
    assert 0.8 < row["exact_over_sharp_unbounded"] < 0.95, row


def test_the_exact_periodic_balance_of_a_drop_in_flow_tends_to_ca():
    """The reference of ``stokes_response.py --mode flow``: a sharp drop in the periodic
    four-roll mill or Kolmogorov shear deforms to first order as Ca times a box factor that
    tends to 1 as the box grows (the flow's strain gets uniform over the drop and the
    images recede): Kolmogorov 0.934 / 0.984 / 0.998 at 8 / 16 / 32 a, the mill within
    0.5 % from 8 a on."""
    bench = _bench("stokes_response")
    for kind in ("mill", "kolmogorov"):
        d = []
        for side in (8.0, 16.0, 32.0):
            vel, _ = bench.imposed_flow(kind, side, 0.025)
            d.append(bench.exact_deformation(vel, side, 1.0, 1.0, n=int(64 * side),
                                             width=0.04) / 0.05)
        assert abs(d[2] - 1.0) < 0.005, (kind, d)
        if kind == "kolmogorov":
            assert abs(d[0] - 1.0) > abs(d[1] - 1.0) > abs(d[2] - 1.0), d


def test_a_released_ellipse_oscillates_near_rayleighs_frequency():
    """The 2D drop released as an ellipse (r = 8 dx, eps 0.15, Oh 0.02) oscillates in
    mode 2 and decays; its frequency, 0.849 of Rayleigh's inviscid one with ``band``
    (0.888 at 12 dx; 0.856 and 0.894 without ``to_interface``), sits below it by the
    viscous shift and the curvature the band loses, so it must lie between 0.8 and 0.95
    of it."""
    row = _bench("drop_oscillation").oscillation(8.0, "band")
    assert 0.8 < row["omega_ratio"] < 0.95, row
    # the lattice ellipse starts at the continuous one's (a - b) / (a + b) (0.1376 there)
    a, b = 1.15, 1 / 1.15
    assert row["damping"] > 0.0 and row["D0"] == pytest.approx((a - b) / (a + b), abs=2e-3)


@pytest.mark.parametrize("name, args, needle", [
    ("ehd_traction", ["--r-dx", "0.5"], "--r-dx must be > 1"),
    ("ehd_traction", ["--S", "-1"], "--S must be > 0"),
    ("ehd_traction", ["--force", "jump"], "--force stress, product, pair or traction"),
    ("ehd_traction", ["--run", "0"], "with --run: T must be > 0"),
    ("ehd_traction", ["--run", "0.1", "--rho", "-1"], "with --run: T must be > 0"),
    ("ehd_traction", ["--run", "0.1", "--r-dx", "6.3"], "whole number of particles"),
    ("csf_curvature", ["--spread", "wide"], "--spread must be one of band, fringe"),
    ("csf_curvature", ["--eps", "1.5"], "--eps must lie in (0, 1)"),
    ("drop_oscillation", ["--r-dx", "2"], "--r-dx must be >= 4"),
    ("drop_oscillation", ["--spread", "wide"], "--spread must be one of band, fringe"),
    ("stokes_response", ["--mode", "lattice"], "--mode must be layer, capillary or flow"),
    ("stokes_response", ["--flow", "taylor"], "--flow must be mill or kolmogorov"),
    ("stokes_response", ["--shifting", "some"], "--shifting must be free, off, relative or none"),
    ("stokes_response", ["--ca", "0.5"], "--ca must lie in (0, 0.2]"),
    ("stokes_response", ["--re", "0"], "--re must lie in (0, 2]"),
    ("stokes_response", ["--spread", "wide"], "--spread must be band, fringe or interface"),
    ("stokes_response", ["--eps", "0.9"], "--eps must lie in (0, 0.5]"),
])
def test_static_benchmarks_reject_bad_options_before_running(name, args, needle):
    with pytest.raises(SystemExit, match=needle.replace("(", r"\(").replace(")", r"\)")):
        _bench(name).main(args)


@pytest.mark.parametrize("args, needle", [
    (["--case", "square-drop", "--sensitivity", "1e-6"], "taylor-green only"),
    (["--sensitivity", "0"], "--sensitivity = 0.0 is out of range (0, 0.1]"),
    (["--sensitivity", "0.5"], "--sensitivity = 0.5 is out of range (0, 0.1]"),
    (["--case", "square-drop", "--shifting", "xu-taper"], "--shifting is a taylor-green"),
    (["--case", "square-drop", "--exact-projection"], "runs taylor-green only"),
    (["--shift-limiter", "midpoint"], "--shift-limiter is the rule of --exact-projection"),
    (["--exact-projection", "--shift-limiter", "rk4"], "shift_limiter must be 'auto' or"),
])
def test_temporal_order_rejects_bad_sensitivity_before_running(args, needle, capsys):
    with pytest.raises(SystemExit):
        _bench("temporal_order").main(args)
    assert needle in capsys.readouterr().err


def test_a_perturbed_step_moves_the_particles_in_proportion_at_first():
    """benchmarks/temporal_order.py --sensitivity: at early times the difference two runs
    get from steps 1 + eps apart is linear in eps (here 1e-8 and 1e-6 a hundred times
    apart, within a factor 2), and nonzero (the measure sees the perturbation)."""
    mod = _bench("temporal_order")
    small = mod.sensitivity("ipc2", 20, 0.005, 1e-8, [0.02, 0.04])
    large = mod.sensitivity("ipc2", 20, 0.005, 1e-6, [0.02, 0.04])
    for k in range(2):
        assert small["particle"][k] > 0.0
        ratio = large["particle"][k] / small["particle"][k]
        assert 50.0 < ratio < 200.0, (k, ratio)


def test_the_fourth_moment_of_a_square_is_its_analytic_value_and_of_a_circle_zero():
    """benchmarks/temporal_order.py's square-drop measure: for a filled square (side 2a)
    sum r^4 cos 4 theta / sum r^4 is -(16/15) / (112/45) = -3/7 = -0.4286; for a filled
    disc 0 by symmetry; only the drop's phase counts."""
    import numpy as np
    import xarray as xr

    mod = _bench("temporal_order")
    g = (np.arange(160) + 0.5) / 160 - 0.5
    x, y = (a.ravel() for a in np.meshgrid(g, g, indexing="ij"))
    square = np.stack([x, y], axis=1) + 3.0
    disc = square[np.hypot(x, y) < 0.5]
    outside = np.full((50, 2), 7.0) + np.random.default_rng(1).random((50, 2))
    for body, want in ((square, -3.0 / 7.0), (disc, 0.0)):
        pos = np.concatenate([body, outside])[None]
        phase = np.r_[np.ones(len(body), int), np.zeros(len(outside), int)]
        ds = xr.Dataset({"position": (("time", "particle", "spatial"), pos)},
                        coords={"phase": ("particle", phase)})
        assert abs(mod.mode4(ds)[0] - want) < 2e-3


def test_projection_stability_finds_the_mode_the_cap_removes():
    """The step's own linear map at frozen positions (benchmarks/projection_stability.py):
    at density ratio 1000 and nx = 20 the uncapped projection has a mode that grows every
    step (measured radius 1.0000832, 85 % of it on the first heavy layer around the
    drop), the capped one none (0.9999996, the slowest viscous decay). The map is
    linear at its probe: ten times the probe moves a column by 6e-7 (a probe of 1 m/s,
    which moves the geometry within the step, read 1.0000843 and 1.00062 for 0.99996 at
    the held drop's own step)."""
    bench = _bench("projection_stability")
    capped = bench.run(20, 1000.0, 10.0, 1e-7)
    free = bench.run(20, 1000.0, None, 1e-7)
    assert capped["spectral_radius"] <= 1.0 + 1e-6, capped
    assert free["spectral_radius"] > 1.0 + 3e-5, free
    assert free["mode_on_first_heavy_layer"] > 0.5, free
    assert capped["linearity"] < 1e-5 and free["linearity"] < 1e-5, (capped, free)
    # the bulk's nu dt / dx^2 at this step: 1e-4 m2/s x 1e-7 s / (2e-3 m)^2 = 2.5e-6, far
    # below the threshold at which the default scene spares it from the cap
    assert capped["heavy_viscous_number"] == pytest.approx(2.5e-6, rel=1e-9)
    assert capped["default_spares_heavy"] is False



@pytest.mark.parametrize("args, needle", [
    (["--nx", "70"], "--nx = 70 is out of range [8, 60]"),
    (["--cut", "0"], "--cut = 0.0 is out of range (0, 1.0]"),
    (["--history-cut", "2"], "--history-cut = 2.0 is out of range (0, 1.0]"),
    (["--dts", "0.001", "--ref", "0.001"], "--ref = 0.001 must be below every --dts"),
    (["--coarse", "5"], "--coarse = 5 is out of range [0, 4]"),
    (["--solver", "lsqr", "--coarse", "0"], "--solver lsqr needs --coarse > 0"),
    (["--solver", "lsqr", "--nx", "250"], "--nx = 250 is out of range [8, 200] (sparse LSQR)"),
])
def test_exact_projection_rejects_bad_options_before_running(args, needle):
    with pytest.raises(SystemExit, match=needle.replace("(", r"\(").replace(")", r"\)")
                       .replace("[", r"\[").replace("]", r"\]")):
        _bench("exact_projection").main(args)


@pytest.mark.parametrize("pair", ["consistent", "adjoint"])
def test_the_exact_projection_is_exact_in_the_modes_it_keeps(pair):
    """benchmarks/exact_projection.py, one step at nx = 12. With every mode of K = D G
    kept (a cut below round-off) the pressure is K's least-squares solution to round-off
    (K^T r = 0). For the gradient's adjoint that is D v = 0 to round-off; for the corrected
    divergence, whose K is not symmetric, the part of D v* outside K's range stays
    (measured: 6.5 % of it), still a thirteenth of what ipc2's own projection leaves. With
    the default cut (weak modes dropped) the solve is no longer exact. Refused on a scene
    with walls."""
    import numpy as np

    from sphframe import Simulation, cases

    mod = _bench("exact_projection")

    def divergence_after_one_step(scheme):
        sim = mod._sim(scheme, 12, 0.004, False)
        sim.step()
        st, nb, sch = sim.state, sim.model.nbrs, sim.scheme
        v = st.v[:st.n_fluid]
        if pair == "adjoint":
            g = mod.gradient_matrices(st, nb, sch.acceleration_pairs(
                nb, sch.inverse_density_pairs(nb)))
            div = mod.adjoint_divergence(st, *g, v)
        else:
            div = mod.corrected_divergence(*mod.gradient_matrices(
                st, nb, np.ones(nb.n_pairs)), v)
        return sim, float(np.abs(div).mean())

    sims, absolute = {}, {}
    for cut in (1e-13, 1e-2):
        mod.register(cut, None, pair)
        sims[cut], absolute[cut] = divergence_after_one_step(mod.NAME)
    assert sims[1e-13].scheme.optimality < 1e-12
    assert sims[1e-2].scheme.optimality > 1e-10
    _, ipc2 = divergence_after_one_step("ipc2")
    if pair == "adjoint":
        assert sims[1e-13].scheme.leftover < 1e-9
        assert ipc2 > 1e4 * absolute[1e-13], (ipc2, absolute)
    else:
        assert 0.01 < sims[1e-13].scheme.leftover < 0.2
        assert ipc2 > 5.0 * absolute[1e-13], (ipc2, absolute)
    with pytest.raises(ValueError, match="doubly periodic single-phase"):
        Simulation(cases.get("couette").scene(10), scheme=mod.NAME)
    with pytest.raises(ValueError, match="pair must be one of"):
        mod.register(1e-2, None, "staggered")
    with pytest.raises(ValueError, match="shift_limiter must be 'auto' or one of"):
        mod.register(1e-2, None, shift_limiter="off")


def test_the_exact_projection_on_a_coarse_pressure_grid_is_a_least_squares_solve():
    """benchmarks/exact_projection.py --coarse 2: the pressure on a grid of 2 dx, p = P q,
    q the least-squares solution of K P q = D_c v / tau (K P has full column rank: no
    cut), so (K P)^T r = 0 to round-off; it leaves less D_c-divergence than ipc2's own
    projection. A grid that does not divide the box is refused at construction."""
    import numpy as np

    mod = _bench("exact_projection")
    mod.register(1e-2, None, "consistent", 2)
    sim = mod._sim(mod.NAME, 12, 0.004, False)
    sim.step()
    assert sim.scheme.optimality < 1e-10
    st, nb = sim.state, sim.model.nbrs
    dc = mod.gradient_matrices(st, nb, np.ones(nb.n_pairs))
    mine = np.abs(mod.corrected_divergence(*dc, st.v[:st.n_fluid])).mean()
    ipc2 = mod._sim("ipc2", 12, 0.004, False)
    ipc2.step()
    st, nb = ipc2.state, ipc2.model.nbrs
    dc = mod.gradient_matrices(st, nb, np.ones(nb.n_pairs))
    theirs = np.abs(mod.corrected_divergence(*dc, st.v[:st.n_fluid])).mean()
    assert mine < 0.5 * theirs, (mine, theirs)
    # LSQR, preconditioned by the coarse grid's Laplacian, finds the same pressure
    mod.register(1e-2, None, "consistent", 2, "lsqr")
    it = mod._sim(mod.NAME, 12, 0.004, False)
    it.step()
    assert it.scheme.optimality < 1e-6 and len(it.scheme.lsqr_iterations) == 2
    assert np.abs(it.state.p - sim.state.p).max() < 1e-6 * np.abs(sim.state.p).max()
    mod.register(1e-2, None, "consistent", 5)
    with pytest.raises(ValueError, match="must divide the box"):
        mod._sim(mod.NAME, 12, 0.004, False)


def test_the_exact_projection_is_second_order_with_a_smooth_shifting_law_only():
    """benchmarks/exact_projection.py, the coarse LSQR projection, Taylor-Green nx = 12 with
    shifting, t = 0.05, dt = 0.005 / 0.0025 / 0.00125 against 0.0003125. Xu's law as
    printed sums r/|r|^3 with no kernel weight, so it jumps whenever a neighbour crosses the
    support: the study reads orders 0.79 / 1.07 at nx = 12 and 0.61 / 1.21 / 0.96 at
    nx = 20 (the shifting cap is never reached: the same digits without it). Tapered to
    zero at the support (``Shifting(taper=True)``) it reads 1.99-2.01 at nx = 12 (against
    0.00015625) and 20."""
    import numpy as np

    mod = _bench("exact_projection")
    mod.register(1e-2, None, "consistent", 2, "lsqr")
    dts, ref, orders = [0.005, 0.0025, 0.00125], 0.0003125, {}
    for law in ("xu-taper", "xu"):
        runs = []
        for dt in [ref, *dts]:
            sim = mod._sim(mod.NAME, 12, dt, law)
            mod._advance(sim, 0.05)
            runs.append(sim.state.fluid_by_id("v"))
        d = [mod.l1(v, runs[0]) for v in runs[1:]]
        orders[law] = [float(np.log2(d[k] / d[k + 1])) for k in range(len(d) - 1)]
    assert min(orders["xu-taper"]) > 1.8, orders
    assert max(orders["xu"]) < 1.4, orders
