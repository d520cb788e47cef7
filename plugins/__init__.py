"""Built-in physics and boundary plugins of sphframe (imported as ``sphframe.plugins``)."""

from .gravity import Gravity
from .periodic import Periodic
from .shifting import Shifting
from .viscosity import Viscosity
from .walls import Walls

__all__ = ["Gravity", "Periodic", "Shifting", "Viscosity", "Walls"]
