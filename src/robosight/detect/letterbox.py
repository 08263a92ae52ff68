"""Letterboxing: fit an image into a fixed network input keeping its aspect ratio, and map boxes back.

Two placements exist in the wild and both must be reproduced exactly, or boxes shift by a pixel:

- ``centre`` (Ultralytics YOLO): scale ``r = min(H/h, W/w)``, resized size ``round(w r) x round(h r)``,
  padding split between both sides with ``round(d/2 - 0.1)`` before and ``round(d/2 + 0.1)`` after;
- ``top_left`` (YOLOX): resized size ``int(w r) x int(h r)`` (truncated), all padding right and bottom.

Padding is grey 114 in both.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.errors import InputError

Placement = Literal["centre", "top_left"]


@dataclass(frozen=True)
class Letterbox:
    """How an image of ``image_size`` (h, w) was placed into an input of ``input_size`` (h, w).

    ``scale`` is the nominal ``r = min(H/h, W/w)``; the image is resized to ``resized_size`` (whole
    pixels), so the exact maps (pixel edges) are ``x_input = x_image * scale_x + pad_x`` with
    ``scale_x = resized_w / w`` (same for y). Boxes and masks are mapped back with these exact scales.
    """

    image_size: tuple[int, int]
    input_size: tuple[int, int]
    scale: float
    pad_x: float
    pad_y: float
    resized_size: tuple[int, int]  # (h, w) of the resized image inside the input

    @property
    def scale_x(self) -> float:
        return self.resized_size[1] / self.image_size[1]

    @property
    def scale_y(self) -> float:
        return self.resized_size[0] / self.image_size[0]

    def boxes_to_image(self, xyxy: NDArray[np.floating]) -> NDArray[np.float32]:
        """Boxes (N, 4) in input pixels -> image pixels, clipped to the image."""
        b = np.asarray(xyxy, dtype=np.float32).reshape(-1, 4).copy()
        h, w = self.image_size
        b[:, [0, 2]] = np.clip((b[:, [0, 2]] - np.float32(self.pad_x)) / np.float32(self.scale_x), 0, w)
        b[:, [1, 3]] = np.clip((b[:, [1, 3]] - np.float32(self.pad_y)) / np.float32(self.scale_y), 0, h)
        return b


def plan_letterbox(
    image_size: tuple[int, int], input_size: tuple[int, int], placement: Placement = "centre"
) -> Letterbox:
    """The :class:`Letterbox` for an image of ``image_size`` (h, w) into ``input_size`` (h, w)."""
    h, w = (int(v) for v in image_size)
    ih, iw = (int(v) for v in input_size)
    if h <= 0 or w <= 0 or ih <= 0 or iw <= 0:
        raise InputError(f"letterbox sizes must be positive, got image {image_size}, input {input_size}")
    r = min(ih / h, iw / w)
    if placement == "centre":
        nw, nh = max(int(round(w * r)), 1), max(int(round(h * r)), 1)
        dw, dh = (iw - nw) / 2.0, (ih - nh) / 2.0
        left, top = int(round(dw - 0.1)), int(round(dh - 0.1))
        return Letterbox((h, w), (ih, iw), r, float(left), float(top), (nh, nw))
    if placement == "top_left":
        # YOLOX truncates w * r; the epsilon keeps a side that is exactly the input's (1269 * 640/1269 =
        # 639.99999...) from losing a column to float rounding.
        nw, nh = max(int(w * r + 1e-6), 1), max(int(h * r + 1e-6), 1)
        return Letterbox((h, w), (ih, iw), r, 0.0, 0.0, (nh, nw))
    raise InputError(f"letterbox placement must be 'centre' or 'top_left', got {placement!r}")


def apply_letterbox(image: NDArray[np.uint8], box: Letterbox, pad_value: int = 114) -> NDArray[np.uint8]:
    """Resize (bilinear) and pad ``image`` as ``box`` says; returns the (H, W[, C]) input image."""
    h, w = box.image_size
    nh, nw = box.resized_size
    ih, iw = box.input_size
    resized = image if (h, w) == (nh, nw) else cv2.resize(image, (nw, nh), interpolation=cv2.INTER_LINEAR)
    top, left = int(box.pad_y), int(box.pad_x)
    bottom, right = ih - nh - top, iw - nw - left
    if top == bottom == left == right == 0:
        return np.ascontiguousarray(resized)
    value = (pad_value,) * (image.shape[2] if image.ndim == 3 else 1)
    out = cv2.copyMakeBorder(resized, top, bottom, left, right, cv2.BORDER_CONSTANT, value=value)
    return np.asarray(out, dtype=np.uint8)
