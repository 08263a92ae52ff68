"""Pipeline stages: detect markers (:class:`MarkerDetectStage`), also solve each one's pose
(:class:`MarkerPoseStage`), and solve rigid multi-marker bodies (:class:`BodyPoseStage`)."""

from __future__ import annotations

from collections import Counter
from collections.abc import Hashable, Sequence
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from robosight.camera import CameraModel
from robosight.errors import FrameError, InputError
from robosight.frames import Frame, Result
from robosight.markers.ambiguity import AmbiguityResolver
from robosight.markers.body import MarkerBody
from robosight.markers.body_pose import solve_body_pose
from robosight.markers.detect import MarkerDetections, MarkerDetector
from robosight.markers.filter import PoseFilterBank
from robosight.markers.pose import MarkerPose, solve_marker_poses
from robosight.markers.tracking import MarkerTracker


def _camera(camera: CameraModel | None, frame: Frame) -> CameraModel:
    """The stage's own camera if it has one, else the frame's; a clear error if neither."""
    cam = camera or frame.camera
    if cam is None:
        raise InputError("pose needs a camera model: pass --camera cam.yaml")
    return cam


def _image(frame: Frame, camera: CameraModel | None) -> NDArray[np.uint8]:
    """The frame's image; :class:`FrameError` (the frame is skipped) if it has none or its size is not
    the camera's."""
    image = frame.image
    if image is None:
        raise FrameError("no image")
    if camera is not None and image.shape[:2] != (camera.height, camera.width):
        raise FrameError(f"image is {image.shape[1]}x{image.shape[0]}, camera is {camera.width}x{camera.height}")
    return image


def poses_by_row(detections: MarkerDetections | None, poses: Sequence[MarkerPose]) -> dict[int, MarkerPose]:
    """``poses`` by the row of ``detections`` each was solved from (``MarkerPose.detection_index``).

    A pose without a valid row (index -1: built by hand, not by :func:`solve_marker_poses`) is matched to
    the row of its id when exactly one row has that id and no other pose claims it; otherwise it has no
    row and is not in the result."""
    n = 0 if detections is None else len(detections)
    out: dict[int, MarkerPose] = {}
    unplaced = []
    for p in poses:
        if 0 <= p.detection_index < n:
            out[p.detection_index] = p
        else:
            unplaced.append(p)
    if unplaced and detections is not None:
        ids = detections.ids.tolist()
        for p in unplaced:
            if ids.count(p.marker_id) == 1 and ids.index(p.marker_id) not in out:
                out[ids.index(p.marker_id)] = p
    return out


def physical_keys(detections: MarkerDetections, poses: Sequence[MarkerPose]) -> list[Hashable | None]:
    """One key per pose naming the physical marker it belongs to, for state kept across frames
    (:class:`AmbiguityResolver`, :class:`PoseFilterBank`): ``(marker_id, track_id)`` when the detections
    carry ``track_ids`` (video mode); otherwise ``(marker_id, None)`` for an id seen once in this frame
    and ``None`` (keep no state: it could be either of the copies) for an id seen more than once."""
    ids = detections.ids
    tids = detections.track_ids
    counts = Counter(ids.tolist())
    keys: list[Hashable | None] = []
    for p in poses:
        k = p.detection_index
        if tids is not None and 0 <= k < len(tids):
            keys.append((int(p.marker_id), int(tids[k])))
        elif counts[p.marker_id] == 1:
            keys.append((int(p.marker_id), None))
        else:
            keys.append(None)
    return keys


class MarkerDetectStage:
    """Fills ``result.markers`` (ids and corners of every marker found; two printed copies of one id are
    two rows) and solves no pose: no marker length or camera is needed.

    ``camera`` (optional; else the frame's, if any) lets the corner refinement work in the undistorted
    image and makes a frame of another size a skipped frame. ``video=True`` (one stream, frames in
    order): search predicted regions first (:class:`MarkerTracker`, kept in :attr:`tracker`)."""

    name = "markers"

    def __init__(self, detector: MarkerDetector, camera: CameraModel | None = None, video: bool = False) -> None:
        self.detector = detector
        self.camera = camera
        self.tracker: MarkerTracker | None = MarkerTracker(detector) if video else None

    def detect(self, frame: Frame, camera: CameraModel | None) -> MarkerDetections:
        """The detections of ``frame`` (through the tracker in video mode); :class:`FrameError` if the
        frame has no image or its size differs from ``camera``'s."""
        image = _image(frame, camera)
        find = self.tracker if self.tracker is not None else self.detector
        return find(image, camera)

    def __call__(self, frame: Frame, result: Result) -> None:
        result.markers = self.detect(frame, self.camera or frame.camera)


class MarkerPoseStage:
    """Fills ``result.markers`` and ``result.marker_poses`` (``T_cam_marker`` per detected marker, each
    with the ``detection_index`` of its row).

    ``marker_length_m`` (the black square's side, metres) is required. The camera comes from the frame,
    or from ``camera`` when given (which wins). ``video=True`` (one stream, frames in order): search
    predicted regions first (:class:`MarkerTracker`) and resolve the two-fold pose ambiguity over time
    (:class:`AmbiguityResolver`). ``smooth=True`` additionally smooths each marker's pose
    (:class:`~robosight.markers.filter.PoseFilter`, no lag on steps). The state of both is kept per
    physical marker (:func:`physical_keys`), so two printed copies of one id do not mix.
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
        self._detect = MarkerDetectStage(detector, camera, video)
        self._resolver = AmbiguityResolver() if video else None
        self._filters = PoseFilterBank() if smooth else None

    @property
    def tracker(self) -> MarkerTracker | None:
        """The video-mode :class:`MarkerTracker` (``None`` outside video mode)."""
        return self._detect.tracker

    def __call__(self, frame: Frame, result: Result) -> None:
        camera = _camera(self.camera, frame)
        result.markers = self._detect.detect(frame, camera)
        poses = solve_marker_poses(result.markers, self.marker_length_m, camera)
        if self._resolver is not None or self._filters is not None:
            keys = physical_keys(result.markers, poses)
            if self._resolver is not None:
                poses = self._resolver.update(poses, frame.index, keys=keys)
            if self._filters is not None:
                poses = [p if k is None else replace(p, T_cam_marker=self._filters.update(k, p.T_cam_marker, frame.t))
                         for p, k in zip(poses, keys)]
                self._filters.forget_before(frame.t)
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
