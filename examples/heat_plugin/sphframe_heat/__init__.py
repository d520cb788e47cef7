"""Heat transfer with Boussinesq buoyancy: a third-party sphframe plugin.

Installed with this package it is found through the entry point ``heat`` of the group
``sphframe.plugins``: ``Scene(physics=["viscosity", Heat(...)])``. It uses only the public
contract: its own fields (``FieldSpec``), the core quantity ``moment_trace`` and
``correction_fluid`` (``requires``), the operators of :mod:`sphframe.operators`, its own
wall conditions through ``sph_boundary_conditions`` (:mod:`sphframe.boundary`) and its own
numba kernels (:mod:`sphframe_heat._kernels`).

The plugin runs in 2D and 3D (``dimensions = (2, 3)``): the dimension is the scene's, every
array is ``(n, dim)`` and the same code serves both; in 2D every extensive quantity is per
unit depth.

Physics:

* the temperature ``T`` (K) is carried by the particles (a Lagrangian field is advected
  with them); shifting moves particles without advecting, so ``T`` is carried to the
  shifted position by ``grad T . dr``;
* diffusion ``rho c_p dT/dt = div(k grad T)``, explicit, with each fluid's conductivity
  ``k`` and heat capacity ``c_p``, ``k_ij`` the harmonic mean across interfaces (flux
  continuity; ``mean="path"`` places the interface by the particles' distances to it).
  The pair-form Laplacian conserves heat exactly (round-off) but errs, on particles the
  flow has disordered, by the first moment of the distribution times ``grad T``: a
  spurious source in a field with a mean gradient (between plates at Ra = 1500 it turns
  a decaying perturbation into a growing one, 20 particles across). ``consistent=True``
  (default) removes that part of each pair's difference (exact for linear fields on any
  distribution), weighted by the particle's own ``k_i`` (``row_coef``): weighted by
  ``k_ij`` it would also remove the jump of ``k_ij`` across an interface, where
  ``grad T`` is one-sided, a heat sink (measured: a hot drop with ``k`` 4 times the
  bulk's, in an insulated box, then lost 1.5 times the heat it had to give; now the
  heat content holds to round-off);
* Boussinesq buoyancy, the acceleration ``-beta (T - T0) g``: with it the mean gravity
  (``rho g``) is only a hydrostatic pressure and needs no gravity plugin. With
  ``balanced=True`` (default, when the scheme applies balanced forces and ``g`` lies along
  a non-periodic axis) it is handed to the core as the potential
  ``(-rho beta (T - T0), g . x)`` (``sph_interfacial_potentials``), which the core applies
  with the pressure's own operators: a temperature that varies linearly along ``g`` (the
  conduction profile between plates) is then at rest to round-off, where the same force
  added in ``sph_forces`` drives a spurious flow of the order of the projection's
  mismatch (measured between plates at Ra = 2500, 16 particles across, after
  ``0.2 H^2 / kappa``: ``|v|max = 1e-8 kappa / H`` as a potential, ``0.24 kappa / H`` as a
  force);
* walls: ``walls={"bottom": 1.0, "top": 0.0}`` fixes wall temperatures (Dirichlet), a
  side named ``"insulated"`` or not named has zero flux, ``("flux", q)`` supplies ``q``
  (W m-2) into the fluid; the sides are the four of a 2D domain and, in 3D, also
  ``back`` and ``front`` (z = lo and z = hi), which a 2D scene refuses;
* time-step limit ``diffusion_number h^2 / kappa_max`` with ``kappa = k / (rho c_p)``
  (0.125 as for the viscous limit);
* diagnostics (units in 2D per unit depth / in 3D): ``heat_content`` (J m-1 / J),
  ``heat_capacity_total`` (J m-1 K-1 / J K-1), ``heat_content_dispersed`` (with a
  dispersed phase), ``temperature_mean`` (K, volume-weighted), the heat each wall side
  with a condition supplies (``heat_flow_<side>``, W m-1 / W), the heat the dispersed
  phase receives across its interface (``interface_heat_flow``), and with two opposite
  walls at different temperatures (plates, on any axis) the Nusselt numbers: the heat
  through the hot (``nusselt_hot``) and the cold plate (``nusselt_cold``) over the
  conductive ``k dT A / D`` (``k`` of the bulk fluid, ``D`` the gap, ``A`` the plate's
  size: its length in 2D, its area in 3D), and their mean ``nusselt``.
"""

from __future__ import annotations

import numpy as np

from sphframe import FieldSpec, Plugin, extensive_unit, hookimpl
from sphframe import operators as op
from sphframe.boundary import CONDITIONS, INSULATED, Dirichlet, Neumann
from sphframe.geometry import SIDE_AXIS, SIDES
from sphframe.scene import check_flag, check_number

from ._kernels import advance, buoyancy, phase_heat_flow

__all__ = ["Heat"]


def _per_fluid(owner, name, value, lo, lo_open=False):
    """A number or a ``{fluid name: number}`` mapping, checked (names later)."""
    if isinstance(value, dict):
        if not value:
            raise ValueError(f"{owner}: {name} must be a number or a non-empty "
                             f"{{fluid: value}} mapping, got {value!r}")
        return {str(k): check_number(owner, f"{name}['{k}']", v, lo=lo, lo_open=lo_open)
                for k, v in value.items()}
    return check_number(owner, name, value, lo=lo, lo_open=lo_open)


def _extensive(dim):
    """The units of the extensive diagnostics (heat, heat capacity, heat flow) and the
    phrase their descriptions end with: per unit depth in 2D."""
    return {"J": extensive_unit("J", dim), "J/K": extensive_unit("J K-1", dim),
            "W": extensive_unit("W", dim), "per": " per unit depth" if dim == 2 else ""}


def _wall_condition(side, value):
    if isinstance(value, CONDITIONS):
        return value
    if isinstance(value, str) and value == "insulated":
        return INSULATED
    if isinstance(value, tuple) and len(value) == 2 and value[0] == "flux":
        return Neumann(check_number("heat", f"walls['{side}'] flux", value[1]))
    return Dirichlet(check_number("heat", f"walls['{side}']", value))


class Heat(Plugin):
    """Temperature field, conduction and Boussinesq buoyancy.

    ``conductivity`` ``k`` (W m-1 K-1, > 0) and ``heat_capacity`` ``c_p`` (J kg-1 K-1, > 0):
    numbers or ``{fluid: value}`` for every fluid; ``initial`` (K): a number,
    ``{fluid: T}`` or ``f(x) -> T`` on the fluid positions; ``walls``: side -> wall
    temperature (K), ``"insulated"``, ``("flux", q)`` or a condition of
    :mod:`sphframe.boundary` (sides ``left, right, bottom, top`` and, in 3D, ``back,
    front``); ``expansion`` ``beta`` (K-1, >= 0, per fluid or one number), ``reference``
    ``T0`` (K) and ``gravity`` ``g`` (m s-2) of the buoyancy ``-beta (T - T0) g``, one
    component per axis of the scene (default ``(0, -9.81)`` in 2D, ``(0, -9.81, 0)`` in 3D:
    y is up in both); ``balanced``: the buoyancy as a potential the pressure balances
    (see the module docstring); ``mean``: ``"harmonic"`` or ``"path"``; ``consistent``:
    remove the distribution's first-moment error (see the module docstring);
    ``diffusion_number`` in (0, 0.5];
    ``correct_shifting``: carry ``T`` along the shifting displacement.
    """

    name = "heat"
    dimensions = (2, 3)
    provides = ("T",)
    requires = ("moment_trace", "correction_fluid")

    def __init__(self, conductivity, heat_capacity=1.0, initial=0.0, walls=None,
                 expansion=0.0, reference=0.0, gravity=None, balanced=True,
                 mean="harmonic", consistent=True, diffusion_number=0.125,
                 correct_shifting=True):
        self.conductivity = _per_fluid("heat", "conductivity", conductivity, 0.0, True)
        self.heat_capacity = _per_fluid("heat", "heat_capacity", heat_capacity, 0.0, True)
        self.expansion = _per_fluid("heat", "expansion", expansion, 0.0)
        if callable(initial):
            self.initial = initial
        else:
            self.initial = _per_fluid("heat", "initial", initial, None)
        if walls is not None and not isinstance(walls, dict):
            raise ValueError(f"heat: walls must map sides to a temperature (K), 'insulated' "
                             f"or ('flux', q); got {walls!r}")
        self.walls = {}
        for side, value in (walls or {}).items():
            if side not in SIDES:
                raise ValueError(f"heat: walls side must be one of {list(SIDES)}, "
                                 f"got {side!r}")
            self.walls[side] = _wall_condition(side, value)
        self.reference = check_number("heat", "reference", reference)
        self._default_gravity = gravity is None
        if gravity is None:
            gravity = (0.0, -9.81)
        try:
            self.gravity = np.array([float(c) for c in gravity])
        except (TypeError, ValueError):
            raise ValueError(f"heat: gravity must be a vector (m s-2), got {gravity!r}") \
                from None
        if not np.all(np.isfinite(self.gravity)):
            raise ValueError(f"heat: gravity must be finite, got {gravity!r}")
        if mean not in ("harmonic", "path"):
            raise ValueError(f"heat: mean must be 'harmonic' or 'path', got {mean!r}")
        self.mean = mean
        self.diffusion_number = check_number("heat", "diffusion_number", diffusion_number,
                                             lo=0.0, hi=0.5, lo_open=True)
        self.correct_shifting = check_flag("heat", "correct_shifting", correct_shifting)
        self.balanced = check_flag("heat", "balanced", balanced)
        self.consistent = check_flag("heat", "consistent", consistent)

    def params(self):
        def show(v):
            return v if not callable(v) else getattr(v, "__name__", "function")

        return {"conductivity": self.conductivity, "heat_capacity": self.heat_capacity,
                "initial": show(self.initial), "expansion": self.expansion,
                "reference": self.reference, "gravity": self.gravity.tolist(),
                "walls": {s: repr(c) for s, c in self.walls.items()}, "mean": self.mean,
                "balanced": self.balanced, "consistent": self.consistent,
                "diffusion_number": self.diffusion_number,
                "units": {"conductivity": "W m-1 K-1", "heat_capacity": "J kg-1 K-1",
                          "T": "K", "expansion": "K-1"}}

    # ---- construction ----------------------------------------------------------------
    def _by_fluid(self, scene, name, value):
        names = [f.name for f in scene.fluids]
        if not isinstance(value, dict):
            return np.full(len(names), float(value))
        missing = [n for n in names if n not in value]
        unknown = [k for k in value if k not in names]
        if missing or unknown:
            raise ValueError(f"heat: {name} must give every fluid of the scene {names}; "
                             f"missing {missing}, unknown {unknown}")
        return np.array([value[n] for n in names])

    @hookimpl
    def sph_validate(self, scene):
        for name in ("conductivity", "heat_capacity", "expansion"):
            self._by_fluid(scene, name, getattr(self, name))
        if not callable(self.initial):
            self._by_fluid(scene, "initial", self.initial)
        for side in self.walls:
            if side not in scene.sides:
                raise ValueError(f"heat: walls side '{side}' exists in 3D only; this scene's "
                                 f"domain is {scene.dim}D with sides {list(scene.sides)}")
        if self._default_gravity:
            self.gravity = np.array([0.0, -9.81, 0.0][: scene.dim])
        if self.gravity.shape != (scene.dim,):
            raise ValueError(f"heat: gravity must have {scene.dim} components in a "
                             f"{scene.dim}D scene, got {self.gravity.tolist()}")

    @hookimpl
    def sph_declare_fields(self, scene):
        return [FieldSpec("T", (), units="K", long_name="temperature", saved=True,
                          owner=self.name, history_name="temperature"),
                FieldSpec("conductivity", (), units="W m-1 K-1",
                          long_name="thermal conductivity", owner=self.name),
                FieldSpec("heat_capacity", (), units="J m-3 K-1",
                          long_name="volumetric heat capacity rho c_p", owner=self.name)]

    @hookimpl
    def sph_boundary_conditions(self, scene):
        return {"T": dict(self.walls)} if self.walls else None

    @hookimpl
    def sph_configure(self, scene, state, scheme):
        nf, n, dim = state.n_fluid, state.n, state.dim
        ph = state.phase[:nf]
        rho = np.array([f.rho for f in scene.fluids])
        k = self._by_fluid(scene, "conductivity", self.conductivity)
        rc = rho * self._by_fluid(scene, "heat_capacity", self.heat_capacity)
        beta = self._by_fluid(scene, "expansion", self.expansion)
        bulk = next(i for i, f in enumerate(scene.fluids) if f.region is None)
        state["conductivity"][:nf] = k[ph]
        state["conductivity"][nf:] = k[bulk]
        state["heat_capacity"][:nf] = rc[ph]
        state["heat_capacity"][nf:] = rc[bulk]
        self._beta = beta[ph]
        self._rho_beta = np.zeros(n)
        self._rho_beta[:nf] = rho[ph] * beta[ph]
        # the potential form needs the geopotential g . x continuous: g along open axes
        periodic = [SIDE_AXIS[s][0] for s, kind in scene.side_kinds.items()
                    if kind == "periodic"]
        along_open = all(self.gravity[a] == 0.0 for a in set(periodic))
        self._balanced = (self.balanced and getattr(scheme, "balanced_forces", True)
                          and along_open and bool(np.any(beta > 0.0)))
        self._phi = np.zeros(n)
        self._geo = np.zeros(n)
        self._g_norm = float(np.linalg.norm(self.gravity))
        self._h = state.h
        t = state["T"]
        if callable(self.initial):
            t0 = np.asarray(self.initial(state.x[:nf].copy()), dtype=float)
            if t0.shape != (nf,) or not np.all(np.isfinite(t0)):
                raise ValueError(f"heat: initial must return {nf} finite temperatures, got "
                                 f"shape {t0.shape}")
            t[:nf] = t0
        else:
            t[:nf] = self._by_fluid(scene, "initial", self.initial)[ph]
        self._bc = state.boundary("T")
        self._limit = self.diffusion_number * state.h ** 2 * float((rc / k).min())
        self._rate = np.zeros(nf)
        self._grad = np.zeros((nf, dim))
        self._lap = np.zeros(nf)
        self._lap0 = np.zeros(nf)
        self._flow = np.zeros(nf)
        self._row = np.zeros(nf)
        self._kij = np.empty(0)
        self._dist = np.full(nf, np.inf)
        self._multi = len(set(k.tolist())) > 1
        self._inside = scene.dispersed[state.phase]
        self._k_ref = float(k[bulk])
        self._plates = self._find_plates(scene)
        self._units = _extensive(dim)

    def _find_plates(self, scene):
        """(hot side, cold side, gap, plate size, temperature difference) for two opposite
        walls at different temperatures (the first such axis), else None; the plate size
        is the domain's extent across the gap: a length in 2D, an area in 3D."""
        fixed = {s: c.value for s, c in self.walls.items() if isinstance(c, Dirichlet)}
        size = scene.domain.hi - scene.domain.lo
        for axis in range(scene.dim):
            lo_side, hi_side = (s for s in scene.sides if SIDE_AXIS[s][0] == axis)
            if lo_side in fixed and hi_side in fixed and fixed[lo_side] != fixed[hi_side]:
                hot, cold = ((lo_side, hi_side) if fixed[lo_side] > fixed[hi_side]
                             else (hi_side, lo_side))
                across = float(np.prod(np.delete(size, axis)))
                return hot, cold, float(size[axis]), across, \
                    abs(float(fixed[hot]) - float(fixed[cold]))
        return None

    # ---- every step ------------------------------------------------------------------
    def _pairs(self, state, nbrs):
        """Per-pair conductivities at the positions of ``nbrs``."""
        self._kij = op.pair_buffer(self._kij, nbrs)
        if self.mean == "path" and self._multi:
            op.interface_distance(state, nbrs, state.phase, self._dist)
        return op.pair_mean(state, nbrs, state["conductivity"], self._kij, mean=self.mean,
                            distance=self._dist if self.mean == "path" else None)

    @hookimpl
    def sph_forces(self, state, nbrs, acc):
        nf = state.n_fluid
        t = state["T"]
        kij = self._pairs(state, nbrs)
        op.laplacian(state, nbrs, t, self._rate, coef=kij, bc=self._bc,
                     divide=state["heat_capacity"], consistent=self.consistent,
                     work=self._grad, row_coef=state["conductivity"])
        if self.correct_shifting and not self.consistent:
            op.gradient(state, nbrs, t, self._grad)
        if not self._balanced:
            buoyancy(t, self._beta, self.reference, self.gravity, nf, acc)

    @hookimpl
    def sph_interfacial_potentials(self, state):
        if not self._balanced:
            return None
        nf = state.n_fluid
        phi = self._phi
        np.subtract(state["T"][:nf], self.reference, out=phi[:nf])
        phi[:nf] *= -self._rho_beta[:nf]
        np.dot(state.x, self.gravity, out=self._geo)
        return [(phi, self._geo, "arithmetic")]

    @hookimpl
    def sph_after_step(self, state):
        advance(state["T"], self._rate, state.dt, self._grad, state.dr,
                self.correct_shifting, state.n_fluid)

    @hookimpl
    def sph_dt_limit(self, state):
        out = [(self._limit, "heat diffusion (0.125 h^2 rho c_p / k)",
                "the heat-diffusion limit dominates; a lower conductivity or coarser dx "
                "relaxes it")]
        if self._balanced:
            # the buoyancy is not in the forces the core's force limit sees
            nf = state.n_fluid
            a = float(np.abs(self._beta * (state["T"][:nf] - self.reference)).max())
            a *= self._g_norm
            if a > 0.0:
                out.append((0.25 * np.sqrt(self._h / a), "buoyancy (0.25 sqrt(h/|a|))",
                            "the buoyancy limit dominates; a smaller expansion or "
                            "temperature difference relaxes it"))
        return min(out, key=lambda c: c[0])

    # ---- output ----------------------------------------------------------------------
    @hookimpl
    def sph_diagnostics(self, state, nbrs):
        nf = state.n_fluid
        t = state["T"][:nf]
        vol = state.vol[:nf]
        rc = state["heat_capacity"][:nf]
        u = self._units
        per = u["per"]
        out = {"heat_content": (float((vol * rc * t).sum()), u["J"],
                                f"sum of V rho c_p T over the fluid{per}"),
               "temperature_mean": (float((vol * t).sum() / vol.sum()), "K",
                                    "volume-weighted mean temperature"),
               "heat_capacity_total": (float((vol * rc).sum()), u["J/K"],
                                       f"sum of V rho c_p over the fluid{per} (heat_content "
                                       f"over it is the temperature at equilibrium)")}
        kij = self._pairs(state, nbrs)
        flows = {}
        if self._bc is not None:
            # each side's wall pairs: the Laplacian with that side's condition alone minus
            # the one with every wall pair dropped
            op.laplacian(state, nbrs, state["T"], self._lap0, coef=kij)
            for side in self.walls:
                op.laplacian(state, nbrs, state["T"], self._lap, coef=kij,
                             bc=self._bc.only(side))
                flows[side] = float((vol * (self._lap - self._lap0)).sum())
                out[f"heat_flow_{side}"] = (flows[side], u["W"],
                                            f"heat the {side} wall supplies to the "
                                            f"fluid{per}")
        if np.any(self._inside[:nf]):
            ins = self._inside[:nf]
            out["heat_content_dispersed"] = (float((vol * rc * t)[ins].sum()), u["J"],
                                             f"sum of V rho c_p T over the dispersed "
                                             f"phase{per}")
            row = self._row
            # the trace-normalised Laplacian's row factor 2 dim / tr a
            np.divide(2.0 * state.dim, state.quantity("moment_trace"), out=row)
            phase_heat_flow(nbrs.offsets, nbrs.j, nbrs.f, state.vol, kij, state["T"],
                            self._inside, row, nf, self._flow)
            out["interface_heat_flow"] = (float(self._flow.sum()), u["W"],
                                          f"heat the dispersed phase receives across its "
                                          f"interface{per}")
        if self._plates is not None:
            hot, cold, gap, across, dtemp = self._plates
            ref = self._k_ref * dtemp * across / gap
            plate = "L" if state.dim == 2 else "A"
            nu_hot, nu_cold = flows[hot] / ref, -flows[cold] / ref
            out["nusselt_hot"] = (nu_hot, "1",
                                  f"heat through the hot plate over k dT {plate} / D")
            out["nusselt_cold"] = (nu_cold, "1",
                                   f"heat through the cold plate over k dT {plate} / D")
            out["nusselt"] = (0.5 * (nu_hot + nu_cold), "1",
                              "mean of the hot and cold plates' Nusselt numbers")
        return out

    def conduction_time(self, scene, length):
        """``length^2 / kappa_max`` (s): the diffusion time over ``length`` (m)."""
        rho = np.array([f.rho for f in scene.fluids])
        k = self._by_fluid(scene, "conductivity", self.conductivity)
        rc = rho * self._by_fluid(scene, "heat_capacity", self.heat_capacity)
        return length ** 2 / float((k / rc).max())
