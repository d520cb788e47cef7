"""The public SPH operators a plugin calls on whole arrays (paper eq. 7-9, 13).

Every function takes the particle ``state`` and the neighbour lists ``nbrs`` it is handed
by a hook, reads the declared data it needs (volumes, the core quantities its plugin
requested, a field's boundary condition) and runs one numba pair loop
(:mod:`sphframe.pairs`) over every fluid particle. Shapes: a scalar field is ``(n,)``
(fluid particles first, then boundary particles), a vector field ``(n, dim)``; results
have one row per fluid particle (``n_fluid``); ``dim`` is ``state.dim`` (2 or 3, from the
scene's domain; the same operators serve both). Pass
``out`` (a reused buffer, at least ``n_fluid`` rows) in a hook that runs every step;
without it a new array is returned.

* :func:`gradient`: corrected gradient (eq. 7), ``B_i sum_j V_j (f_j - f_i) F_ij r_ij``,
  exact for linear fields, over fluid neighbours (``over="fluid"``, needs the core
  quantity ``correction_fluid``) or all neighbours with the boundary particles' stored
  values (``over="all"``, needs ``correction_all``); an optional per-pair weight.
* :func:`divergence`: the trace of the gradient of a vector field.
* :func:`laplacian`: ``div(c grad f)`` in pair form, ``g_i sum_j V_j c_ij F_ij (f_i -
  f_j)``, with a per-pair coefficient ``c_ij`` (:func:`pair_mean`: the harmonic mean
  across interfaces) and the field's boundary condition; the row factor ``g_i`` is
  ``2d / tr a_i`` (``norm="trace"``, needs ``moment_trace``: exact for ``|x|^2`` on any
  neighbourhood; ``4 / tr a`` in 2D), eq. 9's ``4d / (d + tr a_i)`` (``"eq9"``;
  ``8 / (2 + tr a)`` in 2D, derived in :func:`sphframe.pairs.row_factor`) or the
  pressure equation's 2 (``"pair"``).
* :func:`laplacian_rate`: the stiffness of that Laplacian per particle, from which an
  explicit diffusion's stable time step follows (Gershgorin).
* :func:`pair_mean`: per-pair means of a per-particle value (harmonic, arithmetic, path
  averages across an interface placed by :func:`interface_distance`, the laminate mean
  from an interface normal).
* :func:`shepard`: kernel interpolation ``sum_j W_ij f_j / sum_j W_ij`` (eq. 13).
* :class:`EllipticSolver`: ``div(c grad phi) = s`` assembled like the pressure equation
  (symmetric M-matrix) and solved by AMG-preconditioned CG, warm-started, its hierarchy
  reused across steps and carried across particle re-sorts (``reordered``).

On a full lattice ``tr a = d`` in the continuum, 1.98 for ``h = 1.6 dx`` in 2D; eq. 9's factor
partly corrects the second moment of irregular or truncated supports (it halves that
error) and carries a 0.5 % bias on a regular lattice, where ``4 / tr a`` has none; on a
jittered lattice the error of both is set by jitter / h and does not vanish under
refinement at fixed jitter (measured in the tests). Particle shifting keeps the
distribution close to regular.
"""

from __future__ import annotations

import numpy as np

from . import pairs
from .pairs import (
    NO_Z,
    NONE,
    NONE_2D,
    NONE_3D,
    NONE_KIND,
    number_density,  # noqa: F401  (re-exported: the core's and tests')
)
from .pairs import correction as _correction

__all__ = ["gradient", "divergence", "laplacian", "laplacian_rate", "pair_mean", "shepard",
           "interface_distance", "interfacial_terms", "EllipticSolver", "correction_tensors",
           "number_density", "MEANS", "NORMS"]

#: the pair means of :func:`pair_mean`
MEANS = {"harmonic": pairs.HARMONIC, "arithmetic": pairs.ARITHMETIC, "path": pairs.PATH,
         "path_inverse": pairs.PATH_INVERSE, "defined": pairs.DEFINED,
         "laminate": pairs.HARMONIC}
#: the row factors of :func:`laplacian`
NORMS = {"pair": pairs.NORM_PAIR, "trace": pairs.NORM_TRACE, "eq9": pairs.NORM_EQ9}
_OVER = {"fluid": "correction_fluid", "all": "correction_all"}


def correction_tensors(offsets, j, rx, ry, f, vol, n_fluid, b_all, b_fluid, tr_all, rz=NO_Z):
    """All three correction quantities at once (``B`` over all and over fluid neighbours,
    ``tr a``): the low-level kernel :func:`sphframe.pairs.correction` with everything
    asked for (3D: ``rz`` per pair and (n, 3, 3) tensors)."""
    _correction(offsets, j, rx, ry, rz, f, vol, n_fluid, b_all, b_fluid, tr_all, True, True,
                True)


def _rows(state, out, shape, name="out"):
    nf = state.n_fluid
    if out is None:
        return np.empty((nf, *shape))
    if out.shape[0] < nf or out.shape[1:] != tuple(shape):
        raise ValueError(f"operators: {name} must have at least {nf} rows of shape {shape}, "
                         f"got {out.shape}")
    return out[:nf]


def _components(a):
    """``a`` as (n, m) (a view: scalars are one component)."""
    return a.reshape(a.shape[0], 1) if a.ndim == 1 else a.reshape(a.shape[0], -1)


def _quantity(state, name, who):
    try:
        return state.quantity(name)
    except KeyError:
        raise KeyError(f"{who} needs the core quantity '{name}': add it to the requires "
                       f"of the plugin that calls it") from None


def _pair_array(a, nbrs, who):
    if a is None:
        return NONE
    a = np.asarray(a, dtype=float)
    if a.ndim != 1 or a.shape[0] < nbrs.n_pairs:
        raise ValueError(f"{who}: a per-pair array needs {nbrs.n_pairs} entries (one per "
                         f"neighbour pair), got shape {a.shape}")
    return a[: nbrs.n_pairs]


def _particle_array(a, state, who, name):
    """``a`` as a float (n,) array of per-particle values, or a ValueError naming
    ``name`` and the length it needs."""
    a = np.asarray(a, dtype=float)
    if a.ndim != 1 or a.shape[0] < state.n:
        raise ValueError(f"{who}: {name} needs one value per particle ({state.n}, fluid and "
                         f"boundary), got shape {a.shape}")
    return a


def pair_buffer(buf, nbrs, rows=None):
    """A per-pair work array with room for ``nbrs.n_pairs`` entries along its last axis:
    ``buf`` itself while it is large enough (``None`` counts as too small), else a new
    one with 20 % to spare, so that lists that grow and shrink as the particles move do
    not allocate every step. Shape ``(capacity,)``, or ``(rows, capacity)``; slice it to
    ``[..., :nbrs.n_pairs]`` where the length matters (the operators accept it whole)."""
    need = nbrs.n_pairs
    if buf is not None and buf.shape[-1] >= need:
        return buf
    size = int(need * 1.2) + 16
    return np.empty(size if rows is None else (rows, size))


def gradient(state, nbrs, phi, out=None, *, over="fluid", weights=None, sign=1.0):
    """Corrected gradient (eq. 7) of ``phi`` at the fluid particles.

    ``phi`` (n,) gives ``(n_fluid, dim)``; ``phi`` (n, m) gives ``(n_fluid, m, dim)``
    (``out[i, a, b] = d phi_a / d x_b``). ``over="fluid"``: fluid neighbours only, with the
    core quantity ``correction_fluid``; ``"all"``: every neighbour with the boundary
    particles' stored values, with ``correction_all``. ``weights``: a per-pair factor
    inside the sum; ``sign``: a factor on the result (``-1`` for a force ``-grad``)."""
    if over not in _OVER:
        raise ValueError(f"gradient: over must be 'fluid' or 'all', got {over!r}")
    binv = _quantity(state, _OVER[over], f"gradient(over={over!r})")
    u = _components(phi)
    dim = state.dim
    shape = (dim,) if phi.ndim == 1 else (*phi.shape[1:], dim)
    res = _rows(state, out, shape)
    limit = state.n_fluid if over == "fluid" else state.n
    pairs.gradient(nbrs.offsets, nbrs.j, nbrs.rx, nbrs.ry, nbrs.rz, nbrs.f, state.vol, binv,
                   u, limit,
                   _pair_array(weights, nbrs, "gradient"), float(sign),
                   res.reshape(res.shape[0], u.shape[1], dim))
    return res


def divergence(state, nbrs, u, out=None, *, over="all", work=None):
    """Corrected divergence of a vector field ``u`` (n, dim): the trace of its
    :func:`gradient` (``work``: an optional (n_fluid, dim, dim) buffer)."""
    g = gradient(state, nbrs, u, work, over=over)
    res = _rows(state, out, ())
    np.trace(g, axis1=1, axis2=2, out=res)
    return res


def laplacian(state, nbrs, phi, out=None, *, coef=None, bc=None, norm="trace", divide=None,
              floor=0.5, consistent=False, work=None, row_coef=None, rate=None, values=None,
              mean="harmonic"):
    """``div(c grad phi)`` at the fluid particles in pair form (see the module docstring).

    ``coef``: per-pair ``c_ij`` (:func:`pair_mean`; None: 1). ``bc``: the field's
    boundary condition (``state.boundary(name)``; None: every wall pair drops out, zero
    flux). ``norm``: ``"trace"`` (``2d / tr a_i``, needs ``moment_trace``), ``"eq9"``
    (needs ``moment_trace``) or ``"pair"`` (2). ``divide``: per-particle values the result
    is divided by (e.g. ``rho`` or ``rho c_p``). ``floor``: the least distance to a wall
    plane in the mirror, in units of ``dx`` (1/2 keeps an explicit diffusion's stiffness
    bounded next to a wall; an elliptic problem can take less). ``consistent``: each
    pair's difference loses its linear part (``r_ij . grad phi_i``, the corrected gradient
    over fluid neighbours: needs ``correction_fluid``; ``work``: an optional buffer of the
    gradient's shape), which makes the operator exact for linear fields on any particle
    distribution, where the pair sum errs by the distribution's first moment times the
    gradient (a field with a mean gradient on particles that the flow has deformed: a
    spurious source); not exactly conservative then. ``row_coef``: with ``consistent`` and
    a per-pair ``coef`` that jumps across an interface (a harmonic mean of two
    conductivities), the per-particle coefficient ``c_i`` (n,) that weighs each pair's
    linear part instead of ``c_ij``: the correction then removes only the distribution's
    first moment (zero on a regular lattice) and not the jump of ``c_ij``, across which
    the gradient is one-sided and the removed part would be a spurious sink or source.
    ``rate``: an optional (n_fluid,) array that receives :func:`laplacian_rate` of the same
    arguments (for a velocity, from the same pass over the pairs: the viscous force and
    its time-step limit read the pairs once). ``values``: instead of ``coef``, the
    per-particle values (n,) whose :func:`pair_mean` ``mean`` (``"harmonic"``,
    ``"arithmetic"`` or ``"defined"``) is ``c_ij``; for a velocity the mean is taken in the
    pass and no pair array is written.
    ``phi`` (n,) gives ``(n_fluid,)``, ``phi`` (n, m) gives ``(n_fluid, m)``."""
    if norm not in NORMS:
        raise ValueError(f"laplacian: norm must be one of {list(NORMS)}, got {norm!r}")
    tr_a = NONE if norm == "pair" else _quantity(state, "moment_trace",
                                                 f"laplacian(norm={norm!r})")
    u = _components(phi)
    res = _rows(state, out, phi.shape[1:])
    kind, value, normal, offset = _bc_arrays(bc)
    fused = not consistent and u.shape[1] in (2, 3)
    vals, mode = NONE, 0
    if values is not None:
        values = _coefficient_values(values, coef, mean, state, "laplacian")
        if fused:
            vals, mode = values, MEANS[mean]
        else:
            coef = pair_mean(state, nbrs, values, mean=mean)
    if rate is not None:
        rate = _rows(state, rate, (), "rate")
    div = NONE if divide is None else np.asarray(divide, dtype=float)
    grad = NONE_3D
    if consistent:
        g = gradient(state, nbrs, phi, work)
        grad = g.reshape(g.shape[0], u.shape[1], state.dim)
    rows = NONE if (row_coef is None or not consistent) else np.asarray(row_coef, dtype=float)
    slip = _slip(bc, nbrs, "laplacian")
    if slip is not NO_SLIP and not fused:
        raise ValueError(f"laplacian: '{bc.field}' has a Slip wall (a free-slip side), whose "
                         f"mirror images the plain form alone takes: consistent=False")
    if slip is not NO_SLIP and coef is not None:
        raise ValueError(f"laplacian: '{bc.field}' has a Slip wall (a free-slip side): its "
                         f"mirror images need the per-particle coefficient; give values= "
                         f"and mean= instead of a per-pair coef")
    pairs.laplacian_slip(nbrs.offsets, nbrs.j, nbrs.rx, nbrs.ry, nbrs.rz, nbrs.f, state.vol,
                    state.x,
                    _pair_array(coef, nbrs, "laplacian"), u, state.n_fluid, kind, value,
                    normal, offset, float(floor) * state.dx, NORMS[norm], tr_a, div, grad,
                    rows, res.reshape(res.shape[0], u.shape[1]), NONE if rate is None else rate,
                    vals, mode, slip)
    if rate is not None and not fused:
        laplacian_rate(state, nbrs, rate, coef=coef, bc=bc, norm=norm, divide=divide,
                       floor=floor)
    return res


def laplacian_rate(state, nbrs, out=None, *, coef=None, bc=None, norm="trace", divide=None,
                   floor=0.5, values=None, mean="harmonic"):
    """The stiffness of :func:`laplacian` with the same arguments, per fluid particle: the
    magnitude of its operator's diagonal, ``g_i / divide_i sum_j V_j c_ij |F_ij|`` (wall
    mirrors with their ``1 + d_b / d_i``). An explicit (forward-Euler) step of
    ``du/dt = laplacian(u)`` is stable for ``dt <= 1 / max(rate)`` on any particle
    distribution (Gershgorin: the off-diagonal entries of a row sum to at most its
    diagonal); on a full lattice with ``norm="trace"`` that is ``dt <= 0.208 h^2 / nu``
    for ``coef = mu`` and ``divide = rho`` (the lattice's true limit is ``0.348 h^2 /
    nu``). The diffusion limit for a plugin's own ``sph_dt_limit``. ``(n_fluid,)``.
    ``values`` (n,) and ``mean``: the per-particle coefficient and its pair mean instead
    of ``coef`` (as :func:`laplacian` takes them); a field with a Slip wall needs them,
    since its mirror images pair a particle with itself (``c_ii``)."""
    if norm not in NORMS:
        raise ValueError(f"laplacian_rate: norm must be one of {list(NORMS)}, got {norm!r}")
    tr_a = NONE if norm == "pair" else _quantity(state, "moment_trace",
                                                 f"laplacian_rate(norm={norm!r})")
    res = _rows(state, out, ())
    kind, _, normal, offset = _bc_arrays(bc)
    div = NONE if divide is None else np.asarray(divide, dtype=float)
    slip = _slip(bc, nbrs, "laplacian_rate")
    vals, mode = NONE, 0
    if values is not None:
        values = _coefficient_values(values, coef, mean, state, "laplacian_rate")
        if slip is NO_SLIP:
            coef = pair_mean(state, nbrs, values, mean=mean)
        else:
            vals, mode = values, MEANS[mean]
    elif slip is not NO_SLIP and coef is not None:
        raise ValueError(f"laplacian_rate: '{bc.field}' has a Slip wall (a free-slip side): "
                         f"its mirror images need the per-particle coefficient; give values= "
                         f"and mean= instead of a per-pair coef")
    pairs.laplacian_rate(nbrs.offsets, nbrs.j, nbrs.rx, nbrs.ry, nbrs.rz, nbrs.f, state.vol,
                         state.x, _pair_array(coef, nbrs, "laplacian_rate"), state.n_fluid,
                         kind, normal, offset, float(floor) * state.dx, NORMS[norm], tr_a, div,
                         res, slip, vals, mode)
    return res


def _coefficient_values(values, coef, mean, state, owner):
    """The per-particle coefficient ``values`` of a Laplacian, checked (not with ``coef``,
    ``mean`` one of the simple means)."""
    if coef is not None:
        raise ValueError(f"{owner}: give coef or values, not both")
    if mean not in ("harmonic", "arithmetic", "defined"):
        raise ValueError(f"{owner}: with values, mean must be 'harmonic', 'arithmetic' or "
                         f"'defined', got {mean!r}")
    return _particle_array(values, state, owner, "values")


def _bc_arrays(bc):
    if bc is None:
        return NONE_KIND, NONE_2D, NONE_2D, NONE
    return bc.kind, bc.value, bc.normal, bc.offset


#: no Slip planes (the ``slip`` argument of the Laplacian kernels)
NO_SLIP = (NONE_2D, NONE, NONE_2D, NONE)


def _slip(bc, nbrs, owner):
    """The Slip planes of ``bc`` and the kernel's ``(h, normalisation)`` for the mirror
    images of :func:`sphframe.pairs._laplacian_rows` (:data:`NO_SLIP` without any)."""
    if bc is None:
        return NO_SLIP
    sn, so, sv = bc.slip_planes
    if sn.shape[0] == 0:
        return NO_SLIP
    if sv.shape[1] != sn.shape[1]:
        raise ValueError(f"{owner}: a Slip wall needs a field with one component per axis "
                         f"({sn.shape[1]}), got {sv.shape[1]}")
    return sn, so, sv, np.array([float(nbrs.h), float(nbrs.kernel_a)])


def pair_mean(state, nbrs, values, out=None, *, mean="harmonic", distance=None, smooth=None,
              normal=None):
    """Per-pair mean of the per-particle ``values`` (n,): ``"harmonic"``
    ``2 a_i a_j / (a_i + a_j)`` (the series conductance of two equal halves: flux
    continuity across an interface midway), ``"arithmetic"``, ``"path"`` (the series mean
    with the interface placed by ``distance``, from :func:`interface_distance`: exact for a
    planar interface), ``"path_inverse"`` (``1 / (s a_i + (1 - s) a_j)``, the inverse of
    the path average: the projection's ``1/rho_ij``; ``smooth``: a smoothed ``a`` whose
    crossing of the pair's mean places the interface where a distance is missing) or
    ``"defined"`` (the mean, or the one value that is not zero) or ``"laminate"``: on the
    pairs of two phases a coefficient that depends on the pair's angle to the interface
    normal, with the harmonic mean as the pair Laplacian's moment across the interface
    and the arithmetic one along it (a sharp interface's conductivity tensor, see
    :func:`sphframe.pairs.laminate`; ``normal``: (n_fluid, dim) vectors along the normal,
    e.g. the colour gradient; the harmonic mean elsewhere). Boundary pairs get ``a_i``.
    Returns ``(n_pairs,)`` (``out``: a buffer of at least that many entries)."""
    if mean not in MEANS:
        raise ValueError(f"pair_mean: mean must be one of {list(MEANS)}, got {mean!r}")
    if mean in ("path", "path_inverse") and distance is None:
        raise ValueError(f"pair_mean: mean={mean!r} needs distance (interface_distance)")
    if mean == "laminate" and (normal is None or normal.shape[0] < state.n_fluid):
        raise ValueError(f"pair_mean: mean='laminate' needs normal, one vector per fluid "
                         f"particle ({state.n_fluid}), got "
                         f"{None if normal is None else normal.shape}")
    if out is None:
        out = np.empty(nbrs.n_pairs)
    elif out.shape[0] < nbrs.n_pairs:
        raise ValueError(f"pair_mean: out needs {nbrs.n_pairs} entries, got {out.shape[0]}")
    res = out[: nbrs.n_pairs]
    dist = NONE if distance is None else distance
    sm = NONE if smooth is None else smooth
    values = np.asarray(values)
    pairs.pair_mean(nbrs.offsets, nbrs.j, values, state.n_fluid, MEANS[mean], dist, sm, res)
    if mean == "laminate":
        pairs.laminate(nbrs.offsets, nbrs.j, nbrs.rx, nbrs.ry, nbrs.rz, values, state.phase,
                       normal, state.n_fluid, res)
    return res


def interfacial_terms(state, nbrs, phi, c, coef, acc_coef, source, acc, *,
                      mean="defined"):
    """Add an interfacial potential ``(phi, c)``'s terms in the projection's operators in
    one pass over the pairs (:func:`sphframe.pairs.interfacial_terms`): the pair-form
    Laplacian of ``c`` with the coefficients ``phi_ij coef_ij`` into ``source`` (n_fluid,)
    and its corrected gradient (fluid neighbours) with the weights ``phi_ij acc_coef_ij``
    into ``acc`` (n_fluid, dim); ``phi_ij`` is :func:`pair_mean`'s ``mean`` of ``phi``.
    ``acc_coef`` may be ``coef`` itself. Returns False, doing nothing, for a mean that
    needs more than the two values (``"path"``, ``"path_inverse"``, ``"laminate"``): the
    caller then applies the operators one by one."""
    if mean not in MEANS:
        raise ValueError(f"interfacial_terms: mean must be one of {list(MEANS)}, got {mean!r}")
    mode = MEANS[mean]
    if mean == "laminate" or mode not in pairs.SIMPLE_MEANS:
        return False
    binv = _quantity(state, "correction_fluid", "interfacial_terms")
    who = "interfacial_terms"
    own = NONE if acc_coef is coef else _pair_array(acc_coef, nbrs, who)
    pairs.interfacial_terms(nbrs.offsets, nbrs.j, nbrs.rx, nbrs.ry, nbrs.rz, nbrs.f,
                            state.vol, binv, _particle_array(phi, state, who, "phi"),
                            _particle_array(c, state, who, "c"), state.n_fluid, mode,
                            _pair_array(coef, nbrs, who), own, _rows(state, source, (), "source"),
                            _rows(state, acc, (state.dim,), "acc"))
    return True


def interface_distance(state, nbrs, labels, out=None, *, r_close=1.5):
    """Distance of each fluid particle to the interface between particles of different
    ``labels`` (n,) (``inf`` away from it), from the midpoints of pairs closer than
    ``r_close dx`` (see :func:`sphframe.pairs.interface_distance`)."""
    res = _rows(state, out, ())
    pairs.interface_distance(nbrs.offsets, nbrs.j, nbrs.rx, nbrs.ry, nbrs.rz, labels,
                             state.n_fluid,
                             r_close * state.dx, res)
    return res


def shepard(state, nbrs, phi, out=None, *, over="fluid", weights=None):
    """Kernel interpolation ``sum_j W_ij a_j phi_j / sum_j W_ij a_j`` of ``phi`` (n,) over
    each fluid particle and its fluid neighbours (``over="fluid"``) or all neighbours,
    with optional per-particle weights ``a`` (n,); 0 where the weights vanish."""
    from .kernel import w0

    if over not in _OVER:
        raise ValueError(f"shepard: over must be 'fluid' or 'all', got {over!r}")
    res = _rows(state, out, ())
    limit = state.n_fluid if over == "fluid" else state.n
    pairs.shepard(nbrs.offsets, nbrs.j, nbrs.w, w0(state.h, state.dim), phi, limit,
                  NONE if weights is None else weights, res)
    return res


class EllipticSolver:
    """``div(c grad phi) = s`` on the fluid particles, with a field's wall conditions.

    Assembled like the pressure equation (:func:`sphframe.poisson.assemble`: row ``i`` of
    ``-V L`` with ``L`` the pair-form operator of :func:`laplacian` with ``norm="pair"``,
    an exactly symmetric M-matrix; Dirichlet walls by the mirror, their values and Neumann
    fluxes in the right-hand side) and solved by CG preconditioned with classical AMG
    (:class:`sphframe.poisson.AMGSolver`): warm-started from ``x0``, the hierarchy reused
    while it serves and refreshed as the matrix drifts. When the particles are re-sorted
    call :meth:`reordered` from the plugin's ``sph_reordered`` hook: the coarsening is then
    carried over to the new numbering instead of being rebuilt.

    ``name`` names the equation in messages; ``hint``: the likely cause a run guard prints
    when the solve fails; ``floor``: the mirror's least wall distance in units of ``dx``.
    Without a Dirichlet wall the problem is pure Neumann: the source is projected onto the
    operator's range and the solution has zero volume-weighted mean.
    """

    def __init__(self, name, *, rtol=1e-8, maxiter=1000, hint="", floor=0.5):
        from .poisson import AMGSolver

        self.name = name
        self.floor = float(floor)
        self.amg = AMGSolver(name, rtol=rtol, maxiter=maxiter, hint=hint)
        #: the matrix's buffers, reused from solve to solve (``poisson.assemble``'s work:
        #: the matrix of :meth:`assemble` lives until its next call)
        self._work = {}

    @property
    def stats(self) -> dict:
        """Iterations, setups and timings of the solves (see ``AMGSolver``)."""
        return self.amg.stats

    def assemble(self, state, nbrs, coef, bc=None, source=None):
        """``(matrix, rhs, pin)`` of the problem (see :meth:`solve`)."""
        from .boundary import DIRICHLET
        from .poisson import assemble

        nf = state.n_fluid
        dirichlet = bc is not None and bool(np.any(bc.kind[nf:] == DIRICHLET))
        pin = -1 if dirichlet else 0
        a, rhs = assemble(nbrs, state.vol, None, nf, pin=pin,
                          pair_coef=_pair_array(coef, nbrs, f"{self.name} solve"), bc=bc,
                          floor=self.floor * state.dx, x=state.x, work=self._work)
        if source is not None:
            rhs -= state.vol[:nf] * np.asarray(source)[:nf]
        return a, rhs, pin

    def solve(self, state, nbrs, coef, *, bc=None, source=None, x0=None):
        """The solution at the fluid particles (n_fluid,) of ``div(c grad phi) = source``
        (``source`` (n,) or None: 0) with the per-pair coefficient ``coef`` and the field's
        boundary condition ``bc``, from the guess ``x0`` (n_fluid,)."""
        a, rhs, pin = self.assemble(state, nbrs, coef, bc, source)
        nf = state.n_fluid
        if pin >= 0:
            guess = None if x0 is None else np.asarray(x0)[:nf] - np.asarray(x0)[pin]
            phi = self.amg.solve(a, rhs, x0=guess, pin=pin)
            vol = state.vol[:nf]
            phi -= float((vol * phi).sum() / vol.sum())
            return phi
        return self.amg.solve(a, rhs, x0=None if x0 is None else np.asarray(x0)[:nf])

    def reordered(self, perm) -> None:
        """The particles were re-sorted (``perm`` as in ``sph_reordered``): carry the
        coarsening over to the new numbering; None drops the hierarchy (the next solve
        sets one up)."""
        if perm is None:
            self.amg.invalidate()
        else:
            self.amg.permute(perm)
