"""``periodic``: wrap any subset of the domain's axes (x, y; z in 3D)."""

from __future__ import annotations

from sphframe.geometry import AXES, sides_for
from sphframe.hookspecs import hookimpl
from sphframe.plugin import Plugin


class Periodic(Plugin):
    """Periodic axes, e.g. ``Periodic("x")``, ``Periodic("x", "y")`` or, in 3D,
    ``Periodic("x", "y", "z")``.

    Claims both sides of each axis; a periodic axis must span at least ten particles
    (three kernel supports).
    """

    name = "periodic"
    dimensions = (2, 3)

    def __init__(self, *axes: str):
        if not axes:
            raise ValueError("periodic: name at least one axis, 'x', 'y' or 'z'")
        bad = [a for a in axes if not (isinstance(a, str) and len(a) == 1 and a in AXES)]
        if bad:
            raise ValueError(f"periodic: each axis is one of 'x', 'y' or 'z' (3D), one per "
                             f"argument (Periodic('x', 'z')), got {bad!r}")
        if len(set(axes)) != len(axes):
            raise ValueError(f"periodic: axis given twice in {axes}")
        self.axes = tuple(sorted(axes))

    def params(self):
        return {"axes": list(self.axes)}

    def _check_dim(self, scene):
        for a in self.axes:
            if AXES.index(a) >= scene.dim:
                raise ValueError(f"periodic: axis '{a}' needs a 3D domain; this scene is "
                                 f"{scene.dim}D (axes {list(AXES[: scene.dim])})")

    @hookimpl
    def sph_sides(self, scene):
        # before the scene's check of its sides, whose message would name the sides the
        # misplaced axis leaves without a condition
        self._check_dim(scene)
        sides = sides_for(3)
        out = {}
        for k, a in enumerate(AXES[: scene.dim]):
            if a in self.axes:
                out.update({sides[2 * k]: "periodic", sides[2 * k + 1]: "periodic"})
        return out

    @hookimpl
    def sph_validate(self, scene):
        self._check_dim(scene)
        for k, a in enumerate(AXES[: scene.dim]):
            if a in self.axes:
                n = scene.counts[k]
                if n < 10:
                    raise ValueError(f"periodic: the {a}-axis holds {n} particles; a periodic "
                                     f"axis needs at least 10 (three kernel supports)")

    @hookimpl
    def sph_space(self, scene):
        size = scene.domain.size
        return {"period": tuple(float(size[k]) if a in self.axes else 0.0
                                for k, a in enumerate(AXES[: scene.dim]))}
