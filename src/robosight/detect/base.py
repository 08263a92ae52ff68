"""What every detector looks like: ``detector(image_bgr) -> Detections`` plus its class names."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from robosight.checks import as_bgr
from robosight.detect.detections import Detections
from robosight.errors import InputError


@runtime_checkable
class Detector(Protocol):
    """An object detector: an 8-bit BGR image (H, W, 3) (or grey (H, W)) in, :class:`Detections` in that
    image's pixels out. ``class_names`` are the names its ``class_id`` values index."""

    class_names: tuple[str, ...]

    def __call__(self, image: NDArray[np.uint8]) -> Detections: ...


def as_bgr_image(image: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """An 8-bit grey (H, W), BGR (H, W, 3) or BGRA (H, W, 4) image as contiguous BGR
    (:func:`robosight.checks.as_bgr`); :class:`InputError` for any other dtype or shape, or an empty image."""
    return np.ascontiguousarray(as_bgr(image, "detector input"))


def check_imgsz(imgsz: int | tuple[int, int] | None) -> tuple[int, int] | None:
    """A network input size as ``(height, width)`` pixels: an int ``n`` is ``(n, n)``; None stays None.
    :class:`InputError` for anything else or a side that is not a multiple of 32 (>= 32)."""
    if imgsz is None:
        return None
    if isinstance(imgsz, (int, np.integer)) and not isinstance(imgsz, bool):
        hw = (int(imgsz), int(imgsz))
    elif isinstance(imgsz, (tuple, list)) and len(imgsz) == 2:
        hw = (int(imgsz[0]), int(imgsz[1]))
    else:
        raise InputError(f"imgsz must be an int or (height, width), got {imgsz!r}")
    if min(hw) < 32 or hw[0] % 32 or hw[1] % 32:
        raise InputError(f"imgsz must be a multiple of 32 (>= 32), got {imgsz}")
    return hw


def ultralytics_config_dir() -> Path:
    """Where robosight points ultralytics' settings: ``$XDG_CACHE_HOME/robosight/ultralytics``."""
    cache = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(cache) / "robosight" / "ultralytics"


def set_ultralytics_offline_env() -> None:
    """Defaults (variables already set win) that keep ultralytics offline, to apply before importing it:
    ``YOLO_OFFLINE=1`` (no connectivity checks, analytics or hub), ``YOLO_AUTOINSTALL=false`` (no pip
    installs) and ``YOLO_CONFIG_DIR`` in the user cache (nothing written to ``~/.config``)."""
    os.environ.setdefault("YOLO_OFFLINE", "1")
    os.environ.setdefault("YOLO_AUTOINSTALL", "false")
    os.environ.setdefault("YOLO_CONFIG_DIR", str(ultralytics_config_dir()))
