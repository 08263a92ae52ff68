"""Non-maximum suppression: greedy, by descending score, class-aware unless ``agnostic``.

Same rule as ``torchvision.ops.nms`` (a box is dropped when its IoU with a kept, higher-scored box is
strictly greater than ``iou_threshold``), run by OpenCV's C++ ``NMSBoxes``. Class awareness uses the usual
offset trick: boxes of class ``c`` are shifted by ``c * 7680`` px so that different classes never overlap.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.errors import InputError

CLASS_OFFSET_PX = 7680.0  # larger than any image side; the value Ultralytics uses (max_wh)


def nms(
    xyxy: NDArray[np.floating],
    scores: NDArray[np.floating],
    iou_threshold: float,
    class_id: NDArray[np.integer] | None = None,
    max_det: int = 300,
) -> NDArray[np.intp]:
    """Indices of the boxes kept, highest score first, at most ``max_det``.

    ``xyxy`` (N, 4) pixels, ``scores`` (N,), optional ``class_id`` (N,) for class-aware suppression.
    """
    b = np.asarray(xyxy, dtype=np.float64).reshape(-1, 4)
    s = np.asarray(scores, dtype=np.float32).reshape(-1)  # > 0: OpenCV keeps only scores > 0
    if s.shape[0] != b.shape[0]:
        raise InputError(f"nms: {b.shape[0]} boxes but {s.shape[0]} scores")
    if not 0.0 <= iou_threshold <= 1.0:
        raise InputError(f"iou threshold must be in [0, 1], got {iou_threshold}")
    n = b.shape[0]
    if n == 0:
        return np.zeros(0, dtype=np.intp)
    if n == 1:
        return np.zeros(1, dtype=np.intp)
    if class_id is not None:
        off = np.asarray(class_id, dtype=np.float64).reshape(-1, 1) * CLASS_OFFSET_PX
        b = b + off
    rects = np.empty_like(b)
    rects[:, :2] = b[:, :2]
    rects[:, 2:] = b[:, 2:] - b[:, :2]
    # top_k=0: OpenCV's top_k cuts candidates *before* suppression; max_det applies after it.
    kept = cv2.dnn.NMSBoxes(rects, s, 0.0, float(iou_threshold), top_k=0)  # type: ignore[arg-type]
    return np.asarray(kept, dtype=np.intp).reshape(-1)[: int(max_det)]
