"""Defects a 3D walkthrough found (session of 24 December, seventh): each test fails on
the code before its fix."""

import logging

import numpy as np
import pytest

from sphframe import Box, Circle, Cylinder, Ellipse, Fluid, Scene, Simulation, Sphere, cases
from sphframe.plugins import Periodic, Walls


@pytest.mark.parametrize("axes", [("xy",), ("",), ("xyz",), (["x", "y"],), ("x", 1)])
def test_periodic_takes_one_axis_name_per_argument(axes):
    with pytest.raises(ValueError, match=r"periodic: each axis is one of 'x', 'y' or 'z'"):
        Periodic(*axes)


def test_a_z_axis_in_2d_is_named_before_the_sides_it_leaves_open():
    with pytest.raises(ValueError, match=r"periodic: axis 'z' needs a 3D domain; this scene "
                                         r"is 2D"):
        Scene(domain=Box(1, 1), dx=0.1, fluids=[Fluid("w", rho=1.0)],
              boundaries=[Walls(left="no-slip", right="no-slip"), Periodic("z")])


def test_shapes_take_numpy_scalars_as_plain_floats():
    b = Box(*np.array([1, 2, 1]))
    assert (b.width, b.height, b.depth) == (1.0, 2.0, 1.0)
    assert type(b.width) is float
    s = Sphere((0.5, 0.5, 0.5), np.float32(0.25))
    assert type(s.radius) is float and s.radius == 0.25
    c = Cylinder((0, 0, 0), np.int64(1), length=np.float32(2))
    assert (c.radius, c.length) == (1.0, 2.0)
    assert Circle((0, 0), np.int64(2)).radius == 2.0
    e = Ellipse((0, 0), np.float32(1), np.int32(3))
    assert (e.a, e.b) == (1.0, 3.0)
    for bad in (True, np.bool_(True), "1", float("nan"), -1):
        with pytest.raises(ValueError, match="Box width must be a positive finite number"):
            Box(bad, 1)


def test_a_drop_too_small_for_the_pressure_band_says_its_jump_is_nan(caplog):
    """ehd-drop-3d at nx 18: a sphere of r = 3 dx, within band h = 4.8 dx of its surface
    everywhere; the jump is recorded as NaN and said so once."""
    sc = cases.get("ehd-drop-3d").scene(18)
    with caplog.at_level(logging.WARNING, logger="sphframe"):
        ds = Simulation(sc, threads=1).run(t_end=4e-3, output_every=2e-3)
    assert np.isnan(ds["pressure_jump"].values).all()
    said = [r.getMessage() for r in caplog.records if "pressure_jump is NaN" in r.getMessage()]
    assert len(said) == 1 and "band h = 4.8 dx" in said[0]


def test_every_snapshot_of_a_3d_history_shows_the_same_plane(tmp_path):
    from sphframe.history import open_history
    from sphframe.plotting import _slab

    case = cases.get("laplace-3d")
    sc = case.scene(12)
    path = tmp_path / "l3.nc"
    Simulation(sc, threads=1).run(t_end=3e-3, output_every=1e-3, out=path)
    with open_history(path) as h:
        x0 = h["position"].values[0]
        layers = np.unique(np.round(x0[:, 2], 12))
        between = 0.5 * (layers[3] + layers[4])
        planes = {_slab(h, h["position"].values[k], ("z", between))[2]
                  for k in range(h.sizes["time"])}
    assert len(planes) == 1


def test_a_bad_slice_in_analysis_is_named_for_analysis(tmp_path):
    from sphframe import analysis
    from sphframe.history import open_history

    path = tmp_path / "l3.nc"
    Simulation(cases.get("laplace-3d").scene(12), threads=1).run(t_end=1e-3, out=path)
    with open_history(path) as h, pytest.raises(ValueError, match=r"^analysis: slice must be"):
        analysis.to_grid(h, "pressure", dx=0.1, slice="q=0.5")


def test_the_paper_scheme_says_it_drops_the_volume_relaxation(caplog):
    sc = cases.get("laplace").scene(20)
    assert sc.volume_relaxation_time is not None
    with caplog.at_level(logging.WARNING, logger="sphframe"):
        Simulation(sc, threads=1, scheme="paper")
    assert any("volume relaxation is not applied" in r.getMessage() for r in caplog.records)


def test_a_3d_sweep_draws_slice_contours(tmp_path):
    from sphframe.sweep import _interface_at

    path = tmp_path / "e3.nc"
    Simulation(cases.get("ehd-drop-3d").scene(12), threads=1).run(t_end=0.01, out=path)
    lines, x, ind, label = _interface_at(str(path), 1.0)
    assert lines and all(line.ndim == 2 and line.shape[1] == 2 for line in lines)
    assert x.shape[1] == 2 and label.startswith("t=") and label.endswith(" s")
