"""robosight: robot vision from camera pixels to 6-DoF poses in the robot's own frame.

Conventions (frames, units, images, Euler angles) are stated once in :mod:`robosight.geometry`.
Importing this package has no side effects: no files are read, nothing is downloaded.
"""

from robosight.errors import RobosightError

__version__ = "0.1.0"

__all__ = ["RobosightError", "__version__"]
