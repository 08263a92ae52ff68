"""Object detection: the :class:`Detections` container, the :class:`Detector` protocol and its backends
(ONNX YOLO/YOLOX via onnxruntime, ultralytics ``.pt``, OpenCV HOG people, HSV colour blobs), and turning
boxes into metric 3-D positions. Backends with optional dependencies import them lazily."""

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

__all__ = [
    "Detections",
    "Detector",
    "GraspAxis",
    "box_area",
    "box_iou",
    "distance_from_width",
    "grasp_axis",
    "locate_from_width",
    "locate_in_depth",
    "make_detector",
]
