"""What every detector looks like: ``detector(image_bgr) -> Detections`` plus its class names."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from robosight.detect.detections import Detections


@runtime_checkable
class Detector(Protocol):
    """An object detector: an 8-bit BGR image (H, W, 3) (or grey (H, W)) in, :class:`Detections` in that
    image's pixels out. ``class_names`` are the names its ``class_id`` values index."""

    class_names: tuple[str, ...]

    def __call__(self, image: NDArray[np.uint8]) -> Detections: ...
