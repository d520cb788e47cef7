"""A drop in plane Couette flow, with or without an electric field (paper section 5.4).

Geometry and fluids (paper): a box 16 r long (periodic in x) and H = 4 r high between two
no-slip plates moving at -U0/2 (bottom) and +U0/2 (top), U0 = 0.02 m/s; a drop of radius
r = H/4 at the centre, initially at rest, the bulk starting from the undisturbed Couette
profile u = U0 (y/H - 1/2); rho1 = rho2 = 1000 kg/m3, mu1 = mu2 = 0.2 Pa s, gamma = 0.02
N/m, no gravity; pressure gauge at the top plate. The paper's resolution is 400 x 100
particles; ``nx`` counts particles along x (a multiple of 4).

Dimensionless groups (paper eq. 32), with E0 = 1 V/m the imposed field:

* Re = rho2 U0 r / mu2 = 1 gives r = mu2 / (rho2 U0) = 0.2 / (1000 * 0.02) = 0.01 m
  (so H = 0.04 m, length 0.16 m);
* We = rho2 U0^2 r / gamma = 1000 * 0.02^2 * 0.01 / 0.02 = 0.2, as the paper states (a
  check: gamma and r are both fixed already);
* Ei = rho2 U0^2 / (eps2 E0^2) = 50 gives eps2 = rho2 U0^2 / (Ei E0^2) = 0.4 / 50 =
  0.008 F/m.

These numbers make the field weak: the electric stress eps2 E0^2 = 0.008 Pa against the
capillary pressure gamma / r = 2 Pa, an electric capillary number Ca_E = eps2 E0^2 r /
gamma = 0.004, so by the small-deformation theory the field moves D_f by at most about
Ca_E |R^2 + 1 - 3S + R| / (3 (1 + R)^2) ~ 0.01 (measured: under 0.001). The paper's Fig. 9
shows much larger field effects; a reading that fits them is a potential difference of 1 V
across the gap (E0 = 25 V/m, Ca_E = 2.5, Ei = 0.08). ``E0`` (V/m) sets the field with
eps2 kept at its Ei = 50 value, to run that reading.

The drop's properties follow from the ratios S = eps1/eps2 and R = sigma1/sigma2; sigma2
itself only sets the charge relaxation time eps/sigma, which the quasi-static leaky
dielectric model does not see, so any positive value does (default 1 S/m). The plates
carry the potentials 0 (bottom) and E0 H (top): a uniform field of magnitude E0 normal to
the plates. With ``field=False`` (CLI ``--no-field``) the same shear runs without the
``ehd`` plugin, and nothing electric is imported.

The shear rate is G = U0/H = 0.5 1/s and the capillary number Ca = mu2 G r / gamma = 0.05;
t* = t U0 / r (t* = 1 is 0.5 s). ``H_over_r`` (default 4, the paper's 2r/H = 0.5) widens
the gap at the same shear rate (plate speeds scaled, t* kept in units of the paper's r/U0)
to measure the walls' effect. Diagnostics in the history (the ``interface`` plugin plus
this case's ``couette_drop`` plugin): ``drop_deformation`` is D_f = (Lmax - Lmin)/(Lmax +
Lmin) of paper eq. 33 with the diameters from the drop's second moments, ``drop_inclination``
the angle (degrees) of its major axis to the flow direction +x, ``t_star``.

Small-deformation theory (2D, Stokes, unbounded): only the strain part e = G/2 of the
shear deforms the drop. Writing the outer and inner stream functions for a circle in pure
strain (the r^2, r^0, r^-2 and r^2, r^4 terms of sin 2theta) and imposing zero normal
velocity, continuous tangential velocity and tangential stress on r = a leaves a normal
stress jump of 6 mu e cos 2theta whatever the viscosity ratio; the curvature of r = a (1 +
delta cos 2theta) changes by 3 delta cos 2theta / a, so delta = 2 mu e a / gamma and
D = delta = mu G a / gamma = Ca, with the major axis along the extensional direction, 45
degrees to the flow. (The 3D counterpart is Taylor's D = Ca (19 lambda + 16)/(16 lambda +
16).) That D = Ca is the reference ``validate`` judges, in its unbounded limit: the shear
alone to t* = 5 with the gap widened to H / r = 16 (D_f within 10 % of Ca, inclination
within 3 degrees of 45: validation table), with H / r = 8 and the paper's 4 reported beside
it; the plates (2r/H = 0.5 at H / r = 4) and the finite Re raise D and lower the angle.
The plates' part is computed exactly to first order (:func:`confined_deformation`, the same
stream functions between the walls: 1.445 / 1.096 / 1.012 Ca at H / r = 4 / 8 / 16) and
reported beside each gap; the drop Reynolds number Re_drop = rho G r^2 / mu = 0.25 adds
6.5 % (``Re_drop`` sets it through the density alone; at H / r = 16, nx = 160, D_f reads
1.148 / 1.085 / 1.078 Ca and the inclination 44.9 / 42.4 / 41.9 degrees at Re_drop = 0.25
/ 0.05 / 0.01, README), and the rest is the discretisation, which shrinks with r / dx:
1.148 / 1.121 / 1.098 Ca at nx = 160 / 208 / 272 (r = 10 / 13 / 17 dx), so the case's
default is nx = 272. The 45 degrees is the Ca -> 0 limit: the mode-2 relaxation rate
gamma / (2 a mu) (lambda = 1) against the shear's rotation puts the Stokes drop at 45 -
atan(2 Ca) / 2 = 42.1 degrees at Ca = 0.05.

Shifting here is ``Shifting(speed="relative")``: the paper's form scales every shift by
|v|max, which between the plates is their speed, so it shifted the slow drop in the middle
4 times harder at H / r = 16 than at 4 (D_f +9 % there).
"""

from __future__ import annotations

import operator

import numpy as np

from ..geometry import Box, Circle
from ..hookspecs import hookimpl
from ..plugin import Plugin
from ..scene import Fluid, Scene, check_number
from . import Case, Param
from .laplace import capillary_time


def _clamped_biharmonic(k2, rhs, dy):
    """Solve ``(d^2/dy^2 - k2)^2 psi = rhs`` on the interior rows of a uniform grid with
    ``psi = psi' = 0`` at both ends (second order; the ghost row beyond each wall mirrors
    the first interior one)."""
    from scipy.linalg import solve_banded

    n = rhs.shape[0]
    ab = np.zeros((5, n), complex)
    ab[0, 2:] = ab[4, :-2] = 1.0 / dy**4
    ab[1, 1:] = ab[3, :-1] = -4.0 / dy**4 - 2 * k2 / dy**2
    ab[2] = 6.0 / dy**4 + 4 * k2 / dy**2 + k2 * k2
    ab[2, 0] += 1.0 / dy**4
    ab[2, -1] += 1.0 / dy**4
    return solve_banded((2, 2), ab, rhs)


def _ring_response(gap, length, n_mode, parity, basis, grid, width, n_theta=128):
    """Radial velocity modes on r = 1 of the Stokes flow (mu = 1) that an inward normal force
    layer ``cos`` / ``sin`` (n theta) on the unit circle drives, centred between no-slip walls
    ``gap`` apart, periodic in x with period ``length``: Fourier in x, the stream function's
    biharmonic equation by finite differences across the gap for each wavenumber (``psi =
    psi' = 0`` on the walls), the x-mean flow from ``u'' = -<f_x>`` with ``u = 0`` there.
    The velocity is evaluated on ``n_theta`` points of the circle itself (Fourier sums in x,
    a cubic spline across the rows in y), so the modes are projected exactly."""
    from scipy.interpolate import CubicSpline
    from scipy.linalg import solve_banded

    nx, ny = int(round(length / grid)), int(round(gap / grid)) + 1
    x = (np.arange(nx) + 0.5) * length / nx - length / 2
    y = np.linspace(-gap / 2, gap / 2, ny)
    dy = y[1] - y[0]
    X, Y = np.meshgrid(x, y, indexing="ij")
    R = np.maximum(np.hypot(X, Y), 1e-12)
    TH = np.arctan2(Y, X)
    layer = np.exp(-0.5 * ((R - 1.0) / width) ** 2) / (np.sqrt(2 * np.pi) * width)
    fr = -(np.sin(n_mode * TH) if parity == "sin" else np.cos(n_mode * TH)) * layer
    fx = np.fft.fft(fr * X / R, axis=0)
    fy = np.fft.fft(fr * Y / R, axis=0)
    k = 2 * np.pi * np.fft.fftfreq(nx, length / nx)
    dfx = np.zeros_like(fx)
    dfx[:, 1:-1] = (fx[:, 2:] - fx[:, :-2]) / (2 * dy)
    curl = 1j * k[:, None] * fy - dfx                # d f_y / dx - d f_x / dy
    psi = np.zeros_like(curl)
    for m in range(1, nx):
        psi[m, 1:-1] = _clamped_biharmonic(k[m] ** 2, curl[m, 1:-1], dy)
    n = ny - 2
    tri = np.zeros((3, n))
    tri[0, 1:] = tri[2, :-1] = 1.0 / dy**2
    tri[1] = -2.0 / dy**2
    u0 = np.zeros(ny)
    u0[1:-1] = solve_banded((1, 1), tri, -np.real(fx[0, 1:-1]) / nx)
    # x-Fourier coefficients of u (the mean row holds the mean flow) and v
    uh = np.zeros_like(psi)
    uh[:, 1:-1] = (psi[:, 2:] - psi[:, :-2]) / (2 * dy)
    uh[0] = u0 * nx
    vh = -1j * k[:, None] * psi
    if nx % 2 == 0:
        uh[nx // 2] = vh[nx // 2] = 0.0             # the Nyquist mode has no real derivative
    theta = 2 * np.pi * np.arange(n_theta) / n_theta
    px, py = np.cos(theta), np.sin(theta)
    rows = np.abs(y) < 1.0 + 10 * grid
    phase = np.exp(1j * np.outer(k, px - x[0]))
    u = np.real((CubicSpline(y[rows], uh[:, rows], axis=1)(py) * phase).sum(axis=0)) / nx
    v = np.real((CubicSpline(y[rows], vh[:, rows], axis=1)(py) * phase).sum(axis=0)) / nx
    ur = u * px + v * py
    out = []
    for m, par in basis:
        b = np.sin(m * theta) if par == "sin" else np.cos(m * theta)
        out.append(float(ur @ b / (b @ b)))
    return np.array(out)


def _first_order_deformation(h_over_r, l_over_r, modes, grid, width):
    basis = [(m, p) for m in modes for p in ("cos", "sin")]
    mob = np.column_stack([_ring_response(h_over_r, l_over_r, m, p, basis, grid, width)
                           for m, p in basis])
    # u = G y is E r sin 2 theta radially (E = G / 2 = 1 here, so Ca = mu G r / gamma = 2)
    imposed = np.array([1.0 if b == (2, "sin") else 0.0 for b in basis])
    force = np.linalg.solve(mob, -imposed)
    eps = force / np.array([m * m - 1.0 for m, _ in basis])
    return float(np.hypot(eps[0], eps[1]) / 2.0)


def confined_deformation(h_over_r, l_over_r=16.0, modes=(2, 4, 6), grid=0.02, width=0.04):
    """D / Ca of a drop (viscosity ratio 1) at the centre of plane Couette flow between walls
    ``h_over_r`` radii apart, periodic every ``l_over_r`` radii, to first order in Ca (Stokes,
    the counterpart of D = Ca with the case's plates and period): the shape modes ``eps_n``
    (cos and sin of n theta, n in ``modes``) are those whose restoring layers ``(n^2 - 1)
    gamma eps_n / r`` drive a flow cancelling the imposed strain's radial velocity on the
    circle (the layers' mobility matrix from :func:`_ring_response`); D = |eps_2|. A layer
    of width w errs by O(w^2): the result is extrapolated to a sharp interface from ``2
    width`` and ``width``. 1.445 / 1.096 / 1.012 at H / r = 4 / 8 / 16 (the walls raise D,
    the 16 r period lowers it: by 1.4 % with the plates 64 r apart), within 1e-3 of finer
    grids and narrower layers."""
    h_over_r = check_number("confined_deformation", "h_over_r", h_over_r, lo=2.0,
                            lo_open=True)
    l_over_r = check_number("confined_deformation", "l_over_r", l_over_r, lo=2.0,
                            lo_open=True)
    grid = check_number("confined_deformation", "grid", grid, lo=0.0, hi=0.1, lo_open=True)
    width = check_number("confined_deformation", "width", width, lo=grid, hi=0.2)
    try:
        whole = [operator.index(m) for m in modes]        # ints, numpy's too; no floats
    except TypeError:
        whole = None
    if whole is None or 2 not in whole or min(whole) < 2 or len(set(whole)) != len(whole):
        raise ValueError(f"confined_deformation: modes must be distinct whole numbers >= 2 "
                         f"that include 2, got {modes!r}")
    modes = tuple(whole)
    wide = _first_order_deformation(h_over_r, l_over_r, modes, grid, 2 * width)
    narrow = _first_order_deformation(h_over_r, l_over_r, modes, grid, width)
    return (4.0 * narrow - wide) / 3.0


def load_ehd():
    """The ``EHD`` plugin class, imported only when the field is on."""
    from ..plugins import EHD

    return EHD


class CouetteProfile:
    """``initial_velocity``: the undisturbed Couette profile outside the drop, rest inside."""

    def __init__(self, U0, H, drop):
        self.U0, self.H, self.drop = U0, H, drop

    def __call__(self, x):
        v = np.zeros_like(x)
        v[:, 0] = self.U0 * (x[:, 1] / self.H - 0.5)
        v[self.drop.contains(x)] = 0.0
        return v


class CouetteDropDiagnostics(Plugin):
    """Records ``t_star`` = t U0 / r and the major axis' inclination to the flow (degrees)."""

    name = "couette_drop"

    def __init__(self, U0, r):
        self.U0 = check_number("couette_drop", "U0", U0, lo=0.0, lo_open=True)
        self.r = check_number("couette_drop", "r", r, lo=0.0, lo_open=True)
        self._disp = None

    def params(self):
        return {"U0": self.U0, "r": self.r}

    @hookimpl
    def sph_configure(self, scene, state):
        self._disp = scene.dispersed

    @hookimpl
    def sph_diagnostics(self, state):
        from .. import diagnostics as dg

        nf = state.n_fluid
        inside = self._disp[state.phase[:nf]]
        _, _, ang = dg.axes(state.x[:nf], state.vol[:nf], inside)
        return {"t_star": (state.t * self.U0 / self.r, "1", "dimensionless time t U0 / r"),
                "drop_inclination": (float(np.degrees(ang)), "degree",
                                     "angle of the drop's major axis to the flow (+x)")}


class CouetteDrop(Case):
    name = "couette-drop"
    description = "drop in Couette flow, Re 1, We 0.2, Ei 50; S, R, field (paper 5.4)"
    metric = "steady deformation D_f (no field) against 2D small-deformation theory D = Ca"
    #: r = 17 dx: the coarsest of the studied 160 / 208 / 256 / 272 at which the verdict's
    #: D_f is within its 10 % (README, verdicts): 1.148 / 1.121 / 1.106 / 1.098 Ca at
    #: H / r = 16, the rest of the excess being the drop Reynolds
    #: number's (6.5 %) and the walls' (1.2 %); the validation takes about 25 minutes of
    #: one core, against 3 at nx 160
    default_nx = 272
    min_nx = 32
    resolutions = (160, 208, 272)
    params = {"S": Param(lo=0.0, lo_open=True, hi=1e3, help="permittivity ratio eps1/eps2"),
              "R": Param(lo=0.0, lo_open=True, hi=1e3, help="conductivity ratio sigma1/sigma2"),
              "field": Param(kind="bool", help="electric field on (ehd plugin)"),
              "sigma2": Param(lo=0.0, lo_open=True, help="bulk conductivity (S m-1)"),
              "t_star_end": Param(lo=0.0, lo_open=True, help="end time in t* = t U0 / r"),
              "gamma": Param(lo=0.0, lo_open=True, help="surface tension (N m-1)"),
              "H_over_r": Param(lo=2.0, lo_open=True, hi=16.0,
                                help="gap over drop radius (paper 4)"),
              "E0": Param(lo=0.0, lo_open=True, hi=1e6,
                          help="applied field (V m-1); eps2 stays at the Ei = 50 value"),
              "Re_drop": Param(lo=0.0, lo_open=True, hi=10.0,
                               help="drop Reynolds number rho G r^2 / mu (paper 0.25), set "
                                    "by both fluids' density at the same mu, gamma and "
                                    "shear rate")}
    U0, rho, mu, E0 = 0.02, 1000.0, 0.2, 1.0
    Re, Ei = 1.0, 50.0

    @property
    def r(self):
        return self.mu * self.Re / (self.rho * self.U0)            # Re = rho U0 r / mu

    @property
    def Re_drop_paper(self):
        """The paper's drop Reynolds number rho G r^2 / mu with G = U0 / (4 r): Re / 4."""
        return self.Re / 4.0

    @property
    def eps2(self):
        return self.rho * self.U0**2 / (self.Ei * self.E0**2)      # Ei = rho U0^2/(eps E0^2)

    def scene(self, nx, S=1.0, R=1.0, field=True, sigma2=1.0, t_star_end=1.0, gamma=0.02,
              H_over_r=4.0, E0=None, Re_drop=None, **params):
        from ..plugins import Interface, Periodic, Shifting, SurfaceTension, Walls

        nx = self.check_nx(nx)
        # the parameters arrive checked against ``params`` (Case wraps scene)
        ny = nx * H_over_r / 16.0
        if abs(ny - round(ny)) > 1e-9:
            raise ValueError(f"case {self.name}: nx = {nx} must give a whole number of "
                             f"particles across the gap, nx * H_over_r / 16 = {ny:g}; with "
                             f"H_over_r = 4 nx must be a multiple of 4")
        r = self.r
        # a wider gap (H_over_r > 4, a study of confinement) keeps the shear rate U0 / (4 r)
        U0 = self.U0 * H_over_r / 4.0
        H, L = H_over_r * r, 16 * r
        drop = Circle((L / 2, H / 2), r)
        # another drop Reynolds number by the density alone: Ca, the shear rate and the
        # viscous and capillary forces stay the paper's (and so does the volume
        # relaxation's time below, which is the paper's fluids' capillary time)
        rho = self.rho if Re_drop is None else self.rho * Re_drop / self.Re_drop_paper
        bulk = Fluid("bulk", rho=rho, mu=self.mu)
        inner = Fluid("drop", rho=rho, mu=self.mu, region=drop)
        physics = ["viscosity", SurfaceTension(gamma), Interface(radius=r),
                   CouetteDropDiagnostics(self.U0, r)]
        meta = {"case": self.name, "nx": nx, "r": r, "H": H, "U0": U0, "gamma": gamma,
                "rho": rho, "mu": self.mu, "field": field, "t_star_end": t_star_end,
                "H_over_r": H_over_r, "t_star_unit": r / self.U0,
                "Re": rho * U0 * r / self.mu, "We": rho * U0**2 * r / gamma,
                "Ca": self.mu * (U0 / H) * r / gamma,
                "Re_drop": rho * (U0 / H) * r * r / self.mu}
        if field:
            EHD = load_ehd()
            eps2 = self.eps2
            bulk = Fluid("bulk", rho=rho, mu=self.mu, eps=eps2, sigma=sigma2)
            inner = Fluid("drop", rho=rho, mu=self.mu, eps=S * eps2, sigma=R * sigma2,
                          region=drop)
            e0 = self.E0 if E0 is None else E0
            physics.append(EHD(potential={"bottom": 0.0, "top": e0 * H}))
            meta.update(S=S, R=R, eps2=eps2, sigma2=sigma2, E0=e0,
                        Ei=rho * U0**2 / (eps2 * e0**2),
                        Ca_E=eps2 * e0**2 * r / gamma)
        return Scene(domain=Box(L, H), dx=L / nx, fluids=[bulk, inner], physics=physics,
                     boundaries=[Periodic("x"),
                                 Walls(bottom="no-slip", top="no-slip",
                                       velocity={"bottom": (-U0 / 2, 0.0),
                                                 "top": (U0 / 2, 0.0)})],
                     initial_velocity=CouetteProfile(U0, H, drop), pressure_reference="top",
                     # shifting scaled by the flow's speed relative to each particle, not by
                     # the plates' (the paper's |v|max): between plates at +-U0/2 that would
                     # shift the slow drop in the middle by U0, 4 times harder at H / r = 16
                     # than at 4, and raise D_f by 9 % there (README, couette-drop)
                     shifting=Shifting(speed="relative"),
                     # an eighth of the capillary time: at nx = 160 the rate the older 5 %
                     # per step had
                     volume_relaxation_time=capillary_time(self.rho, r, gamma) / 8.0,
                     name=self.name, meta=meta)

    def t_end(self, scene):
        return scene.meta["t_star_end"] * scene.meta["t_star_unit"]

    def output_every(self, scene):
        # every 0.05 t*, and at least 10 records
        return min(0.05 * scene.meta["t_star_unit"], self.t_end(scene) / 10)

    def evaluate(self, ds, scene):
        m = scene.meta
        d = ds["drop_deformation"].values
        ang = ds["drop_inclination"].values
        ts = ds["t_star"].values
        n = max(2, int(round(0.2 * len(d))))             # the last 20 % of the records
        d_end, a_end = float(np.mean(d[-n:])), float(np.mean(ang[-n:]))
        half = n // 2
        drift = float(abs(np.mean(d[-half:]) - np.mean(d[-n:-half])) / max(abs(d_end), 1e-12))
        a = ds["drop_area"].values
        return d_end, m["Ca"], {
            "field": m["field"], "t_star_end": float(ts[-1]), "inclination_deg": a_end,
            "theory_inclination_deg": 45.0, "D_f_drift": drift,
            "area_change": float(a[-1] / a[0] - 1.0), "Ca": m["Ca"], "Re": m["Re"],
            "Re_drop": m["Re_drop"],
            "We": m["We"], "H_over_r": m["H_over_r"]}

    #: the gaps ``validate`` runs: the reference gap (16) judged, the others reported
    validation_gaps = (16, 8, 4)

    def validate(self, nx=None, out=None, progress=False, threads=None, **params):
        """The unbounded limit: no field, to t* = 5 (steady), at H / r = 16 against D = Ca
        and 45 degrees (validation table); H / r = 8 and the paper's 4 reported beside it.
        Each gap also reports the confined small-deformation value
        (:func:`confined_deformation`, ``D_f_H*_confined``), which the walls and the period
        raise above Ca by 1.2 % at H / r = 16, 9.6 % at 8 and 45 % at 4.
        ``out``: history stem, one file per gap (``STEM-H16.nc`` ...)."""
        import os
        import time

        nx = self.check_nx(self.default_nx if nx is None else nx)
        for key in ("H_over_r", "field", "S", "R", "sigma2", "E0"):
            if key in params:
                raise ValueError(f"case {self.name}: validate runs the shear alone at H / r = "
                                 f"{', '.join(map(str, self.validation_gaps))} (the reference "
                                 f"D = Ca is the no-field unbounded limit); {key} is a "
                                 f"parameter of run, not of validate")
        params = {"t_star_end": 5.0, **params, "field": False}
        stem = os.fspath(out)[:-3] if out is not None and os.fspath(out).endswith(".nc") \
            else out
        extra, runs, areas, steps, t0 = {}, [], [], 0, time.perf_counter()
        for gap in self.validation_gaps:
            path = None if stem is None else f"{stem}-H{gap:g}.nc"
            sim, ds, wall = self.run(nx, out=path, progress=progress, threads=threads,
                                     H_over_r=float(gap), **params)
            d, ca, ex = self.evaluate(ds, sim.scene)
            tag = f"H{gap:g}"
            confined = ca * confined_deformation(gap)
            extra[f"D_f_{tag}"] = d
            extra[f"D_f_{tag}_reference"] = ca
            extra[f"D_f_{tag}_confined"] = confined
            extra[f"inclination_{tag}"] = ex["inclination_deg"]
            extra[f"D_f_drift_{tag}"] = ex["D_f_drift"]
            runs.append({"H_over_r": gap, "n_particles": sim.state.n_fluid,
                         "n_steps": sim.state.step, "wall_s": round(wall, 2), "D_f": d,
                         "D_f_confined": confined, "D_f_over_confined": d / confined,
                         "inclination_deg": ex["inclination_deg"], "D_f_drift": ex["D_f_drift"],
                         "t_star_end": ex["t_star_end"], "area_change": ex["area_change"]})
            areas.append(ex["area_change"])
            steps += sim.state.step
            if gap == self.validation_gaps[0]:
                first, n_first, ref = sim, sim.state.n_fluid, ca
        # the drop Reynolds number the runs had (the paper's 0.25 unless Re_drop was given)
        extra.update(Ca=ref, max_area_change=max(areas, key=abs), runs=runs,
                     Re_drop=first.scene.meta["Re_drop"])
        return self.result(nx, first, extra[f"D_f_H{self.validation_gaps[0]:g}"], ref, extra,
                           time.perf_counter() - t0, n_particles=n_first, n_steps=steps)
