"""Plane Couette flow from rest: plates at y = 0 and H move at -U/2 and +U/2.

Run: python examples/couette.py   (writes couette.nc, prints the error against theory)
"""

import numpy as np

from sphframe import Box, Fluid, Scene, Simulation
from sphframe.cases.couette import couette_series
from sphframe.plugins import Periodic, Walls

H, U, rho, mu, nx = 1.0, 1.0, 1.0, 0.5, 20
dx = H / nx
scene = Scene(
    domain=Box(10 * dx, H), dx=dx,
    fluids=[Fluid("fluid", rho=rho, mu=mu)],
    physics=["viscosity"],
    boundaries=[Periodic("x"),
                Walls(bottom="no-slip", top="no-slip",
                      velocity={"bottom": (-U / 2, 0.0), "top": (U / 2, 0.0)})],
)
ds = Simulation(scene).run(t_end=0.25, output_every=0.05, out="couette.nc")
for k in range(1, ds.sizes["time"]):
    t = float(ds.time[k])
    y, u = ds.position.values[k, :, 1], ds.velocity.values[k, :, 0]
    err = np.abs(u - couette_series(y, t, H, U, mu / rho)).max() / U
    print(f"t = {t:.3f} s   max |u - u_exact| / U = {err:.2e}")
