"""JPEG in and out for streams: encode a BGR frame (optionally scaled), decode bytes with checks that bound
memory (the pixel count is read from the JPEG's header before decoding) and catch truncation."""

from __future__ import annotations

from typing import cast

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.cvlog import imdecode_quiet
from robosight.errors import FrameError, InputError

#: Largest image a stream reader decodes by default, pixels (a 40-megapixel frame is 120 MB of BGR).
MAX_PIXELS = 40_000_000
CORRUPT_JPEG = "corrupt JPEG"
JPEG_TOO_LARGE = "JPEG too large"
_SOF_MARKERS = frozenset({0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF})


def encode_jpeg(image: NDArray[np.uint8], quality: int = 80, scale: float = 1.0) -> bytes:
    """JPEG bytes of a BGR (or gray) ``uint8`` image at ``quality`` (1..100), resized by ``scale`` (0, 1]
    first (area interpolation). :class:`FrameError` if OpenCV cannot encode it."""
    if scale != 1.0:
        h, w = image.shape[:2]
        size = (max(1, round(w * scale)), max(1, round(h * scale)))
        image = cast(NDArray[np.uint8], cv2.resize(image, size, interpolation=cv2.INTER_AREA))
    ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise FrameError("JPEG encoding failed")
    return buf.tobytes()


def check_quality_scale(quality: int, scale: float) -> None:
    """:class:`InputError` unless 1 <= ``quality`` <= 100 (an integer) and 0 < ``scale`` <= 1."""
    if isinstance(quality, bool) or not isinstance(quality, int) or not 1 <= quality <= 100:
        raise InputError(f"quality must be an integer in [1, 100], got {quality!r}")
    if not (isinstance(scale, (int, float)) and 0 < scale <= 1):
        raise InputError(f"scale must be in (0, 1], got {scale!r}")


def jpeg_size(data: bytes | memoryview) -> tuple[int, int] | None:
    """(width, height) in pixels from a JPEG's frame header (SOFn), or None if none is found before the
    scan data; reads only the marker segments, never the compressed pixels."""
    view = memoryview(data)
    n = len(view)
    i = 2  # after SOI
    while i + 4 <= n:
        if view[i] != 0xFF:
            return None
        marker = view[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
            continue
        if marker == 0xD8 or 0xD0 <= marker <= 0xD7 or marker == 0x01:  # stand-alone markers
            i += 2
            continue
        length = (view[i + 2] << 8) | view[i + 3]
        if length < 2:
            return None
        if marker in _SOF_MARKERS:
            if i + 9 > n:
                return None
            height = (view[i + 5] << 8) | view[i + 6]
            width = (view[i + 7] << 8) | view[i + 8]
            return width, height
        if marker in (0xDA, 0xD9):  # start of scan / end of image without a frame header
            return None
        i += 2 + length
    return None


def is_complete_jpeg(data: bytes | memoryview) -> bool:
    """True if ``data`` starts with SOI (FF D8) and has the EOI marker (FF D9) in its last 32 bytes (some
    cameras pad after EOI); a truncated JPEG lacks it."""
    view = memoryview(data)
    return view[:2] == b"\xff\xd8" and bytes(view[-32:]).find(b"\xff\xd9") >= 0


def jpeg_problem(data: bytes | memoryview, max_pixels: int = MAX_PIXELS) -> str:
    """What the cheap checks find wrong with a JPEG without decoding it (a few microseconds): ``"corrupt
    JPEG"`` (no frame header, zero size, truncated), ``"JPEG too large"`` (over ``max_pixels``), or ""."""
    size = jpeg_size(data)
    if size is None or size[0] == 0 or size[1] == 0 or not is_complete_jpeg(data):
        return CORRUPT_JPEG
    if size[0] * size[1] > max_pixels:
        return JPEG_TOO_LARGE
    return ""


def decode_jpeg(data: bytes | memoryview, max_pixels: int = MAX_PIXELS) -> tuple[NDArray[np.uint8] | None, str]:
    """(BGR image, "") or (None, reason): ``"corrupt JPEG"`` for bytes OpenCV cannot decode, a truncated
    JPEG, one without a frame header, or one whose image data libjpeg cannot decode without making pixels
    up (:func:`robosight.cvlog.libjpeg_damage`; libjpeg's warnings are captured, never printed);
    ``"JPEG too large"`` if its header announces more than ``max_pixels`` pixels (checked before
    decoding, so no message can make a reader allocate more)."""
    problem = jpeg_problem(data, max_pixels)
    if problem:
        return None, problem
    size = cast(tuple[int, int], jpeg_size(data))
    try:
        image, damage = imdecode_quiet(data, cv2.IMREAD_COLOR)
    except cv2.error:  # a reader must survive any bytes
        return None, CORRUPT_JPEG
    if damage:
        return None, CORRUPT_JPEG
    if image is None or image.ndim != 3 or image.shape[0] * image.shape[1] != size[0] * size[1]:  # EXIF may rotate
        return None, CORRUPT_JPEG
    return cast(NDArray[np.uint8], image), ""
