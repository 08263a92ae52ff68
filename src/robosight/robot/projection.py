"""An arm's markers through a camera: corner pixels at given joints (:func:`project_arm_markers`, the
synthetic-observation model) and the projection with its pose Jacobian the fits use
(:func:`project_with_jacobian`). Pixels are distorted pixels of the given
:class:`~robosight.camera.CameraModel`; ``T_cam_base`` maps base coordinates into the camera frame.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from robosight.camera import CameraModel
from robosight.geometry import Transform
from robosight.robot.arm import ArmDescription


def project_with_jacobian(camera: CameraModel, points: NDArray[np.float64], rvec: NDArray[np.float64],
                          tvec: NDArray[np.float64], jac: bool = False) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    """Project base-frame points (N, 3) through ``T_cam_base = (rvec, tvec)``; optionally the Jacobian
    (2N, 6) of the interleaved pixels w.r.t. ``(rvec, tvec)``."""
    if camera.model == "fisheye":
        uv, J = cv2.fisheye.projectPoints(points.reshape(-1, 1, 3), rvec, tvec, camera.K, camera.dist)
        return np.asarray(uv, dtype=np.float64).reshape(-1, 2), (np.asarray(J[:, 8:14], dtype=np.float64) if jac else None)
    dist = camera.dist if camera.dist.size else np.zeros(4)
    uv, J = cv2.projectPoints(points, rvec, tvec, camera.K, dist)
    return np.asarray(uv, dtype=np.float64).reshape(-1, 2), (np.asarray(J[:, 0:6], dtype=np.float64) if jac else None)


def project_arm_markers(
    arm: ArmDescription,
    camera: CameraModel,
    q: ArrayLike,
    T_cam_base: Transform,
    ids: ArrayLike | None = None,
    visible_only: bool = True,
    max_view_angle_rad: float = math.radians(75.0),
    margin_px: float = 2.0,
) -> dict[int, NDArray[np.float64]]:
    """Distorted corner pixels ``{id: (4, 2)}`` (TL, TR, BR, BL) of the arm's markers at joints ``q``.

    With ``visible_only`` a marker is kept only if it is in front of the camera, seen within
    ``max_view_angle_rad`` of face-on, and all corners are inside the image by ``margin_px``; links do
    not occlude each other here. This is the synthetic-observation model the tests use.
    """
    ids_arr = arm.marker_ids if ids is None else np.asarray(ids, dtype=np.int64).reshape(-1)
    if len(ids_arr) == 0:
        return {}
    P = arm.marker_corners_in_base(q, ids_arr)  # (M, 4, 3)
    Tm = T_cam_base.matrix
    Pc = P @ Tm[:3, :3].T + Tm[:3, 3]
    keep = np.ones(len(ids_arr), dtype=bool)
    if visible_only:
        centre = Pc.mean(axis=1)
        normal = np.cross(Pc[:, 1] - Pc[:, 0], Pc[:, 3] - Pc[:, 0])  # TR-TL x BL-TL = -z: points into the face
        cosang = np.einsum("ij,ij->i", normal, centre) / (
            np.linalg.norm(normal, axis=1) * np.linalg.norm(centre, axis=1))
        keep &= (Pc[..., 2] > 1e-3).all(axis=1) & (cosang > math.cos(max_view_angle_rad))
    out: dict[int, NDArray[np.float64]] = {}
    if not keep.any():
        return out
    uv = camera.project(Pc[keep].reshape(-1, 3)).reshape(-1, 4, 2)
    for mid, c in zip(ids_arr[keep], uv):
        if visible_only and not (
            (c[:, 0] >= margin_px - 0.5).all() and (c[:, 0] <= camera.width - 0.5 - margin_px).all()
            and (c[:, 1] >= margin_px - 0.5).all() and (c[:, 1] <= camera.height - 0.5 - margin_px).all()
        ):
            continue
        out[int(mid)] = c
    return out
