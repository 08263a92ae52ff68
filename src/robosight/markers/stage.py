"""Pipeline stage: detect markers and solve each one's pose."""

from __future__ import annotations

from robosight.camera import CameraModel
from robosight.errors import FrameError, InputError
from robosight.frames import Frame, Result
from robosight.markers.detect import MarkerDetector
from robosight.markers.pose import solve_marker_poses


class MarkerPoseStage:
    """Fills ``result.markers`` and ``result.marker_poses`` (``T_cam_marker`` per detected marker).

    ``marker_length_m`` (the black square's side, metres) is required. The camera comes from the frame,
    or from ``camera`` when given (which wins).
    """

    name = "markers"

    def __init__(
        self, detector: MarkerDetector, marker_length_m: float, camera: CameraModel | None = None
    ) -> None:
        if not marker_length_m > 0:
            raise InputError(f"marker_length_m must be positive (metres), got {marker_length_m}")
        self.detector = detector
        self.marker_length_m = float(marker_length_m)
        self.camera = camera

    def __call__(self, frame: Frame, result: Result) -> None:
        camera = self.camera or frame.camera
        if camera is None:
            raise InputError("marker pose needs a camera model: pass --camera cam.yaml")
        if frame.image is None:
            raise FrameError("no image")
        if frame.image.shape[:2] != (camera.height, camera.width):
            raise FrameError(
                f"image is {frame.image.shape[1]}x{frame.image.shape[0]}, camera is {camera.width}x{camera.height}"
            )
        result.markers = self.detector(frame.image, camera)
        result.marker_poses = solve_marker_poses(result.markers, self.marker_length_m, camera)
