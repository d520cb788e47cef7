"""Water at rest in a closed box under gravity: p = rho g (H - y), velocity at round-off.

Run: python examples/hydrostatic.py
"""

import numpy as np

from sphframe import Box, Fluid, Scene, Simulation
from sphframe.plugins import Gravity, Walls

H, rho, g = 1.0, 1000.0, 9.81
scene = Scene(domain=Box(H, H), dx=H / 20, fluids=[Fluid("water", rho=rho, mu=1.0)],
              physics=["viscosity", Gravity((0.0, -g))], boundaries=[Walls()],
              pressure_reference="top")
ds = Simulation(scene).run(t_end=1.0, out="hydrostatic.nc")
y, p = ds.position.values[-1, :, 1], ds.pressure.values[-1]
exact = rho * g * (H - scene.dx / 2 - y)          # zero mean on the top fluid layer
print("max |p - rho g (H - y)| / (rho g H) =", np.abs(p - exact).max() / (rho * g * H))
print("max |v| =", np.abs(ds.velocity.values).max(), "m/s")
