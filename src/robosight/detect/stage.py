"""Pipeline stages for detection: run a :class:`Detector`, then (optionally) put each box in 3-D.

Stages write ``result.detections`` (a :class:`Detections`); the 3-D stages add its ``position_cam`` (and
``position_base``) data columns.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from robosight.camera import CameraModel
from robosight.detect.base import Detector
from robosight.detect.detections import Detections
from robosight.errors import FrameError
from robosight.frames import Frame, Result
from robosight.geometry import Transform


class DetectStage:
    """Runs ``detector`` on each frame into ``result.detections``; stage times of backends that report
    them go to the ``detect_times_ms`` slot."""

    name = "detect"
    slots = ("detect_times_ms",)

    def __init__(self, detector: Detector) -> None:
        self.detector = detector

    def __call__(self, frame: Frame, result: Result) -> None:
        if frame.image is None:
            raise FrameError("no image")
        result.detections = self.detector(frame.image)
        times = getattr(self.detector, "last_times", None)
        if times is not None:
            result.slots["detect_times_ms"] = times


class DepthLocateStage:
    """Adds 3-D positions from a depth image per frame: ``depth_for(frame)`` returns the (H, W) depth
    registered to the colour image (or None when this frame has none: positions are then left out).
    Detections with masks also get ``grasp_axis_cam``, the unit long axis of the visible surface."""

    name = "locate (depth)"
    slots = ("depth_missing",)  # True on a frame that had no depth image

    def __init__(
        self,
        camera: CameraModel,
        depth_for: Callable[[Frame], NDArray[np.generic] | None],
        T_base_cam: Transform | None = None,
        depth_scale: float | None = None,
    ) -> None:
        self.camera = camera
        self.depth_for = depth_for
        self.T_base_cam = T_base_cam
        self.depth_scale = depth_scale

    def __call__(self, frame: Frame, result: Result) -> None:
        from robosight.detect.locate import locate_in_depth

        det: Detections | None = result.detections
        if det is None:
            return
        depth = self.depth_for(frame)
        if depth is None:
            result.slots["depth_missing"] = True
            return
        located = locate_in_depth(det, depth, self.camera, T_base_cam=self.T_base_cam, depth_scale=self.depth_scale)
        if located.mask is not None and len(located):
            located = located.with_data(grasp_axis_cam=self._grasp_axes(located, depth))
        result.detections = located

    def _grasp_axes(self, det: Detections, depth: NDArray[np.generic]) -> NDArray[np.float64]:
        """(N, 3) unit long axis of each masked object (NaN where too few points): a grasp direction."""
        from robosight.detect.locate import grasp_axis
        from robosight.errors import InputError

        axes = np.full((len(det), 3), np.nan)
        masks = det.mask if det.mask is not None else np.zeros((0,), bool)
        for i in range(len(masks)):
            try:
                axes[i] = grasp_axis(masks[i], depth, self.camera, depth_scale=self.depth_scale).axis_cam
            except InputError:
                pass  # too few valid points under this mask: no axis, the position may still be known
        return axes


class WidthLocateStage:
    """Adds monocular 3-D positions from a known physical object width (pinhole ``z = f W / w``)."""

    name = "locate (width)"

    def __init__(self, camera: CameraModel, object_width_m: float, T_base_cam: Transform | None = None) -> None:
        self.camera = camera
        self.object_width_m = float(object_width_m)
        self.T_base_cam = T_base_cam

    def __call__(self, frame: Frame, result: Result) -> None:
        from robosight.detect.locate import locate_from_width

        det: Detections | None = result.detections
        if det is None:
            return
        located = locate_from_width(det, self.camera, self.object_width_m)
        if self.T_base_cam is not None and len(located):
            pos = located.data["position_cam"]
            located = located.with_data(position_base=self.T_base_cam.apply(pos))
        result.detections = located
