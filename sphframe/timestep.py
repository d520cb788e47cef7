"""Adaptive time step: the CFL limit and the minimum of the plugins' limits."""

from __future__ import annotations

import math

import numpy as np


def interface_density(scene):
    """The least mean density ``(rho_a + rho_b) / 2`` over the pairs of a dispersed and a
    bulk fluid that can meet at an interface (every pair of fluids when none is
    dispersed): the inertia of a capillary wave on the interface between ``a`` and ``b``,
    whose dispersion is ``omega^2 = gamma k^3 / (rho_a + rho_b)``, so that the explicit
    capillary limit is ``sqrt(rho_mean dx^3 / (2 pi gamma))`` (Brackbill, Kothe & Zemach
    1992, eq. 61). With one fluid: its density."""
    rho = [f.rho for f in scene.fluids]
    disp = list(scene.dispersed)
    pairs = [(a, b) for a in range(len(rho)) for b in range(a + 1, len(rho))
             if disp[a] != disp[b] or not any(disp)]
    if not pairs:
        return float(min(rho))
    return float(min(0.5 * (rho[a] + rho[b]) for a, b in pairs))


class NoLimit(ValueError):
    """No time-step limit applies (a fluid at rest with no forces and no ``dt_max``)."""


def limit_mistake(lim) -> str:
    """What is wrong with a plugin's ``sph_dt_limit`` result ``lim`` ("" if nothing)."""
    if lim is None:
        return ""
    if not (isinstance(lim, (tuple, list)) and len(lim) in (2, 3)):
        return (f"returned {lim!r}; a limit is (dt, reason) or (dt, reason, hint), or None "
                f"for none")
    dt, reason = lim[0], lim[1]
    if dt is not None:
        number = f"returned dt = {dt!r} for {reason!r}; a limit's dt is a number of seconds"
        if isinstance(dt, (str, bytes)):
            return number
        try:
            dt = float(dt)
        except (TypeError, ValueError):
            return number
    if dt is not None and not dt > 0.0:
        # zero, less, or NaN (a 0/0 in the plugin's formula: the run would go on without
        # the limit in silence) is the plugin's bug; None or inf: no limit. The guards see
        # a state gone bad after the step that made it, before any limit of it is asked.
        return (f"returned dt = {dt!r} s for {reason!r}; a limit must be a positive number "
                f"of seconds, or None for none")
    return ""


def choose_dt(state, cfl: float, plugin_limits, dt_max=None, acc=None, scale=1.0):
    """Return ``(dt, reason, hint)``.

    ``cfl h / |v|max`` (paper: C = 0.25), a force limit ``0.25 sqrt(h / |a|max)`` from the
    current accelerations, each plugin's ``(dt, reason)`` or ``(dt, reason, hint)`` and the
    scene's ``dt_max``; every limit but ``dt_max`` times ``scale``;
    ``hint`` is what the limiting plugin says to change when its limit
    collapses ("" for the core's own limits: the guards know those).
    """
    h = state.h
    nf = state.n_fluid
    cands = []
    v = state.v[:nf]
    vmax = math.sqrt(float((v * v).sum(axis=1).max())) if nf else 0.0
    if vmax > 0.0:
        cands.append((cfl * h / vmax, f"CFL ({cfl:g} h/|v|max)", ""))
    if acc is not None and nf:
        amax = math.sqrt(float((acc * acc).sum(axis=1).max()))
        if amax > 0.0 and np.isfinite(amax):
            cands.append((0.25 * math.sqrt(h / amax), "force (0.25 sqrt(h/|a|max))", ""))
    for lim in plugin_limits:
        if lim is None:
            continue
        bad = limit_mistake(lim)
        if bad:
            raise ValueError(f"sph_dt_limit: a plugin {bad}")
        dt, reason, *hint = lim
        if dt is not None and dt > 0.0:
            cands.append((float(dt), str(reason), str(hint[0]) if hint else ""))
    if scale != 1.0:
        cands = [(dt * scale, reason, hint) for dt, reason, hint in cands]
    if dt_max is not None:
        cands.append((float(dt_max), "dt_max", ""))
    if not cands:
        raise NoLimit("no time-step limit applies (fluid at rest with no forces): give the "
                         "scene dt_max or an initial velocity")
    return min(cands, key=lambda c: c[0])
