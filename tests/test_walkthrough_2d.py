"""Defects a 2D walkthrough found (24 December, eighth session), each with the behaviour
a user expects; every test here failed on the code before its mend."""

import numpy as np

from sphframe import Box, Circle, Fluid, Scene, Simulation
from sphframe.plugins import EHD, Interface, Periodic, SurfaceTension, Walls


def test_drop_diagnostics_follow_a_drop_across_a_periodic_side():
    """A drop carried at a uniform speed (a Galilean translation) through the periodic x
    side: its shape, pressure jump and field measures are those it had in the middle of
    the box, and its centroid is where it went (mod the period). Before: the moments of
    the two halves read a deformation of 0.44-0.53, circularity 0.67, NaN field."""
    r, u = 0.01, 0.1
    side = 4 * r
    h = _carried_drop(r, side, u)
    still = _carried_drop(r, side, 0.0)
    dx = side / 24
    t = h.time.values
    want_x = np.mod(2 * r + u * t, side)
    got_x = h.drop_centroid_x.values
    dist = np.abs(np.mod(got_x - want_x + side / 2, side) - side / 2)
    assert dist.max() < 0.25 * dx, (got_x, want_x)
    last = -1          # centred on the side x = 0 = side
    assert abs(h.drop_deformation.values[last]) < 0.01
    assert abs(h.circularity.values[last] - still.circularity.values[last]) < 0.01
    assert abs(h.interface_perimeter.values[last] / still.interface_perimeter.values[last]
               - 1) < 0.02
    dp, dp0 = h.pressure_jump.values, still.pressure_jump.values
    assert abs(dp[last] / dp0[last] - 1.0) < 0.05, (dp, dp0)
    assert abs(h.field_deformation.values[last]) < 0.01
    field, field0 = h.drop_field.values, still.drop_field.values
    assert np.isfinite(field).all() and abs(field[last] / field0[last] - 1.0) < 0.01
    assert abs(h.surface_flow.values[last]) < 1e-3 * u


def _carried_drop(r, side, u):
    sc = Scene(domain=Box(side, side), dx=side / 24,
               fluids=[Fluid("bulk", rho=1000.0, mu=0.01, eps=1e-9, sigma=1e-6),
                       Fluid("drop", rho=1000.0, mu=0.01, eps=2e-9, sigma=1e-7,
                             region=Circle((2 * r, 2 * r), r))],
               physics=["viscosity", SurfaceTension(gamma=0.01), Interface(radius=r),
                        EHD(potential={"bottom": 0.0, "top": 10.0})],
               boundaries=[Walls(bottom="free-slip", top="free-slip"), Periodic("x")],
               volume_relaxation_time=0.04,
               initial_velocity=lambda x: np.tile([u, 0.0], (x.shape[0], 1)))
    return Simulation(sc, threads=1).run(t_end=0.2, output_every=0.05, progress=False)
