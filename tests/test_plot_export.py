"""``sphframe plot`` and ``sphframe export --xdmf`` work from the history file alone."""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from sphframe.cli import main


@pytest.fixture(scope="module")
def history(tmp_path_factory):
    d = tmp_path_factory.mktemp("hist")
    path = d / "drop.nc"
    assert main(["run", "laplace", "--nx", "24", "--t-end", "0.02", "--out", str(path),
                 "--quiet"]) == 0
    return path


def _png_size(path):
    with open(path, "rb") as fh:
        head = fh.read(24)
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")


def test_plot_writes_snapshots_and_diagnostics(history, tmp_path, capsys):
    stem = tmp_path / "fig"
    assert main(["plot", str(history), "--time", "0", "0.02", "--field", "pressure",
                 "--streamlines", "--out", str(stem)]) == 0
    snap, diag = f"{stem}-snapshots.png", f"{stem}-diagnostics.png"
    w, h = _png_size(snap)
    assert w > 600 and h > 300           # two panels side by side
    assert os.path.getsize(diag) > 10_000
    assert main(["plot", str(history), "--format", "pdf", "--out", str(stem)]) == 0
    with open(f"{stem}-snapshots.pdf", "rb") as fh:
        assert fh.read(5) == b"%PDF-"
    # an --out with the figure's ending: that ending's format, not 'fig.pdf-snapshots.png'
    os.remove(f"{stem}-snapshots.pdf")
    assert main(["plot", str(history), "--out", f"{stem}.pdf"]) == 0
    with open(f"{stem}-snapshots.pdf", "rb") as fh:
        assert fh.read(5) == b"%PDF-"
    assert not any(".pdf-" in f or ".png-" in f for f in os.listdir(tmp_path))


def test_plot_unknown_field_is_a_clear_error(history, capsys):
    assert main(["plot", str(history), "--field", "nope"]) == 2
    assert "no field 'nope'" in capsys.readouterr().err


def resolve_xdmf(item, folder):
    """Follow an XDMF DataItem (HDF or HyperSlab) with h5py, independently of xarray."""
    import h5py

    if item.get("ItemType") == "HyperSlab":
        sel, src = item.findall("DataItem")
        spec = np.array(sel.text.split(), dtype=int).reshape(3, -1)
        data = resolve_xdmf(src, folder)
        idx = tuple(slice(s, s + c * st, st) for s, st, c in spec.T)
        return np.squeeze(data[idx])
    fname, var = item.text.strip().split(":")
    with h5py.File(os.path.join(folder, fname), "r") as f:
        return f[var][()]


def test_xdmf_points_into_the_netcdf(history, tmp_path):
    pytest.importorskip("h5py")
    import xarray as xr

    out = tmp_path / "view.xdmf"
    assert main(["export", str(history), "--xdmf", "--out", str(out)]) == 0
    root = ET.parse(out).getroot()
    grids = root.findall("./Domain/Grid/Grid")
    ds = xr.open_dataset(history)
    assert len(grids) == ds.sizes["time"]
    n = ds.sizes["particle"]

    def resolve(item):
        return resolve_xdmf(item, out.parent)

    for k, g in enumerate(grids):
        assert float(g.find("Time").get("Value")) == pytest.approx(float(ds.time[k]))
        assert int(g.find("Topology").get("NumberOfElements")) == n
        xy = resolve(g.find("Geometry/DataItem"))
        np.testing.assert_array_equal(xy, ds.position.values[k])
        attrs = {a.get("Name"): resolve(a.find("DataItem")) for a in g.findall("Attribute")}
        assert {"phase", "pressure", "velocity_x", "velocity_y", "colour"} <= set(attrs)
        np.testing.assert_array_equal(attrs["pressure"], ds.pressure.values[k])
        np.testing.assert_array_equal(attrs["velocity_y"], ds.velocity.values[k, :, 1])
        assert all(v.shape == (n,) for v in attrs.values())
    ds.close()


def test_t_star_needs_a_bubble_history(history, capsys):
    assert main(["plot", str(history), "--t-star", "1"]) == 2
    assert "t_star_unit" in capsys.readouterr().err


def test_bubble_history_gives_rise_figure_at_dimensionless_times(tmp_path):
    import sphframe

    path = tmp_path / "rise.nc"
    assert main(["run", "bubble-rise", "--nx", "16", "--t-end", "0.3", "--out", str(path),
                 "--quiet"]) == 0
    stem = tmp_path / "fig"
    assert main(["plot", str(path), "--t-star", "0", "0.4", "--field", "velocity",
                 "--streamlines", "--out", str(stem)]) == 0
    w, h = _png_size(f"{stem}-snapshots.png")
    assert w > 600 and h > w / 2          # two tall panels: the box is twice as high
    assert os.path.getsize(f"{stem}-rise.png") > 10_000
    ds = sphframe.open_history(path)
    # the diagnostics the rise figure draws are in the history
    for name in ("drop_centroid_y", "drop_velocity_y", "circularity", "bubble_pieces"):
        assert name in ds and np.all(np.isfinite(ds[name].values)), name
    ds.close()


def test_accuracy_keeps_histories_and_reports_the_metric_value(tmp_path):
    import csv

    prefix = tmp_path / "acc"
    assert main(["accuracy", "hydrostatic", "--nx", "10", "12", "--out", str(prefix),
                 "--keep-histories"]) == 0
    rows = list(csv.DictReader(open(f"{prefix}.csv")))
    assert [int(r["nx"]) for r in rows] == [10, 12]
    assert all(abs(float(r["value"])) < 1e-6 for r in rows)    # hydrostatic error ~ 1e-9
    for nx in (10, 12):
        assert os.path.exists(f"{prefix}-nx{nx}.nc")


def test_xdmf_of_a_3d_history_has_xyz_points(tmp_path):
    """A 3D run's view: XYZ geometry of the three position components, and the z
    component of each vector."""
    pytest.importorskip("h5py")
    import xarray as xr

    path = tmp_path / "abc.nc"
    assert main(["run", "abc-flow", "--nx", "10", "--t-end", "0.2", "--out", str(path),
                 "--threads", "1", "--quiet"]) == 0
    out = tmp_path / "abc.xdmf"
    assert main(["export", str(path), "--xdmf", "--out", str(out)]) == 0
    ds = xr.open_dataset(path)
    for k, g in enumerate(ET.parse(out).getroot().findall("./Domain/Grid/Grid")):
        geo = g.find("Geometry")
        assert geo.get("GeometryType") == "XYZ"
        np.testing.assert_array_equal(resolve_xdmf(geo.find("DataItem"), out.parent),
                                      ds.position.values[k])
        attrs = {a.get("Name"): a.find("DataItem") for a in g.findall("Attribute")}
        np.testing.assert_array_equal(resolve_xdmf(attrs["velocity_z"], out.parent),
                                      ds.velocity.values[k, :, 2])
    ds.close()


def test_plot_of_a_3d_history_draws_a_slice(tmp_path, history, capsys):
    """A 3D history's snapshots are a slab of particles around a plane (default the
    z mid-plane, or --slice AXIS=VALUE); a bad plane, a slice of a 2D history and
    streamlines in 3D fail with a message."""
    import matplotlib

    matplotlib.use("Agg")
    from sphframe.history import open_history
    from sphframe.plotting import _slab, snapshot

    path = tmp_path / "abc.nc"
    assert main(["run", "abc-flow", "--nx", "10", "--t-end", "0.1", "--out", str(path),
                 "--threads", "1", "--quiet"]) == 0
    assert main(["plot", str(path), "--slice", "y=3", "--field", "velocity", "--out",
                 str(tmp_path / "s")]) == 0
    assert (tmp_path / "s-snapshots.png").exists()
    ds = open_history(path, load=True)
    x = ds.position.values[0]
    keep, axes, _ = _slab(ds, x, ("y", 3.0))
    # one lattice layer of the 10^3 box (spacing 2 pi / 10): the 100 particles at y = 2.83
    assert keep.sum() == 100 and axes == (0, 2)
    keep, axes, z = _slab(ds, x, None)
    assert keep.sum() == 100 and axes == (0, 1) and abs(z - math.pi) < 0.32
    # a plane halfway between two layers (here z = pi, the box's mid-plane) takes one of
    # them, whole
    for plane in (math.pi, math.pi + 1e-9, 0.1 * math.pi):
        keep, _, z = _slab(ds, x, ("z", plane))
        assert keep.sum() == 100 and abs(z - plane) <= 0.5 * ds.attrs["dx"] + 1e-12
    ax = snapshot(ds, 0)
    assert ax.get_xlabel() == "x (m)" and ax.get_ylabel() == "y (m)"
    assert "z = " in ax.get_title()
    assert main(["plot", str(path), "--slice", "w=1"]) == 2
    assert "slice must be AXIS=VALUE" in capsys.readouterr().err
    assert main(["plot", str(path), "--slice", "z=100"]) == 2
    assert "holds no particle" in capsys.readouterr().err
    assert main(["plot", str(path), "--streamlines"]) == 2
    assert "2D histories only" in capsys.readouterr().err
    assert main(["plot", str(history), "--slice", "z=0"]) == 2
    assert "needs a 3D history" in capsys.readouterr().err
