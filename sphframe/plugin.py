"""Base class for plugins (optional: any object with ``@hookimpl`` methods is a plugin)."""

from __future__ import annotations

from .hookspecs import hookimpl


def extensive_unit(unit: str, dim: int) -> str:
    """The unit of an extensive quantity (an energy, a heat flow, a heat capacity) in a
    scene of dimension ``dim``: per unit depth in 2D, where a particle is a column of unit
    depth (``extensive_unit("J", 2) == "J m-1"``, ``extensive_unit("J K-1", 2) ==
    "J m-1 K-1"``), the unit itself in 3D."""
    if dim not in (2, 3):
        raise ValueError(f"extensive_unit: dim must be 2 or 3, got {dim!r}")
    if dim == 3:
        return unit
    head, _, tail = unit.partition(" ")
    return f"{head} m-1 {tail}" if tail else f"{head} m-1"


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
