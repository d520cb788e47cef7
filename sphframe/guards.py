"""Run guards: checks after every step, and the error a tripped check raises."""

from __future__ import annotations

import numpy as np


class SimulationDiverged(RuntimeError):
    """A run stopped by a guard. Attributes name the check, the step, the time, the worst
    particle (storage-independent id, position, phase) and a likely cause."""

    def __init__(self, check, step, t, message, particle=None, position=None, phase=None,
                 cause="", suggestion="", history=None):
        self.check = check
        self.step = step
        self.t = t
        self.particle = particle
        self.position = position
        self.phase = phase
        self.cause = cause
        self.suggestion = suggestion
        self.history = history
        where = ""
        if particle is not None:
            pos = ", ".join(f"{c:.6g}" for c in position)
            where = f"; worst particle {particle} at ({pos}), phase {phase}"
        text = f"{check} at step {step}, t = {t:.6g} s: {message}{where}"
        if cause:
            text += f". Likely cause: {cause}"
        if suggestion:
            text += f". Suggestion: {suggestion}"
        super().__init__(text)

    def with_history(self, path):
        self.history = path
        self.args = (self.args[0] + f". The history up to the last good step is in {path}",)
        return self


#: what to change when one of the core's own limits collapses (a plugin's limit carries
#: its own hint: ``sph_dt_limit`` returns ``(dt, reason, hint)``)
SUGGESTIONS = {
    "CFL": "velocities grew large; check forces and boundary velocities, or lower cfl",
    "force": "accelerations grew large; check body forces and the electric field",
    "dt_max": "the time step was forced by dt_max; lower dt_max to the physical limits",
    "dt_fixed": "the time step was fixed by dt_fixed above the stability limits; remove "
                "dt_fixed or lower it",
}


def stretched(scene, dt_reason: str) -> float:
    """The scene's factor on the stability limits when it set the step (``dt_scale`` > 1
    and the step from one of those limits, not ``dt_max`` or ``dt_fixed``, which the factor
    does not touch); 1 otherwise."""
    scale = float(getattr(scene, "dt_scale", None) or 1.0)
    return scale if scale > 1.0 and not dt_reason.startswith(("dt_max", "dt_fixed")) else 1.0


def likely_cause(dt_reason: str, hint: str = "", scale: float = 1.0) -> tuple[str, str]:
    """``(cause, suggestion)`` of a guard stop from the limit that set the step; with the
    limits stretched by ``scale`` > 1 (:func:`stretched`), that first."""
    cause = f"time step limited by {dt_reason}"
    text = hint or next((t for key, t in SUGGESTIONS.items() if dt_reason.startswith(key)),
                        "reduce dt_max or cfl")
    if scale > 1.0:
        cause = f"every stability limit multiplied by dt_scale = {scale:g} ({cause})"
        text = f"lower dt_scale to 1 or less (the limits hold at 1); {text}"
    return cause, text


def check_state(sim) -> None:
    """Raise :class:`SimulationDiverged` if the state after a step is not sound."""
    st = sim.state
    nf = st.n_fluid
    sc = sim.scene
    x = st.x[:nf]
    v = st.v[:nf]
    p = st.p[:nf]

    def fail(check, message, idx=None, cause=None, suggestion=None):
        c, s = likely_cause(st.dt_reason, st.dt_hint, stretched(sc, st.dt_reason))
        rho = [f.rho for f in sc.fluids]
        if getattr(sim, "scheme_name", None) == "paper" and max(rho) > 1.01 * min(rho):
            # eq. 18-23 as printed have no treatment of a density jump (README: the paper
            # scheme fails at a density ratio); a smaller step does not cure that
            s = (f"the paper scheme does not hold a density ratio ({max(rho) / min(rho):.3g} "
                 f"here): run scheme='balanced' (--scheme balanced); otherwise {s}")
        kw = {}
        if idx is not None:
            kw = {"particle": int(st.ids[idx]), "position": tuple(float(a) for a in x[idx]),
                  "phase": sc.fluids[int(st.phase[idx])].name}
        raise SimulationDiverged(check, st.step, st.t, message, cause=cause or c,
                                 suggestion=suggestion or s, **kw)

    bad = ~(np.isfinite(v).all(axis=1) & np.isfinite(x).all(axis=1) & np.isfinite(p))
    if bad.any():
        fail("non-finite values", f"{int(bad.sum())} particle(s) with NaN/inf velocity, "
             f"position or pressure", int(np.argmax(bad)))
    for name, spec in st.specs.items():
        # the other fields the history keeps (a plugin's transported scalar, a scheme's
        # state): a NaN there is written as surely as one in the velocity
        if not spec.saved or name in ("x", "v", "p") or not np.issubdtype(
                np.dtype(spec.dtype), np.floating):
            continue
        vals = st.arrays[name][:nf].reshape(nf, -1)
        bad = ~np.isfinite(vals).all(axis=1)
        if bad.any():
            owner = spec.owner or "core"
            scale = stretched(sc, st.dt_reason)
            fixed = (f"dt_fixed = {sc.dt_fixed:g} s overrides every stability limit; "
                     if sc.dt_fixed is not None else "")
            fail("non-finite values", f"{int(bad.sum())} particle(s) with NaN/inf in the "
                 f"field '{name}' of '{owner}'", int(np.argmax(bad)),
                 cause=f"the field '{name}' of '{owner}' diverged (time step limited by "
                       f"{st.dt_reason})",
                 suggestion=(f"{fixed}" + (f"lower dt_scale ({scale:g}) to 1 or less; "
                                           if scale > 1.0 else "")
                             + f"check '{owner}''s time-step limit (sph_dt_limit) and "
                               f"its inputs"))
    lo, hi = sc.domain.lo, sc.domain.hi
    tol = 0.5 * st.dx
    for k in range(st.dim):
        if sim.space.period[k] > 0:
            continue
        out = (x[:, k] < lo[k] - tol) | (x[:, k] > hi[k] + tol)
        if out.any():
            fail("particle left the domain", f"{int(out.sum())} particle(s) crossed a wall on the "
                 f"{'xyz'[k]}-axis", int(np.argmax(out)))
    if st.dt < sim.dt_floor:
        fail("time step collapsed", f"dt = {st.dt:.3e} s is below the floor {sim.dt_floor:.3e} s")
    if sc.max_kinetic_energy is not None:
        mass = st.rho[:nf] * st.vol[:nf]
        ke = 0.5 * float((mass * (v * v).sum(axis=1)).sum())
        if ke > sc.max_kinetic_energy:
            idx = int(np.argmax((v * v).sum(axis=1)))
            unit = "J/m" if st.dim == 2 else "J"
            fail("kinetic energy bound", f"kinetic energy {ke:.4g} {unit} exceeds the scene's "
                 f"max_kinetic_energy {sc.max_kinetic_energy:.4g}", idx)
