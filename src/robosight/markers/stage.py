"""Pipeline stage: detect markers and solve each one's pose."""

from __future__ import annotations

from robosight.camera import CameraModel
from robosight.errors import FrameError, InputError
from robosight.frames import Frame, Result
from robosight.markers.ambiguity import AmbiguityResolver
from robosight.markers.body import MarkerBody
from robosight.markers.body_pose import solve_body_pose
from robosight.markers.detect import MarkerDetector
from robosight.markers.filter import PoseFilterBank
from robosight.markers.pose import solve_marker_poses
from robosight.markers.tracking import MarkerTracker


def _camera(camera: CameraModel | None, frame: Frame) -> CameraModel:
    """The stage's own camera if it has one, else the frame's; a clear error if neither."""
    cam = camera or frame.camera
    if cam is None:
        raise InputError("pose needs a camera model: pass --camera cam.yaml")
    return cam


class MarkerPoseStage:
    """Fills ``result.markers`` and ``result.marker_poses`` (``T_cam_marker`` per detected marker).

    ``marker_length_m`` (the black square's side, metres) is required. The camera comes from the frame,
    or from ``camera`` when given (which wins). ``video=True`` (one stream, frames in order): search
    predicted regions first (:class:`MarkerTracker`) and resolve the two-fold pose ambiguity over time
    (:class:`AmbiguityResolver`). ``smooth=True`` additionally smooths each marker's pose
    (:class:`~robosight.markers.filter.PoseFilter`, no lag on steps).
    """

    name = "markers"

    def __init__(
        self,
        detector: MarkerDetector,
        marker_length_m: float,
        camera: CameraModel | None = None,
        video: bool = False,
        smooth: bool = False,
    ) -> None:
        if not marker_length_m > 0:
            raise InputError(f"marker_length_m must be positive (metres), got {marker_length_m}")
        self.detector = detector
        self.marker_length_m = float(marker_length_m)
        self.camera = camera
        self._tracker = MarkerTracker(detector) if video else None
        self._resolver = AmbiguityResolver() if video else None
        self._filters = PoseFilterBank() if smooth else None

    def __call__(self, frame: Frame, result: Result) -> None:
        camera = _camera(self.camera, frame)
        if frame.image is None:
            raise FrameError("no image")
        if frame.image.shape[:2] != (camera.height, camera.width):
            raise FrameError(
                f"image is {frame.image.shape[1]}x{frame.image.shape[0]}, camera is {camera.width}x{camera.height}"
            )
        find = self._tracker if self._tracker is not None else self.detector
        result.markers = find(frame.image, camera)
        poses = solve_marker_poses(result.markers, self.marker_length_m, camera)
        if self._resolver is not None:
            poses = self._resolver.update(poses, frame.index)
        if self._filters is not None:
            from dataclasses import replace

            poses = [replace(p, T_cam_marker=self._filters.update(p.marker_id, p.T_cam_marker, frame.t)) for p in poses]
        result.marker_poses = poses


class BodyPoseStage:
    """Fills ``result.body_poses``: the joint pose ``T_cam_body`` of each rigid multi-marker body (cube,
    board, bracket) from the markers the previous :class:`MarkerPoseStage` found. Bodies with no visible
    marker are left out."""

    name = "bodies"

    def __init__(self, bodies: list[MarkerBody], camera: CameraModel | None = None) -> None:
        names = [b.name for b in bodies]
        if len(set(names)) != len(names):
            raise InputError(f"body names must be unique, got {names}")
        self.bodies = list(bodies)
        self.camera = camera

    def __call__(self, frame: Frame, result: Result) -> None:
        camera = _camera(self.camera, frame)
        if result.markers is None:
            raise InputError("BodyPoseStage must run after MarkerPoseStage")
        poses = [solve_body_pose(result.markers, body, camera) for body in self.bodies]
        result.body_poses = [p for p in poses if p is not None]
