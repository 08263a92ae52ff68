"""What the live view sends for one frame: :class:`Published` (what ``write()`` stored, untouched) and
:class:`FrameEncoder`, which turns it into an :class:`EncodedItem` (annotated JPEG + record message) in the
server's thread, only for the frames that are actually sent.

No network code here, and no optional dependency: this module is plain NumPy/OpenCV/JSON.
"""

from __future__ import annotations

import json
import logging
import math
import time
from collections.abc import Callable
from typing import Any, NamedTuple, cast

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.errors import InputError, require_int
from robosight.frames import Frame, Result
from robosight.jsontext import finite_or_none

logger = logging.getLogger("robosight.io.live")

#: ``frame.t`` above this (2001-09-09) and within :data:`EPOCH_WINDOW_S` of now is taken as a
#: ``time.time()`` capture stamp (network stream sources), so its age is the capture latency.
EPOCH_MIN_S = 1.0e9
#: How far from now an epoch ``frame.t`` may be (either way, clocks differ) and still be trusted, s.
EPOCH_WINDOW_S = 24 * 3600.0

Record = Callable[[Frame, Result], dict[str, Any]]
Annotate = Callable[[Frame, Result], NDArray[np.uint8]]


class Published(NamedTuple):
    """The newest item handed to the server: ``seq`` (1, 2, ... per server), the pipeline's frame and
    result (references, not copies), and ``t_write`` (``time.perf_counter()`` at ``write()``)."""

    seq: int
    frame: Frame
    result: Result
    t_write: float


class EncodedItem(NamedTuple):
    """One frame ready to send: ``jpeg`` (None when the frame has no image), ``text`` (the record message,
    JSON), ``encode_ms`` (annotate + JPEG + record), ``error`` (what failed, "" if nothing)."""

    seq: int
    jpeg: bytes | None
    text: str
    t_write: float
    frame_t: float
    encode_ms: float
    error: str = ""


def basic_record(frame: Frame, result: Result) -> dict[str, Any]:
    """The smallest record: the frame's ``t`` (s) and ``index``."""
    return {"t": round(float(frame.t), 6), "index": int(frame.index)}


def capture_age_s(frame_t: float, now: float | None = None) -> float | None:
    """``now - frame_t`` (seconds, ``time.time()`` clock) when ``frame_t`` looks like an epoch time
    (see :data:`EPOCH_MIN_S`); None for source clocks that start near 0 (video files, synthetic scenes)."""
    now = time.time() if now is None else now
    if not (math.isfinite(frame_t) and frame_t > EPOCH_MIN_S and abs(now - frame_t) < EPOCH_WINDOW_S):
        return None
    return now - frame_t


def to_json(message: dict[str, Any]) -> str:
    """``message`` as strict JSON (NaN and infinities become null; unknown objects their ``str``)."""
    try:
        return json.dumps(message, allow_nan=False, separators=(",", ":"))
    except (ValueError, TypeError):
        return json.dumps(finite_or_none(message), allow_nan=False, separators=(",", ":"), default=str)


def _check_image(image: Any) -> NDArray[np.uint8]:
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.ndim not in (2, 3):
        raise InputError("annotate must return an HxWx3 (or HxW) uint8 image")
    if image.ndim == 3 and image.shape[2] not in (1, 3):
        raise InputError(f"annotate returned {image.shape[2]} channels; need 3 (BGR) or 1")
    return image


class FrameEncoder:
    """Turns a :class:`Published` item into an :class:`EncodedItem`: ``annotate(frame, result)`` (or the
    frame's own image) scaled down to ``max_width`` pixels when wider, JPEG at ``jpeg_quality`` (1-100),
    and ``record(frame, result)`` as the JSON message ``{"type": "record", "seq", "index", "t", "record"}``.

    A failing ``annotate`` sends the plain image, a failing ``record`` sends ``"record": null``; both add
    ``"error"`` to the message (shown on the page), are counted in :attr:`errors` and logged once per
    kind. Called by one server thread at a time (stateful annotators are safe)."""

    def __init__(
        self,
        record: Record | None = None,
        annotate: Annotate | None = None,
        jpeg_quality: int = 80,
        max_width: int | None = None,
    ) -> None:
        if record is not None and not callable(record):
            raise InputError("record must be a function (frame, result) -> dict")
        if annotate is not None and not callable(annotate):
            raise InputError("annotate must be a function (frame, result) -> image")
        self.record = record or basic_record
        self.annotate = annotate
        self.jpeg_quality = require_int("jpeg_quality", jpeg_quality, 1)
        if self.jpeg_quality > 100:
            raise InputError(f"jpeg_quality must be in 1..100, got {jpeg_quality!r}")
        self.max_width = None if max_width is None else require_int("max_width", max_width, 16)
        self.errors = 0
        self._logged: set[str] = set()

    def __call__(self, item: Published) -> EncodedItem:
        t0 = time.perf_counter()
        problems: list[str] = []
        jpeg = self._jpeg(item, problems)
        message: dict[str, Any] = {"type": "record", "seq": item.seq, "index": int(item.frame.index),
                                   "t": float(item.frame.t), "record": self._record(item, problems)}
        if problems:
            message["error"] = "; ".join(problems)
        encode_ms = 1000.0 * (time.perf_counter() - t0)
        return EncodedItem(item.seq, jpeg, to_json(message), item.t_write, float(item.frame.t), encode_ms,
                           message.get("error", ""))

    def _fail(self, what: str, exc: Exception, problems: list[str]) -> None:
        text = f"{what}: {type(exc).__name__}: {exc}"
        problems.append(text)
        self.errors += 1
        key = f"{what}:{type(exc).__name__}"
        if key not in self._logged:  # once per kind: a broken annotator fails on every frame
            self._logged.add(key)
            logger.warning("live view: %s (further errors of this kind are only counted)", text)

    def _record(self, item: Published, problems: list[str]) -> Any:
        try:
            return self.record(item.frame, item.result)
        except Exception as exc:
            self._fail("record", exc, problems)
            return None

    def _image(self, item: Published, problems: list[str]) -> NDArray[np.uint8] | None:
        image = item.frame.image
        if image is None:
            return None
        if self.annotate is not None:
            try:
                return _check_image(self.annotate(item.frame, item.result))
            except Exception as exc:
                self._fail("annotate", exc, problems)
        return image

    def _jpeg(self, item: Published, problems: list[str]) -> bytes | None:
        image = self._image(item, problems)
        if image is None:
            return None
        try:
            return self.encode_jpeg(image)
        except Exception as exc:
            self._fail("jpeg", exc, problems)
            return None

    def encode_jpeg(self, image: NDArray[np.uint8]) -> bytes:
        """``image`` (BGR or gray) as JPEG bytes, scaled down to :attr:`max_width` when wider."""
        h, w = image.shape[:2]
        if self.max_width is not None and w > self.max_width:
            size = (self.max_width, max(1, round(h * self.max_width / w)))
            image = cast(NDArray[np.uint8], cv2.resize(image, size, interpolation=cv2.INTER_AREA))
        ok, data = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality])
        if not ok:
            raise InputError(f"cannot encode a {w}x{h} image as JPEG")
        return data.tobytes()
