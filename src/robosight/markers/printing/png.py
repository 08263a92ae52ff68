"""Raster writer: :func:`render_gray` / :func:`to_png`, a raster at ``dpi``, ``round(mm / 25.4 * dpi)``
pixels a side, the PNG tagged with its resolution."""

from __future__ import annotations

import math
import struct
import zlib

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.errors import InputError
from robosight.markers.printing.checks import require_positive
from robosight.markers.printing.metrics import CAP_HEIGHT_EM, ascii_text
from robosight.markers.printing.sheet import MM_PER_INCH, Sheet

MAX_PIXELS = 400_000_000


def raster_size_px(sheet: Sheet, dpi: float) -> tuple[int, int]:
    """``(width_px, height_px)`` of the sheet at ``dpi``: ``round(mm / 25.4 * dpi)``."""
    d = require_positive("dpi", dpi)
    return int(round(sheet.width_mm / MM_PER_INCH * d)), int(round(sheet.height_mm / MM_PER_INCH * d))


def _span(a_mm: float, b_mm: float, s: float, limit: int) -> tuple[int, int]:
    """Pixels whose centres lie in [a, b) mm: abutting rectangles tile without gaps or overlaps."""
    lo = int(math.ceil(a_mm * s - 0.5))
    hi = int(math.ceil(b_mm * s - 0.5))
    return max(0, lo), min(limit, hi)


def render_gray(sheet: Sheet, dpi: float) -> NDArray[np.uint8]:
    """The sheet as an (H, W) ``uint8`` grey image at ``dpi`` (255 paper, 0 ink). Pixel ``(u, v)`` is
    centred at ``((u + 0.5), (v + 0.5)) * 25.4 / dpi`` mm; a rectangle fills the pixels whose centres it
    covers. Text uses OpenCV's Hershey font scaled to the same cap height as Helvetica."""
    w, h = raster_size_px(sheet, dpi)
    if w * h > MAX_PIXELS:
        raise InputError(f"{w} x {h} pixels at {dpi} dpi is too large; use a lower dpi")
    s = float(dpi) / MM_PER_INCH  # px per mm
    img = np.full((h, w), 255, np.uint8)
    for r in sheet.rects:
        c0, c1 = _span(r.x_mm, r.x_mm + r.w_mm, s, w)
        r0, r1 = _span(r.y_mm, r.y_mm + r.h_mm, s, h)
        img[r0:r1, c0:c1] = 0
    shift = 4
    f = float(1 << shift)

    def px(x_mm: float, y_mm: float) -> tuple[int, int]:  # mm -> fixed-point pixel-centre coordinates
        return int(round((x_mm * s - 0.5) * f)), int(round((y_mm * s - 0.5) * f))

    for ln in sheet.lines:
        level = int(round(255 * min(max(ln.gray, 0.0), 1.0)))
        thick = max(1, int(round(ln.width_mm * s)))
        p0, p1 = np.array([ln.x0_mm, ln.y0_mm]), np.array([ln.x1_mm, ln.y1_mm])
        length = float(np.linalg.norm(p1 - p0))
        if not ln.dash_mm or length == 0:
            pieces = [(0.0, length)]
        else:
            pieces, pos, k = [], 0.0, 0
            while pos < length:
                step = ln.dash_mm[k % len(ln.dash_mm)]
                if k % 2 == 0:
                    pieces.append((pos, min(length, pos + step)))
                pos += max(step, 1e-3)
                k += 1
        for a, b in pieces:
            qa = p0 + (p1 - p0) * (a / length if length else 0)
            qb = p0 + (p1 - p0) * (b / length if length else 0)
            cv2.line(img, px(*qa), px(*qb), level, thick, cv2.LINE_8, shift)
    font = cv2.FONT_HERSHEY_SIMPLEX
    (_, ref_h), _ = cv2.getTextSize("H", font, 1.0, 1)
    for t in sheet.texts:
        text = ascii_text(t.text)
        scale = CAP_HEIGHT_EM * t.size_mm * s / ref_h
        thick = max(1, int(round(scale * 1.6)))
        (tw, _), _ = cv2.getTextSize(text, font, scale, thick)
        x = t.x_mm * s - {"start": 0.0, "middle": tw / 2, "end": float(tw)}[t.anchor]
        cv2.putText(img, text, (int(round(x)), int(round(t.y_mm * s))), font, scale, 0, thick, cv2.LINE_AA)
    return img


def to_png(sheet: Sheet, dpi: float) -> bytes:
    """PNG bytes of :func:`render_gray`, with a ``pHYs`` chunk recording ``dpi`` so that viewers and
    printers that honour it print at the right size."""
    img = render_gray(sheet, dpi)
    ok, buf = cv2.imencode(".png", img)
    if not ok:  # pragma: no cover - OpenCV always encodes a uint8 grey image
        raise InputError("PNG encoding failed")
    data = buf.tobytes()
    ppm = int(round(float(dpi) / 0.0254))
    payload = struct.pack(">IIB", ppm, ppm, 1)
    chunk = struct.pack(">I", len(payload)) + b"pHYs" + payload + struct.pack(">I", zlib.crc32(b"pHYs" + payload))
    ihdr_end = 8 + 4 + 4 + 13 + 4  # signature, then IHDR: length, type, 13 bytes, crc
    return data[:ihdr_end] + chunk + data[ihdr_end:]
