"""OpenCV's HOG + linear-SVM people detector (Dalal & Triggs, the default 64x128 pedestrian model).

A model-free baseline: no weights to download, runs on a CPU, finds upright, mostly whole people of at
least ~128 px tall (at the working resolution). It does not find seated, occluded or close-up, cropped
people; use a learned detector (:class:`robosight.detect.onnx.OnnxDetector`) for those.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.detect.detections import Detections
from robosight.errors import InputError, require_int

__all__ = ["HogPeopleDetector"]


def _pair(name: str, value: Any, minimum: int) -> tuple[int, int]:
    try:
        a, b = value
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a pair of integers, got {value!r}") from None
    return require_int(f"{name}[0]", a, minimum), require_int(f"{name}[1]", b, minimum)


class HogPeopleDetector:
    """People in an image with ``cv2.HOGDescriptor`` and its default people SVM.

    - ``win_stride``, ``padding``, ``scale``, ``hit_threshold``: ``detectMultiScale``'s ``winStride``
      (pixels, multiples of the 8 px block stride), ``padding`` (pixels), pyramid ``scale`` (> 1) and
      ``hitThreshold`` (SVM margin a window needs to count).
    - ``group_threshold``: ``detectMultiScale``'s ``finalThreshold``: a cluster of overlapping windows
      needs more than this many members to survive OpenCV's grouping (0 = no grouping, raw windows).
    - ``max_width``: images wider than this are downscaled (INTER_AREA) to this width first, for speed;
      boxes are mapped back to the input image's pixels. None = never downscale.
    - ``nms_iou``: greedy non-maximum suppression (``cv2.dnn.NMSBoxes``) at this IoU, because OpenCV's
      grouping still leaves nested and overlapping boxes around one person.
    - ``margin_scale``: see ``confidence`` below.

    Output: ``xyxy`` float32 pixel edges of the input image, clipped to it; ``class_id`` 0, ``class_names``
    ``("person",)``; ``confidence = 1 / (1 + exp(-margin / margin_scale))`` where ``margin`` is the SVM's
    decision value for the window. That is a monotone map of the margin onto (0, 1), 0.5 at the SVM's own
    boundary, for ranking and thresholding, **not** a calibrated probability. ``data["svm_margin"]`` (N,)
    float32 carries the raw value. Rows are ordered by confidence, highest first.

    Input: uint8 BGR (H, W, 3) or grey (H, W) / (H, W, 1); other shapes or dtypes are an
    :class:`InputError`. An image smaller than the 64x128 window gives no detections.
    """

    class_names: tuple[str, ...] = ("person",)

    def __init__(
        self,
        win_stride: tuple[int, int] = (8, 8),
        padding: tuple[int, int] = (8, 8),
        scale: float = 1.05,
        hit_threshold: float = 0.0,
        max_width: int | None = 640,
        nms_iou: float = 0.45,
        group_threshold: int = 2,
        margin_scale: float = 0.5,
    ) -> None:
        self.win_stride = _pair("win_stride", win_stride, 1)
        self.padding = _pair("padding", padding, 0)
        if not np.isfinite(scale) or scale <= 1.0:
            raise InputError(f"scale must be > 1 (the pyramid step), got {scale!r}")
        self.scale = float(scale)
        if not np.isfinite(hit_threshold):
            raise InputError(f"hit_threshold must be finite, got {hit_threshold!r}")
        self.hit_threshold = float(hit_threshold)
        self.max_width = None if max_width is None else require_int("max_width", max_width, 64)
        if not np.isfinite(nms_iou) or not 0.0 < nms_iou <= 1.0:
            raise InputError(f"nms_iou must be in (0, 1], got {nms_iou!r}")
        self.nms_iou = float(nms_iou)
        self.group_threshold = require_int("group_threshold", group_threshold, 0)
        if not np.isfinite(margin_scale) or margin_scale <= 0:
            raise InputError(f"margin_scale must be > 0, got {margin_scale!r}")
        self.margin_scale = float(margin_scale)
        self._hog = cv2.HOGDescriptor()
        self._hog.setSVMDetector(np.asarray(cv2.HOGDescriptor.getDefaultPeopleDetector(), np.float32))
        self._win = tuple(int(v) for v in self._hog.winSize)  # (64, 128) = (width, height)

    def __call__(self, image: NDArray[np.uint8]) -> Detections:
        """People in a uint8 BGR or grey image; see the class docstring for the output."""
        img = _check_image(image)
        h, w = img.shape[:2]
        work = img
        if self.max_width is not None and w > self.max_width:
            new_w = self.max_width
            new_h = max(1, round(h * new_w / w))
            work = np.asarray(cv2.resize(img, (new_w, new_h), interpolation=cv2.INTER_AREA), np.uint8)
        wh, ww = work.shape[:2]
        if ww < self._win[0] or wh < self._win[1]:
            return self._empty()

        found, weights = self._hog.detectMultiScale(
            work,
            hitThreshold=self.hit_threshold,
            winStride=self.win_stride,
            padding=self.padding,
            scale=self.scale,
            groupThreshold=self.group_threshold,
        )
        rects = np.asarray(found, dtype=np.float32).reshape(-1, 4)
        margin = np.asarray(weights, dtype=np.float32).reshape(-1)
        if rects.shape[0] == 0:
            return self._empty()

        # NMS on the (0, 1) confidence: NMSBoxes refuses negative scores, and the map is monotone.
        confidence = 1.0 / (1.0 + np.exp(-margin.astype(np.float64) / self.margin_scale))
        kept = cv2.dnn.NMSBoxes(
            rects.tolist(), confidence.tolist(), score_threshold=0.0, nms_threshold=self.nms_iou
        )
        keep = np.asarray(kept, dtype=np.intp).reshape(-1)
        keep = keep[np.argsort(-margin[keep], kind="stable")]
        rects, margin, confidence = rects[keep], margin[keep], confidence[keep]

        sx, sy = w / ww, h / wh
        x1, y1 = rects[:, 0] * sx, rects[:, 1] * sy
        x2, y2 = (rects[:, 0] + rects[:, 2]) * sx, (rects[:, 1] + rects[:, 3]) * sy
        xyxy = np.clip(np.column_stack([x1, y1, x2, y2]), 0.0, np.array([w, h, w, h], np.float32))
        return Detections(
            xyxy=xyxy.astype(np.float32),
            confidence=confidence.astype(np.float32),
            class_id=np.zeros(len(keep), np.int32),
            data={"svm_margin": margin},
            class_names=self.class_names,
        )

    def _empty(self) -> Detections:
        return Detections.empty(self.class_names).with_data(svm_margin=np.zeros(0, np.float32))

    def __repr__(self) -> str:
        return (
            f"HogPeopleDetector(win_stride={self.win_stride}, padding={self.padding}, scale={self.scale}, "
            f"hit_threshold={self.hit_threshold}, max_width={self.max_width}, nms_iou={self.nms_iou})"
        )


def _check_image(image: Any) -> NDArray[np.uint8]:
    if not isinstance(image, np.ndarray):
        raise InputError(
            f"image must be a numpy uint8 array (H, W, 3) BGR or (H, W) grey, got {type(image).__name__}"
        )
    if image.dtype != np.uint8:
        raise InputError(f"image must be uint8 (H, W, 3) BGR or (H, W) grey, got dtype {image.dtype}")
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if not (image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 3)):
        raise InputError(f"image must be (H, W, 3) BGR or (H, W) grey, got shape {image.shape}")
    if image.shape[0] == 0 or image.shape[1] == 0:
        raise InputError(f"image is empty (shape {image.shape})")
    return np.ascontiguousarray(image)
