"""``periodic``: wrap one or both axes of the domain."""

from __future__ import annotations

from sphframe.hookspecs import hookimpl
from sphframe.plugin import Plugin


class Periodic(Plugin):
    """Periodic axes, e.g. ``Periodic("x")`` or ``Periodic("x", "y")``.

    Claims both sides of each axis; a periodic axis must span at least ten particles
    (three kernel supports).
    """

    name = "periodic"

    def __init__(self, *axes: str):
        if not axes:
            raise ValueError("periodic: name at least one axis, 'x' or 'y'")
        bad = [a for a in axes if a not in ("x", "y")]
        if bad:
            raise ValueError(f"periodic: axes must be 'x' or 'y', got {bad}")
        if len(set(axes)) != len(axes):
            raise ValueError(f"periodic: axis given twice in {axes}")
        self.axes = tuple(sorted(axes))

    def params(self):
        return {"axes": list(self.axes)}

    @hookimpl
    def sph_sides(self, scene):
        out = {}
        if "x" in self.axes:
            out.update(left="periodic", right="periodic")
        if "y" in self.axes:
            out.update(bottom="periodic", top="periodic")
        return out

    @hookimpl
    def sph_validate(self, scene):
        for k, a in enumerate("xy"):
            if a in self.axes:
                n = scene.counts[k]
                if n < 10:
                    raise ValueError(f"periodic: the {a}-axis holds {n} particles; a periodic "
                                     f"axis needs at least 10 (three kernel supports)")

    @hookimpl
    def sph_space(self, scene):
        d = scene.domain
        return {"period": (d.width if "x" in self.axes else 0.0,
                           d.height if "y" in self.axes else 0.0)}
