"""``shifting``: artificial particle displacement that keeps the distribution regular.

Two laws:

* ``kind="xu"`` (paper eq. 18, Xu et al. 2009):
  ``dr_i = alpha r0_i^2 |v|max dt sum_j r_ij / |r_ij|^3``, ``alpha = 0.05``, with ``r0_i``
  the mean distance from ``i`` to its neighbours (Xu's definition).
* ``kind="fickian"`` (Lind et al. 2012): ``dr_i = -A h |v_i| dt grad C_i`` with the
  concentration gradient ``grad C_i = sum_j V_j grad W_ij`` and ``A = 2``. Smooth in the
  positions (a kernel gradient), but scaled by the particle's own speed, which vanishes at
  stagnation points: Taylor-Green nx = 50 loses its arrangement there (``ipc2``'s L1 error
  761 % at t = 0.2 with A = 2, 1.3 % at t = 0.5 with A = 10, against Xu's 0.37 %).

Both sum over all neighbours, walls included, which keeps particles off walls. A
displacement is capped at ``max_fraction * dx`` so a disordered start cannot throw
particles across cells.

Near an interface (``interface``): the phases travel with the particles, so a shift across
an interface moves it. ``"tangential"`` keeps only the part along the interface within 2h
of it, ``"off"`` shifts nothing there. Measured (README, couette-drop): a sheared drop at
r = 6 dx reads D_f / Ca 1.527 free, 1.455 tangential, 1.359 off, 1.314 unshifted, and at
that resolution free shifting lets it creep (1.40 -> 1.73 from t* = 2 to 20; steady at
10 dx). But a rising bubble needs its interface shifted: with ``"off"`` Hysing's case fails
and bubble-breakup's pressure solve stops converging on the clustered interface; with
``"tangential"`` Hysing's peak time is 5.6 % late. Hence ``"free"`` by default.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from sphframe import operators as op
from sphframe.hookspecs import hookimpl
from sphframe.plugin import Plugin
from sphframe.scene import check_flag, check_number


@nb.njit(cache=True, inline="always")
def _add_capped(dr, i, sx, sy, sz, cap):
    """``dr_i += (sx, sy[, sz])``, shortened to length ``cap`` if longer (``sz`` is
    used in 3D only, where ``dr`` has three columns)."""
    three = dr.shape[1] == 3
    m2 = sx * sx + sy * sy
    if three:
        m2 += sz * sz
    m = np.sqrt(m2)
    if m > cap:
        sx *= cap / m
        sy *= cap / m
        sz *= cap / m
    dr[i, 0] += sx
    dr[i, 1] += sy
    if three:
        dr[i, 2] += sz


@nb.njit(parallel=True, cache=True)
def shift_kernel(offsets, j, rx, ry, rz, coef, cap, rc, dr):
    """Xu's displacement, ``coef_i`` (alpha U dt) per particle; ``rz``: the z separations
    (``NO_Z`` in 2D: see sphframe.pairs). ``rc`` > 0 tapers each term and the mean
    distance ``r0`` by ``(1 - (r / rc)^2)^2`` (zero from ``rc`` on), so that the sum does
    not jump when a neighbour crosses the support; ``rc`` = 0: Xu's sum as printed."""
    n = offsets.shape[0] - 1
    three = rz.ndim == 1
    taper = rc > 0.0
    for i in nb.prange(n):
        sx = 0.0
        sy = 0.0
        sz = 0.0
        rsum = 0.0
        wsum = 0.0
        for k in range(offsets[i], offsets[i + 1]):
            r2 = rx[k] * rx[k] + ry[k] * ry[k]
            if three:
                r2 += rz[k] * rz[k]
            r = np.sqrt(r2)
            inv3 = 1.0 / (r2 * r)
            if taper:
                q2 = r2 / (rc * rc)
                w = (1.0 - q2) * (1.0 - q2) if q2 < 1.0 else 0.0
                inv3 *= w
                rsum += w * r
                wsum += w
            else:
                rsum += r
            sx += rx[k] * inv3
            sy += ry[k] * inv3
            if three:
                sz += rz[k] * inv3
        if not taper:
            wsum = offsets[i + 1] - offsets[i]
        r0 = rsum / wsum if wsum > 0 else 0.0
        sx *= coef[i] * r0 * r0
        sy *= coef[i] * r0 * r0
        sz *= coef[i] * r0 * r0
        if taper:
            # a smooth cap: dr / sqrt(1 + (|dr| / cap)^2), below the cap everywhere and
            # within 0.5 % of dr up to a tenth of it (a hard cap is a switch in time)
            s = 1.0 / np.sqrt(1.0 + (sx * sx + sy * sy + sz * sz) / (cap * cap))
            sx *= s
            sy *= s
            sz *= s
        _add_capped(dr, i, sx, sy, sz, cap)


@nb.njit(parallel=True, cache=True)
def relative_speed(offsets, j, v, out):
    """``out_i``: the largest ``|v_j - v_i|`` over the particle's neighbours (walls
    included), the speed of the flow relative to it across its kernel support."""
    n = offsets.shape[0] - 1
    dim = v.shape[1]
    for i in nb.prange(n):
        best = 0.0
        for k in range(offsets[i], offsets[i + 1]):
            d2 = 0.0
            for c in range(dim):
                d = v[j[k], c] - v[i, c]
                d2 += d * d
            if d2 > best:
                best = d2
        out[i] = np.sqrt(best)


@nb.njit(parallel=True, cache=True)
def fickian_kernel(offsets, j, rx, ry, rz, f, vol, v, coef, cap, dr):
    """Lind's displacement; ``rz``: the z separations (``NO_Z`` in 2D: see sphframe.pairs)."""
    n = offsets.shape[0] - 1
    three = rz.ndim == 1
    for i in nb.prange(n):
        gx = 0.0
        gy = 0.0
        gz = 0.0
        for k in range(offsets[i], offsets[i + 1]):
            c = vol[j[k]] * f[k]
            gx += c * rx[k]
            gy += c * ry[k]
            if three:
                gz += c * rz[k]
        v2 = v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1]
        if three:
            v2 += v[i, 2] * v[i, 2]
        s = -coef * np.sqrt(v2)
        _add_capped(dr, i, s * gx, s * gy, s * gz, cap)


#: what shifting does within 2h of an interface (see :class:`Shifting`)
INTERFACE_MODES = ("free", "tangential", "off")
#: the speed that scales Xu's displacement (see :class:`Shifting`)
SPEEDS = ("max", "relative")


@nb.njit(parallel=True, cache=True)
def restrict_at_interfaces(offsets, j, rx, ry, rz, f, vol, phase, n_fluid, dr, remove_all):
    """At every fluid particle with a fluid neighbour of another phase, remove from ``dr``
    its component along the interface normal (``remove_all``: all of it). The normal is the
    direction of ``sum_j V_j F_ij r_ij`` over those neighbours (the gradient of the
    particle's own phase indicator, up to sign); ``rz``: the z separations (``NO_Z`` in
    2D)."""
    three = rz.ndim == 1
    for i in nb.prange(n_fluid):
        gx = 0.0
        gy = 0.0
        gz = 0.0
        other = False
        for k in range(offsets[i], offsets[i + 1]):
            jj = j[k]
            if jj >= n_fluid or phase[jj] == phase[i]:
                continue
            other = True
            if remove_all:
                break                    # no normal needed: the particle is not shifted
            c = vol[jj] * f[k]
            gx += c * rx[k]
            gy += c * ry[k]
            if three:
                gz += c * rz[k]
        if not other:
            continue
        if remove_all:
            for kk in range(dr.shape[1]):
                dr[i, kk] = 0.0
            continue
        g2 = gx * gx + gy * gy + gz * gz
        if g2 == 0.0:
            continue
        d = dr[i, 0] * gx + dr[i, 1] * gy
        if three:
            d += dr[i, 2] * gz
        d /= g2
        dr[i, 0] -= d * gx
        dr[i, 1] -= d * gy
        if three:
            dr[i, 2] -= d * gz


class Shifting(Plugin):
    """Particle shifting.

    ``kind``: ``"xu"`` (paper, default) or ``"fickian"``; ``alpha`` in (0, 0.5] (Xu's
    coefficient, paper 0.05); ``A`` in (0, 10] (Fickian coefficient, default 2);
    ``max_fraction`` in (0, 1]: cap of one displacement in units of ``dx``.
    ``interface``: ``"free"`` (default) shifts every particle alike; for a particle with a
    neighbour of another phase (within 2h of an interface) ``"tangential"`` keeps only the
    displacement along the interface and ``"off"`` none (the phases travel with the
    particles, so a shift across the interface moves it).
    ``speed`` (``kind="xu"``): ``"max"`` (paper eq. 18, default) scales every displacement by
    the fastest fluid particle's speed; ``"relative"`` scales each particle's by the largest
    speed of a neighbour relative to it, which is what disorders an arrangement: the same in
    every frame, and not raised by fast walls far away (between plates moving at +-U the
    paper's form shifts a drop in the middle by U, however slowly the fluid moves there).
    Wall particles count with their wall velocity, so next to a no-slip wall the relative
    speed is the shear across the support, next to a free-slip one the slip speed.
    ``taper`` (``kind="xu"``): Xu's sum of ``r_ij / |r_ij|^3`` has no kernel weight, so it
    jumps whenever a neighbour crosses the support, and a time step study sees those jumps
    (a discontinuous right-hand side is first order in time whatever the scheme).
    ``taper=True`` weights each term, and the mean distance ``r0``, by
    ``(1 - (r / 2h)^2)^2``, and caps the displacement smoothly
    (``dr / sqrt(1 + (|dr| / cap)^2)``), which makes it a smooth function of the
    positions (:attr:`smooth_displacement`; ``ipc2`` then weights its Adams-Bashforth
    correction by the turn of the shift instead of switching it off where the shift
    reversed). The taper removes the outer neighbours' terms and weakens the law, so its
    default ``alpha`` is 0.1 (at 0.05 Taylor-Green nx = 50 loses its arrangement by
    t = 0.2). It is meant for time-step studies; Xu's law as printed stays the default
    (README, "Shifting that keeps the order").
    """

    name = "shifting"
    dimensions = (2, 3)

    def __init__(self, kind="xu", alpha=None, A=None, max_fraction=0.2, correct_velocity=False,
                 interface="free", speed="max", taper=False):
        self.correct_velocity = check_flag("shifting", "correct_velocity", correct_velocity)
        if kind not in ("xu", "fickian"):
            raise ValueError(f"shifting: kind must be 'xu' or 'fickian', got {kind!r}")
        # each kind has its own coefficient: the other one, given, would be ignored
        if kind == "fickian" and alpha is not None:
            raise ValueError("shifting: alpha is the coefficient of kind='xu'; kind='fickian' "
                             "takes A (default 2)")
        if kind == "xu" and A is not None:
            raise ValueError("shifting: A is the coefficient of kind='fickian'; kind='xu' takes "
                             "alpha (default 0.05)")
        self.kind = kind
        self.taper = check_flag("shifting", "taper", taper)
        if kind == "fickian" and self.taper:
            raise ValueError("shifting: taper is an option of kind='xu'; kind='fickian' is a "
                             "kernel gradient, smooth already")
        if alpha is None:
            alpha = 0.1 if self.taper else 0.05
        self.alpha = check_number("shifting", "alpha", alpha, lo=0.0, hi=0.5, lo_open=True)
        self.A = check_number("shifting", "A", 2.0 if A is None else A, lo=0.0, hi=10.0,
                              lo_open=True)
        self.max_fraction = check_number("shifting", "max_fraction", max_fraction, lo=0.0,
                                         hi=1.0, lo_open=True)
        if interface not in INTERFACE_MODES:
            raise ValueError(f"shifting: interface must be one of {list(INTERFACE_MODES)}, "
                             f"got {interface!r}")
        self.interface = interface
        if speed not in SPEEDS:
            raise ValueError(f"shifting: speed must be one of {list(SPEEDS)}, got {speed!r}")
        if kind == "fickian" and speed != "max":
            raise ValueError("shifting: speed is an option of kind='xu'; kind='fickian' scales "
                             "by each particle's own speed")
        self.speed = speed
        self._coef = None               # per-particle alpha U dt, made once
        self._grad_v = None             # buffers of the velocity correction, made once
        self.requires = ("correction_all",) if self.correct_velocity else ()

    @property
    def smooth_displacement(self) -> bool:
        """Whether the displacement is a smooth function of the positions and velocities
        (no jump when a neighbour crosses the support, no hard cap): ``taper=True`` on
        the whole fluid (``interface="free"``). A scheme may then extrapolate it in time
        without limiting."""
        return self.taper and self.interface == "free" and not self.correct_velocity

    def params(self):
        out = {"kind": self.kind, "max_fraction": self.max_fraction,
               "correct_velocity": self.correct_velocity, "interface": self.interface}
        out.update({"alpha": self.alpha} if self.kind == "xu" else {"A": self.A})
        if self.speed != "max":
            # only when set: a history written before the option restarts with the default
            out["speed"] = self.speed
        if self.taper:
            out["taper"] = True
        return out

    @hookimpl
    def sph_displacement(self, state, nbrs, dt, dr):
        self._displace(state, nbrs, dt, dr)
        if self.interface != "free":
            restrict_at_interfaces(nbrs.offsets, nbrs.j, nbrs.rx, nbrs.ry, nbrs.rz, nbrs.f,
                                   state.vol, state.phase, state.n_fluid, dr,
                                   self.interface == "off")
        if self.correct_velocity:
            nf = state.n_fluid
            # carry the velocity to the shifted position: v += (grad v) . dr
            if self._grad_v is None:
                self._grad_v = np.empty((nf, state.dim, state.dim))
                self._dv = np.empty((nf, state.dim))
            op.gradient(state, nbrs, state.v, self._grad_v, over="all")
            np.einsum("iml,il->im", self._grad_v, dr, out=self._dv)
            state.v[:nf] += self._dv

    def _displace(self, state, nbrs, dt, dr):
        nf = state.n_fluid
        cap = self.max_fraction * state.dx
        if self.kind == "fickian":
            fickian_kernel(nbrs.offsets, nbrs.j, nbrs.rx, nbrs.ry, nbrs.rz, nbrs.f, state.vol,
                           state.v,
                           self.A * state.h * dt, cap, dr)
            return
        if self._coef is None or self._coef.shape[0] != nf:
            self._coef = np.empty(nf)
        if self.speed == "relative":
            relative_speed(nbrs.offsets, nbrs.j, state.v, self._coef)
            self._coef *= self.alpha * dt
        else:
            v = state.v[:nf]
            vmax = float(np.sqrt((v * v).sum(axis=1).max())) if nf else 0.0
            if vmax == 0.0:
                return
            self._coef.fill(self.alpha * vmax * dt)
        rc = 2.0 * state.h if self.taper else 0.0
        shift_kernel(nbrs.offsets, nbrs.j, nbrs.rx, nbrs.ry, nbrs.rz, self._coef, cap, rc, dr)
