"""The ``interface`` plugin and its diagnostics in 3D: volume, centroid, principal axes,
deformation, sphericity (marching tetrahedra on the smoothed indicator), pieces and the
pressure jump; and that the 2D outputs are those of the 2D measures."""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest

from sphframe import diagnostics as dg
from sphframe.geometry import Box, Sphere
from sphframe.integrator import Simulation
from sphframe.neighbours import Neighbours, Space
from sphframe.plugins import Interface, SurfaceTension, Walls
from sphframe.scene import Fluid, Scene


def _lattice(nr, side):
    """A cubic lattice of spacing 1/nr filling [0, side]^3 (cell centres)."""
    dx = 1.0 / nr
    g = np.arange(dx / 2, side, dx)
    z, y, x = np.meshgrid(g, g, g, indexing="ij")
    return np.c_[x.ravel(), y.ravel(), z.ravel()], dx


def _ellipsoid_sphericity(a, b, c, n=801):
    """The exact sphericity of an ellipsoid of semi-axes a, b, c (surface by quadrature
    over the parametrisation by polar and azimuthal angle)."""
    th = np.linspace(0.0, np.pi, n)
    ph = np.linspace(0.0, 2.0 * np.pi, 2 * n)
    t, p = np.meshgrid(th, ph, indexing="ij")
    xt = np.stack([a * np.cos(t) * np.cos(p), b * np.cos(t) * np.sin(p), -c * np.sin(t)])
    xp = np.stack([-a * np.sin(t) * np.sin(p), b * np.sin(t) * np.cos(p), 0.0 * t])
    da = np.linalg.norm(np.cross(xt, xp, axis=0), axis=0)
    s = np.trapezoid(np.trapezoid(da, ph, axis=1), th)
    v = 4.0 / 3.0 * math.pi * a * b * c
    return math.pi ** (1.0 / 3.0) * (6.0 * v) ** (2.0 / 3.0) / s


def _sphere_field(spacing, r=1.0, width=0.3, half=1.5):
    g = np.arange(-half, half + 1e-9, spacing)
    z, y, x = np.meshgrid(g, g, g, indexing="ij")
    return np.clip(0.5 - (np.sqrt(x * x + y * y + z * z) - r) / width, 0.0, 1.0), -half


def test_isosurface_of_a_sphere_is_closed_oriented_and_converges():
    """Marching tetrahedra on a smooth field of a unit sphere: the mesh is watertight
    (every edge in two faces), of genus 0 (V - E + F = 2), oriented outwards (the
    divergence-theorem volume of the faces equals the inside volume, positive), and area
    and volume converge at second order (the interpolant's error)."""
    errs = []
    for sp in (0.1, 0.05):
        f, lo = _sphere_field(sp)
        s, v = dg.isosurface_measure(f, sp)
        verts, faces = dg.isosurface(f, sp, (lo, lo, lo))
        edges = np.sort(np.c_[faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]
                        .reshape(-1, 2), axis=1)
        uniq, count = np.unique(edges, axis=0, return_counts=True)
        assert np.all(count == 2)
        assert len(verts) - len(uniq) + len(faces) == 2
        p0, p1, p2 = (verts[faces[:, k]] for k in range(3))
        assert np.einsum("ij,ij->i", p0, np.cross(p1, p2)).sum() / 6 == pytest.approx(v,
                                                                                   rel=1e-9)
        assert np.abs(np.linalg.norm(verts, axis=1) - 1.0).max() < 0.5 * sp
        errs.append(abs(s / (4 * math.pi) - 1.0))
        assert v == pytest.approx(4 * math.pi / 3, rel=0.01)
    assert errs[1] < 1e-3 and errs[0] / errs[1] > 3.0


@pytest.mark.parametrize("nr", [7.5, 10.0])
def test_lattice_sphere_volume_centroid_axes_and_sphericity(nr):
    """A lattice sphere of radius r = nr dx: volume the particles' (and 4/3 pi r^3 to the
    lattice's staircase), centroid at the centre, three equal diameters 2r (to about a
    spacing), D ~ 0, and sphericity 1 within 3e-3 at the plugin's smoothing (2h) and
    grid (dx). Measured: 0.9983 / 0.9989 at r = 7.5 / 10 dx (0.9994 at 15 dx), the
    smoothed surface's own discretisation error, shrinking with the resolution; a cube
    reads 0.806 and an ellipsoid of D = 0.2 0.978, so 3e-3 separates a sphere from a
    shape deformed by D ~ 0.05."""
    x, dx = _lattice(nr, 3.6)
    c = np.full(3, 1.8)
    vol = np.full(x.shape[0], dx**3)
    inside = ((x - c) ** 2).sum(axis=1) < 1.0
    assert dg.volume(vol, inside) == pytest.approx(4 * math.pi / 3, rel=0.03)
    assert dg.centroid(x, vol, inside) == pytest.approx(c, abs=1e-9)
    diam, dirs = dg.principal_axes(x, vol, inside)
    assert diam == pytest.approx(np.full(3, 2.0), abs=dx)
    assert dg.deformation(diam[0], diam[2]) < 0.01
    assert np.allclose(dirs.T @ dirs, np.eye(3), atol=1e-12)
    s, area, v = dg.sphericity(x, inside, 2 * 1.6 * dx, dx)
    assert s == pytest.approx(1.0, abs=3e-3)
    assert s <= 1.0 + 1e-9


def test_ellipsoid_axes_deformation_direction_and_sphericity():
    """A jittered lattice ellipsoid of semi-axes 1.2 : 0.9 : 0.8 turned by 30 degrees about
    z: diameters 2.4 / 1.8 / 1.6 and D = (2.4 - 1.6) / (2.4 + 1.6) = 0.2 (lattice error of
    a spacing in the diameters), the major axis along the turned x; sphericity within
    3e-3 of its exact 0.97811 (measured 0.9781)."""
    rng = np.random.default_rng(3)
    x, dx = _lattice(10.0, 3.6)
    x = x + 0.1 * dx * rng.standard_normal(x.shape)
    c = np.full(3, 1.8)
    a = math.radians(30.0)
    rot = np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0],
                    [0.0, 0.0, 1.0]])
    q = (x - c) @ rot                                  # body coordinates
    inside = (q[:, 0] / 1.2) ** 2 + (q[:, 1] / 0.9) ** 2 + (q[:, 2] / 0.8) ** 2 < 1.0
    vol = np.full(x.shape[0], dx**3)
    diam, dirs = dg.principal_axes(x, vol, inside)
    assert diam == pytest.approx([2.4, 1.8, 1.6], abs=dx)
    assert dg.deformation(diam[0], diam[2]) == pytest.approx(0.2, abs=0.01)
    # the major axis along the turned x within 2 degrees (measured 0.8: the lattice's
    # staircase at r = 8 - 12 dx), the minor along z
    assert math.degrees(math.acos(min(1.0, abs(dirs[:, 0] @ rot[:, 0])))) < 2.0
    assert abs(dirs[2, 2]) == pytest.approx(1.0, abs=1e-3)
    exact = _ellipsoid_sphericity(1.2, 0.9, 0.8)
    assert exact == pytest.approx(0.97811, abs=1e-5)
    s, _, _ = dg.sphericity(x, inside, 2 * 1.6 * dx, dx)
    assert s == pytest.approx(exact, abs=3e-3)
    cube = np.all(np.abs(x - c) < 0.8, axis=1)
    s_cube, _, _ = dg.sphericity(x, cube, 2 * 1.6 * dx, dx)
    # the smoothing rounds the cube's edges: above the sharp cube's 0.806, below the
    # ellipsoid
    assert (math.pi / 6) ** (1 / 3) < s_cube < exact


def test_pieces_in_3d_need_the_z_separation():
    """Two balls side by side in z: two pieces; a bridge of one particle's width joins
    them. Without the z term every pair of two x-y columns would join."""
    x, dx = _lattice(8.0, 2.0)
    h = 1.6 * dx
    nb = Neighbours(Space(lo=np.zeros(3), hi=np.full(3, 2.0), period=np.zeros(3)),
                    h).build(x, x.shape[0])
    r1 = np.sqrt(((x - [1.0, 1.0, 0.5]) ** 2).sum(axis=1))
    r2 = np.sqrt(((x - [1.0, 1.0, 1.5]) ** 2).sum(axis=1))
    two = (r1 < 0.4) | (r2 < 0.4)
    k, labels = dg.pieces(nb, two, 1.5 * dx)
    assert k == 2
    assert labels[np.argmin(r1)] != labels[np.argmin(r2)]
    line = (np.abs(x[:, 0] - 1.0 + dx / 2) < dx / 2) & (np.abs(x[:, 1] - 1.0 + dx / 2)
                                                         < dx / 2)
    assert dg.pieces(nb, two | line, 1.5 * dx)[0] == 1


def test_pressure_jump_sampling_in_3d():
    """A sphere of pressure 2 gamma / r inside and 0 outside (smeared over the interface):
    the band-sampled jump is exact; a radial pressure that is constant in each band is
    read, and a band too wide for the drop gives NaN, not a number."""
    x, dx = _lattice(10.0, 3.0)
    c = np.full(3, 1.5)
    vol = np.full(x.shape[0], dx**3)
    d = np.sqrt(((x - c) ** 2).sum(axis=1))
    inside = d < 1.0
    p = np.where(d < 0.9, 2.0, np.where(d > 1.1, 0.0, 2.0 * (1.1 - d) / 0.2)) + 7.0
    dp, pin, pout = dg.pressure_jump(x, p, vol, inside, 1.0, 0.15)
    assert (dp, pin, pout) == pytest.approx((2.0, 9.0, 7.0), abs=1e-12)
    assert math.isnan(dg.pressure_jump(x, p, vol, inside, 1.0, 1.2)[0])
    assert dg.equivalent_radius(4 * math.pi / 3 * 0.5**3, 3) == pytest.approx(0.5)
    assert dg.equivalent_radius(math.pi * 0.5**2, 2) == pytest.approx(0.5)


def test_interface_plugin_in_a_3d_drop_at_rest(caplog):
    """The plugin in a small 3D Laplace drop (r = 6 dx, 6 steps): its 3D outputs, the
    volume the drop's particles', a sphere's shape (D < 0.02, sphericity above 0.99 at
    r = 6 dx), no motion of the centroid, one piece, and a pressure jump near the 3D
    Young-Laplace 2 gamma / r (within 15 %; the laplace-3d case judges it at 2 %), far
    from the 2D law's gamma / r."""
    r, side, gamma = 0.01, 0.04, 0.01
    sc = Scene(domain=Box(side, side, side), dx=side / 24,
               fluids=[Fluid("bulk", rho=1000.0, mu=0.1),
                       Fluid("drop", rho=1000.0, mu=0.1,
                             region=Sphere((2 * r, 2 * r, 2 * r), r))],
               physics=["viscosity", SurfaceTension(gamma),
                        Interface(band=2.0, gamma=gamma)],
               boundaries=[Walls()])
    sim = Simulation(sc, threads=1)
    for _ in range(6):
        sim.step()
    with caplog.at_level(logging.WARNING, logger="sphframe"):
        d = sim.diagnostics()
    assert "equivalent radius" not in caplog.text          # r = 6 dx is resolved
    for k in Interface.keys_3d:
        assert k in d, k
    assert "drop_area" not in d and "circularity" not in d and "drop_angle" not in d
    st = sim.state
    inside = st.phase[:st.n_fluid] == 1
    assert d["drop_volume"] == pytest.approx(st.vol[:st.n_fluid][inside].sum())
    assert d["drop_volume"] == pytest.approx(4 / 3 * math.pi * r**3, rel=0.05)
    for ax in "xyz":
        assert d[f"drop_centroid_{ax}"] == pytest.approx(2 * r, abs=1e-3 * r)
    assert d["drop_deformation"] < 0.02
    assert d["drop_major_axis"] >= d["drop_middle_axis"] >= d["drop_minor_axis"]
    assert d["sphericity"] > 0.99
    assert d["bubble_pieces"] == 1
    assert d["largest_piece_fraction"] == pytest.approx(1.0, abs=1e-12)
    assert d["pressure_jump"] == pytest.approx(2 * gamma / r, rel=0.15)
    assert d["capillary_number"] < 0.01


def test_a_drop_too_coarse_for_its_isosurface_is_said_once(caplog):
    side = 0.04
    sc = Scene(domain=Box(side, side, side), dx=side / 16,
               fluids=[Fluid("bulk", rho=1000.0, mu=0.1),
                       Fluid("drop", rho=1000.0, mu=0.1,
                             region=Sphere((side / 2,) * 3, 3 * side / 16))],
               physics=["viscosity", Interface()], boundaries=[Walls()], dt_max=1e-3)
    sim = Simulation(sc, threads=1)
    with caplog.at_level(logging.WARNING, logger="sphframe"):
        d = sim.diagnostics()
        sim.diagnostics()
    assert caplog.text.count("equivalent radius is 3") == 1
    assert "interface_area reads low" in caplog.text
    assert d["interface_area"] < 0.8 * 4 * math.pi * (3 * side / 16) ** 2


def test_2d_outputs_are_the_2d_measures():
    """In 2D the plugin's keys are the 2D set (no 3D name leaks in), and the principal
    axes of the generic moments are those of the 2D measure ``axes``."""
    rng = np.random.default_rng(1)
    dx = 1.0 / 16
    g = np.arange(dx / 2, 2.0, dx)
    gx, gy = np.meshgrid(g, g)
    x = np.c_[gx.ravel(), gy.ravel()] + 0.1 * dx * rng.standard_normal((g.size**2, 2))
    q = x - 1.0
    inside = (q[:, 0] / 0.7) ** 2 + ((q[:, 1] - 0.3 * q[:, 0]) / 0.4) ** 2 < 1.0
    vol = np.full(x.shape[0], dx * dx)
    big, small, ang = dg.axes(x, vol, inside)
    diam, dirs = dg.principal_axes(x, vol, inside)
    assert diam == pytest.approx([big, small], rel=1e-12)
    assert abs(math.atan2(dirs[1, 0], dirs[0, 0]) - ang) % math.pi == pytest.approx(
        0.0, abs=1e-9)
