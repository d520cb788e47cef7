"""A complete third-party sphframe plugin: a harmonic trap, ``a = -k (x - center)``.

Installed with this package it is found through the entry point ``trap`` of the group
``sphframe.plugins``: ``Scene(physics=["trap"])`` or ``Scene(physics=[Trap(k=4.0)])``.
It declares its own saved field (the distance to the centre), a time-step limit (a tenth
of the trap's oscillation period) and a diagnostic (the trap's potential energy).
"""

from __future__ import annotations

import math

import numpy as np

from sphframe import FieldSpec, Plugin, hookimpl


class Trap(Plugin):
    """Body force ``-k (x - center)`` per unit mass; ``k`` in s-2 (> 0)."""

    name = "trap"

    def __init__(self, k=1.0, center=(0.5, 0.5)):
        if not (isinstance(k, (int, float)) and math.isfinite(k) and k > 0):
            raise ValueError(f"trap: k must be a positive number (s-2), got {k!r}")
        self.k = float(k)
        self.center = np.asarray(center, dtype=float)

    def params(self):
        return {"k": self.k, "center": self.center.tolist(), "units": "s-2"}

    @hookimpl
    def sph_declare_fields(self, scene):
        return [FieldSpec("trap_distance", (), units="m", long_name="distance to the trap",
                          saved=True, owner=self.name)]

    @hookimpl
    def sph_forces(self, state, acc):
        nf = state.n_fluid
        d = state.x[:nf] - self.center
        state["trap_distance"][:nf] = np.hypot(d[:, 0], d[:, 1])
        acc -= self.k * d

    @hookimpl
    def sph_dt_limit(self):
        return 0.1 * 2 * math.pi / math.sqrt(self.k), "trap (a tenth of its period)"

    @hookimpl
    def sph_diagnostics(self, state):
        nf = state.n_fluid
        mass = state.rho[:nf] * state.vol[:nf]
        r = state["trap_distance"][:nf]
        return {"trap_energy": (0.5 * self.k * float((mass * r * r).sum()), "J m-1",
                                "potential energy in the trap")}
