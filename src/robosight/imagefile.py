"""The project's one image reader: ``read_image(path) -> (H, W, 3) uint8 BGR``, never a half-grey guess.

``cv2.imread`` decodes a JPEG that was cut short (a copy interrupted, a full disk) by filling the
missing rows grey, and returns it as if it were good; a 16-bit PNG comes back as ``uint16`` and a PNG with an alpha
channel as four channels. This module refuses what it cannot return faithfully and says why:

- **path**: a regular file only (:func:`robosight.files.regular_file`): a missing file, a folder, a FIFO
  or a device is an :class:`~robosight.errors.InputError`; so is a file that cannot be read.
- **truncated**: a JPEG whose segments end before the end-of-image marker ``FF D9`` (the segment
  lengths and entropy-coded scans are followed from the start-of-image marker; anything after ``FF D9``,
  such as zero padding or a phone's appended trailer, is ignored), or a PNG whose chunks end before the
  ``IEND`` chunk. Other formats (BMP, TIFF, WebP, ...) are checked by their decoder only.
- **corrupt**: ``cv2.imdecode`` returns nothing (not an image, or a format OpenCV cannot decode), or a
  JPEG whose structure is whole but whose image data libjpeg could not decode without making pixels up
  (a bad Huffman code, data that end early: :func:`robosight.cvlog.libjpeg_damage`). libjpeg's warnings
  are captured, never printed; a JPEG with a few stray bytes, which decodes as stored, is read quietly.
- **bit depth**: only 8 bits per channel; a 16-bit or floating-point image is refused, not scaled (which
  scale would be a guess). Depth images have their own reader, :func:`robosight.io.depth.read_depth`.
- **alpha**: an alpha channel that is fully opaque (every value 255) is dropped, which loses nothing; an
  image with any transparent pixel is refused, because the colour under a transparent pixel is
  undefined and putting it on a background would invent pixels.
- grey images are returned as three equal channels (lossless). EXIF orientation is *not* applied: the
  pixels are returned as stored, because camera intrinsics refer to the sensor's pixel layout.

Problems with the content are a :class:`~robosight.errors.FrameError` naming the file, so a source that
reads many images can skip and count the bad ones.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import cast

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.checks import as_bgr, as_gray
from robosight.cvlog import imdecode_quiet
from robosight.errors import FrameError, InputError
from robosight.files import regular_file

__all__ = [
    "IMAGE_SUFFIXES",
    "VIDEO_SUFFIXES",
    "check_complete",
    "decode_image",
    "decode_image_gray",
    "image_format",
    "read_image",
    "read_image_gray",
]

#: What every command treats as an image file and as a video file (one list for the whole project).
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp", ".pgm", ".ppm", ".pbm")
VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v", ".mpg", ".mpeg", ".wmv")

_JPEG_SOI = b"\xff\xd8"
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
# In entropy-coded data 0xFF is followed by 0x00 (byte stuffing) or a restart marker D0-D7; any other
# byte after 0xFF is the next marker (fill bytes 0xFF may precede it).
_NEXT_MARKER = re.compile(rb"\xff[^\x00\xd0-\xd7\xff]")
_STANDALONE = frozenset([0x01, 0xD8, *range(0xD0, 0xD8)])  # markers without a length field


def image_format(data: bytes) -> str | None:
    """``"jpeg"`` or ``"png"`` from the file's first bytes (its signature), else None."""
    if data[:3] == b"\xff\xd8\xff":
        return "jpeg"
    if data[:8] == _PNG_SIGNATURE:
        return "png"
    return None


def _jpeg_problem(data: bytes) -> str | None:
    """Why the JPEG ``data`` is incomplete, or None when its marker structure reaches EOI."""
    n = len(data)
    pos = len(_JPEG_SOI)
    while True:
        pos = data.find(b"\xff", pos)  # libjpeg skips stray bytes between segments; so do we
        if pos < 0:
            return "truncated JPEG: the data end before the end-of-image marker (FF D9)"
        while pos < n and data[pos] == 0xFF:
            pos += 1
        if pos >= n:
            return "truncated JPEG: the data end inside a marker"
        marker = data[pos]
        pos += 1
        if marker == 0xD9:
            return None
        if marker in _STANDALONE or marker == 0x00:
            continue
        if pos + 2 > n:
            return f"truncated JPEG: the data end inside the header of segment FF {marker:02X}"
        length = (data[pos] << 8) | data[pos + 1]
        if length < 2:
            return f"corrupt JPEG: segment FF {marker:02X} at byte {pos - 2} has length {length}"
        pos += length
        if pos > n:
            return f"truncated JPEG: segment FF {marker:02X} is cut off ({pos - n} bytes missing)"
        if marker == 0xDA:  # start of scan: entropy-coded data run to the next marker
            found = _NEXT_MARKER.search(data, pos)
            if found is None:
                return "truncated JPEG: the image data end inside a scan, before the end-of-image marker (FF D9)"
            pos = found.start()


def _png_problem(data: bytes) -> str | None:
    """Why the PNG ``data`` is incomplete, or None when its chunks reach IEND."""
    n = len(data)
    pos = len(_PNG_SIGNATURE)
    while True:
        if pos + 8 > n:
            return "truncated PNG: the data end before the IEND chunk"
        length = int.from_bytes(data[pos : pos + 4], "big")
        kind = data[pos + 4 : pos + 8]
        if length > 0x7FFFFFFF:
            return f"corrupt PNG: chunk at byte {pos} has length {length}"
        end = pos + 12 + length  # length, type, data, CRC
        if end > n:
            name = kind.decode("latin-1") if kind.isalpha() else repr(kind)
            return f"truncated PNG: chunk {name} is cut off ({end - n} bytes missing), before the IEND chunk"
        if kind == b"IEND":
            return None
        if kind == b"IHDR" and length >= 8:
            width = int.from_bytes(data[pos + 8 : pos + 12], "big")
            height = int.from_bytes(data[pos + 12 : pos + 16], "big")
            if width == 0 or height == 0:
                return f"corrupt PNG: its header (IHDR) gives a {width} x {height} image"
        pos = end


def check_complete(data: bytes, name: str) -> None:
    """:class:`FrameError` naming ``name`` if ``data`` is a JPEG or PNG that ends before its last marker
    or chunk (see the module docstring); other formats pass (their decoder checks them)."""
    kind = image_format(data)
    problem = _jpeg_problem(data) if kind == "jpeg" else _png_problem(data) if kind == "png" else None
    if problem is not None:
        raise FrameError(f"{name}: {problem}")


def _decode_unchanged(data: bytes, name: str) -> NDArray[np.uint8]:
    """The image in ``data`` as stored (1, 3 or 4 channels, uint8), after the completeness and depth
    checks; :class:`FrameError` naming ``name`` otherwise."""
    if len(data) == 0:
        raise FrameError(f"{name}: the file is empty")
    check_complete(data, name)
    try:
        image, damage = imdecode_quiet(data, cv2.IMREAD_UNCHANGED)
    except cv2.error as exc:  # e.g. more pixels than OpenCV's CV_IO_MAX_IMAGE_PIXELS (2**30 by default)
        raise FrameError(f"{name}: OpenCV cannot decode it: {_cv_reason(exc)}") from None
    if damage:
        raise FrameError(f"{name}: {damage}")
    if image is None or image.size == 0:
        raise FrameError(f"{name}: not a readable image (corrupt, or a format OpenCV cannot decode)")
    if image.dtype != np.uint8:
        bits = image.dtype.itemsize * 8
        kind = "floating-point" if np.issubdtype(image.dtype, np.floating) else f"{bits}-bit"
        raise FrameError(
            f"{name}: a {kind} image ({image.dtype}); robosight reads 8-bit images (convert it to 8 bits; "
            "depth images are read by robosight.io.depth.read_depth)"
        )
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if image.ndim == 3 and image.shape[2] not in (3, 4):
        raise FrameError(f"{name}: an image with {image.shape[2]} channels; expected grey, BGR or BGRA")
    return cast(NDArray[np.uint8], image)  # uint8: checked above


def _cv_reason(exc: cv2.error) -> str:
    """A one-line reason from an OpenCV exception (its ``err`` text, not the multi-line banner)."""
    text = str(getattr(exc, "err", "") or exc).strip().splitlines()
    reason = text[-1].strip() if text else "unknown error"
    if "CV_IO_MAX_IMAGE_PIXELS" in reason:
        return "it has more pixels than OpenCV decodes (CV_IO_MAX_IMAGE_PIXELS, 2**30 by default)"
    return reason


def _opaque(image: NDArray[np.uint8], name: str) -> NDArray[np.uint8]:
    """The colour channels of a BGRA image whose alpha is all 255; :class:`FrameError` otherwise."""
    alpha = image[:, :, 3]
    if not np.all(alpha == 255):
        count = int(np.count_nonzero(alpha != 255))
        raise FrameError(
            f"{name}: {count} of {alpha.size} pixels are transparent (alpha < 255); robosight reads opaque "
            "images: flatten it onto a background first"
        )
    return np.ascontiguousarray(image[:, :, :3])


def decode_image(data: bytes, name: str = "image") -> NDArray[np.uint8]:
    """Encoded image bytes -> (H, W, 3) uint8 BGR, with :func:`read_image`'s checks; ``name`` (a path or
    a stream's name) goes into the :class:`FrameError` messages."""
    image = _decode_unchanged(data, name)
    if image.ndim == 3 and image.shape[2] == 4:
        image = _opaque(image, name)
    return np.ascontiguousarray(as_bgr(image, name))


def decode_image_gray(data: bytes, name: str = "image") -> NDArray[np.uint8]:
    """Encoded image bytes -> (H, W) uint8 grey, with :func:`read_image`'s checks. A grey image is
    returned as stored; a colour one is converted with ``cv2.COLOR_BGR2GRAY`` (ITU-R BT.601 weights)."""
    image = _decode_unchanged(data, name)
    if image.ndim == 3 and image.shape[2] == 4:
        image = _opaque(image, name)
    return np.ascontiguousarray(as_gray(image, name))


def _read_bytes(path: str | Path) -> tuple[bytes, str]:
    p = regular_file(path, "image file")
    try:
        return p.read_bytes(), str(p)
    except OSError as exc:
        raise InputError(f"cannot read image file {p}: {exc.strerror or exc}") from None


def read_image(path: str | Path) -> NDArray[np.uint8]:
    """The image file at ``path`` as (H, W, 3) uint8 BGR.

    :class:`~robosight.errors.InputError` when ``path`` is not an existing, readable regular file;
    :class:`~robosight.errors.FrameError` naming the file when it is empty, truncated (JPEG, PNG),
    corrupt, not 8 bits per channel, or has transparent pixels (see the module docstring). Grey images
    come back as three equal channels, a fully opaque alpha channel is dropped.

    >>> import cv2, numpy as np, tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "grey.png"
    >>> _ = p.write_bytes(cv2.imencode(".png", np.full((2, 3), 7, np.uint8))[1].tobytes())
    >>> read_image(p).shape, read_image(p).dtype.name, int(read_image(p)[0, 0, 2])
    ((2, 3, 3), 'uint8', 7)
    """
    data, name = _read_bytes(path)
    return decode_image(data, name)


def read_image_gray(path: str | Path) -> NDArray[np.uint8]:
    """The image file at ``path`` as (H, W) uint8 grey; the checks and errors of :func:`read_image`."""
    data, name = _read_bytes(path)
    return decode_image_gray(data, name)
