"""Object detection: the :class:`Detections` container, the :class:`Detector` protocol and its backends
(ONNX YOLO/YOLOX via onnxruntime, ultralytics ``.pt``, OpenCV HOG people, HSV colour blobs), and turning
boxes into metric 3-D positions. Backends with optional dependencies import them lazily."""

from robosight.detect.base import Detector
from robosight.detect.detections import Detections, box_area, box_iou

__all__ = ["Detections", "Detector", "box_area", "box_iou"]
