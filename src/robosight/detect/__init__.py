"""Object detection: the :class:`Detections` container, the :class:`Detector` protocol and its backends
(ONNX YOLO/YOLOX via onnxruntime, ultralytics ``.pt``, OpenCV HOG people, HSV colour blobs), and turning
boxes into metric 3-D positions. Backends with optional dependencies import them lazily; the backend
classes (:class:`OnnxDetector`, :class:`UltralyticsDetector`, :class:`HogPeopleDetector`,
:class:`ColorBlobDetector`) are imported from their modules on first use of the name here."""

from typing import Any

from robosight.detect.base import Detector
from robosight.detect.detections import Detections, box_area, box_iou
from robosight.detect.factory import make_detector
from robosight.detect.locate import (
    GraspAxis,
    distance_from_width,
    grasp_axis,
    locate_from_width,
    locate_in_depth,
)
from robosight.lazy import lazy_attribute

#: The backends, by name: their modules load on first use (``onnx`` needs onnxruntime only then).
_BACKENDS = {
    "ColorBlobDetector": "robosight.detect.color",
    "HogPeopleDetector": "robosight.detect.hog",
    "OnnxDetector": "robosight.detect.onnx",
    "UltralyticsDetector": "robosight.detect.ultralytics",
}


def __getattr__(name: str) -> Any:
    return lazy_attribute(__name__, _BACKENDS, name)


__all__ = [
    "ColorBlobDetector",
    "Detections",
    "Detector",
    "GraspAxis",
    "HogPeopleDetector",
    "OnnxDetector",
    "UltralyticsDetector",
    "box_area",
    "box_iou",
    "distance_from_width",
    "grasp_axis",
    "locate_from_width",
    "locate_in_depth",
    "make_detector",
]
