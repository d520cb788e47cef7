"""The plugin contract: every hook a scheme or the build calls, in the order of a run.

Hooks are called once per step per plugin with whole arrays; implementations hand them to
numba kernels (the public operators of :mod:`sphframe.operators` are such kernels). An
implementation may accept any subset of a hook's arguments. The guide for plugin authors,
with the order of the hooks in one step of each scheme, is ``docs/plugins.md``.

Declared data. A plugin reads only what is declared:

* fields: per-particle arrays of length ``n`` (fluid particles first, then boundary
  particles), declared with :class:`~sphframe.state.FieldSpec` in ``sph_declare_fields``
  (its own) or by the core (``x``, ``v``, ``p``, ``rho``, ``phase``, ``vol``, ``acc``,
  ``dr``; ``wall_normal``, ``wall_offset`` when a boundary supplies particles);
* core quantities, computed only when some plugin or the scheme names them in its
  ``requires`` and read with ``state.quantity(name)``: ``correction_all`` and
  ``correction_fluid`` (the inverse moment matrices ``B`` of eq. 7 over all neighbours and
  over fluid neighbours, shape ``(n_fluid, dim, dim)``), ``moment_trace`` (``tr a``,
  ``(n_fluid,)``), ``number_density`` (``psi``), ``projection_coefficients`` (the pressure
  equation's per-pair ``1/rho_ij``, after the step's solve); see
  :data:`sphframe.state.QUANTITIES`;
* boundary conditions of fields (``state.boundary(name)``), stated by the fields' owners in
  ``sph_boundary_conditions``;
* the neighbour lists ``nbrs`` (CSR: ``offsets``, ``j``, and per pair ``rx``, ``ry``,
  ``rz`` (3D; an empty 2D array in 2D), ``w`` = ``W_ij``, ``f`` = ``F_ij``; see
  :mod:`sphframe.neighbours`).

Shapes are ``(n, dim)`` with ``dim = state.dim``, 2 or 3 (the scene's domain decides); a
plugin lists the dimensions it supports in its ``dimensions`` attribute (2D only when it
does not), and a scene of another dimension refuses it at construction.

A plugin class (or instance) sets ``requires`` (fields of other plugins and core
quantities it reads) and ``provides`` (fields it computes in ``sph_auxiliary`` for
others): the registry orders plugins so that a provider's ``sph_auxiliary`` runs before its
consumers', and the build fails early when a required field is not declared. No plugin
reads another plugin's object or names another plugin: what they share is a field.

Acceleration convention: ``sph_forces`` adds *accelerations* (force per unit mass, m s-2)
into ``acc``; a force density ``f`` enters as ``f / rho_i``.
"""

from __future__ import annotations

import pluggy

PROJECT = "sphframe"
hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


# ---- construction ---------------------------------------------------------------------

@hookspec
def sph_validate(scene):
    """Check the plugin's parameters against the scene; raise ``ValueError`` naming the
    parameter, its value and the allowed range. Called while the scene is built."""


@hookspec
def sph_sides(scene):
    """Return ``{side: kind}`` for the sides of the domain this boundary plugin claims:
    ``"wall"`` (boundary particles behind the side, where fields take the conditions of
    ``sph_boundary_conditions``) or ``"periodic"``. Every side of the domain
    (``left``, ``right``, ``bottom``, ``top``, and in 3D ``back`` (z-) and ``front`` (z+))
    must be claimed by exactly one plugin; the scene fails at construction otherwise. The
    claims are ``scene.side_kinds``."""


@hookspec(firstresult=True)
def sph_space(scene):
    """Return ``{"period": (px, py)}`` in 2D, ``(px, py, pz)`` in 3D: the periodic length
    of each axis (0 for an open axis).
    Exactly one party answers; the core's default (no periodic axis) runs last."""


@hookspec
def sph_boundary_particles(scene, dx, h):
    """Return the boundary particles the plugin owns, as a dict with ``x`` (m, dim), ``v``
    (m, dim, the prescribed wall velocity), ``side`` (m,) the index in
    :data:`sphframe.geometry.SIDES` of the side each particle lies deepest behind
    (optional: the core finds it from the positions) and optional ``fields`` (name ->
    per-particle values for these particles). Boundary particles never move."""


@hookspec
def sph_declare_fields(scene):
    """Return a list of :class:`sphframe.state.FieldSpec` the plugin needs. Only declared
    arrays are allocated."""


@hookspec
def sph_boundary_conditions(scene):
    """Return ``{field: {side: condition}}`` for fields whose wall conditions this plugin
    owns (normally the fields it declares; the wall plugin states the velocity's), with
    conditions from :mod:`sphframe.boundary`: ``Dirichlet(value)``, ``Neumann(flux)``,
    ``INSULATED``, ``Slip(value)`` (vector fields). A wall side not named is insulated
    (zero flux). Naming a periodic side or a side without a wall, or a (field, side) that
    another plugin names too, fails at scene construction. The core resolves the conditions
    to the wall particles at the build: ``state.boundary(field)``, read by the operators."""


@hookspec
def sph_configure(scene, state, scheme):
    """Fill initial values of the plugin's fields and precompute constants; allocate the
    buffers the step reuses.

    ``scheme`` is the time-stepping scheme that will run (None when a plugin is configured
    outside a simulation). A plugin adapts to what the step provides through its
    attributes: ``scheme.balanced_forces`` (False: the step never calls
    ``sph_interfacial_potentials``, so a force with a balanced form goes into
    ``sph_forces``) and ``scheme.own_density_forces`` (True: a force density enters as
    ``f / rho_i`` with the particle's own density, as the paper's eq. 19 writes it)."""


# ---- every step -----------------------------------------------------------------------

@hookspec
def sph_auxiliary(state, nbrs):
    """Compute fields other plugins read before the forces (colour, curvature, electric
    potential and field). Called in requires/provides order."""


@hookspec
def sph_forces(state, nbrs, acc):
    """Add accelerations (m s-2) of fluid particles into ``acc`` (shape (n_fluid, dim))."""


@hookspec
def sph_dt_limit(state, nbrs):
    """Return ``(dt_max, reason)`` or ``(dt_max, reason, hint)`` or None; the step is the
    minimum of all limits and the CFL limit ``0.25 h / |v|max``. ``hint`` says what to
    change when this limit collapses (the run guards print it). ``nbrs``: the neighbour
    lists of the positions the step is chosen at (those of the last force evaluation),
    for a limit from the discrete operators (:func:`sphframe.operators.laplacian_rate`).
    An explicit force's limit for forward Euler is scaled by the scheme's
    ``explicit_diffusion`` (told in ``sph_configure``)."""


@hookspec
def sph_displacement(state, nbrs, dt, dr):
    """Add a non-advective displacement (particle shifting, eq. 18) into ``dr``.

    A plugin whose displacement is a smooth function of the positions and velocities (no
    jump when a neighbour enters the support, no hard cap) says so with an attribute
    ``smooth_displacement = True``; ``ipc2`` then limits its Adams-Bashforth extrapolation
    of the displacement smoothly instead of by a switch (see ``Shifting(taper=True)``).
    Without the attribute a displacement is taken as non-smooth. Such a plugin should
    read the positions only through the pair vectors ``nbrs.rx``, ``ry``, ``rz`` (and
    ``state.v``): ``ipc2``'s ``shift_limiter = "midpoint"`` calls the hook a second time
    in a step with those vectors moved to the half-step positions and ``state.v`` at the
    half step, over the same pairs (``nbrs.w``, ``f`` and ``state.x`` are those of the
    step's start)."""


@hookspec
def sph_interfacial_potentials(state, nbrs):
    """Return a list of ``(phi, c)`` or ``(phi, c, mean)`` (arrays over the particles, at
    least ``n_fluid`` long): forces the pressure must balance exactly, each the force
    density ``phi grad c`` (N m-3), given at the projection's positions (``nbrs`` is their
    neighbour list).

    The core applies each one the way it applies the pressure (Basilisk's ``iforce.h``
    does the same for interfacial potentials): with ``phi_ij`` the pair's mean of
    ``phi``, the pressure equation gets the source ``2 sum_j V_j F_ij c_ij phi_ij (c_i -
    c_j)`` and the corrector the acceleration ``B_i sum_j V_j phi_ij (c_j - c_i) c'_ij
    F_ij r_ij``, with the projection's own per-pair coefficients ``c_ij`` (``1/rho_ij``)
    and ``c'_ij`` (the corrector's). A pressure with ``p_i - p_j = phi_ij (c_i - c_j)`` on
    every pair (``p = phi c`` for ``phi`` uniform; ``p = a c + b c^2 / 2`` for ``phi = a +
    b c`` with the arithmetic mean) then cancels the force to round-off whatever the
    densities, where a force added in ``sph_forces`` is balanced only up to the mismatch of
    the pressure equation's Laplacian and the corrector's gradient.

    ``mean``: ``"defined"`` (default: the mean of the two values, or the one that is not
    zero when the other is: zero means "no value here", Basilisk's rule),
    ``"arithmetic"``, or ``"density"`` with ``phi`` None: the force density ``rho grad
    c``, with the pair's density the projection's own (``phi_ij = 1 / c_ij``), so that
    the pressure holding it is exact whatever the corrector's coefficients (gravity is
    ``(None, g . x, "density")``). Surface tension is ``(gamma kappa, C)``; a Boussinesq
    buoyancy ``-rho beta (T - T0) g`` is ``(-rho beta (T - T0), g . x, "arithmetic")``; a plain
    potential force ``-grad Psi`` is ``(-1, Psi)``. Do not add the same force in
    ``sph_forces`` too. Schemes with ``balanced_forces = False`` never call this hook."""


@hookspec
def sph_after_step(state, nbrs):
    """Called after positions and velocities are updated, with ``state.dt`` the step just
    taken (update a transported field here, e.g. ``T += dt dT/dt``)."""


@hookspec
def sph_reordered(state, perm):
    """The fluid particles were re-sorted (every ``resort_every`` steps, and when a
    rollback or a restart rearranges them): slot ``i`` of every field now holds what slot
    ``perm[i]`` held (the core permutes the fields). Carry over whatever the plugin keeps
    in particle order outside its fields (an :class:`~sphframe.operators.EllipticSolver`:
    ``reordered(perm)``)."""


@hookspec
def sph_restarted(state, record):
    """The run continues from a history (``Simulation.restart``, ``--restart``): every
    saved field holds the values of the history's last record (restored after this
    scene's construction, which configured the plugins and ran ``sph_auxiliary`` on the
    initial fields, and after the ``sph_reordered`` calls that put the particles in order),
    and ``state.t``, ``state.step`` are its time and step. ``record``: that record's
    scalars, ``{name: float}`` (the core's and every plugin's diagnostics as written).
    Called once, before the first step: rebuild here whatever the plugin keeps outside its
    saved fields, and resume a running sum (a ``<term>_dissipation`` continues from
    ``record["<term>_dissipation"]``; a sum kept in a saved per-particle field needs
    nothing)."""


# ---- output ---------------------------------------------------------------------------

@hookspec
def sph_diagnostics(state, nbrs):
    """Return ``{name: float}`` (or ``{name: (value, units, long name)}``) scalar
    diagnostics recorded at each output, at the positions of the record (``nbrs`` is their
    neighbour list, with the core quantities the scene requested).

    Units follow the scene's dimension: an extensive diagnostic is per unit depth in 2D
    (J m-1, W m-1) and not in 3D (J, W): ``sphframe.extensive_unit("J", state.dim)``
    gives the right one.

    Energy budget: a plugin that owns an energy reports it as ``<term>_energy`` (J m-1 in
    2D, J in 3D; e.g. ``gravitational_energy``, ``surface_energy``) and the energy its
    force has taken out of the flow since the start as ``<term>_dissipation``; the core
    adds them to the kinetic energy in ``energy_total``, which stays constant but for the
    scheme's own losses (and the work of moving walls and external fields)."""


@hookspec
def sph_history_attrs(scene):
    """Return ``{name: json-serialisable}`` describing the plugin for the history file."""
