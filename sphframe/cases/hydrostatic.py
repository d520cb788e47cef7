"""A closed box of fluid at rest under gravity: the pressure must be rho g (H - y) and the
velocity stay at round-off (the discrete projection balances gravity exactly)."""

from __future__ import annotations

import numpy as np

from ..geometry import Box
from ..scene import Fluid, Scene
from . import Case


class Hydrostatic(Case):
    name = "hydrostatic"
    description = "closed box at rest under gravity: p = rho g (H - y), no spurious flow"
    metric = "max |p - rho g (H - y)| / (rho g H)"
    default_nx = 20
    resolutions = (20, 40, 80)
    H, rho, mu, g = 1.0, 1000.0, 1.0, 9.81

    def scene(self, nx, **params):
        from ..plugins import Gravity, Walls

        return Scene(domain=Box(self.H, self.H), dx=self.H / nx,
                     fluids=[Fluid("water", rho=self.rho, mu=self.mu)],
                     physics=["viscosity", Gravity((0.0, -self.g))], boundaries=[Walls()],
                     pressure_reference="top", name=self.name,
                     meta={"case": self.name, "nx": nx})

    def t_end(self, scene):
        return 1.0

    def evaluate(self, ds, scene):
        y = ds.position.values[-1, :, 1]
        p = ds.pressure.values[-1]
        pe = self.rho * self.g * (self.H - y)
        # the gauge sets the top fluid layer's mean to zero: compare up to the constant
        err = (p - p.mean()) - (pe - pe.mean())
        vmax = float(np.abs(ds.velocity.values).max())
        scale = self.rho * self.g * self.H
        return float(np.abs(err).max() / scale), 0.0, {
            "max_speed": vmax, "max_speed_over_sqrt_gH": vmax / np.sqrt(self.g * self.H)}


class Hydrostatic3D(Hydrostatic):
    """The closed box at rest in 3D: a cube with no-slip walls on all six sides, gravity
    along -y; the pressure must be ``rho g (H - y)`` to round-off, as in 2D."""

    name = "hydrostatic-3d"
    description = "closed cube at rest under gravity (3D): p = rho g (H - y), no spurious flow"
    default_nx = 10
    min_nx = 8
    resolutions = (10, 14, 20)

    def scene(self, nx, **params):
        from ..plugins import Gravity, Walls

        return Scene(domain=Box(self.H, self.H, self.H), dx=self.H / nx,
                     fluids=[Fluid("water", rho=self.rho, mu=self.mu)],
                     physics=["viscosity", Gravity((0.0, -self.g, 0.0))],
                     boundaries=[Walls()], pressure_reference="top", name=self.name,
                     meta={"case": self.name, "nx": nx})
