"""External loads: gravity for any head orientation, linear springs to fixed points or between nodes."""
from .gravity import Gravity, gravity_direction
from .nodal import NodalLoad
from .springs import Springs

__all__ = ["Gravity", "NodalLoad", "Springs", "gravity_direction"]
