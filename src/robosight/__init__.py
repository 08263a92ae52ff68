"""robosight: robot vision from camera pixels to 6-DoF poses in the robot's own frame.

Conventions (frames, units, images, Euler angles) are stated once in :mod:`robosight.geometry`.
Importing this package has no side effects: no files are read, nothing is downloaded.

The one-call functions of :mod:`robosight.quick` (``robosight.marker_poses``, ``robosight.detect_markers``,
``robosight.load_camera``) are imported on first use, so ``import robosight`` stays cheap (no OpenCV,
NumPy or SciPy until one is touched).
"""

from __future__ import annotations

from robosight.errors import RobosightError

# Not `from typing import TYPE_CHECKING`: importing typing alone would double this package's import time.
# Type checkers treat any constant named TYPE_CHECKING as True.
TYPE_CHECKING = False
if TYPE_CHECKING:  # for type checkers and IDEs; at run time __getattr__ imports them on first access
    from typing import Any

    from robosight.quick import detect_markers as detect_markers
    from robosight.quick import load_camera as load_camera
    from robosight.quick import marker_poses as marker_poses
del TYPE_CHECKING

__version__ = "0.1.0"

#: Names served lazily from robosight.quick.
_QUICK = ("detect_markers", "load_camera", "marker_poses")

__all__ = ["RobosightError", "__version__", "detect_markers", "load_camera", "marker_poses"]


def __getattr__(name: str) -> Any:
    if name in _QUICK:
        from robosight import quick

        value = getattr(quick, name)
        globals()[name] = value  # later accesses skip this function
        return value
    raise AttributeError(f"module 'robosight' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *_QUICK})
