"""Per-simulation plugin managers: built-in plugins by name, third parties by entry point.

Nothing here is a process-wide PluginManager: :func:`build_manager` makes a fresh one for
each scene/simulation holding the core and exactly the plugins the scene names.
"""

from __future__ import annotations

import importlib
from importlib.metadata import entry_points

import pluggy

from . import hookspecs
from .hookspecs import PROJECT

ENTRY_POINT_GROUP = "sphframe.plugins"

#: name -> "module:Class" of the plugins shipped with sphframe
BUILTINS = {
    "viscosity": "sphframe.plugins.viscosity:Viscosity",
    "gravity": "sphframe.plugins.gravity:Gravity",
    "walls": "sphframe.plugins.walls:Walls",
    "periodic": "sphframe.plugins.periodic:Periodic",
    "shifting": "sphframe.plugins.shifting:Shifting",
    "surface_tension": "sphframe.plugins.surface_tension:SurfaceTension",
    "interface": "sphframe.plugins.interface:Interface",
    "ehd": "sphframe.plugins.ehd:EHD",
}

_EXTRA: dict[str, object] = {}


def register_plugin(name: str, factory) -> None:
    """Make ``factory`` (a plugin class or a callable returning a plugin) known by ``name``.

    This is the public API for plugins that are not installed as an entry point (a plugin
    defined in a notebook or a test); installed packages use the entry-point group
    ``sphframe.plugins`` instead.
    """
    if not isinstance(name, str) or not name:
        raise ValueError("plugin name must be a non-empty string")
    if not (isinstance(factory, type) or callable(factory) or _is_plugin(factory)):
        raise ValueError(f"register_plugin({name!r}, ...): the factory must be a plugin "
                         f"class, a callable returning a plugin, or a plugin object; got "
                         f"{factory!r}")
    _EXTRA[name] = factory


def _is_plugin(obj) -> bool:
    return any(n.startswith("sph_") for n in dir(obj))


#: the hooks through which a plugin changes the state or the step as a run goes on; a
#: plugin that implements none of them only reads it (diagnostics, history attributes,
#: checks). ``sph_configure`` is not among them: it sets a plugin up (the interface
#: diagnostics ask for quantities there), and what it may set in the state at the start a
#: restart reads back from the history
ACTING_HOOKS = ("sph_sides", "sph_space", "sph_boundary_particles", "sph_boundary_conditions",
                "sph_auxiliary", "sph_forces", "sph_dt_limit", "sph_displacement",
                "sph_interfacial_potentials", "sph_after_step")


def acts_on_state(plugin) -> bool:
    """Whether ``plugin`` (an instance or a class) implements a hook that changes the
    state or the step (:data:`ACTING_HOOKS`)."""
    mark = f"{PROJECT}_impl"
    return any(hasattr(getattr(plugin, h, None), mark) for h in ACTING_HOOKS)


def plugin_class(name: str):
    """The class (or factory) a plugin name stands for, or None if it is not known here."""
    try:
        return _load_factory(name)
    except (ValueError, ImportError):
        return None


def unregister_plugin(name: str) -> None:
    _EXTRA.pop(name, None)


def _entry_points() -> dict:
    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def known_plugins() -> list[str]:
    """Every plugin name a scene can use: built-ins, registered and installed ones."""
    return sorted(set(BUILTINS) | set(_EXTRA) | set(_entry_points()))


def _load_factory(name: str):
    if name in _EXTRA:
        return _EXTRA[name]
    if name in BUILTINS:
        mod, _, attr = BUILTINS[name].partition(":")
        return getattr(importlib.import_module(mod), attr)
    eps = _entry_points()
    if name in eps:
        ep = eps[name]
        try:
            return ep.load()
        except (ImportError, AttributeError) as exc:
            # an installed package whose entry point does not resolve: name both
            raise ValueError(f"plugin '{name}': its entry point {ep.value!r} (package "
                             f"{getattr(ep.dist, 'name', '?')}) does not load: "
                             f"{type(exc).__name__}: {exc}") from None
    raise ValueError(f"unknown plugin '{name}'; known plugins: {', '.join(known_plugins())}")


def _construct(name, factory):
    """``factory()``, or a ``ValueError`` naming the arguments a plugin given by name (or
    by class) needs: it cannot be built without them."""
    import inspect

    try:
        sig = inspect.signature(factory)
    except (TypeError, ValueError):
        return factory()
    try:
        sig.bind()
    except TypeError:
        need = [p.name for p in sig.parameters.values()
                if p.default is p.empty and p.kind in (p.POSITIONAL_ONLY,
                                                       p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]
        cls = getattr(factory, "__name__", name)
        raise ValueError(f"plugin {name!r} needs {', '.join(need)}: give it configured, as "
                         f"{cls}({', '.join(f'{n}=...' for n in need)}), not by name") from None
    return factory()


def _by_name(name, kwargs=None):
    """The plugin ``name`` (an installed one or a built-in), built with ``kwargs`` when
    given (a ``(name, {parameter: value})`` entry, the form a JSON list on the command
    line can give): a parameter it does not take, or one it needs and lacks, is a
    ValueError naming the plugin and its parameters."""
    import inspect

    factory = _load_factory(name)
    if not callable(factory):
        if kwargs:
            raise ValueError(f"plugin {name!r} is an object, not a class: it takes no "
                             f"parameters (give it by name alone)")
        plugin = factory
    elif not kwargs:
        plugin = _construct(name, factory)
    else:
        try:
            sig = inspect.signature(factory)
        except (TypeError, ValueError):
            sig = None                            # no signature to check: let it decide
        if sig is not None:
            params = sig.parameters.values()
            named = [q.name for q in params
                     if q.kind in (q.POSITIONAL_OR_KEYWORD, q.KEYWORD_ONLY)]
            takes = ", ".join(named) or "none by name"
            unknown = sorted(set(kwargs) - set(named))
            if unknown and not any(q.kind == q.VAR_KEYWORD for q in params):
                raise ValueError(f"plugin {name!r} takes no parameter {', '.join(unknown)}; "
                                 f"its parameters: {takes}")
            try:
                sig.bind(**kwargs)
            except TypeError as exc:
                raise ValueError(f"plugin {name!r}: {exc} (its parameters: {takes})") from None
        plugin = factory(**kwargs)
    if not _is_plugin(plugin):
        raise ValueError(f"plugin {name!r} gave {plugin!r}, which is not a plugin (an object "
                         f"with @hookimpl sph_* methods)")
    return plugin


def resolve(spec):
    """Turn a scene entry (a name, a ``(name, {parameter: value})`` pair, a plugin class
    or a plugin instance) into an instance."""
    if (isinstance(spec, (tuple, list)) and len(spec) == 2 and isinstance(spec[0], str)
            and isinstance(spec[1], dict)):
        return _by_name(spec[0], spec[1])
    if isinstance(spec, str):
        return _by_name(spec)
    if isinstance(spec, type):
        return _construct(spec.__name__, spec)
    if spec is None:
        raise ValueError("None is not a plugin; remove it from the scene's lists")
    if not _is_plugin(spec):
        raise ValueError(f"{spec!r} is not a plugin (a name, a [name, {{parameters}}] pair, a "
                         f"plugin class or an object with @hookimpl sph_* methods)")
    return spec


def plugin_name(plugin) -> str:
    return getattr(plugin, "name", None) or type(plugin).__name__.lower()


def order_plugins(plugins: list) -> list:
    """Order plugins so that each runs after the providers of the fields it requires.

    Raises on a cycle and when two plugins provide the same field.
    """
    providers: dict[str, object] = {}
    for p in plugins:
        for f in getattr(p, "provides", ()):
            if f in providers and providers[f] is not p:
                raise ValueError(f"field '{f}' is provided by both '{plugin_name(providers[f])}' "
                                 f"and '{plugin_name(p)}'")
            providers[f] = p
    ordered: list = []
    state: dict[int, int] = {}

    def visit(p, chain):
        key = id(p)
        if state.get(key) == 2:
            return
        if state.get(key) == 1:
            names = " -> ".join(plugin_name(q) for q in (*chain, p))
            raise ValueError(f"plugins depend on each other in a cycle: {names}")
        state[key] = 1
        for f in getattr(p, "requires", ()):
            q = providers.get(f)
            if q is not None and q is not p:
                visit(q, (*chain, p))
        state[key] = 2
        ordered.append(p)

    for p in plugins:
        visit(p, ())
    return ordered


def call_each(pm: pluggy.PluginManager, hook_name: str, **kwargs) -> list:
    """``[(plugin name, result), ...]`` of every implementation of ``hook_name``, in the
    order pluggy calls them (None results included): for hooks whose answers are checked
    against each other with the plugin named (sides claimed, boundary conditions)."""
    caller = getattr(pm.hook, hook_name)
    out = []
    for impl in reversed(caller.get_hookimpls()):
        args = {a: kwargs[a] for a in impl.argnames}
        out.append((impl.plugin_name, impl.function(**args)))
    return out


def build_manager(plugins: list, core=None) -> pluggy.PluginManager:
    """A fresh manager with the core default plugin and the given plugins.

    pluggy calls implementations last-registered-first, so plugins are registered in
    reverse dependency order: providers' hooks then run before their consumers'.
    """
    pm = pluggy.PluginManager(PROJECT)
    pm.add_hookspecs(hookspecs)
    if core is not None:
        pm.register(core, name="core")
    ordered = order_plugins(plugins)
    used: set[str] = set()
    for p in reversed(ordered):
        name = plugin_name(p)
        if name in used:
            raise ValueError(f"plugin '{name}' appears twice in the scene")
        used.add(name)
        _check_marked(pm, p, name)
        try:
            pm.register(p, name=name)
        except pluggy.PluginValidationError as exc:
            raise ValueError(f"plugin '{name}': {exc}") from None
    try:
        pm.check_pending()
    except pluggy.PluginValidationError as exc:
        # a method marked @hookimpl whose name is no hook of the spec (a misspelling)
        import difflib
        import re

        found = re.search(r"unknown hook '(\w+)'", str(exc))
        near = difflib.get_close_matches(found.group(1), _hook_names(), n=1) if found else []
        hint = f"; did you mean {near[0]}?" if near else ""
        who = pm.get_name(exc.plugin) if getattr(exc, "plugin", None) is not None else "?"
        raise ValueError(f"plugin '{who}': {exc}{hint} (the hooks are: "
                         f"{', '.join(_hook_names())})") from None
    return pm


def _hook_names() -> list[str]:
    return sorted(n for n in dir(hookspecs) if n.startswith("sph_"))


def _check_marked(pm, plugin, name) -> None:
    """A method named like a hook (``sph_...``) that is not marked ``@hookimpl`` would be
    ignored in silence, and the scene would run without what it computes."""
    for attr in dir(plugin):
        if not attr.startswith("sph_"):
            continue
        fn = getattr(plugin, attr, None)
        if callable(fn) and pm.parse_hookimpl_opts(plugin, attr) is None:
            raise ValueError(f"plugin '{name}': method {attr} is not marked @hookimpl, so it "
                             f"would never be called; decorate it with sphframe.hookimpl "
                             f"(or rename it if it is not a hook)")
