"""Marker observations of an arm, screened and prepared for the estimators of :mod:`robosight.robot.estimate`.

Observations are ``{marker_id: corners (4, 2)}`` in distorted pixels of the given
:class:`~robosight.camera.CameraModel` (TL, TR, BR, BL). Bad observations never fail a frame:
:func:`screen_observations` sets aside markers whose corners are not finite, lie far outside the image or
span no area (collinear or coincident corners), and names them; the estimators use the rest.
"""

from __future__ import annotations

from collections.abc import Mapping

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from robosight.camera import CameraModel
from robosight.errors import InputError
from robosight.markers.detect import MarkerDetections
from robosight.markers.pose import MarkerPose, solve_marker_pose
from robosight.robot.arm import ArmDescription

#: A marker whose corner quad spans less than this many square pixels is set aside: its corners are
#: collinear or coincide, so no pose and no useful residual direction can come from it.
MIN_QUAD_AREA_PX2 = 1.0
#: Corners further outside the image than this many image widths / heights are set aside: no detector
#: reports them, and projecting far outside the lens model's valid range is meaningless.
MAX_OUTSIDE_IMAGE = 1.0


def observations_from_detections(detections: MarkerDetections) -> dict[int, NDArray[np.float64]]:
    """``{marker_id: corners (4, 2)}`` from detections; an id detected more than once is left out (one of
    the two is a misdetection and there is no telling which)."""
    ids = [int(i) for i in detections.ids]
    return {i: np.asarray(c, dtype=np.float64) for i, c in zip(ids, detections.corners) if ids.count(i) == 1}


def quad_problem(corners: NDArray[np.float64], width: int, height: int) -> str | None:
    """Why corner quad ``corners`` (4, 2) (distorted pixels of a ``width`` x ``height`` image) cannot be
    used, or ``None`` when it can: non-finite corners, corners more than :data:`MAX_OUTSIDE_IMAGE` image
    sizes outside the image, or an area below :data:`MIN_QUAD_AREA_PX2` (collinear / coincident corners)."""
    if not np.all(np.isfinite(corners)):
        return "corners are not finite"
    u, v = corners[:, 0], corners[:, 1]
    if (np.abs(u - 0.5 * width) > (0.5 + MAX_OUTSIDE_IMAGE) * width).any() or (
            np.abs(v - 0.5 * height) > (0.5 + MAX_OUTSIDE_IMAGE) * height).any():
        return "corners lie far outside the image"
    area = 0.5 * abs(float(np.dot(u, np.roll(v, -1)) - np.dot(v, np.roll(u, -1))))  # shoelace
    if not area >= MIN_QUAD_AREA_PX2:
        return f"corners span {area:.2g} px^2 (collinear or coincident)"
    return None


def screen_observations(
    arm: ArmDescription, camera: CameraModel, observations: Mapping[int, ArrayLike]
) -> tuple[dict[int, NDArray[np.float64]], dict[int, str]]:
    """Split ``observations`` ``{marker_id: corners (4, 2) px}`` into the usable ones (float64 copies) and
    ``{marker_id: why}`` for the arm markers set aside by :func:`quad_problem`. Ids not on the arm are
    dropped silently (they belong to other objects). Raises :class:`InputError` when ``observations`` is
    not a mapping or a corner array does not hold 4 (u, v) points: that is a caller's bug, not bad data."""
    if not isinstance(observations, Mapping):
        raise InputError("observations must be a mapping {marker_id: corners (4, 2)}")
    usable: dict[int, NDArray[np.float64]] = {}
    rejected: dict[int, str] = {}
    for k, v in observations.items():
        mid = int(k)
        if not arm.has_marker(mid):
            continue
        c = np.array(v, dtype=np.float64).reshape(-1, 2)
        if c.shape != (4, 2):
            raise InputError(f"marker {mid}: corners must be 4 (u, v) points, got shape {np.shape(v)}")
        why = quad_problem(c, camera.width, camera.height)
        if why is None:
            usable[mid] = c
        else:
            rejected[mid] = why
    return usable, rejected


def marker_poses_from_observations(
    arm: ArmDescription, camera: CameraModel, observations: Mapping[int, NDArray[np.float64]]
) -> list[MarkerPose]:
    """Per-marker IPPE poses (:func:`~robosight.markers.solve_marker_pose`) of screened ``observations``;
    a marker with no finite pose is left out (OpenCV's solvers can also assert on near-degenerate quads:
    that too only costs the marker)."""
    poses = []
    for mid, c in observations.items():
        try:
            poses.append(solve_marker_pose(c, arm.marker_length_m(mid), camera, mid))
        except (InputError, cv2.error):
            continue
    return poses
