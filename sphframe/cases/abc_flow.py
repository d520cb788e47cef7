"""Arnold-Beltrami-Childress flow in a triply periodic box of side 2 pi (3D).

``u = (A sin z + C cos y, B sin x + A cos z, C sin y + B cos x) exp(-nu t)`` with
``A = B = C = 1``. Each component is a combination of unit-wavenumber modes, so
``lap u = -u``, and the flow is Beltrami (``curl u = u``): the advection term
``u . grad u = grad(|u|^2 / 2) - u x curl u = grad(|u|^2 / 2)`` is a gradient, taken up
by the pressure ``p = -rho |u|^2 / 2``. The velocity is an exact Navier-Stokes solution
that decays as ``exp(-nu t)``; at ``nu = 0.1`` (Re = 10 on the box's wavenumber) it is
below the flow's linear instability.

The metric is the L1 error of the velocity vector at ``t = 2``, ``mean |v - v_exact| /
mean |v_exact|`` (the vector, not the magnitude: a rotated velocity field counts); the
magnitude error of the Taylor-Green case and the kinetic-energy decay rate (exact: ``2
nu``) are reported beside it.
"""

from __future__ import annotations

import math

import numpy as np

from ..geometry import Box
from ..scene import Fluid, Scene
from . import Case, Param

L = 2.0 * math.pi


def abc_velocity(x, t, nu=0.1, a=1.0, b=1.0, c=1.0):
    """The exact ABC velocity (n, 3) at positions ``x`` (n, 3) and time ``t``."""
    dec = math.exp(-nu * t)
    return np.column_stack([a * np.sin(x[:, 2]) + c * np.cos(x[:, 1]),
                            b * np.sin(x[:, 0]) + a * np.cos(x[:, 2]),
                            c * np.sin(x[:, 1]) + b * np.cos(x[:, 0])]) * dec


class ABCFlow(Case):
    name = "abc-flow"
    description = "triply periodic ABC (Beltrami) flow, A = B = C = 1, nu = 0.1 (3D)"
    metric = "L1 velocity error at t_end"
    default_nx = 32               # the resolution the issue states its tolerance at
    min_nx = 10
    resolutions = (16, 24, 32)
    rho, nu = 1.0, 0.1
    params = {"nu": Param(lo=0.0, lo_open=True, help="kinematic viscosity (m2 s-1)"),
              "shifting": Param(kind="any", help="true, false or a Shifting plugin")}

    def scene(self, nx, nu=None, shifting=None, **params):
        from ..plugins import Periodic, Shifting

        nu = self.nu if nu is None else float(nu)
        return Scene(domain=Box(L, L, L), dx=L / nx,
                     fluids=[Fluid("fluid", rho=self.rho, mu=self.rho * nu)],
                     physics=["viscosity"], boundaries=[Periodic("x", "y", "z")],
                     shifting=shifting if shifting is not None else Shifting(),
                     initial_velocity=lambda x: abc_velocity(x, 0.0, nu),
                     name=self.name, meta={"case": self.name, "nx": nx, "nu": nu})

    def t_end(self, scene):
        return 2.0

    def output_every(self, scene):
        return 0.25

    def evaluate(self, ds, scene):
        nu = scene.meta["nu"]
        errs, mags = [], []
        for k in range(1, ds.sizes["time"]):
            t = float(ds.time[k])
            x = ds.position.values[k]
            v = ds.velocity.values[k]
            ve = abc_velocity(x, t, nu)
            norm = float(np.mean(np.linalg.norm(ve, axis=1)))
            errs.append(float(np.mean(np.linalg.norm(v - ve, axis=1))) / norm)
            mags.append(float(np.mean(np.abs(np.linalg.norm(v, axis=1)
                                             - np.linalg.norm(ve, axis=1)))) / norm)
        ke = ds.kinetic_energy.values
        t = ds.time.values
        rate = -np.polyfit(t, np.log(ke / ke[0]), 1)[0]
        rate_exact = 2.0 * nu
        return errs[-1], 0.0, {"l1_error_by_time": errs, "l1_magnitude_error": mags[-1],
                               "ke_decay_rate": float(rate),
                               "ke_decay_rate_exact": float(rate_exact),
                               "ke_rate_rel_error": float(abs(rate - rate_exact) / rate_exact)}
