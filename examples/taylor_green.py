"""Taylor-Green vortices at Re = 100 in a doubly periodic box; kinetic energy decays as
exp(-16 pi^2 nu t / L^2).

Run: python examples/taylor_green.py
"""

import numpy as np

from sphframe import Box, Fluid, Scene, Simulation
from sphframe.cases.taylor_green import tg_velocity
from sphframe.plugins import Periodic

L, U, nu, nx = 1.0, 1.0, 0.01, 50
scene = Scene(domain=Box(L, L), dx=L / nx, fluids=[Fluid("fluid", rho=1.0, mu=nu)],
              physics=["viscosity"], boundaries=[Periodic("x", "y")],
              initial_velocity=lambda x: tg_velocity(x, 0.0, U, L, nu))
ds = Simulation(scene).run(t_end=0.5, output_every=0.1, out="taylor_green.nc")
ke = ds.kinetic_energy.values
for t, e in zip(ds.time.values, ke / ke[0]):
    print(f"t = {t:.2f}   KE/KE0 = {e:.4f}   theory {np.exp(-16 * np.pi**2 * nu * t):.4f}")
