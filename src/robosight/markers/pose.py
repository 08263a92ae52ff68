"""Single-marker 6-DoF pose by IPPE (both solutions kept), in the camera frame."""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.camera import CameraModel
from robosight.errors import InputError
from robosight.geometry import Transform
from robosight.markers.detect import MarkerDetections

#: The two IPPE solutions are called ambiguous when the second's RMS reprojection error is below
#: ``max(AMBIGUITY_RATIO * best, best + AMBIGUITY_MARGIN_PX)``: either comparable in ratio, or both within
#: what ordinary corner noise (a few tenths of a pixel) can explain.
AMBIGUITY_RATIO = 2.0
AMBIGUITY_MARGIN_PX = 0.25


def marker_object_points(marker_length_m: float) -> NDArray[np.float64]:
    """Corners of a marker in its own frame (x right, y up, z out of the face), TL, TR, BR, BL; metres.

    >>> marker_object_points(0.1).tolist()
    [[-0.05, 0.05, 0.0], [0.05, 0.05, 0.0], [0.05, -0.05, 0.0], [-0.05, -0.05, 0.0]]
    """
    if not marker_length_m > 0:
        raise InputError(f"marker_length_m must be a positive length in metres, got {marker_length_m}")
    h = marker_length_m / 2
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


@dataclass(frozen=True)
class MarkerPose:
    """The pose of one marker: ``T_cam_marker`` and the quality of the fit.

    ``reprojection_error_px``: RMS over the 4 corners. ``alternative`` is IPPE's other solution (the
    mirror-flipped pose a planar square always admits) and its error; ``ambiguous`` is True when the two
    errors are close (see :data:`AMBIGUITY_RATIO`), i.e. the image cannot tell them apart reliably.
    """

    marker_id: int
    T_cam_marker: Transform
    reprojection_error_px: float
    ambiguous: bool
    alternative: Transform | None = None
    alternative_error_px: float = float("inf")
    side_px: float = float("nan")  # mean side of the detected quad, pixels
    detection_index: int = -1  # row of the MarkerDetections this pose was solved from (-1: not from one)

    @property
    def distance_m(self) -> float:
        """Distance from the camera centre to the marker centre, metres."""
        return float(np.linalg.norm(self.T_cam_marker.translation))

    @property
    def T_marker_cam(self) -> Transform:
        """The camera's pose in the marker frame (for localising the camera against a fixed marker)."""
        return self.T_cam_marker.inverse()

    @property
    def rpy_deg(self) -> NDArray[np.float64]:
        """Roll, pitch, yaw of ``T_cam_marker`` in degrees (intrinsic Z-Y-X)."""
        return np.degrees(self.T_cam_marker.as_rpy())

    @property
    def view_angle_rad(self) -> float:
        """Angle between the marker's normal and the line of sight to it (0 = seen face-on)."""
        t = self.T_cam_marker.translation
        n = self.T_cam_marker.rotation[:, 2]
        cos = float(-n @ t) / max(float(np.linalg.norm(t)), 1e-12)
        return float(np.arccos(np.clip(cos, -1.0, 1.0)))


def solve_marker_pose(
    corners_px: NDArray, marker_length_m: float, camera: CameraModel, marker_id: int = -1
) -> MarkerPose:
    """Pose of one square marker from its 4 distorted corner pixels (TL, TR, BR, BL).

    Uses ``SOLVEPNP_IPPE_SQUARE`` on the camera's distortion model, returning the lower-error solution and
    keeping the other. Raises :class:`InputError` on a wrong corner shape or non-positive length.

    A 10 cm marker seen as a 50 px square centred on (370, 240) by an f = 500 px camera with principal
    point (320, 240) is ``500 * 0.1 / 50 = 1`` m away, ``1 * 50 / 500 = 0.1`` m right of the axis, and
    faces the camera (its z axis is the camera's -z):

    >>> cam = CameraModel.from_intrinsics(500.0, 500.0, 320.0, 240.0, 640, 480)
    >>> pose = solve_marker_pose([[345, 215], [395, 215], [395, 265], [345, 265]], 0.1, cam, marker_id=7)
    >>> T = pose.T_cam_marker
    >>> (T.translation.round(6) + 0.0).tolist(), (T.rotation[:, 2].round(6) + 0.0).tolist()
    ([0.1, 0.0, 1.0], [0.0, 0.0, -1.0])
    >>> T.to_frame, T.from_frame, round(pose.reprojection_error_px, 6), pose.side_px
    ('cam', 'marker_7', 0.0, 50.0)
    """
    c = np.asarray(corners_px, dtype=np.float64).reshape(-1, 2)
    if c.shape != (4, 2) or not np.all(np.isfinite(c)):
        raise InputError(f"corners_px must be 4 finite (u, v) points, got shape {np.shape(corners_px)}")
    obj = marker_object_points(marker_length_m)
    img, dist = camera.pnp_inputs(c)  # IPPE needs a pinhole: fisheye corners are undistorted first
    n, rvecs, tvecs, errs, finite = _ippe(obj, img, camera.K, dist, cv2.SOLVEPNP_IPPE_SQUARE)
    if not finite:
        # OpenCV 5.1's IPPE_SQUARE returns NaN for some exactly fronto-parallel squares; the general
        # planar IPPE gives the same two solutions there.
        n, rvecs, tvecs, errs, finite = _ippe(obj, img, camera.K, dist, cv2.SOLVEPNP_IPPE)
    if not finite:
        # Both IPPE variants can fail on an exactly frontal square; SQPNP (one global solution) does not.
        n, rvecs, tvecs, errs, finite = _ippe(obj, img, camera.K, dist, cv2.SOLVEPNP_SQPNP)
    if not finite:
        raise InputError("IPPE found no finite pose for these corners (degenerate quad)")
    order = sorted(finite, key=lambda k: errs[k])
    n = len(order)
    best = order[0]
    T = Transform.from_rvec_tvec(rvecs[best], tvecs[best], "cam", f"marker_{marker_id}")
    alt = alt_err = None
    ambiguous = False
    if n > 1:
        k = order[1]
        alt = Transform.from_rvec_tvec(rvecs[k], tvecs[k], "cam", f"marker_{marker_id}")
        alt_err = float(errs[k])
        e0 = float(errs[best])
        ambiguous = bool(alt_err < max(AMBIGUITY_RATIO * e0, e0 + AMBIGUITY_MARGIN_PX))
    return MarkerPose(
        marker_id=int(marker_id),
        T_cam_marker=T,
        reprojection_error_px=float(errs[best]),
        ambiguous=ambiguous,
        alternative=alt,
        alternative_error_px=float("inf") if alt_err is None else alt_err,
        side_px=float(np.linalg.norm(c - np.roll(c, -1, axis=0), axis=1).mean()),
    )


def _ippe(obj, img, K, dist, flag):
    try:
        n, rvecs, tvecs, errs = cv2.solvePnPGeneric(obj, img.reshape(-1, 1, 2), K, dist, flags=flag)
    except cv2.error:  # undistorted corners that are not finite (absurd distortion): no pose, like a degenerate quad
        return 0, (), (), np.zeros(0), []
    errs = np.asarray(errs, dtype=np.float64).reshape(-1)
    finite = [
        k for k in range(n)
        if np.all(np.isfinite(rvecs[k])) and np.all(np.isfinite(tvecs[k])) and np.isfinite(errs[k])
    ]
    return n, rvecs, tvecs, errs, finite


def solve_marker_poses(
    detections: MarkerDetections, marker_length_m: float, camera: CameraModel
) -> list[MarkerPose]:
    """:func:`solve_marker_pose` for every detection, in detection order, each with its
    ``detection_index``; a degenerate quad (no finite pose) is left out rather than failing the frame."""
    poses = []
    for k, (i, c) in enumerate(zip(detections.ids, detections.corners)):
        try:
            pose = solve_marker_pose(c, marker_length_m, camera, int(i))
        except InputError:
            continue
        poses.append(replace(pose, detection_index=k))
    return poses
