"""``viscosity``: Newtonian viscous force ``div(mu (grad v + grad v^T))`` for
incompressible flow, i.e. ``mu lap v``, with harmonic averaging of ``mu`` across interfaces.

The ``mu_ij``-weighted Laplacian of the velocity (:func:`sphframe.operators.laplacian`
with the row factor ``4 / tr a_i``, not eq. 8/9's ``8 / (2 + tr a_i)``, its first-order
expansion about ``tr a = 2``: ``4 / tr a`` makes the operator exact for ``|x|^2`` on any
neighbourhood and removes the 0.5 % bias eq. 9 keeps on a lattice, where ``tr a = 1.98``,
which set a floor under the Poiseuille and Couette errors). At a wall the velocity's
condition (stated by the wall plugin: no-slip or free-slip, the wall's velocity) enters
by the mirror through the wall plane, exact for a linear profile.

Where the viscosity varies, the rest of the stress, ``(grad v)^T . grad mu``, takes
``grad mu`` from the pair viscosities of the Laplacian, ``2 B_i sum_j V_j (mu_ij - mu_i)
F_ij r_ij`` (the corrected gradient with pair weights ``2 mu_i / (mu_i + mu_j)``): across
an interface its integral is still the jump of ``mu``, but it lies on the viscous side,
where the plain gradient put half of it on the side of the other fluid, whose own ``mu /
rho`` is then exceeded by ``mu_heavy / rho_light`` (at rho 1000 / 1 and mu 10 / 0.1 that
made the explicit step unstable at 25 times the viscous limit of the light fluid).

Time-step limit: ``1 / max_i d_i`` with ``d_i`` the diagonal of the viscous Laplacian
at particle ``i`` (:func:`sphframe.operators.laplacian_rate`: ``(4 / tr a_i) / rho_i
sum_j V_j mu_ij |F_ij|``, wall mirrors included). The off-diagonal entries of a row sum to
at most its diagonal, so by Gershgorin's theorem a forward-Euler viscous step is stable
below it on any particle distribution, with each particle's own ``rho_i`` and the pairs'
harmonic ``mu_ij``; on a lattice it is ``0.208 h^2 rho / mu``, against the lattice's true
limit ``0.348 h^2 rho / mu`` and Morris et al.'s (1997) ``0.125 h^2 rho / mu``, which this
plugin applied to ``min(rho) / max(mu)`` over all fluids (issue 17): at rho 1000 / 1, mu
10 / 0.1 the step at dx = 1/40 is 2e-3 s instead of 2e-5 s. It is computed when the
step is chosen, at the positions of the last force evaluation, and scaled by the
scheme's ``explicit_diffusion`` (0.5 for ``ipc2``, whose viscous update is stable to half
of Euler's ``dt |lambda|``).

Energy budget: each step adds ``-dt m_i a_i . (v_i + v_i') / 2`` (the work of the viscous
acceleration ``a_i`` at the mean of the velocity it was computed from and the velocity
after the step, ``m_i = rho_i V_i``) to the particle's
``viscous_loss`` (J m-1 in 2D, J in 3D; saved, so a restart continues the sum); the diagnostic
``viscous_dissipation`` is their total. With walls at rest that is the energy the viscous
force has dissipated; a moving wall's work on the fluid is counted in it with a minus sign.
"""

from __future__ import annotations

import numpy as np

from sphframe import operators as op
from sphframe.hookspecs import hookimpl
from sphframe.plugin import Plugin, extensive_unit
from sphframe.scene import check_flag
from sphframe.state import FieldSpec

from ._viscosity_kernels import series_weights, transpose_stress


def _geometry_key(nbrs):
    """What identifies the lists' current geometry: each refresh counts one update."""
    return (id(nbrs), nbrs.n_updates)


class Viscosity(Plugin):
    """Viscous stresses with each fluid's ``mu``.

    ``full_stress`` (default True): where the viscosity varies (an interface between fluids
    of different ``mu``) add ``(grad v)^T . grad mu``, the rest of
    ``div(mu (grad v + grad v^T))`` (paper eq. 11); False keeps ``div(mu grad v)`` only.
    """

    name = "viscosity"
    dimensions = (2, 3)

    def __init__(self, full_stress=True):
        self.full_stress = check_flag("viscosity", "full_stress", full_stress)
        self.requires = ("moment_trace",) + (("correction_fluid",) if self.full_stress
                                             else ())

    def params(self):
        return {"full_stress": self.full_stress}

    @hookimpl
    def sph_validate(self, scene):
        if all(f.mu == 0.0 for f in scene.fluids):
            raise ValueError("viscosity: every fluid has mu = 0; give Fluid(mu=...) > 0 or "
                             "drop the 'viscosity' plugin")

    @hookimpl
    def sph_declare_fields(self, scene):
        return [FieldSpec("mu", (), units="Pa s", long_name="dynamic viscosity",
                          owner=self.name),
                FieldSpec("viscous_loss", (), units=extensive_unit("J", scene.dim), saved=True,
                          long_name="energy the viscous force has taken from the particle "
                                    "since the start", owner=self.name)]

    @hookimpl
    def sph_configure(self, scene, state, scheme):
        mu = state["mu"]
        nf = state.n_fluid
        for k, fl in enumerate(scene.fluids):
            mu[:nf][state.phase[:nf] == k] = fl.mu
        self._varying = len({f.mu for f in scene.fluids}) > 1
        self._stability = float(getattr(scheme, "explicit_diffusion", 1.0))
        self._rate = np.zeros(nf)
        #: the geometry ``_rate`` was computed on (None: none yet)
        self._rate_key = None
        self._w_mu = np.empty(0)
        dim = state.dim
        self._acc = np.zeros((nf, dim))
        self._acc_t = np.zeros((nf, dim))
        self._grad_v = np.zeros((nf, dim, dim))
        self._grad_mu = np.zeros((nf, dim))
        self._v_seen = np.zeros((nf, dim))
        self._power = np.zeros(nf)
        # the velocity's wall condition (None without walls)
        self._bc = state.boundary("v")

    @hookimpl
    def sph_forces(self, state, nbrs, acc):
        nf = state.n_fluid
        mu = state["mu"]
        # mu_ij (harmonic) taken in the pass, and the time-step limit's stiffness from the
        # same pass (sph_dt_limit reads it while the lists are these)
        own = op.laplacian(state, nbrs, state.v, self._acc, values=mu, mean="harmonic",
                           bc=self._bc, divide=state.rho, rate=self._rate)
        self._rate_key = _geometry_key(nbrs)
        acc += own
        if self.full_stress and self._varying:
            # its own buffer too, added after the first part as it always was
            gv = op.gradient(state, nbrs, state.v, self._grad_v)
            self._w_mu = op.pair_buffer(self._w_mu, nbrs)
            series_weights(nbrs.offsets, nbrs.j, mu, nf, self._w_mu)
            gm = op.gradient(state, nbrs, mu, self._grad_mu, weights=self._w_mu[:nbrs.n_pairs])
            t = self._acc_t
            transpose_stress(gv, gm, state.rho, t)
            acc += t
            own += t
        self._v_seen[:] = state.v[:nf]              # booked after the step

    @hookimpl
    def sph_after_step(self, state):
        nf = state.n_fluid
        # the work of the acceleration over the step at the mean of the velocity it saw
        # and the velocity after the step (exact for a kick of a^n on v^n)
        vm = self._v_seen
        vm += state.v[:nf]
        vm *= 0.5
        p = self._power
        np.multiply(self._acc[:, 0], vm[:, 0], out=p)
        for k in range(1, state.dim):
            p += self._acc[:, k] * vm[:, k]
        p *= state.rho[:nf] * state.vol[:nf]
        state["viscous_loss"][:nf] -= state.dt * p

    @hookimpl
    def sph_diagnostics(self, state):
        return {"viscous_dissipation": (
            float(state["viscous_loss"][: state.n_fluid].sum()), extensive_unit("J", state.dim),
            "energy dissipated by the viscous force since the start (minus moving walls' "
            "work)")}

    @hookimpl
    def sph_dt_limit(self, state, nbrs):
        # at the positions the step is chosen at (the forces' own after a force
        # evaluation; after a restart, before one, the same positions' lists)
        key = _geometry_key(nbrs)
        rate = self._rate
        if self._rate_key != key:                   # else the forces' own, same lists
            # mu itself, as the forces take it (free-slip walls' images need mu_i)
            op.laplacian_rate(state, nbrs, rate, values=state["mu"], mean="harmonic",
                              bc=self._bc, divide=state.rho)
            self._rate_key = key
        rmax = float(rate.max()) if state.n_fluid else 0.0
        if not rmax > 0.0:
            return None
        return (self._stability / rmax,
                "viscosity (1 / max of the viscous Laplacian's diagonal)",
                "the viscous limit dominates; a lower viscosity or coarser dx relaxes it")
