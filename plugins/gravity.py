"""``gravity``: a uniform body force (any vector), ``f = rho g``.

Energy budget: the diagnostic ``gravitational_energy`` is ``-sum_i m_i g . x_i`` (J m-1
in 2D, J in 3D, ``m_i = rho_i V_i``), zero at the origin."""

from __future__ import annotations

import math

import numpy as np

from sphframe.hookspecs import hookimpl
from sphframe.plugin import Plugin, extensive_unit
from sphframe.scene import check_number


class Gravity(Plugin):
    """Uniform body acceleration ``g`` (m s-2), one component per axis: default
    ``(0, -9.81)`` in 2D and ``(0, -9.81, 0)`` in 3D (y is up in both).

    Time-step limit ``0.25 sqrt(h / |g|)``.
    """

    name = "gravity"
    dimensions = (2, 3)

    def __init__(self, g=None):
        self.default = g is None
        if g is None:
            g = (0.0, -9.81)
        try:
            comps = [float(c) for c in g]
        except (TypeError, ValueError):
            raise ValueError(f"gravity: g must be a 2-vector (gx, gy) or a 3-vector "
                             f"(gx, gy, gz) in m s-2, got {g!r}") from None
        if len(comps) not in (2, 3):
            raise ValueError(f"gravity: g must be a 2-vector (gx, gy) or a 3-vector "
                             f"(gx, gy, gz) in m s-2, got {g!r}")
        for k, c in enumerate(comps):
            check_number("gravity", f"g[{k}]", c)
        self.g = np.array(comps)

    @hookimpl
    def sph_validate(self, scene):
        if self.default:
            self.g = np.array([0.0, -9.81, 0.0][: scene.dim])
        if self.g.shape[0] != scene.dim:
            raise ValueError(f"gravity: g = {tuple(self.g.tolist())} has {self.g.shape[0]} "
                             f"components in a {scene.dim}D scene; give {scene.dim}")

    def params(self):
        return {"g": self.g.tolist(), "units": "m s-2"}

    @hookimpl
    def sph_configure(self, state):
        self._h = state.h

    @hookimpl
    def sph_forces(self, acc):
        acc += self.g

    @hookimpl
    def sph_diagnostics(self, state):
        nf = state.n_fluid
        m = state.rho[:nf] * state.vol[:nf]
        return {"gravitational_energy": (float(-(m * (state.x[:nf] @ self.g)).sum()),
                                         extensive_unit("J", state.dim),
                                         "potential energy in the body force, -sum m g.x")}

    @hookimpl
    def sph_dt_limit(self):
        gn = float(np.hypot(*self.g)) if self.g.shape[0] == 2 else float(np.sqrt(self.g @ self.g))
        if gn == 0.0:
            return None
        return 0.25 * math.sqrt(self._h / gn), "gravity (0.25 sqrt(h/|g|))"
