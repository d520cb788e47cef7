"""Base class for plugins (optional: any object with ``@hookimpl`` methods is a plugin)."""

from __future__ import annotations

from .hookspecs import hookimpl


class Plugin:
    """Convenience base: a ``name``, declared ``requires``/``provides`` field names, and
    ``params()`` used to describe the plugin in the history's global attributes.

    ``dimensions``: the space dimensions the plugin supports. A scene of any other
    dimension refuses it at construction, naming it (a plugin without the attribute is
    taken to be 2D only: its kernels were written for ``(n, 2)`` arrays)."""

    name: str = ""
    requires: tuple = ()
    provides: tuple = ()
    dimensions: tuple = (2,)

    def params(self) -> dict:
        return {}

    @hookimpl
    def sph_history_attrs(self, scene):
        return {self.name or type(self).__name__.lower(): self.params()}

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.params().items())
        return f"{type(self).__name__}({args})"
