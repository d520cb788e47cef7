"""Base class for plugins (optional: any object with ``@hookimpl`` methods is a plugin)."""

from __future__ import annotations

from .hookspecs import hookimpl


class Plugin:
    """Convenience base: a ``name``, declared ``requires``/``provides`` field names, and
    ``params()`` used to describe the plugin in the history's global attributes."""

    name: str = ""
    requires: tuple = ()
    provides: tuple = ()

    def params(self) -> dict:
        return {}

    @hookimpl
    def sph_history_attrs(self, scene):
        return {self.name or type(self).__name__.lower(): self.params()}

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.params().items())
        return f"{type(self).__name__}({args})"
