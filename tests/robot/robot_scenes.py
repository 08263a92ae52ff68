"""Camera placement shared by the robot tests (a helper module, not a conftest: tests/detect imports its conftest by name, which a second conftest.py would shadow)."""

from __future__ import annotations

import numpy as np

from robosight.geometry import Transform


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> Transform:  # type: ignore[no-untyped-def]
    """``T_cam_base`` of a camera at ``eye`` (base frame) looking at ``target``, image x to the right."""
    eye = np.asarray(eye, dtype=float)
    z = np.asarray(target, dtype=float) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    return Transform.from_rt(np.column_stack([x, np.cross(z, x), z]), eye, "base", "cam").inverse()
