"""``ehd``: leaky-dielectric electrohydrodynamics, quasi-static (paper eq. 14-17).

Each fluid carries a permittivity ``eps`` (F m-1) and a conductivity ``sigma`` (S m-1).
Every step, at the positions ``x^n`` and before the forces:

1. the potential from charge conservation with instantaneous relaxation,
   ``div(sigma grad phi) = 0``, by the public elliptic solve
   (:class:`sphframe.operators.EllipticSolver`: assembled like the pressure equation, a
   symmetric M-matrix ``-V L``, AMG-preconditioned CG), warm-started from the previous
   potential, its hierarchy carried across particle re-sorts (``sph_reordered``);
2. the field ``E = -grad phi`` (corrected gradient, eq. 7, over fluid neighbours);
3. the free charge ``q = div(eps E) = -div(eps grad phi)`` (eq. 16) in the same discrete
   form as the potential's operator, so that it vanishes to solver tolerance wherever
   ``eps / sigma`` is uniform (in a single fluid, in particular) and the total charge of a
   region is the discrete flux of ``eps E`` through its edge (exactly so on a uniform
   lattice; the per-row lattice normalisation 2/tr(a) makes it approximate elsewhere);
4. the force density ``f = div T`` with the Maxwell stress ``T = eps (E E - |E|^2 I / 2)``
   (eq. 14-15; ``force="stress"``, default), the corrected gradient of each component of
   ``T``; or, with ``force="product"``, eq. 17 as the paper writes it,
   ``f = q E - |E|^2 grad(eps) / 2``, with ``grad eps`` the corrected gradient of the
   particles' permittivity; or, with ``force="pair"``, eq. 17 with both products taken
   across the pairs that cross the interface (:func:`._ehd_kernels.pair_force`: the charge
   meets the mean of its own and the other side's field, the permittivity's jump the
   product ``E_i . E_j`` of the two sides' fields), which over a planar band sums to the
   jump of the Maxwell stress however the band splits the charge. Each is added as
   ``f / rho``. Or, with ``force="traction"`` (two fluids), the traction of a sharp
   interface, spread over the band by the colour gradient as CSF spreads ``gamma kappa``
   (below, "The traction form").

Why the divergence form is the default. The two are equal in the continuum, not
discretely: across an interface the normal field jumps by ``sigma_out / sigma_in`` while
the charge is a smeared delta, and eq. 17's product ``q E`` weights the two sides' fields by
where the charge happens to sit in the band. Measured D_N / D_F (``ehd-drop``, 8r box,
nx = 48, i.e. r = 6 dx, and nx = 64, 80):

============================  ======================  =========================
(S, R, Ca_E)                  eq. 17 (``product``)    div T (``stress``)
============================  ======================  =========================
(0.5, 0.05, 0.1)              1.45 (48)               0.994 / 1.007 / 1.021
(1, 0.1, 0.05)                1.17 (48)               1.066 / 0.998 / 0.991
(0.5, 3, 0.1)                 1.07 (48)               1.087 / 1.091 / 1.067
(2.2, 2, 1)                   0.84 (48), 1.46 (96)    -0.35 / 0.52 / 0.79, 0.87 (96)
============================  ======================  =========================

The pair form, measured on the same set in the 16 r box at nx = 96 (r = 6 dx; 24
December, sixth session), against the stress form's figures then (README): (0.5, 3) 0.94
/ 1.02 / 1.14 at Ca_E 0.05 / 0.1 / 0.2 (stress 1.03 / 1.08 / 1.17), (1, 0.1) 0.99 / 1.16 /
1.24 at 0.025 / 0.05 / 0.1 (0.89 / 1.05 / 1.10), (0.5, 0.05) 1.29 / 1.58 / 1.56 at 0.05 /
0.1 / 0.2 (0.86 / 1.10 / 1.12), (2.2, 2) 1.00 / 0.97 / 0.75 at 0.5 / 1 / 2 (0.22 / -0.16 /
-0.48): every sign right, (2.2, 2) within 3 % at its
two smaller Ca_E, but the drop with the least conductivity over-deforms by half. On the
drop at rest (``benchmarks/ehd_traction.py --dim 2 --box-over-r 8``) the pair form
carries 0.86 / 1.17 of (2.2, 2)'s normal P2 traction at r = 6 / 12 dx where the stress
form carries 0.46 / 0.82, and for (0.5, 0.05), whose P2 normal traction is a near
cancellation of the charge's and the tangential field's parts (a2 = E_in^2 (R^2 + 1 -
2 S) / 2 with R^2 + 1 - 2 S = 0.0025, each part about 0.24 E_in^2), both forms get a2
wrong by tens of times its value (the potential's error at the interface, below, makes the
tangential field there 10-15 % strong at 6 dx). At r = 12 dx (nx = 192) the pair form
reads 1.19 for (0.5, 0.05, 0.1) and 1.29 for (2.2, 2, 1), the stress form 0.87 for the
latter: the stress form converges, the pair form's (2.2, 2) overshoots. So the pair form
is kept as an option for coarse runs, not the default.

(2.2, 2) is the hard one for both: its net deformation is a small difference of large
normal-stress terms (R^2 + 1 = 5 against 2S = 4.4 in Feng's discriminant), so an error of
a few per cent in either side's stress is tens of per cent of the result; it converges
under refinement with the divergence form and not monotonically with eq. 17. A one-sided
field (the gradient over the particle's own phase) in ``T`` and a pair stress with the
pair's own potential difference were tried and are not better (1.16-1.18 for (2.2, 2) at
nx = 64-80).

Interface coefficients (the pair coefficients of the potential equation and the charge).
``mean="laminate"`` (default) gives a pair that crosses the interface the conductivity a
sharp interface has inside the band: the series (harmonic) mean across it and the
parallel (arithmetic) mean along it. A scalar per pair cannot be a tensor, but the pair
form of the Laplacian sums ``c_ij F r r`` over all directions, so a coefficient that
depends on the angle between the pair and the interface normal (the two particles' mean
colour gradient), ``c = A + B cos^2``, can have the right normal and tangential moments
(``op.pair_mean(mean="laminate")``; :func:`sphframe.pairs.laminate` derives A and B in
2D and 3D; floored at a quarter of the harmonic mean where the contrast is too large).
``mean="harmonic"`` is the paper's (section 2, "harmonic average"): every crossing pair
conducts in series, also where the current runs along the interface, so the band carries
too little tangential current, a first-order error (a layer of missing conductance).
Measured at r = 6 dx (16 r box, one solve): the uniform field inside a drop is 1.024 /
1.038 / 1.048 / 1.012 of 2 E0 / (1 + R) with ``harmonic`` for (S, R) = (0.5, 3) / (1,
0.1) / (0.5, 0.05) / (2.2, 2), and 1.009 / 0.977 / 0.992 / 1.006 with ``laminate`` (3D,
6r cube: 1.033 / 1.036 against 1.009 / 0.978 for (0.5, 3) / (1, 0.1)); the cos(theta)
error of the potential inside the drop falls from 0.008 to 0.002 E0 a (S = R = 3); a
planar layer in a normal field (contrast 10) is off by 1.4e-3 against 3.3e-3. On the
``ehd-drop`` set (nx = 96) the circulating oblate cases move from 1.22-1.30 to 1.07-1.12
of Feng's D at Ca_E >= 0.05 (README). A localised error of the potential at the
interface itself remains with every mean (0.037-0.048 E0 a at 6 dx, half that at 12 dx);
it is why the traction right at the interface is still first-order in dx.
``mean="path"`` places the interface between the pair by the particles' distances to it
and takes the series mean, exact for a planar interface; ``mean="arithmetic"`` is the
plain average, which overstates the flux through a layer of low conductivity.

Electric boundaries: ``potential={"bottom": 0.0, "top": 1.0}`` fixes the potential (V) on
those walls: the plugin states ``Dirichlet`` conditions of its field ``phi`` there
(``sph_boundary_conditions``; the wall particles take the value mirrored through the wall
plane, exact for a potential linear across it, see :mod:`sphframe.boundary`); a wall side
not named has zero normal gradient (insulating); a periodic side stays periodic (no
potential may be given there: the scene says so at construction).

Where an interface meets an insulating wall the charge reads low: the wall's pairs drop out
of the charge operator as they do from the potential's, which is exact for the potential
(zero normal flux) but truncates the curvature of ``phi`` next to the wall (two planar
layers between insulating side walls, nx = 40: the particles next to the walls carry 30 %
less charge, the total is 2 % low; with periodic sides it is 0.3 % low).

The traction form (``force="traction"``). The three forms above take the two sides' normal
stresses each from its own smeared field, and (2.2, 2)'s deformation is their small
difference. This one evaluates the sharp interface's traction at each particle of the band
from one side's field alone and the jump conditions of this model (``E_t`` continuous,
``sigma E_n`` continuous: the instantaneous charge relaxation of step 1), so the two sides
cannot err apart: ``t_n = (eps_out E_n,out^2 - eps_in E_n,in^2) / 2 - (eps_out - eps_in)
E_t^2 / 2`` and ``t_t = (eps_out E_n,out - eps_in E_n,in) E_t`` with the outward normal
``-grad C / |grad C|`` (``C`` the Shepard colour of the dispersed fluid). The field is
the corrected gradient of ``phi`` over the particle's own fluid only, with that
neighbourhood's own moment matrix (:func:`._ehd_kernels.one_sided_field`: exact for a
potential linear on that side, where a gradient over both sides averages two slopes); the
continuous fluid's band takes the dispersed side's, carried from its dispersed neighbours
(:func:`._ehd_kernels.carry_field`), because the inner field of a drop is smooth (uniform
for a circle or an ellipse) where the outer one falls off over r. The force density is
``t_t |grad C| - t_n grad C``; with a balanced scheme its normal part goes to the
projection as the interfacial potential ``(-t_n, C)``, exactly as CSF's ``(gamma kappa, C)``
does, and only the tangential part is added in ``sph_forces``. Over a planar interface
in a normal or an oblique field (potential exact) its column sum is the Maxwell stress
jump to the lattice's partition-of-unity error (tests). On the drop at rest (16 r box,
r = 6 dx, ``mean="path"``) it carries 1.14 / 1.15 / 1.09 of the sharp normal P2 traction
for (S, R) = (3, 3) / (2.2, 2) / (0.5, 3) where the stress form carries 0.69 / 0.38 / 0.95:
one relative error for every pair, set by the field next to the interface (the one-sided
field in the first row inside the poles reads 1.08 of E_in at 6 dx, 1.05 at 12 dx), not
by a cancellation. Measured on the ``ehd-drop`` set: README, "The traction form".

In 3D the same steps run on ``(n, 3)`` arrays, the stress with its six components; the
deformation is measured along the field axis against the mean of the two across it, and
the circulation as the azimuthal vorticity over the drop's half on the +axis side.
``surface_flow`` (2D and 3D) is the mean velocity towards the nearer pole over the drop's
outer shell: it has the sign of the steady circulation from the first steps, where the
vorticity of a drop still deforming does not. The traction this force puts on a drop at
rest against the sharp-interface one is measured by ``benchmarks/ehd_traction.py``; at
r = 4-6 dx in 3D the stress form carries 84-89 % of the normal (P2) traction of (S, R) =
(0.5, 3) and for a perfect dielectric pair (R = S) only 26-53 %, with a spurious
tangential part (README, "Electrohydrodynamics in 3D").

Time-step limit: ``0.25 sqrt(rho_mean h^2 / (2 pi eps_max |E|max^2))``, the capillary limit
with the electric stress ``eps E^2`` over a smoothing length in place of ``gamma / h`` and,
as there, the mean density of the two fluids at the interface
(:func:`sphframe.timestep.interface_density`); the core's force limit also sees the
electric acceleration, which is applied per particle.
"""

from __future__ import annotations

import math

import numpy as np

from sphframe import diagnostics as dg
from sphframe import operators as op
from sphframe.boundary import Dirichlet
from sphframe.geometry import SIDE_AXIS, sides_for
from sphframe.hookspecs import hookimpl
from sphframe.plugin import Plugin
from sphframe.scene import check_number
from sphframe.state import FieldSpec
from sphframe.timestep import interface_density

from ._ehd_kernels import (
    add_force_density,
    carry_field,
    electric_acceleration,
    interface_traction,
    maxwell_stress,
    one_sided_field,
    pair_force,
    stress_force,
    stress_index,
)

#: the sides an electrode may sit on (``back`` / ``front`` exist in 3D scenes only)
SIDES = sides_for(3)

MEANS = ("harmonic", "path", "arithmetic", "laminate")
#: the discrete forms of the electric force (see :class:`EHD`)
FORCES = ("stress", "product", "pair", "traction")
#: the potential's mirror keeps a fluid particle at least this far (in dx) from an
#: electrode's plane (an elliptic solve has no stiffness to bound)
MIRROR_FLOOR = 0.1


def towards_pole(d, axis):
    """The unit tangents of the meridians through the points ``d`` (n, dim) (from the
    drop's centre) pointing towards the nearer pole on the ``axis`` (zero on the axis)."""
    axial = d[:, axis]
    radial = d.copy()
    radial[:, axis] = 0.0
    rho = np.sqrt((radial * radial).sum(axis=1))
    dist = np.maximum(np.sqrt((d * d).sum(axis=1)), 1e-300)
    # sign(axial) rho along the axis, minus |axial| along the radial direction, over |d|
    t = -radial * (np.abs(axial) / np.maximum(rho, 1e-300))[:, None]
    t[:, axis] = np.sign(axial) * rho
    return t / dist[:, None]


class EHD(Plugin):
    """Leaky-dielectric electric force.

    ``potential``: side -> potential (V) for the Dirichlet (electrode) walls, at least one;
    ``mean``: interface average of ``eps`` and ``sigma``, ``"laminate"`` (default: series
    across the interface, parallel along it), ``"harmonic"`` (paper), ``"path"`` or
    ``"arithmetic"``; ``rtol``: relative tolerance of the potential solve;
    ``force``: ``"stress"`` (divergence of the Maxwell stress, default), ``"product"``
    (eq. 17), ``"pair"`` (eq. 17 with its products taken across the interface pairs) or
    ``"traction"`` (the sharp interface's traction from one side's field and the jump
    conditions; two fluids only); see the module docstring for what each gets right.
    """

    name = "ehd"
    dimensions = (2, 3)
    provides = ("phi", "E", "q")
    requires = ("correction_fluid", "correction_all", "moment_trace")

    def __init__(self, potential=None, mean="laminate", rtol=1e-8, force="stress"):
        if not isinstance(potential, dict) or not potential:
            raise ValueError("ehd: potential must map at least one wall side to its potential "
                             "(V), e.g. {'bottom': 0.0, 'top': 1.0}; an electric field needs "
                             f"a potential boundary, got potential={potential!r}")
        self.potential = {}
        for side, value in potential.items():
            if side not in SIDES:
                raise ValueError(f"ehd: potential side must be one of {list(SIDES)}, "
                                 f"got {side!r}")
            self.potential[side] = check_number("ehd", f"potential['{side}']", value)
        if mean not in MEANS:
            raise ValueError(f"ehd: mean must be one of {list(MEANS)}, got {mean!r}")
        self.mean = mean
        self.rtol = check_number("ehd", "rtol", rtol, lo=1e-14, hi=1e-2)
        if force not in FORCES:
            raise ValueError(f"ehd: force must be 'stress' (divergence of the Maxwell stress, "
                             f"eq. 14), 'product' (q E - E^2 grad(eps) / 2, eq. 17), 'pair' "
                             f"(eq. 17 with its products taken per interface pair) or "
                             f"'traction' (the sharp interface's traction from one side's "
                             f"field and the jump conditions), got {force!r}")
        self.force = force
        axes = {SIDE_AXIS[s][0] for s in self.potential}
        #: the axis of the applied field (None when electrodes sit on both axes)
        self.field_axis = axes.pop() if len(axes) == 1 else None
        self.solver = op.EllipticSolver(
            "electric potential", rtol=self.rtol, floor=MIRROR_FLOOR,
            hint="particles clustered at an electrode or a huge conductivity ratio")

    def params(self):
        return {"potential": self.potential, "mean": self.mean, "rtol": self.rtol,
                "force": self.force,
                "units": {"potential": "V", "eps": "F m-1", "sigma": "S m-1"}}

    # ---- construction ----------------------------------------------------------------
    @hookimpl
    def sph_validate(self, scene):
        for s in self.potential:
            if s not in scene.sides:
                raise ValueError(f"ehd: potential side '{s}' exists in 3D only; this scene's "
                                 f"domain is {scene.dim}D with sides {list(scene.sides)}")
        for f in scene.fluids:
            for prop, unit in (("eps", "F m-1"), ("sigma", "S m-1")):
                if getattr(f, prop) is None:
                    raise ValueError(f"ehd: Fluid '{f.name}' has no {prop}; give every fluid a "
                                     f"{prop} > 0 ({unit}) in a scene with the ehd plugin")
        if self.force == "traction" and len(scene.fluids) != 2:
            raise ValueError(f"ehd: force='traction' takes the jump conditions between two "
                             f"fluids (a bulk and a dispersed one); this scene has "
                             f"{len(scene.fluids)} ({', '.join(f.name for f in scene.fluids)}): "
                             f"use force='stress'")

    @hookimpl
    def sph_boundary_conditions(self, scene):
        # electrodes; the other walls are insulating (the default)
        return {"phi": {side: Dirichlet(value) for side, value in self.potential.items()}}

    @hookimpl
    def sph_declare_fields(self, scene):
        own = self.name
        return [
            FieldSpec("phi", (), units="V", long_name="electric potential", saved=True,
                      owner=own, history_name="electric_potential"),
            FieldSpec("E", ("dim",), units="V m-1", long_name="electric field", saved=True,
                      owner=own, history_name="electric_field"),
            FieldSpec("q", (), units="C m-3", long_name="free charge density", saved=True,
                      owner=own, history_name="free_charge_density"),
            FieldSpec("eps", (), units="F m-1", long_name="permittivity", owner=own),
            FieldSpec("sigma", (), units="S m-1", long_name="conductivity", owner=own),
            FieldSpec("electric_force", ("dim",), units="N m-3",
                      long_name="electric force density (eq. 14-17)", owner=own),
        ]

    @hookimpl
    def sph_configure(self, scene, state, scheme):
        nf, n = state.n_fluid, state.n
        eps = np.array([f.eps for f in scene.fluids])
        sig = np.array([f.sigma for f in scene.fluids])
        ph = state.phase[:nf]
        state["eps"][:nf] = eps[ph]
        state["sigma"][:nf] = sig[ph]
        bulk = next(k for k, f in enumerate(scene.fluids) if f.region is None)
        state["eps"][nf:] = eps[bulk]
        state["sigma"][nf:] = sig[bulk]
        self._bc = state.boundary("phi")
        self._lo, self._period = dg.scene_period(scene)
        self._h, self._dx = state.h, state.dx
        self._multi = len(set(eps.tolist())) > 1 or len(set(sig.tolist())) > 1
        self._dist = np.full(nf, np.inf)
        self._csig = np.empty(0)
        self._ceps = np.empty(0)
        dim = state.dim
        self._comp_a, self._comp_b, self._comp_idx = stress_index(dim)
        nc = self._comp_a.shape[0]
        self._lap = np.zeros(nf)
        self._geps = np.zeros((nf, dim))
        self._stress = np.zeros((n, nc))
        self._grad_t = np.zeros((nf, nc, dim))
        self._grad_v = np.zeros((nf, dim, dim))
        self._dispersed = scene.dispersed
        self._eps_max = float(eps.max())
        self._rho_mean = interface_density(scene)
        if self.mean == "laminate" or self.force == "traction":
            self._lam_c = np.zeros(n)
            self._lam_col = np.zeros(n)
            self._lam_gc = np.zeros((nf, dim))
        if self.force == "traction":
            inner = next(k for k, f in enumerate(scene.fluids) if f.region is not None)
            self._sides = (eps[inner], eps[bulk], sig[inner], sig[bulk])
            # the normal traction goes into the projection as an interfacial potential
            # (as CSF's gamma kappa does) where the scheme takes one
            self._balanced = getattr(scheme, "balanced_forces", True)
            self._e_own = np.zeros((nf, dim))
            self._e_side = np.zeros((nf, dim))
            self._has = np.zeros(nf, dtype=np.bool_)
            self._has2 = np.zeros(nf, dtype=np.bool_)
            self._disp = np.zeros(nf, dtype=np.bool_)
            # the normal traction's interfacial potential -t_n (zero off the band and on
            # the boundary particles: no value there)
            self._t_phi = np.zeros(n)
            self._t_tan = np.zeros((nf, dim))
            self._t_col = np.zeros(n)

    # ---- every step ------------------------------------------------------------------
    def _coefficients(self, state, nbrs, prop, out):
        out = op.pair_buffer(out, nbrs)
        op.pair_mean(state, nbrs, prop, out, mean=self.mean,
                     distance=self._dist if self.mean == "path" else None,
                     normal=self._lam_gc if self.mean == "laminate" else None)
        return out

    @hookimpl
    def sph_reordered(self, state, perm):
        # carry the AMG coarsening over to the new numbering (drop it: None)
        self.solver.reordered(perm)

    @hookimpl
    def sph_auxiliary(self, state, nbrs):
        nf = state.n_fluid
        if self._multi and self.mean == "path":
            op.interface_distance(state, nbrs, state.phase, self._dist)
        if self._multi and (self.mean == "laminate" or self.force == "traction"):
            self._lam_c[:nf] = self._dispersed[state.phase[:nf]]
            op.shepard(state, nbrs, self._lam_c, self._lam_col)
            op.gradient(state, nbrs, self._lam_col, self._lam_gc)
        self._csig = self._coefficients(state, nbrs, state["sigma"], self._csig)
        phi = state["phi"]
        phi[:nf] = self.solver.solve(state, nbrs, self._csig, bc=self._bc, x0=phi)
        e = op.gradient(state, nbrs, phi, state["E"])
        e *= -1.0
        self._ceps = self._coefficients(state, nbrs, state["eps"], self._ceps)
        op.laplacian(state, nbrs, phi, self._lap, coef=self._ceps, bc=self._bc,
                     floor=MIRROR_FLOOR)
        state["q"][:nf] = -self._lap
        if self._multi and self.force == "product":
            op.gradient(state, nbrs, state["eps"], self._geps)

    @hookimpl
    def sph_forces(self, state, nbrs, acc):
        nf = state.n_fluid
        if self.force == "traction":
            self._traction(state, nbrs, acc)
            return
        if self.force == "stress":
            fe = state["electric_force"]
            t = self._stress
            maxwell_stress(state["eps"], state["E"], nf, self._comp_a, self._comp_b, t)
            g = op.gradient(state, nbrs, t, self._grad_t)
            stress_force(g, nf, self._comp_idx, fe)
            add_force_density(fe, state.rho, nf, acc)
            return
        if self.force == "pair":
            fe = state["electric_force"]
            pair_force(nbrs.offsets, nbrs.j, nbrs.rx, nbrs.ry, nbrs.rz, nbrs.w, nbrs.f,
                       state.vol, state.quantity("correction_fluid"), state["E"], state["q"],
                       state["eps"], state.phase, nf, fe)
            add_force_density(fe, state.rho, nf, acc)
            return
        electric_acceleration(state["E"], state["q"], self._geps, state.rho, nf, acc,
                              state["electric_force"])

    def _traction(self, state, nbrs, acc):
        """``force="traction"``: each band particle's field from its own fluid's side, the
        continuous fluid's band given the dispersed side's (carried over from its
        dispersed neighbours, then once more to the band's outer rows), and the traction
        of the sharp interface from that field and the jump conditions, spread by the
        colour gradient of the step's start (``_lam_gc``, from ``sph_auxiliary``)."""
        nf = state.n_fluid
        gc = self._lam_gc
        fe = state["electric_force"]
        if not self._multi:
            fe[:nf] = 0.0                   # one fluid, or two alike: no interface force
            return
        disp = np.greater(self._lam_c[:nf], 0.5, out=self._disp)
        one_sided_field(nbrs.offsets, nbrs.j, nbrs.rx, nbrs.ry, nbrs.rz, nbrs.f, state.vol,
                        state.phase, state["phi"], nf, gc, state["E"], self._e_own)
        # two passes: the rows next to the dispersed fluid, then the band's outer rows
        # (|grad C| reaches two supports out, the dispersed neighbours one)
        carry_field(nbrs.offsets, nbrs.j, nbrs.w, state.vol, disp, nf, gc, self._e_own,
                    self._e_side, self._has)
        carry_field(nbrs.offsets, nbrs.j, nbrs.w, state.vol, self._has, nf, gc,
                    self._e_side, self._e_own, self._has2)
        eps_in, eps_out, sig_in, sig_out = self._sides
        interface_traction(self._e_own, self._has2, gc, nf, eps_in, eps_out, sig_in, sig_out,
                           self._t_phi, self._t_tan)
        np.multiply(self._t_phi[:nf, None], gc, out=fe[:nf])
        fe[:nf] += self._t_tan                                 # the whole traction
        add_force_density(self._t_tan if self._balanced else fe, state.rho, nf, acc)

    @hookimpl
    def sph_interfacial_potentials(self, state, nbrs):
        if self.force != "traction" or not self._balanced or not self._multi:
            return None
        # the normal traction as the potential -t_n of the colour at the projection's
        # positions (the force -t_n grad C), balanced by the pressure like CSF's gamma kappa
        op.shepard(state, nbrs, self._lam_c, self._t_col)
        return [(self._t_phi, self._t_col)]

    @hookimpl
    def sph_dt_limit(self, state):
        e = state["E"][: state.n_fluid]
        e2 = float((e * e).sum(axis=1).max()) if state.n_fluid else 0.0
        if not e2 > 0.0:
            return None
        dt = 0.25 * math.sqrt(self._rho_mean * self._h ** 2
                              / (2 * math.pi * self._eps_max * e2))
        return (dt, "electric stress (0.25 sqrt(rho_mean h^2 / (2 pi eps |E|^2)))",
                "the electric-stress limit dominates; a weaker field or finer dx relaxes it")

    # ---- output ----------------------------------------------------------------------
    @hookimpl
    def sph_diagnostics(self, state, nbrs):
        nf, dim = state.n_fluid, state.dim
        e = state["E"][:nf]
        vol = state.vol[:nf]
        st = self.solver.stats
        out = {
            "potential_iterations": (float(st["last_iterations"]), "1",
                                     "CG iterations of the last potential solve"),
            "potential_residual": (float(st["last_residual"]), "1",
                                   "relative residual of the last potential solve"),
            "electric_field_max": (float(np.sqrt((e * e).sum(axis=1).max())), "V m-1",
                                   "largest |E| over fluid particles"),
            "free_charge_total": (float((vol * state["q"][:nf]).sum()),
                                  "C m-1" if dim == 2 else "C",
                                  "total free charge" + (" per unit depth"
                                                         if dim == 2 else "")),
        }
        inside = self._dispersed[state.phase[:nf]]
        if not np.any(inside) or self.field_axis is None:
            return out
        # one body across a periodic side (the positions are wrapped into the box)
        x = dg.about_phase(state.x[:nf], inside, vol, self._lo, self._period)
        w = vol[inside]
        c = (x[inside] * w[:, None]).sum(axis=0) / w.sum()
        d = x[inside] - c
        m2 = (w[:, None] * d * d).sum(axis=0) / w.sum()
        ax = self.field_axis
        across = [k for k in range(dim) if k != ax]
        # extents from the second moments (the factor is a uniform ellipse's or
        # ellipsoid's; it cancels in D), across the field the mean of the cross moments
        a_par = math.sqrt(m2[ax])
        b_perp = math.sqrt(float(np.mean(m2[across])))
        out["field_deformation"] = ((a_par - b_perp) / (a_par + b_perp), "1",
                                    "D_N = (A - B)/(A + B) (eq. 31): extents along and "
                                    "across the applied field, not the drop's own axes")
        # field inside the drop, over its core (half the equivalent radius)
        if dim == 2:
            r_eq = math.sqrt(w.sum() / math.pi)
        else:
            r_eq = (3.0 * w.sum() / (4.0 * math.pi)) ** (1.0 / 3.0)
        core = np.sqrt((d * d).sum(axis=1)) < 0.5 * r_eq
        if np.any(core):
            e_in = e[inside][core]
            out["drop_field"] = (float(-np.sign(self._field_sign()) *
                                       (e_in[:, ax] * w[core]).sum() / w[core].sum()),
                                 "V m-1", "mean field component along the applied field in "
                                          "the drop's core (r < r_eq / 2; NaN: no particle "
                                          "of the phase there, as after a break-up)")
        out["surface_flow"] = (self._surface_flow(state.v[:nf][inside], d, w, r_eq), "m s-1",
                               "mean velocity towards the nearer pole (the field axis) "
                               "over the drop's outer shell r > 0.7 r_eq (> 0: from the "
                               "equator to the poles)")
        grad_v = op.gradient(state, nbrs, state.v, self._grad_v, over="all")[inside]
        if dim == 2:
            # circulation of the drop's quadrant on the +axis side of the field and the +
            # side of the other axis, oriented as e_rho x e_axis (the 3D measure below):
            # with the field along y that is the top-right quadrant, > 0 counter-clockwise;
            # with the field along x the same pattern turned by 90 degrees reads the same
            omega = grad_v[:, 1, 0] - grad_v[:, 0, 1]
            quad = (d[:, ax] > 0) & (d[:, 1 - ax] > 0)
            sense = 1.0 if ax == 1 else -1.0
            out["quadrant_circulation"] = (float(sense * (omega[quad] * w[quad]).sum()),
                                           "m2 s-1",
                                           "sum of V omega (e_rho x e_field) over the drop's "
                                           "quadrant on the + side of both axes (field along "
                                           "y: the top-right one, > 0 counter-clockwise)")
            return out
        # 3D: the azimuthal vorticity omega . (e_rho x e_axis) over the half of the drop
        # on the +axis side; in a meridional plane it is the 2D quadrant's omega (with
        # e_rho for +x and the axis for +y), so its sign has the same meaning
        omega = np.stack([grad_v[:, 2, 1] - grad_v[:, 1, 2],
                          grad_v[:, 0, 2] - grad_v[:, 2, 0],
                          grad_v[:, 1, 0] - grad_v[:, 0, 1]], axis=1)
        rho_vec = d.copy()
        rho_vec[:, ax] = 0.0
        rho_len = np.sqrt((rho_vec * rho_vec).sum(axis=1))
        half = (d[:, ax] > 0) & (rho_len > 0.25 * state.dx)
        e_rho = rho_vec[half] / rho_len[half, None]
        e_axis = np.zeros(3)
        e_axis[ax] = 1.0
        azim = (omega[half] * np.cross(e_rho, e_axis)).sum(axis=1)
        out["quadrant_circulation"] = (float((azim * w[half]).sum()), "m3 s-1",
                                       "sum of V omega . (e_rho x e_axis) over the drop's "
                                       "half on the +axis side (> 0: the 2D quadrant's "
                                       "counter-clockwise sense in a meridional plane)")
        return out

    def _surface_flow(self, v, d, w, r_eq):
        """The volume-weighted mean of ``v . t`` over the drop's particles at ``|d| > 0.7
        r_eq`` (``d`` from the centroid), ``t`` the unit tangent of the meridian towards
        the nearer pole. Unlike the quadrant's vorticity it has the sense of the steady
        circulation from the first steps on: the flow of a drop that deforms towards its
        steady shape runs the same way along the interface (prolate: to the poles), while
        its vorticity inside has the opposite sign to the circulation's (measured: the
        quadrant's vorticity of (S, R) = (0.5, 3) at r = 3-4 dx is negative for the first
        one to two viscous times, in 2D and in 3D)."""
        shell = np.sqrt((d * d).sum(axis=1)) > 0.7 * r_eq
        if not np.any(shell):
            return float("nan")
        t = towards_pole(d[shell], self.field_axis)
        w = w[shell]
        return float((w * (v[shell] * t).sum(axis=1)).sum() / w.sum())

    def _field_sign(self):
        """+1 when the potential rises along +field_axis (the field points to -axis)."""
        ax = self.field_axis
        lo = [v for s, v in self.potential.items() if SIDE_AXIS[s] == (ax, -1)]
        hi = [v for s, v in self.potential.items() if SIDE_AXIS[s] == (ax, 1)]
        if lo and hi:
            return 1.0 if hi[0] > lo[0] else -1.0
        return 1.0
