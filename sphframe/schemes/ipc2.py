"""``ipc2``: a kick-drift-kick (velocity Verlet) projection with second-order time
structure and one geometry per step.

The Lagrangian equations ``dx/dt = v``, ``dv/dt = a(x, v) - grad p / rho`` with
``div v = 0`` on the moving particles are advanced by the trapezoidal rule in velocity and
the midpoint velocity in position, with the pressure as the Lagrange multiplier of the
constraint at the end of the step:

1. kick: ``v^{n+1/2} = v^n + dt/2 F^n``, with ``F^n = a^n - grad p~^n / rho + a_bal^n``
   the total acceleration of the end of the last step (the scheme's state, saved in the
   history as ``total_acceleration``; ``p~`` is the filtered pressure, below);
2. drift: ``x^{n+1} = x^n + dt v^{n+1/2} + dr``, with the shifting displacement ``dr``
   (and the volume relaxation's, computed at ``x^n`` with the last projection's matrix);
3. the geometry (neighbours, volumes, correction tensors) at ``x^{n+1}``, the only one of
   the step, which the next step and the diagnostics reuse;
4. forces ``a^{n+1}`` at ``x^{n+1}`` with the extrapolated velocity ``v^n + dt F^n``
   (second-order accurate; the viscous term's amplification factor is then Heun's,
   stable to ``|lambda dt| <= 2`` like Euler's);
5. kick and projection: ``v* = v^{n+1/2} + dt/2 a^{n+1}``, ``L p^{n+1} = div v* / (dt/2)``,
   ``v^{n+1} = v* - dt/2 grad p^{n+1} / rho`` (plus the balanced forces in the same
   half-step form).

The old pressure enters through ``F^n`` and the projection adds the new one with the half
step, so the pressure impulse of a step is the trapezoidal ``dt/2 (grad p^n + grad
p^{n+1})``: the structure of the second-order pressure-correction scheme of van Kan
(1986, SIAM J. Sci. Stat. Comput. 7, 870), reviewed by Guermond, Minev & Shen (2006,
Comput. Methods Appl. Mech. Engrg. 195, 6011), by which Trask et al. (2015, Comput.
Methods Appl. Mech. Engrg. 289, 155) reach second order with SPH. The rotational
correction (``p += -nu div v~``, Timmermans et al. 1996) removes the splitting error of
an implicit viscous predictor; the viscous force here is explicit, so there is none.

Measured order: first, like ``balanced``, with a third of its error constant (Taylor-Green
nx = 30 without shifting, t = 0.05, dt = 0.005 ... 0.000625). The SPH projection is
approximate: the pressure equation's Laplacian ``L`` is not the divergence of the
corrected gradient ``D G``, so each projection leaves in the velocity a part
``~ tau grad L^-1 (L - D G) p`` of order ``dt`` that moves the particles by ``dt^2`` per
step. Projecting only the increment ``p^{n+1} - p^n`` (van Kan's form proper) makes that
part second order, but then the pressure drifts, step by step, towards the solution of
``D G p = div v*``, whose near-null modes the increments never damp (measured: velocity
differences that stop converging at 4e-4); a second projection pass shrinks the
leftover fivefold at the price of a solve and the same drift. Second order needs an exact
projection (``L = D G``), which this operator set does not have.

Pressure filter: the constraint fixes ``p^{n+1} + p^n``, so the trapezoidal rule carries
a period-2 pressure mode. Reused as is in the next kick it is neutral in theory and grew
in practice (Taylor-Green nx = 30: the pressure range alternated by 30 % from step 10 on
and shifting hit its cap each step); the kick uses
``p~ = 3/4 p^{n+1} + 1/2 p^n - 1/4 p^{n-1}``, which cancels the mode, is exact for a
pressure linear in time and damps the mode by 0.91 per step.

Shifting: its displacement per step is ``u_s dt``; taken at ``x^n`` alone it is Euler's
rule for that term of the position equation. It is advanced by Adams-Bashforth 2,
``dr = dt (u_s^n + dt / (2 dt_prev) (u_s^n - u_s^{n-1}))`` with the last step's ``u_s`` in
the history (``shift_velocity``), except where ``u_s`` reversed since the last step (a
particle pushed back and forth at the shifting cap, where the extrapolation doubles the
swing: Taylor-Green nx = 30 at CFL 0.25 reached 40 % of dx per step; the L1 error peaked
at 4.9 % near t = 0.3 and ended at 1.2 % at t = 0.5, with the limiter 1.9 % and 0.7 %).
``shift_limiter = "midpoint"`` replaces the extrapolation by the explicit midpoint rule: the
law evaluated a second time at the half-step positions (:meth:`IPC2Scheme._midpoint_shift`),
second order and stable to Euler's step; it is for smooth laws (``Shifting(taper=True)``)
and step studies, and not the default (README, "Shifting that keeps the order").

Start: the analytic initial velocity is not discretely divergence-free; it is first
projected at ``x^0``, then ``F^0`` is the total acceleration of a half step from ``x^0``
(forces at ``x^0``, projection at ``x^0 + dt/2 v^0``), which carries the pressure of the
motion (for Taylor-Green vortices all of it) to first order in ``dt``.

Multi-phase: the pair coefficients (path-averaged density, corrector cap) and the
balanced forces are those of :mod:`sphframe.schemes.balanced`.
"""

from __future__ import annotations

import copy

import numba as nb
import numpy as np

from .. import operators as op
from ..poisson import assemble, flux_divergence
from ..state import DIM, FieldSpec
from .balanced import BalancedScheme
from .base import Stopwatch

TOTAL_ACCELERATION = FieldSpec(
    "total_acceleration", (DIM,), units="m s-2", saved=True, owner="ipc2",
    long_name="total acceleration at the end of the last step (forces and filtered pressure)")
SHIFT_VELOCITY = FieldSpec(
    "shift_velocity", (DIM,), units="m s-1", saved=True, owner="ipc2",
    long_name="shifting displacement per unit time of the last step")
PRESSURE_1 = FieldSpec("pressure_1", (), units="Pa", saved=True, owner="ipc2",
                       long_name="pressure one step back")
PRESSURE_2 = FieldSpec("pressure_2", (), units="Pa", saved=True, owner="ipc2",
                       long_name="pressure two steps back")

#: how the shift is advanced: the limiters of its Adams-Bashforth correction (see
#: :func:`ab2_shift`), or ``"midpoint"``, the explicit midpoint rule (see
#: :meth:`IPC2Scheme._midpoint_shift`)
SHIFT_LIMITERS = ("switch", "smooth", "none", "midpoint")
MIDPOINT = SHIFT_LIMITERS.index("midpoint")

#: weights of the pressure filter on (p^n, p^{n-1}, p^{n-2}): they sum to one, cancel a
#: period-2 oscillation and are exact for a pressure linear in time
FILTER = (0.75, 0.5, -0.25)


@nb.njit(cache=True)
def ab2_shift(dr, dt, u_prev, c, mode=0):
    """Shifting displacement ``dr`` (the rate ``u = dr / dt`` at ``x^n``) advanced by
    Adams-Bashforth 2, ``dr += c (u - u_prev)`` with ``c = dt^2 / (2 dt_prev)``, limited
    where the rate turned since the last step (a particle the shifting pushes back and
    forth, where the extrapolation would double the swing: AB2 is stable on a decay
    only for half the step Euler's rule takes). ``mode`` 0 (:data:`SHIFT_LIMITERS`
    ``"switch"``): where the rate reversed (``u . u_prev <= 0``) the Euler displacement
    stays. 1 (``"smooth"``): the correction is weighted by ``((1 + cos) / 2)^2``, ``cos`` the
    angle between ``u`` and ``u_prev``; a rate that turns smoothly in time has
    ``cos = 1 - O(dt^2)``, and a reversed one gets Euler's rule. 2 (``"none"``): plain AB2.
    Leaves ``u`` in ``u_prev``."""
    dim = dr.shape[1]
    for i in range(dr.shape[0]):
        dot = 0.0
        uu = 0.0
        pp = 0.0
        for k in range(dim):
            u = dr[i, k] / dt
            dot += u * u_prev[i, k]
            uu += u * u
            pp += u_prev[i, k] * u_prev[i, k]
        if mode == 2:
            w = 1.0 if c > 0.0 else 0.0
        elif mode == 1:
            w = 1.0
            if uu > 0.0 and pp > 0.0:
                w = 0.5 * (1.0 + dot / np.sqrt(uu * pp))
                w *= w
            w = w if c > 0.0 else 0.0
        else:
            w = 1.0 if c > 0.0 and dot > 0.0 else 0.0
        for k in range(dim):
            u = dr[i, k] / dt
            if w > 0.0:
                dr[i, k] += w * c * (u - u_prev[i, k])
            u_prev[i, k] = u


@nb.njit(cache=True, parallel=True)
def advance_pairs(offsets, j, rx, ry, rz, disp, ox, oy, oz):
    """The pair separations ``x_i - x_j`` after every particle moved by ``disp`` (n, dim;
    walls included), same pairs: ``o = r + disp_i - disp_j`` (``rz``/``oz``: ``NO_Z`` in
    2D)."""
    n = offsets.shape[0] - 1
    three = rz.ndim == 1
    for i in nb.prange(n):
        for k in range(offsets[i], offsets[i + 1]):
            jj = j[k]
            ox[k] = rx[k] + disp[i, 0] - disp[jj, 0]
            oy[k] = ry[k] + disp[i, 1] - disp[jj, 1]
            if three:
                oz[k] = rz[k] + disp[i, 2] - disp[jj, 2]


class IPC2Scheme(BalancedScheme):
    """Kick-drift-kick projection: trapezoidal velocity, midpoint-velocity drift."""

    name = "ipc2"
    description = ("kick-drift-kick projection (trapezoidal velocity, midpoint drift, "
                   "filtered pressure): one geometry and one pressure solve per step")
    #: the shift's AB2 limiter: "auto" (a smooth one when every displacement plugin is
    #: smooth, else the switch), or one of :data:`SHIFT_LIMITERS`; a subclass sets it
    #: (``benchmarks/exact_projection.py --shift-limiter``), "none" only for step studies,
    #: "midpoint" (no extrapolation: the midpoint rule) only with smooth displacements
    shift_limiter = "auto"

    def fields(self, scene):
        return [TOTAL_ACCELERATION, SHIFT_VELOCITY, PRESSURE_1, PRESSURE_2,
                *super().fields(scene)]

    def attach(self, model):
        super().attach(model)
        nf = self.state.n_fluid
        self._vhalf = np.zeros((nf, self.state.dim))
        self._pf = np.zeros(self.state.n)
        self._apf = np.zeros((nf, self.state.dim))
        self._kept = None           # (matrix, corrector pair coefficients) of the last solve
        self._mid_disp = self._mid_r = None     # buffers of the midpoint shift
        # the reversal limiter is a switch in time: made smooth when every displacement is
        # smooth in the positions (Shifting(taper=True)), where a switch would cost the order
        shifters = [model.pm.get_plugin(impl.plugin_name)
                    for impl in model.hook.sph_displacement.get_hookimpls()]
        smooth = bool(shifters) and all(getattr(p, "smooth_displacement", False)
                                        for p in shifters)
        limiter = self.shift_limiter
        if limiter == "auto":
            limiter = "smooth" if smooth else "switch"
        if limiter == "midpoint" and shifters and not smooth:
            # the second evaluation hands over pair vectors at the half step, not particles
            rough = [p.name for p in shifters if not getattr(p, "smooth_displacement", False)]
            raise ValueError(f"ipc2: shift_limiter 'midpoint' needs displacement plugins "
                             f"with smooth_displacement (e.g. Shifting(taper=True)); "
                             f"{rough} are not")
        self._shift_mode = SHIFT_LIMITERS.index(limiter)

    def invalidate(self):
        self._kept = None
        super().invalidate()

    def params(self):
        return {**super().params(), "pressure_filter": list(FILTER)}

    # ---- the step ---------------------------------------------------------------------
    #: the viscous force of a step is evaluated with the velocity ``v^n + dt F^n`` and
    #: enters with ``a^n`` of the last step (trapezoidal): for ``dv/dt = lambda v`` the
    #: state ``(v, dt a)`` is multiplied by ``[[1 + z/2, (1 + z)/2], [z, z]]``, ``z =
    #: lambda dt``, whose eigenvalues reach modulus 1 at ``z = -1`` (``mu = -1``), half
    #: of Euler's ``z = -2`` (Couette nx = 20 at Euler's limit: 8 % error, at 0.8 of it
    #: 0.36 %)
    explicit_diffusion = 0.5

    def step(self, t_stop=None) -> None:
        m = self.model
        st = self.state
        hook = self.hook
        nf = st.n_fluid
        # the last projection's matrix is that of x^n unless the particles were re-sorted
        # or the state replaced since
        resort = st.step > 0 and st.step % m.resort_every == 0
        kept = self._kept if (m.fresh and not resort) else None
        nb = self.begin_step()                      # geometry at x^n
        sw = Stopwatch(self.timers)
        F = st["total_acceleration"][:nf]
        if st.step == 0:
            dt, reason = self._start(nb, t_stop, sw)
        else:
            dt, reason, _ = self.choose_step(F, t_stop, nb)
        dt_prev = st.dt
        st.dt, st.dt_reason = dt, reason
        v = st.v
        x = st.x
        # shifting at x^n, second order by Adams-Bashforth on its rate (or the midpoint rule)
        dr = st.dr[:nf]
        dr[:] = 0.0
        hook.sph_displacement(state=st, nbrs=nb, dt=dt, dr=dr)
        us_prev = st["shift_velocity"][:nf]
        if self._shift_mode == MIDPOINT:
            self._midpoint_shift(nb, dt, F, dr)
            np.multiply(dr, 1.0 / dt, out=us_prev)
        else:
            c = 0.5 * dt * dt / dt_prev if st.step > 0 and dt_prev > 0.0 else 0.0
            ab2_shift(dr, dt, us_prev, c, self._shift_mode)
        sw.lap("predictor")
        # volume relaxation from x^n, with the matrix of x^n
        beta = self.relaxation_fraction(dt, dt)
        if beta > 0.0:
            if kept is None:
                inv_rho = self.inverse_density_pairs(nb)
                a, _ = assemble(nb, st.vol, None, nf, pin=0, pair_coef=inv_rho)
                kept = (a, self.acceleration_pairs(nb, inv_rho).copy())
            dr += self.volume_displacement(nb, kept[0], kept[1], beta)
        sw.lap("volume_relaxation")
        # kick, drift
        vh = self._vhalf
        np.multiply(F, 0.5 * dt, out=vh)
        vh += v[:nf]
        self._vold[:] = v[:nf]
        x[:nf] += dt * vh + dr
        m.space.wrap(x[:nf])
        sw.lap("predictor")
        nb = m.geometry()                           # at x^{n+1}
        sw.lap()
        # forces at x^{n+1} with the extrapolated velocity v^n + dt F^n
        v[:nf] = self._vold + dt * F
        acc = self.evaluate_forces(nb, sw)
        # kick and projection with the half step
        v[:nf] = vh + (0.5 * dt) * acc
        a, inv_acc = self._project(nb, 0.5 * dt, sw)
        F[:] = acc + self._filtered_pressure_acceleration(nb, inv_acc) + self._acc_bal
        if beta > 0.0:
            self._kept = (a, inv_acc.copy())
        st.t += dt
        st.step += 1
        hook.sph_after_step(state=st, nbrs=nb)
        m.fresh = True                              # the geometry is that of x^{n+1}
        sw.lap("update")

    def _midpoint_shift(self, nb, dt, F, dr):
        """The shift of the explicit midpoint rule: ``dr`` (Euler's, from ``x^n`` and
        ``v^n``) is replaced by the displacement at ``x^n + dt/2 (v^{n+1/2} + dr / dt)``
        with the velocity ``v^{n+1/2} = v^n + dt/2 F^n``. Second order like Adams-Bashforth
        2, but stable on a decay up to Euler's step (``1 + z + z^2/2``), where AB2 is
        stable only to half of it. The second evaluation moves the pair vectors, not the
        particles: the hook gets the same pairs with ``x_i - x_j`` at the half-step
        positions, which is all a smooth displacement plugin reads (its kernel values
        ``w``, ``f`` stay those of ``x^n``); a pair that enters the support in the half
        step is missed, at a weight of the taper's ``O(dt^2)``."""
        st = self.state
        nf = st.n_fluid
        if self._mid_disp is None or self._mid_disp.shape[0] != st.n:
            self._mid_disp = np.zeros((st.n, st.dim))
        disp = self._mid_disp
        np.multiply(st.v[nf:], 0.5 * dt, out=disp[nf:])    # walls move with their velocity
        vh = self._vhalf
        np.multiply(F, 0.5 * dt, out=vh)
        vh += st.v[:nf]
        # disp = dt/2 vh + dr/2, in place (no temporaries in the step)
        d = disp[:nf]
        np.multiply(vh, dt, out=d)
        d += dr
        d *= 0.5
        npair = nb.rx.shape[0]
        if self._mid_r is None or self._mid_r[0].shape[0] < npair:
            self._mid_r = [np.empty(npair + npair // 4) for _ in range(st.dim)]
        ox, oy = self._mid_r[0][:npair], self._mid_r[1][:npair]
        oz = self._mid_r[2][:npair] if st.dim == 3 else nb.rz
        advance_pairs(nb.offsets, nb.j, nb.rx, nb.ry, nb.rz, disp, ox, oy, oz)
        mid = copy.copy(nb)
        mid.rx, mid.ry, mid.rz = ox, oy, oz
        v_n = self._vold
        v_n[:] = st.v[:nf]
        st.v[:nf] = vh
        dr[:] = 0.0
        try:
            self.hook.sph_displacement(state=st, nbrs=mid, dt=dt, dr=dr)
        finally:
            st.v[:nf] = v_n

    def _project(self, nb, tau, sw):
        """Make ``state.v`` divergence-free at the current positions with the step
        ``tau``: solve for ``state.p``, leave ``-grad p / rho`` in ``self._ap`` and the
        balanced forces in ``self._acc_bal``, and add ``tau`` times both to ``v``.
        Returns the matrix and the corrector's pair coefficients (a reused buffer)."""
        st = self.state
        nf = st.n_fluid
        a, inv_acc = self.solve_pressure(nb, tau, sw)
        op.gradient(st, nb, st.p, self._ap, weights=inv_acc, sign=-1.0)
        st.v[:nf] += tau * (self._ap + self._acc_bal)
        return a, inv_acc

    def _filtered_pressure_acceleration(self, nb, inv_acc):
        """``-grad p~ / rho`` at the current positions for the next kick, with ``p~`` the
        filtered pressure (:data:`FILTER`); shifts the pressure history by one step.

        The pressure the projection returns carries the trapezoidal rule's period-2 mode
        (``p^{n+1} + p^n`` is what the constraint fixes): reused unfiltered in the next
        kick it is neutral in theory and grows slowly in practice (the SPH projection is
        approximate): at Taylor-Green nx = 30 the pressure range alternated by 30 % from
        step 10 on and shifting hit its cap at every step. Filtered, the mode decays by
        0.91 per step and the kick stays second order."""
        st = self.state
        nf = st.n_fluid
        p1, p2 = st["pressure_1"], st["pressure_2"]
        pf = self._pf
        w0, w1, w2 = FILTER
        pf[:nf] = w0 * st.p[:nf] + w1 * p1[:nf] + w2 * p2[:nf]
        p2[:nf] = p1[:nf]
        p1[:nf] = st.p[:nf]
        return op.gradient(st, nb, pf, self._apf, weights=inv_acc, sign=-1.0)

    def _start(self, nb, t_stop, sw):
        """``F^0``, the pressure history and the first step's ``dt`` (see the module
        docstring); leaves the geometry at ``x^0``."""
        m = self.model
        st = self.state
        nf = st.n_fluid
        acc = self.evaluate_forces(nb, sw)
        dt, reason, _ = self.choose_step(acc, t_stop, nb)
        a0 = acc.copy()
        # the initial velocity, discretely divergence-free at x^0 (no balanced force:
        # it is a projection of the given field, not a time step)
        inv_rho = self.inverse_density_pairs(nb)
        a, _ = assemble(nb, st.vol, None, nf, pin=0, pair_coef=inv_rho)
        flux_divergence(nb.offsets, nb.j, nb.rx, nb.ry, nb.rz, nb.f, st.vol, st.v, nf,
                        *self.velocity_walls(), st.v[:nf], self._div)
        q = self.ppe.solve(a, -st.vol[:nf] * self._div, pin=0)
        op.gradient(st, nb, q, self._ap, weights=self.acceleration_pairs(nb, inv_rho),
                    sign=-1.0)
        st.v[:nf] += self._ap
        # a half step: forces at x^0, projection at x^0 + dt/2 v^0
        x0 = st.x[:nf].copy()
        v0 = st.v[:nf].copy()
        st.x[:nf] += 0.5 * dt * v0
        m.space.wrap(st.x[:nf])
        nb1 = m.geometry()
        self._vold[:] = v0                      # the half step's start
        st.v[:nf] = v0 + 0.5 * dt * a0
        self._project(nb1, 0.5 * dt, sw)
        st["total_acceleration"][:nf] = a0 + self._ap + self._acc_bal
        st["pressure_1"][:nf] = st.p[:nf]
        st["pressure_2"][:nf] = st.p[:nf]
        st.x[:nf] = x0
        st.v[:nf] = v0
        st.acc[:nf] = a0
        m.geometry()
        return dt, reason
