"""What order in time `ipc2` reaches when its projection is exact: an experiment (issue 14).

    python benchmarks/exact_projection.py                 # order study, nx 20, t 0.05
    python benchmarks/exact_projection.py --coarse 0 --pair adjoint --nx 30 --json
    python benchmarks/exact_projection.py --long --dt 0.0025

`ipc2` is first order in time once a pressure acts (README, time-stepping schemes): its
pressure equation's Laplacian L is not the divergence of the corrected gradient G, so each
projection leaves a divergence of order dt. This script swaps in a projection that is exact
for a divergence D and the corrected gradient G: the pressure solves K p = D v / tau with
K = D G, so that v - tau G p has D v = 0 in every mode the solve keeps. Two pairs:

- ``--pair consistent`` (default): D_c, the trace of the corrected velocity gradient
  (exact for linear fields); K = D_c G is not symmetric and is solved by a truncated SVD.
- ``--pair adjoint``: D = -V^-1 G^T V, the adjoint of G in the volume-weighted inner
  product; K = G^T V G (times V^-1) is symmetric, solved by a truncated eigendecomposition.
  The adjoint of a difference-form gradient is a sum-form divergence, which is not
  consistent on a disordered particle set.

K has weak modes (on a lattice the checkerboards are exact null modes of G; on a
disordered set they are merely weak), and they decide everything:
- the solve keeps only the modes above ``--cut`` times the largest singular value (or
  eigenvalue); ``--cut 1e-12`` keeps them all;
- ``--history-cut`` (default: ``--cut``) cuts the pressure that ipc2 keeps for its next kick
  and reports: the weak modes' pressure, of order 1 / (tau sigma), re-applied at the next
  positions, is where a long run goes unstable.

``--coarse C`` (default 2) does without a cut: the pressure lives on a periodic grid of
spacing C dx, bilinearly interpolated to the particles (p = P q), and q is the
least-squares solution of K P q = D v / tau. The pressure has fewer unknowns than the
velocity, as in an inf-sup stable mixed method, so the weak modes cannot be excited.
``--coarse 0`` puts the pressure at the particles and uses ``--cut``.

The solve is dense (at most 3600 particles), except ``--solver lsqr`` with the consistent
pair and a coarse grid, which uses sparse products only (nx up to 200). Doubly periodic
single-phase scenes, Taylor-Green only. It is a measurement, not a scheme of sphframe's.

Order study (default): Taylor-Green, ``--nx`` (20), to ``--t-end`` (0.05) with fixed steps
``--dts`` (0.005 ... 0.000625) against ``--ref`` (0.000078125), shifting off unless
``--shifting xu`` (Xu et al. 2009, the case's default), ``xu-taper`` (Xu's law tapered
smoothly to zero at the support: ``Shifting(taper=True)``) or ``fickian`` (Lind et al. 2012);
for ``ipc2`` and the exact projection, the velocity L1 difference to the
scheme's own reference, particle by particle, the orders between consecutive steps, and
the mean |D v| / |D v*| the projection left (the last step of the finest run).
``--long``: both schemes at ``--dt`` to t = 0.5 with shifting (Xu's unless ``--shifting
fickian``); the L1 error of |v|
against the exact vortex (PySPH's measure) and the pressure range at t = 0.1 ... 0.5.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import types

import numpy as np

MAX_PARTICLES = 3600
#: the shifting laws of ``--shifting``: Xu's as printed, Xu's tapered at the support
#: (smooth in the positions), Lind's Fickian law
SHIFTING = {"xu": {}, "xu-taper": {"taper": True},
            "xu-taper-nocap": {"taper": True, "max_fraction": 1.0},
            "fickian": {"kind": "fickian"}}
NAME = "ipc2-exact"
PAIRS = ("consistent", "adjoint")


def gradient_matrices(st, nb, weight):
    """The corrected gradient of ``sphframe.operators.gradient`` over fluid neighbours with
    the per-pair ``weight``, as two sparse (n_fluid, n_fluid) matrices (x and y rows)."""
    import scipy.sparse as sp

    nf = st.n_fluid
    off = nb.offsets
    rows = np.repeat(np.arange(nf), np.diff(off[: nf + 1]))
    k = np.arange(off[nf])
    cols = nb.j[k].astype(np.int64)
    fluid = cols < nf
    rows, k, cols = rows[fluid], k[fluid], cols[fluid]
    c = st.vol[cols] * nb.f[k] * weight[k]
    raw = []
    for r in (nb.rx, nb.ry):
        g = sp.csr_matrix((c * r[k], (rows, cols)), shape=(nf, nf))
        raw.append(g - sp.diags(np.asarray(g.sum(axis=1)).ravel()))
    b = st.quantity("correction_fluid")[:nf]
    gx = sp.diags(b[:, 0, 0]) @ raw[0] + sp.diags(b[:, 0, 1]) @ raw[1]
    gy = sp.diags(b[:, 1, 0]) @ raw[0] + sp.diags(b[:, 1, 1]) @ raw[1]
    return gx.tocsr(), gy.tocsr()


def adjoint_divergence(st, gx, gy, v):
    """``D v = -V^-1 G^T V v`` at the fluid particles."""
    vol = st.vol[: st.n_fluid]
    return -(gx.T @ (vol * v[:, 0]) + gy.T @ (vol * v[:, 1])) / vol


def corrected_divergence(dx, dy, v):
    """``D_c v``, the trace of the corrected gradient of ``v`` (``dx``, ``dy``: the
    unweighted :func:`gradient_matrices`)."""
    return dx @ v[:, 0] + dy @ v[:, 1]


def bilinear(x, cells, domain):
    """Periodic bilinear interpolation from a ``cells`` x ``cells`` cell-centred grid over
    the (square) ``domain`` to the points ``x``: a sparse (n, cells^2) matrix."""
    import scipy.sparse as sp

    h = domain.size[0] / cells
    g = (x - np.asarray(domain.lo)[:2]) / h - 0.5
    i0 = np.floor(g).astype(np.int64)
    f = g - i0
    rows, cols, vals = [], [], []
    for di in (0, 1):
        for dj in (0, 1):
            w = (f[:, 0] if di else 1.0 - f[:, 0]) * (f[:, 1] if dj else 1.0 - f[:, 1])
            rows.append(np.arange(len(x)))
            cols.append(((i0[:, 0] + di) % cells) * cells + (i0[:, 1] + dj) % cells)
            vals.append(w)
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(len(x), cells * cells))


def _scheme_class():
    from sphframe.schemes.ipc2 import IPC2Scheme

    class ExactIPC2(IPC2Scheme):
        """ipc2 with the projection exact for (G, D) in the modes it keeps."""

        name = NAME
        pair = "consistent"
        cut = 1e-2
        history_cut = None
        #: 0: the pressure at the particles (cut); k > 0: on a grid of spacing k dx
        coarse = 0
        #: the coarse least squares: "dense" or "lsqr"
        solver = "dense"

        def attach(self, model):
            sc = model.scene
            periodic = all(k == "periodic" for k in sc.side_kinds.values())
            if sc.dim != 2 or len(sc.fluids) != 1 or not periodic:
                raise ValueError(f"{NAME}: a doubly periodic single-phase 2D scene only")
            super().attach(model)
            sparse = self.coarse and self.solver == "lsqr" and self.pair == "consistent"
            if self.state.n_fluid > MAX_PARTICLES and not sparse:
                raise ValueError(f"{NAME}: at most {MAX_PARTICLES} particles (a dense "
                                 f"solve a step), got {self.state.n_fluid}")
            self.leftover = float("nan")
            self.lsqr_iterations = []
            if self.coarse:
                cells = sc.domain.size[0] / (self.coarse * sc.dx)
                self._grid = n = int(round(cells))
                if abs(cells - n) > 1e-9 or n < 4:
                    raise ValueError(f"{NAME}: coarse = {self.coarse} must divide the box "
                                     f"into at least 4 cells of coarse * dx")
                # the symbol of the coarse grid's periodic 5-point Laplacian (LSQR's
                # preconditioner), its mean mode set to 1 (dropped in the solve)
                h = sc.domain.size[0] / n
                k = 2.0 * np.pi * np.fft.fftfreq(n, d=h)
                self._symbol = -(4.0 / h**2) * (np.sin(k[:, None] * h / 2) ** 2
                                                + np.sin(k[None, :] * h / 2) ** 2)
                self._symbol[0, 0] = 1.0

        def divergence(self, v):
            """``D v`` of the pair, at the operators of the last solve."""
            if self.pair == "adjoint":
                return adjoint_divergence(self.state, *self._g, v)
            return corrected_divergence(*self._d, v)

        def solve_pressure(self, nb, tau, sw, relax=0.0):
            import scipy.sparse as sp

            st = self.state
            nf = st.n_fluid
            inv_acc = self.acceleration_pairs(nb, self.inverse_density_pairs(nb))
            self._g = gx, gy = gradient_matrices(st, nb, inv_acc)
            v = st.v[:nf]
            kp = None                   # K P, when formed sparse
            if self.pair == "adjoint":
                vol = st.vol[:nf]
                k = (gx.T @ sp.diags(vol) @ gx + gy.T @ sp.diags(vol) @ gy).toarray()
                rhs = (gx.T @ (vol * v[:, 0]) + gy.T @ (vol * v[:, 1])) / tau
                if not self.coarse:
                    sigma, modes = np.linalg.eigh(k)
                    left = right = modes
            else:
                self._d = dx, dy = gradient_matrices(st, nb, np.ones(nb.n_pairs))
                rhs = corrected_divergence(dx, dy, v) / tau
                if self.coarse and self.solver == "lsqr":
                    # sparse products only, K itself never formed: the cost per step is
                    # linear in the particles (no particle limit)
                    interp = bilinear(st.x[:nf], self._grid, self.scene.domain)
                    k = kp = (dx @ (gx @ interp) + dy @ (gy @ interp)).tocsr()
                else:
                    k = (dx @ gx + dy @ gy).toarray()
                if not self.coarse:
                    left, sigma, right_t = np.linalg.svd(k)
                    right = right_t.T
            if self.coarse:
                # the pressure on a grid of spacing coarse * dx, interpolated bilinearly
                # to the particles, p = P q: least squares on K P, no cut
                if kp is None:
                    interp = bilinear(st.x[:nf], self._grid, self.scene.domain)
                    if self.pair == "adjoint":
                        # the rows of D = -V^-1 G^T V itself (K and D v scaled by 1 / V)
                        k = k / st.vol[:nf, None]
                        rhs = rhs / st.vol[:nf]
                    kp = k @ interp.toarray()
                if self.solver == "lsqr":
                    q = self._lsqr(kp, rhs)
                else:
                    q, *_ = np.linalg.lstsq(kp, rhs, rcond=None)
                p = interp @ q
                st.p[:nf] = p - p.mean()
                self._p_hist = None
                resid = rhs - kp @ q
                self.optimality = float(np.linalg.norm(kp.T @ resid)
                                        / np.linalg.norm(kp.T @ rhs))
            else:
                coef = left.T @ rhs
                top = np.abs(sigma).max()

                def pressure(cut):
                    keep = sigma > cut * top
                    p = right[:, keep] @ (coef[keep] / sigma[keep])
                    return p - p.mean()

                st.p[:nf] = pressure(self.cut)
                # the least-squares optimality of the solve: K^T (rhs - K p) against
                # K^T rhs (zero, to round-off, when every mode is kept)
                resid = rhs - k @ st.p[:nf]
                self.optimality = float(np.linalg.norm(k.T @ resid)
                                        / np.linalg.norm(k.T @ rhs))
                hist = self.history_cut
                self._p_hist = None if hist is None or hist == self.cut else pressure(hist)
            self._div_before = float(np.abs(self.divergence(v)).mean())
            self._acc_bal[:] = 0.0
            sw.lap("ppe_solve")
            return sp.csr_matrix(k), inv_acc

        def _lsqr(self, kp, rhs):
            """LSQR on ``K P M^-1`` (``M``: the coarse grid's periodic 5-point Laplacian,
            inverted by FFT), to 1e-8; the iterations of each solve go to
            :attr:`lsqr_iterations`."""
            import scipy.sparse.linalg as sla

            n, sym = self._grid, self._symbol

            def minv(y):            # symmetric: its own transpose
                f = np.fft.fft2(y.reshape(n, n)) / sym
                f[0, 0] = 0.0
                return np.real(np.fft.ifft2(f)).ravel()

            op = sla.LinearOperator(kp.shape, matvec=lambda y: kp @ minv(y),
                                    rmatvec=lambda r: minv(kp.T @ r))
            out = sla.lsqr(op, rhs, atol=1e-8, btol=1e-8, iter_lim=1000)
            self.lsqr_iterations.append(int(out[2]))
            return minv(out[0])

        def _project(self, nb, tau, sw):
            a, inv = super()._project(nb, tau, sw)
            st = self.state
            after = float(np.abs(self.divergence(st.v[:st.n_fluid])).mean())
            self.leftover = after / self._div_before if self._div_before > 0 else 0.0
            if self._p_hist is not None:
                st.p[: st.n_fluid] = self._p_hist
            return a, inv

    return ExactIPC2


def register(cut, history_cut, pair="consistent", coarse=0, solver="dense",
             shift_limiter="auto"):
    """Make the exact projection's scheme known to ``Simulation(scheme=...)`` under
    :data:`NAME`, with its pair (``"consistent"`` or ``"adjoint"``), its cuts and its
    pressure grid (``coarse`` > 0: spacing ``coarse * dx``; 0: at the particles) and the
    coarse solve (``"dense"`` or ``"lsqr"``); ``shift_limiter``: the limiter of its
    shift's Adams-Bashforth correction, or ``"midpoint"``, the midpoint rule (``"auto"`` or
    one of ``sphframe.schemes.ipc2.SHIFT_LIMITERS``; plain ipc2 keeps ``"auto"``)."""
    from sphframe import schemes

    if pair not in PAIRS:
        raise ValueError(f"register: pair must be one of {PAIRS}, got {pair!r}")
    if solver not in ("dense", "lsqr"):
        raise ValueError(f"register: solver must be 'dense' or 'lsqr', got {solver!r}")
    from sphframe.schemes.ipc2 import SHIFT_LIMITERS

    if shift_limiter not in ("auto", *SHIFT_LIMITERS):
        raise ValueError(f"register: shift_limiter must be 'auto' or one of "
                         f"{SHIFT_LIMITERS}, got {shift_limiter!r}")
    cls = _scheme_class()
    cls.cut, cls.history_cut, cls.pair, cls.coarse = cut, history_cut, pair, coarse
    cls.solver = solver
    cls.shift_limiter = shift_limiter
    mod = types.ModuleType("_sphframe_exact_projection")
    mod.ExactIPC2 = cls
    sys.modules[mod.__name__] = mod
    schemes.SCHEMES[NAME] = f"{mod.__name__}:ExactIPC2"


def _sim(scheme, nx, dt, shifting):
    """Taylor-Green at the fixed step ``dt``; ``shifting``: None (off), or a key of
    :data:`SHIFTING`."""
    from sphframe import Simulation, cases
    from sphframe.plugins import Shifting

    law = Shifting(**SHIFTING[shifting]) if shifting else False
    sc = cases.get("taylor-green").scene(nx, shifting=law)
    sc.dt_fixed = dt
    return Simulation(sc, threads=1, scheme=scheme)


def _advance(sim, t):
    while sim.state.t < t * (1 - 1e-12):
        sim.step(t)


def l1(a, b):
    return float(np.mean(np.linalg.norm(a - b, axis=1)) / np.mean(np.linalg.norm(b, axis=1)))


def _iterations(sim):
    """The LSQR iterations a solve of a run (mean, max), or None."""
    its = getattr(sim.scheme, "lsqr_iterations", None)
    return [round(float(np.mean(its)), 1), int(max(its))] if its else None


def order_study(scheme, nx, t_end, dts, ref, shifting):
    t0 = time.perf_counter()
    runs = []
    for dt in [ref, *dts]:
        sim = _sim(scheme, nx, dt, shifting)
        _advance(sim, t_end)
        runs.append(sim)
    vr = runs[0].state.fluid_by_id("v")
    diffs = [l1(s.state.fluid_by_id("v"), vr) for s in runs[1:]]
    orders = [float(np.log(diffs[k] / diffs[k + 1]) / np.log(dts[k] / dts[k + 1]))
              for k in range(len(dts) - 1)]
    return {"scheme": scheme, "nx": nx, "t": t_end, "shifting": shifting, "ref": ref,
            "dts": dts, "diff": [float(f"{d:.4g}") for d in diffs],
            "orders": [round(o, 2) for o in orders],
            "leftover_divergence": getattr(runs[-1].scheme, "leftover", None),
            "lsqr_iterations_finest": _iterations(runs[-1]),
            "wall_s": round(time.perf_counter() - t0, 1)}


def long_run(scheme, nx, dt, shifting="xu"):
    from sphframe.cases.taylor_green import tg_velocity

    t0 = time.perf_counter()
    sim = _sim(scheme, nx, dt, shifting)
    st = sim.state
    nf = st.n_fluid
    rows = []
    for t in (0.1, 0.2, 0.3, 0.4, 0.5):
        _advance(sim, t)
        v, ve = st.v[:nf], tg_velocity(st.x[:nf], st.t, nu=sim.scene.meta["nu"])
        speed, exact = np.linalg.norm(v, axis=1), np.linalg.norm(ve, axis=1)
        err = np.mean(np.abs(speed - exact)) / np.mean(exact)
        rows.append({"t": t, "l1_error": float(f"{err:.4g}"),
                     "pressure_range": float(f"{np.ptp(st.p[:nf]):.4g}")})
    return {"scheme": scheme, "nx": nx, "dt": dt, "shifting": shifting, "steps": st.step,
            "records": rows,
            "lsqr_iterations": _iterations(sim),
            "wall_s": round(time.perf_counter() - t0, 1)}


def _positive(name, value, hi=None):
    if not value > 0.0 or (hi is not None and value > hi):
        rng = f"(0, {hi}]" if hi is not None else "(0, inf)"
        raise SystemExit(f"exact_projection: {name} = {value} is out of range {rng}")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--nx", type=int, default=20)
    p.add_argument("--pair", choices=PAIRS, default="consistent",
                   help="the divergence the projection makes exact (see the docstring)")
    p.add_argument("--t-end", type=float, default=0.05)
    p.add_argument("--dts", type=float, nargs="+", default=[0.005, 0.0025, 0.00125, 0.000625])
    p.add_argument("--ref", type=float, default=0.000078125)
    p.add_argument("--shifting", choices=tuple(SHIFTING), default=None,
                   help="shifting in the order study (default off) and its law in --long "
                        "(default xu)")
    p.add_argument("--cut", type=float, default=1e-2,
                   help="keep the modes of K above this fraction of its largest one")
    p.add_argument("--history-cut", type=float, default=None,
                   help="the same for the pressure kept for the next kick (default --cut)")
    p.add_argument("--coarse", type=int, default=2,
                   help="the pressure on a grid of spacing COARSE dx (least squares, no "
                        "cut); 0: at the particles, with --cut")
    p.add_argument("--solver", choices=("dense", "lsqr"), default="dense",
                   help="the coarse least squares: dense, or LSQR preconditioned by the "
                        "coarse grid's Laplacian (FFT)")
    from sphframe.schemes.ipc2 import SHIFT_LIMITERS

    p.add_argument("--shift-limiter", choices=("auto", *SHIFT_LIMITERS),
                   default="auto",
                   help="the exact projection's limiter of its AB2 shift (auto: smooth for "
                        "a smooth shifting law, else the switch; none: plain AB2, for step "
                        "studies only)")
    p.add_argument("--long", action="store_true", help="to t = 0.5 with shifting at --dt")
    p.add_argument("--dt", type=float, default=0.005, help="the step of --long (s)")
    p.add_argument("--json", action="store_true", help="JSON lines only")
    a = p.parse_args(argv)
    sparse = a.solver == "lsqr" and a.pair == "consistent" and a.coarse > 0
    top = 200 if sparse else 60
    if not 8 <= a.nx <= top:
        why = ("sparse LSQR" if sparse
               else f"at most {MAX_PARTICLES} particles: a dense solve a step")
        raise SystemExit(f"exact_projection: --nx = {a.nx} is out of range [8, {top}] "
                         f"({why})")
    if not 0 <= a.coarse <= 4:
        raise SystemExit(f"exact_projection: --coarse = {a.coarse} is out of range [0, 4]")
    _positive("--cut", a.cut, 1.0)
    if a.history_cut is not None:
        _positive("--history-cut", a.history_cut, 1.0)
    _positive("--t-end", a.t_end, 0.5)
    _positive("--ref", a.ref, 0.1)
    _positive("--dt", a.dt, 0.1)
    for dt in a.dts:
        _positive("--dts", dt, 0.1)
    if min(a.dts) <= a.ref:
        raise SystemExit(f"exact_projection: --ref = {a.ref} must be below every "
                         f"--dts ({min(a.dts)})")
    if a.solver == "lsqr" and a.coarse == 0:
        raise SystemExit("exact_projection: --solver lsqr needs --coarse > 0")
    register(a.cut, a.history_cut, a.pair, a.coarse, a.solver, a.shift_limiter)
    for scheme in ("ipc2", NAME):
        row = (long_run(scheme, a.nx, a.dt, a.shifting or "xu") if a.long
               else order_study(scheme, a.nx, a.t_end, a.dts, a.ref, a.shifting))
        if scheme == NAME:
            row.update(pair=a.pair, coarse=a.coarse, solver=a.solver, cut=a.cut,
                       history_cut=a.history_cut, shift_limiter=a.shift_limiter)
        print(json.dumps(row), flush=True)
        if not a.json:
            if a.long:
                print("  " + "; ".join(f"t {r['t']}: L1 {100 * r['l1_error']:.2f} %, p range "
                                       f"{r['pressure_range']}" for r in row["records"]),
                      file=sys.stderr)
            else:
                print(f"  {scheme}: differences {row['diff']}, orders {row['orders']}",
                      file=sys.stderr)


if __name__ == "__main__":
    main()
