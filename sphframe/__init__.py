"""sphframe: incompressible SPH for multi-phase and electrohydrodynamic flows.

Compose a :class:`Scene` from fluids, physics and boundaries, run it with
:class:`Simulation`, analyse the history with xarray (:func:`open_history`).
"""

from .geometry import Box, Circle, Cylinder, Ellipse, Ellipsoid, Shape, Sphere
from .history import HistoryError, open_history
from .hookspecs import hookimpl
from .integrator import Simulation
from .plugin import Plugin, extensive_unit
from .registry import known_plugins, register_plugin
from .scene import Fluid, Scene
from .state import FieldSpec

try:
    from importlib.metadata import version as _v

    __version__ = _v("sphframe")
except Exception:  # pragma: no cover
    __version__ = "unknown"

__all__ = [
    "Box", "Circle", "Ellipse", "Sphere", "Ellipsoid", "Cylinder", "Shape", "Fluid", "Scene",
    "Simulation", "FieldSpec",
    "Plugin", "extensive_unit", "hookimpl", "open_history", "HistoryError", "register_plugin",
    "known_plugins",
    "__version__",
]
