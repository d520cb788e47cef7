"""``paper``: Almasi et al. (2019), eq. 18-23, as printed.

One step from ``x^n, v^n``:

* eq. 18 ``x* = x^n + dt v^n + dr^n`` with the shifting displacement ``dr`` from ``x^n``;
* eq. 19 ``v* = v^n + dt RHS / rho_i``: every force in ``sph_forces``, surface tension as
  the CSF force ``gamma kappa grad C`` divided by the particle's own density (no balanced
  form, no Brackbill density scaling);
* eq. 20 ``psi* = psi^n - dt psi^n div v*``, the divergence by the corrected gradient
  (eq. 7) over all neighbours at ``x^n``; the intermediate volumes are ``1/psi*`` and the
  intermediate density, for particles of fixed mass, ``rho* = rho psi* / psi^n``;
* eq. 21 ``(1/rho*_i) lap p = div v* / dt`` at ``x*`` with the scalar Laplacian of eq. 9,
  ``lap p_i = 8 / (2 + tr a_i) sum_j V_j (p_i - p_j) F_ij``, and per-particle
  coefficients: row ``i`` carries ``1 / rho*_i`` and ``8 / (2 + tr a_i)`` of its own, so
  the matrix is not symmetric (it is a symmetric matrix with its rows scaled) and is
  solved by BiCGSTAB with the AMG V-cycle as preconditioner;
* eq. 22, read as the velocity update (the printed left side carries a stray
  divergence): ``v^{n+1} = v* - dt grad p / rho*_i``, corrected gradient (eq. 7);
* eq. 23 ``x^{n+1} = x^n + dt (v^n + v^{n+1}) / 2 + dr^n``.

No acceleration cap, no volume relaxation (a scene's relaxation is not applied; the
history says so). Where the paper is silent the framework's choices stand, the same for
every scheme: walls drop out of the pressure equation (homogeneous Neumann in flux form)
and enter the divergence of its right-hand side in flux form with their prescribed
velocity (:func:`~sphframe.poisson.flux_divergence`), the pressure gauge is
``Scene.pressure_reference``, and the time step is the minimum of the CFL limit and the
plugins' limits.
"""

from __future__ import annotations

import logging

import numpy as np

from .. import operators as op
from ..poisson import AMGSolver, assemble, flux_divergence, row_pair_values, scale_rows
from .base import Scheme, Stopwatch

log = logging.getLogger("sphframe")


class PaperScheme(Scheme):
    """The paper's predictor-corrector (eq. 18-23), per-particle coefficients, BiCGSTAB."""

    name = "paper"
    description = ("eq. 18-23 of Almasi et al. (2019) as printed: CSF force / rho_i, eq. 20 "
                   "density, eq. 9 Laplacian, per-particle PPE coefficients (BiCGSTAB)")
    balanced_forces = False
    own_density_forces = True
    requires = ("correction_fluid", "correction_all", "moment_trace")

    def attach(self, model):
        super().attach(model)
        nf = self.state.n_fluid
        self._vold = np.zeros((nf, self.state.dim))
        self._xold = np.zeros((nf, self.state.dim))
        self._div = np.zeros(nf)
        self._grad = np.zeros((nf, self.state.dim, self.state.dim))
        self._rho_star = np.zeros(nf)
        self._row = np.zeros(nf)
        self._ap = np.zeros((nf, self.state.dim))
        self._ones = np.empty(0)
        self._pair = np.empty(0)
        self.ppe = AMGSolver("pressure", rtol=self.scene.meta.get("ppe_rtol", 1e-8),
                             method="bicgstab")
        self.solvers = [self.ppe]
        sc = self.scene
        if sc.volume_relaxation > 0.0 or sc.volume_relaxation_time is not None:
            log.warning("scheme 'paper': the scene's volume relaxation is not applied (eq. "
                        "18-23 have none)")

    def params(self):
        sc = self.scene
        relax = sc.volume_relaxation > 0.0 or sc.volume_relaxation_time is not None
        return {"pressure_solver": "bicgstab",
                "volume_relaxation": "not applied (eq. 18-23 have none)" if relax else "off"}

    def _pairs(self, nb):
        if self._ones.shape[0] < nb.n_pairs:
            self._ones = op.pair_buffer(None, nb)
            self._ones.fill(1.0)
            self._pair = op.pair_buffer(None, nb)
        return self._ones[: nb.n_pairs], self._pair[: nb.n_pairs]

    def step(self, t_stop=None) -> None:
        m = self.model
        st = self.state
        hook = self.hook
        nf = st.n_fluid
        nb = self.begin_step()                      # x^n: psi^n, V = 1/psi^n, a_i
        sw = Stopwatch(self.timers)
        acc = self.evaluate_forces(nb, sw)
        dt, reason, _ = self.choose_step(acc, t_stop, nb)
        st.dt, st.dt_reason = dt, reason
        v, x = st.v, st.x
        self._vold[:] = v[:nf]
        self._xold[:] = x[:nf]
        # eq. 18's dr^n, from x^n and v^n
        dr = st.dr[:nf]
        dr[:] = 0.0
        hook.sph_displacement(state=st, nbrs=nb, dt=dt, dr=dr)
        # eq. 19
        v[:nf] += dt * acc
        # eq. 20 at x^n, corrected divergence over all neighbours
        op.gradient(st, nb, v, self._grad, over="all")
        div = self._grad[:, 0, 0] + self._grad[:, 1, 1]
        if st.dim == 3:
            div += self._grad[:, 2, 2]
        shrink = 1.0 - dt * div
        psi_star = m.psi * shrink
        np.multiply(st.rho[:nf], shrink, out=self._rho_star)
        # eq. 18
        x[:nf] = self._xold + dt * self._vold + dr
        m.space.wrap(x[:nf])
        sw.lap("predictor")
        st.vol[:nf] = 1.0 / psi_star
        nb = m.geometry(volumes=False)              # x* with the volumes of eq. 20
        sw.lap()
        # eq. 21: row i of -V L2 (symmetric, L2 = 2 sum V F (p_i - p_j)) times
        # 2d / ((d + tr a_i) rho*_i) is -V_i (1/rho*_i) (eq. 9 Laplacian)_i (eq. 9's
        # 4d / (d + tr a) over the pair form's 2; 4 / (2 + tr a) in 2D: pairs.row_factor)
        ones, pair = self._pairs(nb)
        flux_divergence(nb.offsets, nb.j, nb.rx, nb.ry, nb.rz, nb.f, st.vol, v, nf,
                        *self.velocity_walls(), self._vold, self._div)
        a, _ = assemble(nb, st.vol, None, nf, pin=0, pair_coef=ones)
        row = self._row
        np.multiply(st.dim + st.quantity("moment_trace"), self._rho_star, out=row)
        np.divide(2.0 * st.dim, row, out=row)
        scale_rows(a.indptr, a.data, row)
        rhs = -st.vol[:nf] * self._div / dt
        sw.lap("ppe_assemble")
        # the operator's left null vector is 1/row: the right-hand side is projected on it
        p = self.ppe.solve(a, rhs, x0=st.p[:nf] - st.p[0], pin=0, null=1.0 / row)
        st.p[:nf] = p - self.gauge(p)
        sw.lap("ppe_solve")
        # eq. 22 with the per-particle 1/rho*_i
        row_pair_values(nb.offsets, 1.0 / self._rho_star, pair)
        if "projection_coefficients" in m.requested:
            st._quantities["projection_coefficients"] = pair
        op.gradient(st, nb, st.p, self._ap, weights=pair, sign=-1.0)
        v[:nf] += dt * self._ap
        # eq. 23
        x[:nf] = self._xold + 0.5 * dt * (self._vold + v[:nf]) + dr
        m.space.wrap(x[:nf])
        st.t += dt
        st.step += 1
        hook.sph_after_step(state=st, nbrs=nb)
        sw.lap("update")
