"""Scene -> model: the plugin manager, the particle state, the boundary particles and the
neighbour space of one simulation.

:func:`build` does everything that happens once, before the first step: a fresh pluggy
manager with the core and exactly the scene's plugins, the fluid lattice and its phases,
the plugins' boundary particles, the fields they (and the scheme) declare, the periodic
space and the neighbour lists, the particle sort and ``sph_configure``. It returns a
:class:`Model`, the shared object a scheme advances and a runner drives; the model also
holds the geometry of the current positions (number density, volumes, correction
tensors), which every scheme needs.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import replace

import numpy as np

from . import registry
from .boundary import DIRICHLET, check_condition
from .boundary import resolve as resolve_conditions
from .geometry import SIDE_AXIS, SIDES, lattice, wall_layers
from .hookspecs import hookimpl
from .kernel import SUPPORT, kernel_values, w0
from .neighbours import Neighbours, Space
from .pairs import NONE, correction, number_density
from .state import (
    CORE_FIELDS,
    QUANTITIES,
    RECORD_NAMES,
    VARIABLE_NAME,
    WALL_FIELDS,
    FieldSpec,
    ParticleState,
)

log = logging.getLogger("sphframe")

#: phases of the run loop timed in :attr:`Model.timers` (seconds, cumulative)
TIMER_NAMES = ("neighbours", "geometry", "auxiliary", "forces", "predictor", "ppe_assemble",
               "ppe_solve", "volume_relaxation", "update", "output")


class _Core:
    """The core's default hook implementations (registered first, so called last)."""

    @hookimpl(trylast=True)
    def sph_space(self, scene):
        return {"period": (0.0,) * scene.dim}


def lattice_volume(dx: float, h: float, dim: int = 2) -> float:
    """``1/psi`` on a full square (2D) or cubic (3D) lattice of spacing ``dx``: the volume
    of wall particles."""
    m = int(math.ceil(SUPPORT * h / dx)) + 1
    grids = np.meshgrid(*([np.arange(-m, m + 1)] * dim))
    if dim == 2:
        r = np.hypot(*grids).ravel() * dx
    else:
        r = np.sqrt(sum(g.astype(float) ** 2 for g in grids)).ravel() * dx
    r = r[r > 0]
    w, _ = kernel_values(r, h, dim)
    return 1.0 / (w0(h, dim) + w.sum())


def check_threads(threads):
    """``threads`` is None or a whole number >= 1 (``ValueError`` otherwise)."""
    if threads is not None:
        try:
            ok = not isinstance(threads, bool) and int(threads) == threads and threads >= 1
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise ValueError(f"Simulation: threads must be a whole number >= 1, got "
                             f"{threads!r}")
    return threads


class Model:
    """What a scheme advances: scene, plugin manager, state, space, neighbour lists.

    ``geometry()`` brings the neighbour lists, the number density ``psi``, the volumes
    ``1/psi`` and the core quantities some plugin or the scheme requested (correction
    tensors, ``tr a``: ``state.quantity(name)``) to the current positions; ``fresh`` says
    whether they are current. ``timers`` accumulates wall time per phase of the step
    (:data:`TIMER_NAMES`).
    """

    def __init__(self, scene, pm, state, space, nbrs, psi0, threads_requested,
                 parallel_threshold, resort_every):
        self.scene = scene
        self.pm = pm
        self.hook = pm.hook
        self.state = state
        self.space = space
        self.nbrs = nbrs
        #: number density of a full lattice (the value volume relaxation restores)
        self.psi0 = psi0
        self.w0 = w0(state.h, state.dim)
        self.psi = np.zeros(state.n_fluid)
        self.multi_density = len({f.rho for f in scene.fluids}) > 1
        self.threads_requested = threads_requested
        self.parallel_threshold = parallel_threshold
        self.resort_every = resort_every
        self.threads = 1
        #: whether a thread count above numba's has been said (once)
        self._said_threads = False
        self.fresh = False
        self.timers = dict.fromkeys(TIMER_NAMES, 0.0)
        self._correction = None

    def request(self, names) -> None:
        """Allocate the core quantities ``names`` (:data:`~sphframe.state.QUANTITIES`) that
        the geometry computes; the others are never built."""
        st = self.state
        nf, dim = st.n_fluid, st.dim
        names = set(names)
        st._quantities["number_density"] = self.psi
        arrays = {}
        for name, shape in (("correction_all", (nf, dim, dim)),
                            ("correction_fluid", (nf, dim, dim)), ("moment_trace", (nf,))):
            if name in names:
                arrays[name] = st._quantities[name] = np.zeros(shape)
        if arrays:
            self._correction = (arrays.get("correction_all", np.empty((0, dim, dim))),
                                arrays.get("correction_fluid", np.empty((0, dim, dim))),
                                arrays.get("moment_trace", NONE),
                                "correction_all" in arrays, "correction_fluid" in arrays,
                                "moment_trace" in arrays)
        #: the quantities requested, including those a scheme sets itself
        self.requested = names | {"number_density"}

    # ---- threads, order, geometry -----------------------------------------------------
    def set_threads(self) -> None:
        """Numba threads for this run: the requested count, or one below
        ``parallel_threshold`` fluid particles (a parallel region costs more than it saves
        there), never more than numba was started with."""
        import numba

        n = self.threads_requested
        if n is None:
            n = numba.config.NUMBA_NUM_THREADS
            if self.state.n_fluid < self.parallel_threshold:
                n = 1
        self.threads = min(int(n), numba.config.NUMBA_NUM_THREADS)
        if self.threads < int(n) and not self._said_threads:
            # said (once per run), not silent: the provenance records the count that ran
            self._said_threads = True
            logging.getLogger("sphframe").warning(
                "threads = %d requested, but numba has %d (NUMBA_NUM_THREADS, by default "
                "the machine's cores): running on %d", int(n),
                numba.config.NUMBA_NUM_THREADS, self.threads)
        numba.set_num_threads(self.threads)

    def sort(self, notify=True):
        """Re-sort the fluid particles by cell (locality); returns the permutation. The
        plugins hear of it through ``sph_reordered`` (unless ``notify`` is False: the
        build's first sort, before they are configured)."""
        st = self.state
        perm = self.nbrs.sort_order(st.x[: st.n_fluid])
        st.reorder_fluid(perm)
        self.nbrs.invalidate()
        if notify:
            self.hook.sph_reordered(state=st, perm=perm)
        return perm

    def moved(self, old_ids):
        """The fluid slots were rearranged (a rollback or a restart put other values in
        them): tell the plugins the permutation from the order of ``old_ids`` (the ids
        before) to the current one (``sph_reordered``), unless nothing moved."""
        st = self.state
        if np.array_equal(old_ids, st.ids):
            return
        where = np.empty(st.n_fluid, dtype=np.int64)
        where[old_ids] = np.arange(st.n_fluid)
        self.hook.sph_reordered(state=st, perm=where[st.ids])

    def geometry(self, volumes=True):
        """Neighbour lists, ``psi``, volumes and correction tensors at the current
        positions; returns the neighbour lists. With ``volumes=False`` the volumes already
        in ``state.vol`` are kept (a scheme that advances ``psi`` itself)."""
        st = self.state
        nf = st.n_fluid
        t0 = time.perf_counter()
        nb = self.nbrs.update(st.x, nf)
        t1 = time.perf_counter()
        if volumes:
            number_density(nb.offsets, nb.j, nb.w, self.w0, self.psi)
            st.vol[:nf] = 1.0 / self.psi
        q = self._correction
        if q is not None:
            correction(nb.offsets, nb.j, nb.rx, nb.ry, nb.rz, nb.f, st.vol, nf, *q)
        t2 = time.perf_counter()
        self.timers["neighbours"] += t1 - t0
        self.timers["geometry"] += t2 - t1
        return nb

    def current_geometry(self):
        """The geometry of the current positions, computed only if stale."""
        if not self.fresh:
            self.geometry()
            self.fresh = True
        return self.nbrs


def _check_requires(scene, st, scheme):
    """Every name a plugin requires is a declared field or a core quantity; returns the
    core quantities requested (by the plugins and the scheme)."""
    wanted = set(getattr(scheme, "requires", ()))
    for p in scene.plugins:
        for f in getattr(p, "requires", ()):
            if f in QUANTITIES:
                wanted.add(f)
            elif not st.has(f):
                raise ValueError(f"plugin '{registry.plugin_name(p)}' requires field '{f}', "
                                 f"which no plugin of the scene declares")
    return wanted


def _own_sides(scene, xb):
    """The side each boundary particle lies deepest behind (ties in SIDES order)."""
    lo, hi = scene.domain.lo, scene.domain.hi
    depth = np.full((xb.shape[0], len(scene.sides)), -np.inf)
    for k, s in enumerate(scene.sides):
        if scene.side_kinds.get(s) != "wall":
            continue
        axis, sign = SIDE_AXIS[s]
        plane = hi[axis] if sign > 0 else lo[axis]
        depth[:, k] = sign * (xb[:, axis] - plane)
    return np.argmax(depth, axis=1)


def _wall_geometry(st, own_side, scene):
    """``wall_normal`` / ``wall_offset`` of the boundary particles from their own sides."""
    nf = st.n_fluid
    lo, hi = scene.domain.lo, scene.domain.hi
    normal, offset = st["wall_normal"], st["wall_offset"]
    for k, s in enumerate(scene.sides):
        sel = np.flatnonzero(own_side == k) + nf
        if sel.size == 0:
            continue
        axis, sign = SIDE_AXIS[s]
        plane = hi[axis] if sign > 0 else lo[axis]
        nvec = np.zeros(st.dim)
        nvec[axis] = -sign
        normal[sel] = nvec
        offset[sel] = nvec[axis] * plane


def _conditions(scene, st, own_side):
    """Resolve the plugins' stated wall conditions to the boundary particles, and put the
    Dirichlet values in the fields' boundary entries."""
    for fname, stated in getattr(scene, "field_conditions", {}).items():
        if not st.has(fname):
            raise ValueError(f"plugin '{scene.condition_owner[fname]}' states boundary "
                             f"conditions for field '{fname}', which no plugin of the scene "
                             f"declares")
        spec = st.specs[fname]
        m = int(np.prod(spec.shape)) if spec.shape else 1
        for s, cond in stated.items():
            check_condition(scene.condition_owner[fname], fname, s, cond, m)
        bc = resolve_conditions(spec, stated, st.x, st.n_fluid, scene.domain, own_side,
                                [s for s in SIDES if scene.side_kinds.get(s) == "wall"])
        st._boundary[fname] = bc
        arr = st[fname].reshape(st.n, -1)
        dirichlet = bc.kind == DIRICHLET
        arr[dirichlet] = bc.value[dirichlet]


def _check_saved_names(st) -> None:
    """Every saved field's history name is a netCDF variable name of its own (not the
    history's own variables', not another field's)."""
    seen = {}
    for name, spec in st.specs.items():
        if not spec.saved:
            continue
        key = spec.stored_as
        who = spec.owner or "?"
        if not VARIABLE_NAME.fullmatch(key):
            raise ValueError(f"field '{name}' (declared by {who}) is saved as {key!r}; a "
                             f"history name is a letter followed by letters, digits or '_'")
        if key in RECORD_NAMES or key in seen:
            by = f"field '{seen[key][0]}' (declared by {seen[key][1]})" if key in seen \
                else "the history itself"
            raise ValueError(f"field '{name}' (declared by {who}) is saved as {key!r}, a name "
                             f"{by} already uses; give it another name or history_name")
        seen[key] = (name, who)


def build(scene, *, fields=(), threads=None, parallel_threshold=20000, resort_every=20,
          neighbour_skin=0.5, neighbour_trigger="max", scheme=None) -> Model:
    """Build the :class:`Model` of ``scene``.

    ``fields``: extra :class:`~sphframe.state.FieldSpec` the scheme needs (allocated
    after the core's, before the plugins'). ``neighbour_skin``: the largest Verlet skin of the
    neighbour candidates in units of ``h``; ``neighbour_trigger``: when the candidates are
    searched again (:data:`sphframe.neighbours.TRIGGERS`). ``scheme`` (the scheme that
    will advance the model) is handed to the plugins' ``sph_configure``; its ``requires``
    (core quantities) join the plugins'. The state ends sorted by cell, configured, without geometry
    (``Model.fresh`` is False).
    """
    threads = check_threads(threads)
    pm = registry.build_manager(scene.plugins, core=_Core())
    hook = pm.hook
    dx, h = scene.dx, scene.h
    dim = scene.dim
    period = np.asarray(hook.sph_space(scene=scene)["period"], dtype=float)
    if period.shape != (dim,):
        raise ValueError(f"sph_space: the period must have one entry per axis ({dim}), got "
                         f"{period.tolist()}")

    xf = lattice(scene.domain, dx)
    phase = scene.phases(xf)
    blocks = [b for b in hook.sph_boundary_particles(scene=scene, dx=dx, h=h) if b]
    xb = np.concatenate([b["x"] for b in blocks]) if blocks else np.zeros((0, dim))
    vb = np.concatenate([b["v"] for b in blocks]) if blocks else np.zeros((0, dim))

    st = ParticleState(n_fluid=xf.shape[0], n_boundary=xb.shape[0], dx=dx, h=h,
                       space_dim=dim)
    for spec in CORE_FIELDS:
        st.allocate(spec)
    for spec in fields:
        st.allocate(spec)
    if xb.shape[0]:
        for spec in WALL_FIELDS:
            st.allocate(spec)
    for who, specs in registry.call_each(pm, "sph_declare_fields", scene=scene):
        for spec in specs or ():
            if not isinstance(spec, FieldSpec):
                raise ValueError(f"sph_declare_fields: plugin '{who}' returns {spec!r}; it "
                                 f"must return a list of sphframe.FieldSpec")
            st.allocate(replace(spec, owner=spec.owner or who))
    _check_saved_names(st)
    wanted = _check_requires(scene, st, scheme)
    nf = st.n_fluid
    st.ids = np.arange(nf)
    st.x[:nf] = xf
    st.x[nf:] = xb
    st.v[nf:] = vb
    st.phase[:nf] = phase
    st.phase[nf:] = -1
    start = nf
    own_side = np.empty(xb.shape[0], dtype=np.int64)
    for b in blocks:
        m = b["x"].shape[0]
        for name, values in (b.get("fields") or {}).items():
            st[name][start:start + m] = values
        own_side[start - nf:start - nf + m] = (b["side"] if b.get("side") is not None
                                               else _own_sides(scene, b["x"]))
        start += m
    if xb.shape[0]:
        _wall_geometry(st, own_side, scene)
    _conditions(scene, st, own_side)
    rho = np.array([f.rho for f in scene.fluids])
    st.rho[:nf] = rho[phase]
    st.rho[nf:] = rho.max()
    if scene.initial_velocity is not None:
        v0 = np.asarray(scene.initial_velocity(xf.copy()), dtype=float)
        if v0.shape != (nf, dim):
            raise ValueError(f"Scene: initial_velocity must return an array of shape "
                             f"({nf}, {dim}) (one velocity per fluid particle), got {v0.shape}")
        if not np.all(np.isfinite(v0)):
            bad = int(np.count_nonzero(~np.isfinite(v0).all(axis=1)))
            raise ValueError(f"Scene: initial_velocity must return finite values; {bad} of "
                             f"the {nf} velocities are NaN or infinite")
        vmax = float(np.abs(v0).max()) if nf else 0.0
        if vmax > 1e100:
            # finite, but its kinetic energy (and the first record) would overflow to inf
            raise ValueError(f"Scene: initial_velocity gives speeds up to {vmax:.3g} m/s, out "
                             f"of range (<= 1e100 m/s: the kinetic energy must stay finite)")
        st.v[:nf] = v0
    v_lattice = lattice_volume(dx, h, dim)
    st.vol[nf:] = v_lattice

    margin = (wall_layers(h, dx) + 2) * dx
    lo = scene.domain.lo.copy()
    hi = scene.domain.hi.copy()
    for k in range(dim):
        if period[k] == 0.0:
            lo[k] -= margin
            hi[k] += margin
    space = Space(lo=lo, hi=hi, period=period)
    nbrs = Neighbours(space, h, skin=neighbour_skin * h, adaptive=True,
                      trigger=neighbour_trigger)
    model = Model(scene, pm, st, space, nbrs, 1.0 / v_lattice, threads, parallel_threshold,
                  resort_every)
    model.set_threads()
    model.sort(notify=False)
    model.request(wanted)
    hook.sph_configure(scene=scene, state=st, scheme=scheme)
    log.info("scene '%s': %d fluid and %d wall particles, dx = %g, plugins: %s",
             scene.name, st.n_fluid, st.n_boundary, dx, ", ".join(scene.plugin_names))
    return model
