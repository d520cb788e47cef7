"""Body-force driven channel flow from rest against the transient series solution.

Run: python examples/poiseuille.py
"""

import numpy as np

from sphframe import Box, Fluid, Scene, Simulation
from sphframe.cases.poiseuille import poiseuille_series
from sphframe.plugins import Gravity, Periodic, Walls

L, rho, mu, F, nx = 1.0, 1.0, 1.0, 8.0, 20          # u_max = F L^2 / (8 nu) = 1 m/s
dx = L / nx
scene = Scene(domain=Box(10 * dx, L), dx=dx, fluids=[Fluid("fluid", rho=rho, mu=mu)],
              physics=["viscosity", Gravity((F, 0.0))],
              boundaries=[Periodic("x"), Walls(bottom="no-slip", top="no-slip")])
ds = Simulation(scene).run(t_end=0.25, output_every=0.05, out="poiseuille.nc")
for k in range(1, ds.sizes["time"]):
    t = float(ds.time[k])
    y, u = ds.position.values[k, :, 1], ds.velocity.values[k, :, 0]
    err = np.abs(u - poiseuille_series(y, t, L, F, mu / rho)).max()
    print(f"t = {t:.3f} s   max |u - u_exact| = {err:.2e} m/s")
