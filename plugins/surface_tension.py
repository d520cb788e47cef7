"""``surface_tension``: continuum surface force (CSF, Brackbill et al. 1992; paper eq. 12-13).

Each step: colour ``c = 1`` on the particles of the dispersed fluid(s) (every fluid with a
``region``), 0 on the bulk fluid; smoothed colour ``C`` (eq. 13, fluid neighbours); its
corrected gradient; unit normals ``n = grad C / |grad C|`` only where
``|grad C| > normal_threshold / h``; curvature ``kappa = -div n`` from reliable normals
only, then spread over the whole band as the ``|grad C|``-weighted mean of the reliable
values nearby; force density ``f = gamma kappa grad C``.

The threshold defaults to 0.05/h. Across the interface ``|grad C|`` peaks near ``0.5/h``
on a lattice (0.49/h measured on a lattice circle of r = 10 dx; a planar interface on a
continuum has ``15 / (7 pi h)`` = 0.68/h in 2D, 0.7/h in 3D: C rises from 0 to 1 over two
smoothing lengths each side); far from it the colour of
a uniform neighbourhood has a gradient at round-off. 0.05/h keeps the inner part of the
band, where ``n`` is well defined, and drops its fringes, where a few stray neighbours
would set the direction (the spurious-current source the paper names in section 5.1).

With ``balanced=True`` (default) the force is handed to the core as the interfacial
potential ``(gamma kappa, C)`` (hook ``sph_interfacial_potentials``, at the intermediate
positions ``x*``), which the core applies with the pressure's own operators: the pressure
equation gets the source ``2 sum_j V_j F_ij c_ij gamma kappa_ij (C_i - C_j)`` and the
corrector the acceleration ``B_i sum_j V_j gamma kappa_ij (C_j - C_i) c_ij F_ij r_ij``,
with the projection's per-pair ``c_ij = 1/rho_ij`` and ``kappa_ij`` the mean curvature of
the pair (of the one that has one). For a uniform curvature ``p = gamma kappa C`` then
cancels it exactly, whatever the density ratio and wherever the pair densities put the
interface: the force density is ``gamma kappa grad C`` and the jump ``gamma kappa``. (Added
in ``sph_forces`` as ``gamma kappa grad C / rho``, it is balanced only up to the mismatch
between the divergence of the source and the pressure gradient, which at a density ratio
puts a spurious pressure dip on the heavy side of the interface.)

``balanced=False`` adds the force in ``sph_forces``, and so does a scheme that never calls
``sph_interfacial_potentials`` (``paper``). Then with ``density_weighted=True`` the force is
divided by the mean of the two densities, not by the particle's own (Brackbill's density
scaling): at density ratio 1000 the light phase is not flung by the full capillary force.
A scheme that asks for the particle's own density (``paper``, eq. 19) gets that. For equal
densities the two are identical.

Spreading the curvature. The reliable particles' ``-div n`` is spread onto the band's
particles without a reliable normal as the ``|grad C|``-weighted mean of the reliable
curvatures within their support. With ``spread="band"`` (default) every particle of the
band takes that mean, a smoothing along the interface that also attenuates how the
curvature varies around a deformed drop; with ``spread="fringe"`` each reliable particle
keeps its own. On a lattice sphere (circle) strained continuously onto a spheroid
(ellipse), as a flow deforms a drop, ``band`` carries 0.85 (3D) / 0.94 (2D) of the exact
P2 (restoring) curvature at r = 6 dx and 0.98 / 0.97 at 10 dx, ``fringe`` 0.93 / 1.01 and
1.02 / 0.99 (``benchmarks/csf_curvature.py --shape strained``); a steady deformation is
inflated by about the inverse. Measured on every multi-phase case at its default (README):
``fringe`` brings ``ehd-drop`` (nx 96, r = 6 dx) 0.03-0.09 closer to Feng's D in eight of
its nine circulating cases (the least steady, (0.5, 3, 0.05), moves from 0.97 to 0.86)
and passes the 2D verdicts that ``band`` passes, but it raises
the spurious currents of a coarse light drop (density ratio 1000, viscosity ratio 100,
nx 20: capillary number up to 0.058 against 0.022, over tests/test_hard.py's 0.05) and the
static jumps (``laplace`` +1.47 % against +1.17 %, ``laplace-3d`` +2.95 % against
+2.27 %). In 3D it brings ``ehd-drop-3d``'s ratio-judged cases from 1.18-1.34 to
1.07-1.20 of Taylor's D (r = 6 dx). So ``band`` stays the default and ``fringe`` is the
choice for the deformation of drops at moderate density ratios.

``spread="interface"`` gives every particle of the band the curvature of the interface
itself, the ``C = 1/2`` level. Across the band each level set of C has its own curvature
(a sphere's ``2 / rho``): on the ``laplace-3d`` drop (r = 8 dx) ``band`` leaves 1.21 x
2/r at 0.65 r and 0.89 at 1.27 r. The balanced projection integrates the curvature over
the colour's rise, ``int gamma kappa dC``, so that variation lifts the static jump
(``laplace-3d`` +2.27 %, where the ``|grad C|``-weighted curvature is only +0.3 % off).
``interface`` fits ``kappa_j ~ a + b (C_j - 1/2)`` over each particle's reliable
neighbours (weights ``W_ij |grad C_j|``) and keeps ``a``, where the neighbourhood reaches
both sides of ``C = 1/2``; a particle whose neighbourhood does not takes the mean of its
fitted neighbours' values. Measured with it at each case's default (README, "Curvature
across the band"): ``laplace`` +0.78 %, ``laplace-3d`` +0.92 % (passes its 2 %), Hysing's
five metrics all closer to the reference; but the circulating ``ehd-drop`` cases read
1.13-1.30 of Feng's D (against 0.97-1.30 with ``band``, larger at the smallest Ca_E), the
sheared drop +27.2 % of D = Ca (+24.9 %), the coarse light drop's spurious capillary
number reaches 0.038 (0.022), and the ``|grad C|``-weighted P2 curvature of a deformed
drop is 2-7 % lower. A released ellipse's mode-2 frequency
(``benchmarks/drop_oscillation.py``) orders the three the same way: at r = 8 dx its
omega^2 is 2.6 % below ``band``'s with ``interface``, 4.0 % above with ``fringe``, the gaps
closing with resolution. So ``band`` stays the default.

Carrying the curvature to the interface (``to_interface=True``). Before it is spread,
each reliable ``-div n`` is the curvature of the level set of C through its particle,
not of the interface: a sphere's level set at depth ``t`` below it has ``2 / (r - t)``.
With ``to_interface`` each is carried along its normal to the ``C = 1/2`` level,
``kappa_0 = kappa / (1 + kappa t / (dim - 1))``, the depth ``t`` read from the particle's
colour through the profile a planar interface has on a continuum (``C(t) = 1/2 + int_0^t
W1``, with ``W1`` the kernel integrated along the interface; exact for spheres and
circles, the mean of the principal curvatures' shifts elsewhere, capped at ``|kappa t /
(dim - 1)| <= 0.5``). Unlike ``interface`` it fits nothing and smooths nothing along the
interface, and it works with ``band`` and ``fringe`` alike. On the lattice circle and
sphere at rest the band's inner / outer curvature goes from 1.134 to 0.963 (2D, r = 8
dx) and from 1.216 to 0.966 (3D, r = 6 dx). It is the default: at every multi-phase
case's default (README, "Curvature carried to the interface") every verdict that passed
still passes, ``laplace-3d`` goes from +2.27 % (fail) to +1.35 % (pass), ``ehd-drop-3d``'s
judged ratios from 1.14-1.23 to 1.05-1.12, and the coarse light drop's spurious capillary
number from 0.022 to 0.007 (the strained sphere's P2 curvature at 6 dx: 0.86 -> 0.91).

Time-step limit: ``0.25 sqrt(rho_mean h^3 / (2 pi gamma))`` with ``rho_mean`` the mean
density of the two fluids at the interface (Brackbill et al. 1992: a capillary wave moves
the mass of both sides; :func:`sphframe.timestep.interface_density`). It had ``rho_min``,
1/500 of that at density ratio 1000; the core's force limit ``0.25 sqrt(h / |a|)`` still
bounds a particle's own capillary kick where the force is applied per particle.

Energy budget: the diagnostic ``surface_energy`` is ``gamma sum_i V_i |grad C_i|`` (J m-1 in 2D,
J in 3D) with the colour and its gradient at the positions of the record: ``gamma`` times the
interface length, as ``|grad C|`` integrates to one across the interface. The diagnostic
``capillary_number`` is ``mu_max |v|max / gamma`` (the spurious-current measure of a drop
at rest).
"""

from __future__ import annotations

import math

import numpy as np

from sphframe import diagnostics as dg
from sphframe import operators as op
from sphframe.hookspecs import hookimpl
from sphframe.kernel import w0
from sphframe.plugin import Plugin, extensive_unit
from sphframe.scene import check_flag, check_number
from sphframe.state import FieldSpec
from sphframe.timestep import interface_density

from ._surface_tension_kernels import (
    csf_acceleration,
    curvature,
    curvature_at_interface,
    curvature_to_interface,
    extend_fitted,
    normal_weights,
    planar_depth_table,
    unit_normals,
)

#: how the curvature is spread over the band (see the module notes)
SPREADS = ("band", "fringe", "interface")
#: the largest |kappa t / (dim - 1)| the carrying to the interface applies
TO_INTERFACE_LIMIT = 0.5


class SurfaceTension(Plugin):
    """CSF surface tension with coefficient ``gamma`` (N m-1, >= 0)."""

    name = "surface_tension"
    dimensions = (2, 3)
    provides = ("colour", "colour_gradient", "normal", "curvature")
    requires = ("correction_fluid",)

    def __init__(self, gamma=0.0728, normal_threshold=0.05, density_weighted=True,
                 balanced=True, spread="band", to_interface=True):
        self.gamma = check_number("surface_tension", "gamma", gamma, lo=0.0)
        self.normal_threshold = check_number("surface_tension", "normal_threshold",
                                             normal_threshold, lo=0.0, hi=1.0, lo_open=True)
        self.density_weighted = check_flag("surface_tension", "density_weighted",
                                           density_weighted)
        self.balanced = check_flag("surface_tension", "balanced", balanced)
        if spread not in SPREADS:
            raise ValueError(f"surface_tension: spread must be one of {list(SPREADS)} ('band': "
                             f"every band particle takes the |grad C|-weighted mean of the "
                             f"reliable curvatures nearby; 'fringe': a particle with a "
                             f"reliable normal keeps its own; 'interface': every band "
                             f"particle takes the curvature of the C = 1/2 level nearby), "
                             f"got {spread!r}")
        self.spread = spread
        # each reliable curvature carried along its normal to C = 1/2 before the spreading
        self.to_interface = check_flag("surface_tension", "to_interface", to_interface)

    def params(self):
        return {"gamma": self.gamma, "units": "N m-1", "normal_threshold_times_h":
                self.normal_threshold, "density_weighted": self.density_weighted,
                "balanced": self.balanced, "spread": self.spread,
                "to_interface": self.to_interface}

    @hookimpl
    def sph_validate(self, scene):
        if len(scene.fluids) < 2:
            raise ValueError("surface_tension: the scene has one fluid; surface tension needs "
                             "an interface between at least two fluids")

    @hookimpl
    def sph_declare_fields(self, scene):
        return [
            FieldSpec("colour", (), long_name="smoothed colour function (eq. 13)", saved=True,
                      owner=self.name),
            FieldSpec("colour_gradient", ("dim",), units="m-1", long_name="gradient of colour",
                      owner=self.name),
            FieldSpec("normal", ("dim",), long_name="interface unit normal", owner=self.name),
            FieldSpec("curvature", (), units="m-1", long_name="interface curvature",
                      saved=True, owner=self.name),
        ]

    @hookimpl
    def sph_configure(self, scene, state, scheme):
        nf = state.n_fluid
        # a scheme without the balanced-force hook gets the force in sph_forces, and one
        # that divides forces by the particle's own density (the paper's) gets that
        self._balanced = self.balanced and getattr(scheme, "balanced_forces", True)
        own = getattr(scheme, "own_density_forces", False)
        dispersed = scene.dispersed
        self._c = np.zeros(state.n)
        self._col_star = np.zeros(state.n)
        self._grad_diag = np.zeros((state.n, state.dim))
        self._dispersed = dispersed
        self._valid = np.zeros(nf, dtype=np.int64)
        self._reliable = np.zeros(nf, dtype=np.bool_)
        self._kraw = np.zeros(nf)
        if self.to_interface:                      # depth below a planar interface, from C
            self._depth = planar_depth_table(state.dim)
        if self.spread == "interface":             # the fit's values and where it applies
            self._kfit = np.zeros(nf)
            self._fitted = np.zeros(nf, dtype=np.int8)
        rho = np.array([f.rho for f in scene.fluids])
        self._rho_mean = interface_density(scene)
        # the force's density: the two phases' mean (Brackbill) or the particle's own
        self._rho_ref = (np.full(nf, 0.5 * (rho[dispersed].mean() + rho[~dispersed].mean()))
                         if self.density_weighted and not own else state.rho)
        self._h = state.h
        self._phi = np.zeros(state.n)
        self._weight = np.zeros(state.n)
        self._mu = max(f.mu for f in scene.fluids)

    @hookimpl
    def sph_auxiliary(self, state, nbrs):
        nf = state.n_fluid
        ph = state.phase[:nf]
        self._c[:nf] = self._dispersed[ph]
        col = state["colour"]
        op.shepard(state, nbrs, self._c, col)
        grad = op.gradient(state, nbrs, col, state["colour_gradient"])
        unit_normals(grad, nf, self.normal_threshold / state.h, state["normal"], self._valid)
        curvature(nbrs.offsets, nbrs.j, nbrs.rx, nbrs.ry, nbrs.rz, nbrs.f, state.vol,
                  state["normal"], self._valid, nf, self._kraw)
        if self.to_interface:
            curvature_to_interface(self._kraw, self._valid, col, self._depth, state.h,
                                   state.dim, TO_INTERFACE_LIMIT, nf)
        # spread over the band: the |grad C|-weighted mean of the reliable curvatures
        normal_weights(grad, self._valid, nf, self._weight)
        if self.spread == "interface":
            curvature_at_interface(nbrs.offsets, nbrs.j, nbrs.w, w0(state.h, state.dim),
                                   self._kraw, col, self._weight, nf, self._kfit,
                                   self._fitted)
            extend_fitted(nbrs.offsets, nbrs.j, nbrs.w, self._kfit, self._fitted, nf,
                          state["curvature"])
        else:
            op.shepard(state, nbrs, self._kraw, state["curvature"], weights=self._weight)
        if self.spread == "fringe":
            np.equal(self._valid, 1, out=self._reliable)
            np.copyto(state["curvature"][:nf], self._kraw, where=self._reliable)

    @hookimpl
    def sph_forces(self, state, acc):
        if self._balanced:
            return
        nf = state.n_fluid
        csf_acceleration(self.gamma, state["curvature"], state["colour_gradient"],
                         self._rho_ref, nf, acc)

    @hookimpl
    def sph_interfacial_potentials(self, state, nbrs):
        if not self._balanced or self.gamma == 0.0:
            return None
        # colour at x* (the phases travel with the particles); curvature from x^n
        op.shepard(state, nbrs, self._c, self._col_star)
        np.multiply(state["curvature"], self.gamma, out=self._phi)
        return [(self._phi, self._col_star)]

    @hookimpl
    def sph_diagnostics(self, state, nbrs):
        nf = state.n_fluid
        self._c[:nf] = self._dispersed[state.phase[:nf]]
        col = self._col_star                        # scratch: colour of these positions
        op.shepard(state, nbrs, self._c, col)
        grad = op.gradient(state, nbrs, col, self._grad_diag)
        # the interface length (2D) or area (3D), sum V |grad C|
        length = float((state.vol[:nf] * np.sqrt((grad * grad).sum(axis=1))).sum())
        what = "length" if state.dim == 2 else "area"
        out = {"surface_energy": (self.gamma * length, extensive_unit("J", state.dim),
                                  f"gamma times the interface {what}, gamma sum V |grad C|")}
        if self.gamma > 0:
            v = state.v[:nf]
            vmax = float(np.sqrt((v * v).sum(axis=1).max()))
            out["capillary_number"] = (dg.capillary_number(self._mu, vmax, self.gamma), "1",
                                       "spurious-current capillary number mu |v|max / gamma")
        return out

    @hookimpl
    def sph_dt_limit(self):
        if self.gamma == 0.0:
            return None
        return (0.25 * math.sqrt(self._rho_mean * self._h**3 / (2 * math.pi * self.gamma)),
                "surface tension (0.25 sqrt(rho_mean h^3 / (2 pi gamma)))",
                "the capillary time-step limit dominates; reduce dx or gamma, or check the "
                "density ratio of the phases")
