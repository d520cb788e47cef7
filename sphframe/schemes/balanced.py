"""``balanced``: the projection step sphframe has always run (paper eq. 18-23 with a
balanced-force pressure equation).

One step (neighbour lists at ``x^n`` and at ``x*``, from one Verlet candidate list):

1. neighbours, number density ``psi`` and volumes ``V = 1/psi``, correction tensors;
2. plugins' auxiliary fields, then forces into ``acc`` (accelerations);
3. ``dt`` from CFL and the plugins' limits; predictor ``v* = v^n + dt acc`` (eq. 19);
4. pressure Poisson equation ``div(grad p / rho) = div v* / dt`` (eq. 21), symmetric
   M-matrix, AMG-preconditioned CG, warm-started; the plugins' interfacial potentials
   (``sph_interfacial_potentials``: surface tension) add their source here, applied with
   the pressure's own operators (:meth:`Scheme.interfacial_forces`);
5. corrector ``v^{n+1} = v* - dt grad p / rho`` (eq. 22) plus the balanced forces;
6. ``x^{n+1} = x^n + dt (v^n + v^{n+1})/2 + dr + dr_vol`` with shifting ``dr`` (eq. 18,
   23) and, with ``Scene.volume_relaxation_time`` (or the older per-step
   ``Scene.volume_relaxation``), a displacement ``dr_vol`` that relaxes the number
   density back to the lattice value.

Across a density interface each pair uses the density averaged along its segment
(:func:`~sphframe.operators.pair_mean` with ``mean="path_inverse"``) in the pressure
equation; the
corrector caps that coefficient at ``1/rho_i`` across large density ratios
(:meth:`BalancedScheme.acceleration_pairs`).

Volume relaxation is a position correction solved with the pressure equation's matrix
(``L phi = beta (psi0 - psi) / psi``, ``dr_vol = -grad phi / rho``): it moves particles
by the fraction ``beta`` of their volume error per step and leaves pressure and velocity
alone; ``beta = 1 - exp(-dt / tau)`` with the scene's time constant ``tau``
(``volume_relaxation_time``), so the error decays at the same rate in physical time
whatever the step (the per-step ``volume_relaxation`` is ``beta`` itself, scaled down for
a step shortened to reach an output time). As a source ``beta (psi0 - psi) / (psi dt^2)``
of the pressure equation it would add a pressure
``~ rho beta dx^2 (psi0 - psi) / (psi dt^2)`` and a velocity ``~ beta dx / dt``; at a
density ratio the light phase's capillary and viscous limits shrink ``dt`` 6-600 fold
and that pressure, which scales with the heavy density, grows with ``1/dt^2`` (Laplace
drop, density ratio 10, nx = 40: the pressure scatter on the heavy side of the interface
is 0.11 Pa with it, 0.04 Pa without, as for equal densities).

The paper advances ``psi`` with eq. 20; here it is recomputed from positions each step,
which is the same quantity without accumulated drift.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from .. import operators as op
from ..poisson import AMGSolver, SolveFailed, assemble, cap_heavy_pairs, flux_divergence
from ..state import VOLUME_POTENTIAL
from .base import Scheme, Stopwatch

log = logging.getLogger("sphframe")


def viscous_numbers(state, dx):
    """Each fluid particle's viscous number ``nu dt / dx^2`` (``nu = mu / rho``, ``dt``
    the state's step) for the corrector cap's exemption
    (:meth:`BalancedScheme.cap_exemptions`); None without the viscosity plugin's ``mu``
    or before a step is chosen."""
    mu = state.arrays.get("mu")
    if mu is None or not state.dt > 0.0:
        return None
    nf = state.n_fluid
    return mu[:nf] / state.rho[:nf] * (state.dt / (dx * dx))


class BalancedScheme(Scheme):
    """First-order predictor-corrector projection with balanced forces (the default)."""

    name = "balanced"
    description = ("first-order projection: balanced-force pressure equation, path-averaged "
                   "interface density, corrector cap across density ratios > 10")

    def fields(self, scene):
        relax = scene.volume_relaxation > 0.0 or scene.volume_relaxation_time is not None
        return [VOLUME_POTENTIAL] if relax else []

    def attach(self, model):
        super().attach(model)
        st = self.state
        nf = st.n_fluid
        sc = self.scene
        #: pairs whose density ratio exceeds this get the corrector's coefficient capped
        #: at ``1/rho_i`` (:meth:`acceleration_pairs`): ``Scene.corrector_cap_ratio``,
        #: infinite (never capped) where that is None
        cap = sc.corrector_cap_ratio
        self.acceleration_cap_ratio = math.inf if cap is None else float(cap)
        rho = [f.rho for f in sc.fluids]
        #: whether any pair can be capped: fluids whose density ratio exceeds the cap's
        self._capping = max(rho) > self.acceleration_cap_ratio * min(rho)
        #: a heavy particle whose fluid's viscous number ``nu dt / dx^2`` reaches this in a
        #: step is not capped in it (``Scene.corrector_cap_viscous_number``; None: always
        #: capped): its viscosity damps the mode the cap removes (:meth:`acceleration_pairs`)
        self.cap_viscous_number = sc.corrector_cap_viscous_number
        self._exempt = np.zeros(0, dtype=np.uint8)
        self._beta = float(sc.volume_relaxation)
        self._tau = sc.volume_relaxation_time
        self._rho_s = st.rho.copy()
        self._pair_buf = None
        self._acc_buf = None
        self._vold = np.zeros((nf, st.dim))
        self._xold = np.zeros((nf, st.dim))
        self._div = np.zeros(nf)
        self._ap = np.zeros((nf, st.dim))
        self._acc_bal = np.zeros((nf, st.dim))
        self._dr_vol = np.zeros((nf, st.dim))
        #: the pressure matrix's buffers (poisson.assemble's ``work``)
        self._asm_work = {}
        #: scratch of the two-component (pressure, volume potential) gradient
        self._pair_fields = None
        self._pair_grad = None
        self._volume_solution = None
        self._dist = np.full(nf, np.inf)
        self.ppe = AMGSolver("pressure", rtol=sc.meta.get("ppe_rtol", 1e-8))
        self.volume_solver = AMGSolver("volume relaxation",
                                       rtol=sc.meta.get("volume_rtol", 1e-6))
        self.solvers = [self.ppe]
        #: steps whose volume-relaxation solve did not converge (relaxation skipped)
        self.relaxation_skipped = 0

    def params(self):
        sc = self.scene
        return {"volume_relaxation_time": sc.volume_relaxation_time,
                "volume_relaxation_per_step": sc.volume_relaxation,
                "acceleration_cap_ratio": (None if math.isinf(self.acceleration_cap_ratio)
                                           else self.acceleration_cap_ratio),
                "cap_viscous_number": self.cap_viscous_number}

    def diagnostics(self):
        out = super().diagnostics()
        if self._beta > 0.0 or self._tau is not None:
            out["volume_relaxation_skipped"] = float(self.relaxation_skipped)
        return out

    def step(self, t_stop=None) -> None:
        m = self.model
        st = self.state
        hook = self.hook
        nf = st.n_fluid
        nb = self.begin_step()
        sw = Stopwatch(self.timers)
        acc = self.evaluate_forces(nb, sw)
        dt, reason, dt_natural = self.choose_step(acc, t_stop, nb)
        st.dt, st.dt_reason = dt, reason
        v = st.v
        self._vold[:] = v[:nf]
        v[:nf] += dt * acc
        # shifting from the x^n distribution, then the intermediate positions (eq. 18)
        dr = st.dr[:nf]
        dr[:] = 0.0
        hook.sph_displacement(state=st, nbrs=nb, dt=dt, dr=dr)
        self._xold[:] = st.x[:nf]
        st.x[:nf] += dt * self._vold + dr
        m.space.wrap(st.x[:nf])
        sw.lap("predictor")                         # dt, v*, shifting, x*
        # pressure projection at x* (eq. 21-22)
        nb = m.geometry()
        sw.lap()
        beta = self.relaxation_fraction(dt, dt_natural)
        a, inv_acc = self.solve_pressure(nb, dt, sw, relax=beta)
        abal = self._acc_bal
        drv = None
        if beta > 0.0:
            # with the pressure's gradient from the same pass (booked to this phase)
            drv = self.volume_displacement(nb, a, inv_acc, beta, self._volume_solution,
                                           pressure_gradient=self._ap)
        sw.lap("volume_relaxation")
        if drv is None:
            op.gradient(st, nb, st.p, self._ap, weights=inv_acc, sign=-1.0)
        v[:nf] += dt * (self._ap + abal)
        # final positions (eq. 23)
        st.x[:nf] = self._xold + 0.5 * dt * (self._vold + v[:nf]) + dr
        if drv is not None:
            st.x[:nf] += drv
        m.space.wrap(st.x[:nf])
        st.t += dt
        st.step += 1
        hook.sph_after_step(state=st, nbrs=nb)
        sw.lap("update")

    def solve_pressure(self, nb, tau, sw, relax=0.0):
        """The pressure that makes ``state.v`` divergence-free at the positions of ``nb``
        over the step ``tau`` (``L p = div v / tau`` plus the balanced forces' source,
        whose accelerations it leaves in ``self._acc_bal``), into ``state.p``, gauged.
        With ``relax > 0`` the volume relaxation's potential for that fraction is solved
        with it, on the same matrix in the same CG run (:meth:`AMGSolver.solve_pair`), and
        left in ``self._volume_solution`` (or the :class:`SolveFailed` of its solve).
        Returns the matrix and the corrector's pair coefficients (a reused buffer)."""
        st = self.state
        nf = st.n_fluid
        flux_divergence(nb.offsets, nb.j, nb.rx, nb.ry, nb.rz, nb.f, st.vol, st.v, nf,
                        *self.velocity_walls(), self._vold, self._div)
        inv_rho = self.inverse_density_pairs(nb)
        # into the scheme's buffers: the matrix lives until the next step's assembly
        a, _ = assemble(nb, st.vol, None, nf, pin=0, pair_coef=inv_rho, work=self._asm_work)
        inv_acc = self.acceleration_pairs(nb, inv_rho)
        src = self._div / tau
        abal = self._acc_bal
        abal[:] = 0.0
        self.interfacial_forces(nb, inv_rho, inv_acc, src, abal)
        if "projection_coefficients" in self.model.requested:
            st._quantities["projection_coefficients"] = inv_rho
        rhs = -st.vol[:nf] * src
        sw.lap("ppe_assemble")
        if relax > 0.0:
            vs = self.volume_solver
            phi = st["volume_potential"]
            p, self._volume_solution = self.ppe.solve_pair(
                a, rhs, st.p[:nf] - st.p[0], vs, -st.vol[:nf] * self.volume_source(relax),
                phi[:nf] - phi[0], pin=0)
        else:
            p = self.ppe.solve(a, rhs, x0=st.p[:nf] - st.p[0], pin=0)
        st.p[:nf] = p - self.gauge(p)
        sw.lap("ppe_solve")
        return a, inv_acc

    # ---- the projection's coefficients ------------------------------------------------
    def inverse_density_pairs(self, nb):
        """Per-pair ``1/rho_ij`` for the projection (path average across interfaces)."""
        st = self.state
        out = self._pair_buf = op.pair_buffer(self._pair_buf, nb)
        if self.model.multi_density:
            op.shepard(st, nb, st.rho, self._rho_s)
            op.interface_distance(st, nb, st.rho, self._dist)
        return op.pair_mean(st, nb, st.rho, out, mean="path_inverse", distance=self._dist,
                            smooth=self._rho_s)

    def acceleration_pairs(self, nb, inv_rho):
        """Per-pair coefficients of the corrector: ``1/rho_ij``, capped at ``1/rho_i`` for a
        particle at least :attr:`acceleration_cap_ratio` times denser than its neighbour.

        The pressure equation keeps the path-averaged ``1/rho_ij`` (flux continuity across
        the interface). In the corrector it lets a heavy particle next to light ones
        respond to pressure as if it were light (at density ratio 1000 up to ~10 times its
        own ``1/rho``) while it carries its full mass and feels the viscosity with its own
        density; that projection is not energy-stable. A heavy drop at rest (gamma = 0,
        1e-3 m/s random start, ratio 1000) gains speed in the heavy row next to the
        interface, 3e-3 -> 6e-2 m/s in 10 ms, and the Laplace drop diverges by
        t ~ 0.02 s. Capped (no particle responds more than its own density allows) the
        light particles still see the path average, the heavy ones respond less than the
        pressure equation assumes and the leftover divergence goes over the next steps;
        the perturbation then decays. A cap of 2/rho_i is not enough (still grows).
        ``benchmarks/projection_stability.py`` measures it with one step per unknown:
        uncapped, the step's linear map at frozen positions and dt = 1e-7 s has a mode
        that grows by 8e-5 to 4.5e-4 a step (nx 20-40), 85-90 % of it on the first heavy
        layer and mostly radial; capped, none does. With the cap at ``C / rho_i`` (a
        scratch patch, not kept) C = 1.25 already grows at nx 30.

        With gravity as a body force the cap cost the exactness of layered hydrostatics
        (two layers of ratio 2 capped: 0.085 m/s spurious speed), hence it applies only
        where the pair's density ratio exceeds ``acceleration_cap_ratio`` (10: the
        Laplace drop at ratio 10 is stable without it). Gravity now enters as a potential
        applied with these same weights (:mod:`sphframe.plugins.gravity`), which the
        hydrostatic pressure cancels pair by pair, capped or not.
        """
        if not self._capping:
            return inv_rho
        self._acc_buf = op.pair_buffer(self._acc_buf, nb)
        out = self._acc_buf[: nb.n_pairs]
        cap_heavy_pairs(nb.offsets, nb.j, self.state.rho, inv_rho,
                        self.acceleration_cap_ratio, out, self.cap_exemptions())
        return out

    def cap_exemptions(self):
        """The fluid particles the cap spares in this step (a 0/1 array; empty: none): those
        whose viscous number ``nu dt / dx^2`` (``nu = mu / rho``, ``dt`` the step's) is at
        least :attr:`cap_viscous_number`.

        The cap removes a mode of the projection that grows by up to about 1e-3 a step on
        the first heavy layer (``benchmarks/projection_stability.py``). The heavy fluid's
        viscosity damps that layer's motion within the step by about ``nu dt / dx^2``, so
        where that is large enough the mode cannot grow and the path-averaged response,
        which carries a bubble's buoyant rise at the right speed, can stay. Measured with
        the step's map uncapped, at the scene's own first step (a light drop held by
        surface tension, density ratio 1000, its viscosity ratio swept): at ``nu dt /
        dx^2`` = 5.3e-4 the map grows at nx 30 and 40 (1.0012, 1.0011); from 1.24e-3 on
        it is damped at nx 20, 30 and 40 (0.99979, 0.999995, 0.99995), and more so at
        3.8e-3, 1.1e-2 and 3.5e-2 (0.99973, 0.99921, 0.99741 at nx 30). The default
        threshold, 0.01, is eight times the lowest damped value; Hysing's test case 2
        (viscosity-limited steps) sits at 0.035, the held drop at its default viscosities
        at 5.3e-4, capped. Without the viscosity plugin nothing is spared."""
        thr = self.cap_viscous_number
        number = None if thr is None else viscous_numbers(self.state, self.scene.dx)
        if number is None:
            return self._exempt[:0]
        if self._exempt.shape[0] != number.shape[0]:
            self._exempt = np.zeros(number.shape[0], dtype=np.uint8)
        np.greater_equal(number, thr, out=self._exempt, casting="unsafe")
        return self._exempt

    def relaxation_fraction(self, dt, dt_natural) -> float:
        """The fraction of the number-density error a step of ``dt`` removes:
        ``1 - exp(-dt / tau)`` for ``Scene.volume_relaxation_time``; for the per-step
        ``Scene.volume_relaxation``, that fraction per natural step (a step shortened to
        hit an output time relaxes proportionally less); 0 without relaxation."""
        if self._tau is not None:
            return -math.expm1(-dt / self._tau)
        if self._beta > 0.0:
            return self._beta * dt / dt_natural
        return 0.0

    def volume_source(self, beta):
        """The right-hand side ``beta (psi0 - psi) / psi`` of the volume relaxation."""
        psi = self.model.psi
        return beta * (self.model.psi0 - psi) / psi

    def volume_displacement(self, nb, a, inv_rho, beta, solution=None,
                            pressure_gradient=None):
        """Displacement relaxing the number density by ``beta`` of its error (at ``x*``).

        Solves ``L phi = beta (psi0 - psi) / psi`` with the pressure matrix ``a`` (and its
        AMG hierarchy) and returns ``-grad phi / rho`` in the projection's gradient form:
        the displacement a pressure ``phi / dt^2`` would cause, without the pressure and
        without the velocity. ``solution``: ``phi`` (or the solve's :class:`SolveFailed`)
        when it was solved with the pressure already. ``pressure_gradient``: an
        (n_fluid, dim) array that also receives ``-grad p / rho`` of ``state.p`` with the
        same weights, from the same pass over the pairs (a two-component gradient reads
        each pair once; the same bits as two gradients).

        The relaxation is a correction, not part of the equations: where its solve does
        not converge (particles clustered where a bubble breaks up) the step goes on
        without it (logged), instead of stopping the run.
        """
        st = self.state
        nf = st.n_fluid
        phi = st["volume_potential"]
        sol = solution
        if sol is None:
            vs = self.volume_solver
            vs.share(self.ppe, a)                       # same matrix: share the hierarchy
            try:
                sol = vs.solve(a, -st.vol[:nf] * self.volume_source(beta),
                               x0=phi[:nf] - phi[0], pin=0)
            except SolveFailed as exc:
                sol = exc
        if isinstance(sol, SolveFailed):
            log.info("step %d: volume relaxation skipped (%s)", st.step + 1, sol)
            self.relaxation_skipped += 1
            self._dr_vol[:] = 0.0
            if pressure_gradient is not None:
                op.gradient(st, nb, st.p, pressure_gradient, weights=inv_rho, sign=-1.0)
            return self._dr_vol
        phi[:nf] = sol
        if pressure_gradient is None:
            return op.gradient(st, nb, phi, self._dr_vol, weights=inv_rho, sign=-1.0)
        pair = self._pair_fields
        if pair is None or pair.shape[0] != st.n or self._pair_grad.shape[0] != nf:
            pair = self._pair_fields = np.empty((st.n, 2))
            self._pair_grad = np.empty((nf, 2, st.dim))
        pair[:, 0] = st.p
        pair[:, 1] = phi
        g = op.gradient(st, nb, pair, self._pair_grad, weights=inv_rho, sign=-1.0)
        pressure_gradient[:] = g[:, 0]
        self._dr_vol[:] = g[:, 1]
        return self._dr_vol
