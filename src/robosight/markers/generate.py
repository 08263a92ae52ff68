"""Printable markers, boards and cube nets at exact physical scale: SVG, PDF and PNG.

A :class:`Sheet` is one page of vector items in **millimetres**, origin at the page's top-left corner,
x to the right and y *down* the page (as SVG and OpenCV images count). Layout functions build sheets
(pure, no I/O); writers turn a sheet into a file's content:

* :func:`to_svg` -- ``width="210mm" height="297mm"`` with a viewBox in mm, so 1 user unit = 1 mm;
* :func:`to_pdf` -- vector PDF, 1 mm = 72/25.4 pt, filled rectangles (``re f``) and Helvetica text,
  several pages in one file, ``/PrintScaling /None`` so viewers don't shrink it to fit;
* :func:`render_gray` / :func:`to_png` -- a raster at ``dpi``, ``round(mm / 25.4 * dpi)`` pixels a side,
  the PNG tagged with its resolution.

A marker's ``length_mm`` is the outer side of its black square (OpenCV's marker length), the black
border included. Each marker has a white quiet zone ``quiet_zone_cells`` cells wide, corner cut marks just
outside that zone and an ID label below. Print at 100 % / "actual size"; every page carries a scale bar
to check the printer with a ruler.
"""

from __future__ import annotations

import math
import re
import struct
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.errors import InputError, require_int
from robosight.files import atomic_write, check_all_writable
from robosight.markers.dictionary import canonical_name, dictionary_size, get_dictionary

MM_PER_INCH = 25.4
PT_PER_MM = 72.0 / MM_PER_INCH

#: Named page sizes, (width_mm, height_mm), portrait.
PAGE_SIZES: dict[str, tuple[float, float]] = {
    "a3": (297.0, 420.0),
    "a4": (210.0, 297.0),
    "a5": (148.0, 210.0),
    "letter": (215.9, 279.4),
    "legal": (215.9, 355.6),
}

#: Cube faces, by the cube-frame axis of their outward normal; ``ids`` of a cube are given in this order.
CUBE_FACES: tuple[str, ...] = ("+x", "-x", "+y", "-y", "+z", "-z")

PageSpec = str | tuple[float, float]
LayoutName = Literal["sheet", "grid", "charuco", "cube"]

_CUT_GAP_MM = 1.0  # cut marks start this far outside the corner they mark, so they never touch the zone
_CUT_LEN_MM = 3.0
_CUT_EXT_MM = _CUT_GAP_MM + _CUT_LEN_MM
_LINE_MM = 0.2
_LABEL_MM = 3.0  # label font size (em), shrunk when a label would be wider than its marker
_FOOTER_MM = 10.0  # footer band: one line of text and a scale bar
_MAX_PIXELS = 400_000_000


# ----- the layout model ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Rect:
    """A filled black rectangle, top-left corner ``(x_mm, y_mm)`` on the page (y down).
    ``group`` names what it belongs to (``"marker-17"``, ``"board"``); writers may group by it."""

    x_mm: float
    y_mm: float
    w_mm: float
    h_mm: float
    group: str = ""


@dataclass(frozen=True)
class Line:
    """A stroked segment; ``gray`` 0 = black .. 1 = white; ``dash_mm`` = (on, off, ...) or () for solid."""

    x0_mm: float
    y0_mm: float
    x1_mm: float
    y1_mm: float
    width_mm: float = _LINE_MM
    gray: float = 0.0
    dash_mm: tuple[float, ...] = ()


@dataclass(frozen=True)
class Text:
    """One line of black Helvetica text; ``(x_mm, y_mm)`` is on the baseline, at its start, middle or end
    as ``anchor`` says; ``size_mm`` is the font size (em height). ASCII only (others print as ``?``)."""

    x_mm: float
    y_mm: float
    text: str
    size_mm: float = _LABEL_MM
    anchor: Literal["start", "middle", "end"] = "start"


@dataclass(frozen=True)
class PlacedMarker:
    """Where a marker was put: ``centre_mm`` (page, y down) and ``length_mm`` of its black square,
    printed upright (its top edge towards the top of the page)."""

    dictionary: str
    marker_id: int
    centre_mm: tuple[float, float]
    length_mm: float

    def corners_mm(self) -> NDArray[np.float64]:
        """(4, 2) page positions of the black square's corners: top-left, top-right, bottom-right,
        bottom-left (OpenCV's order)."""
        h = self.length_mm / 2
        cx, cy = self.centre_mm
        return np.array([[cx - h, cy - h], [cx + h, cy - h], [cx + h, cy + h], [cx - h, cy + h]])


@dataclass(frozen=True)
class Sheet:
    """One page: ``width_mm`` x ``height_mm`` and its items. ``markers`` records every marker placed (the
    ground truth of what is printed where); ``board_origin_mm`` is the page position of the board frame's
    origin for a board sheet (OpenCV's: top-left corner of the first marker for a GridBoard, of the
    chessboard for a CharucoBoard), else ``None``."""

    width_mm: float
    height_mm: float
    rects: tuple[Rect, ...] = ()
    lines: tuple[Line, ...] = ()
    texts: tuple[Text, ...] = ()
    markers: tuple[PlacedMarker, ...] = ()
    board_origin_mm: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if not (_finite_positive(self.width_mm) and _finite_positive(self.height_mm)):
            raise InputError(f"page size must be positive millimetres, got {self.width_mm} x {self.height_mm}")


# ----- input checks ---------------------------------------------------------------------------------
def _finite_positive(x: Any) -> bool:
    try:
        return math.isfinite(float(x)) and float(x) > 0
    except (TypeError, ValueError):
        return False


def _positive(name: str, value: Any) -> float:
    if isinstance(value, bool) or not _finite_positive(value):
        raise InputError(f"{name} must be a positive number, got {value!r}")
    return float(value)


def _non_negative(name: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = float("nan")
    if isinstance(value, bool) or not (math.isfinite(v) and v >= 0):
        raise InputError(f"{name} must be a number >= 0, got {value!r}")
    return v


def _quiet(value: Any) -> float:
    q = _non_negative("quiet_zone_cells", value)
    if q < 1:
        raise InputError(f"quiet_zone_cells must be at least 1 (the detector needs a white margin), got {value!r}")
    return q


def page_size_mm(page: PageSpec) -> tuple[float, float]:
    """``(width_mm, height_mm)`` of ``page``: a name in :data:`PAGE_SIZES` (case-insensitive, e.g.
    ``"A4"``, ``"letter"``) or a ``(width_mm, height_mm)`` pair. Raises :class:`InputError` otherwise."""
    if isinstance(page, str):
        key = page.strip().lower()
        if key not in PAGE_SIZES:
            raise InputError(f"unknown page size '{page}'; use one of {', '.join(PAGE_SIZES)} or (width_mm, height_mm)")
        return PAGE_SIZES[key]
    try:
        w, h = page
    except (TypeError, ValueError):
        raise InputError(f"page must be a name or a (width_mm, height_mm) pair, got {page!r}") from None
    w, h = _positive("page width_mm", w), _positive("page height_mm", h)
    if not (MIN_PAGE_MM <= w <= MAX_PAGE_MM and MIN_PAGE_MM <= h <= MAX_PAGE_MM):
        raise InputError(f"page {w:g} x {h:g} mm: each side must be {MIN_PAGE_MM:g}-{MAX_PAGE_MM:g} mm "
                         "(PDF's largest page is 200 inches)")
    return w, h


MIN_PAGE_MM = 10.0
MAX_PAGE_MM = 5080.0  # 14400 PDF units of 1/72 inch: the largest page PDF readers open


def parse_ids(text: str, dictionary: str | None = None) -> list[int]:
    """Marker IDs from a list of numbers and inclusive ranges: ``"0-19,25,30-32"`` -> ``[0, ..., 19, 25,
    30, 31, 32]``, in the order written. Spaces are ignored. With ``dictionary``, every ID must exist in it.
    Raises :class:`InputError` for empty text, a piece that is not ``N`` or ``A-B`` with ``A <= B``, or a
    repeated ID."""
    if not isinstance(text, str) or not text.strip():
        raise InputError(f"marker ids: expected text like '0-19,25,30-32', got {text!r}")
    ids: list[int] = []
    for piece in text.replace(" ", "").split(","):
        m = re.fullmatch(r"(\d+)(?:-(\d+))?", piece)
        if m is None:
            raise InputError(f"marker ids: '{piece}' in '{text}' is not a number N or a range A-B (e.g. '0-19,25')")
        lo = int(m.group(1))
        hi = int(m.group(2)) if m.group(2) is not None else lo
        if hi < lo:
            raise InputError(f"marker ids: range '{piece}' runs backwards; write it as {hi}-{lo}")
        if hi - lo > 100_000:
            raise InputError(f"marker ids: range '{piece}' is too long")
        ids.extend(range(lo, hi + 1))
    if dictionary is not None:
        return validate_ids(dictionary, ids)
    _no_repeats(ids)
    return ids


def _no_repeats(ids: Sequence[int]) -> None:
    seen: set[int] = set()
    for i in ids:
        if i in seen:
            raise InputError(f"marker id {i} is listed twice")
        seen.add(i)


def validate_ids(dictionary: str, ids: Sequence[int] | str) -> list[int]:
    """``ids`` as a list of ints, each a distinct ID of ``dictionary``; a string goes through
    :func:`parse_ids`. Raises :class:`InputError` (unknown dictionary, empty list, out-of-range ID, repeat)."""
    if isinstance(ids, str):
        return parse_ids(ids, dictionary)
    n = dictionary_size(dictionary)
    out: list[int] = []
    for i in ids:
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)):
            raise InputError(f"marker id {i!r} is not an integer")
        if not 0 <= int(i) < n:
            raise InputError(f"marker id {int(i)} is not in dictionary {canonical_name(dictionary)} (valid ids: 0-{n - 1})")
        out.append(int(i))
    if not out:
        raise InputError("no marker ids given")
    _no_repeats(out)
    return out


# ----- text metrics ---------------------------------------------------------------------------------
# Helvetica advance widths (1/1000 em) for ASCII 32..126, from Adobe's Helvetica AFM.
_HELVETICA_WIDTHS = (
    278, 278, 355, 556, 556, 889, 667, 191, 333, 333, 389, 584, 278, 333, 278, 278,
    556, 556, 556, 556, 556, 556, 556, 556, 556, 556, 278, 278, 584, 584, 584, 556,
    1015, 667, 667, 722, 722, 667, 611, 778, 722, 278, 500, 667, 556, 833, 722, 778,
    667, 778, 722, 667, 611, 722, 667, 944, 667, 667, 611, 278, 278, 278, 469, 556,
    333, 556, 556, 500, 556, 556, 278, 556, 556, 222, 222, 500, 222, 833, 556, 556,
    556, 556, 333, 500, 278, 556, 500, 722, 500, 500, 500, 334, 260, 334, 584,
)  # fmt: skip
_CAP_HEIGHT_EM = 0.718


def _ascii(text: str) -> str:
    return "".join(c if 32 <= ord(c) <= 126 else "?" for c in text)


def text_width_mm(text: str, size_mm: float) -> float:
    """Width of ``text`` set in Helvetica at ``size_mm``."""
    return sum(_HELVETICA_WIDTHS[ord(c) - 32] for c in _ascii(text)) * size_mm / 1000.0


def _fmt_mm(x: float) -> str:
    s = f"{x:.2f}".rstrip("0")
    return s + "0" if s.endswith(".") else s


# ----- building blocks --------------------------------------------------------------------------------
def marker_cells(dictionary: str, marker_id: int) -> NDArray[np.bool_]:
    """(n, n) bool, True where a cell is black, border included (n = bits + 2), row 0 = top as printed."""
    d = get_dictionary(dictionary)
    n = d.markerSize + 2
    img = cv2.aruco.generateImageMarker(d, int(marker_id), n)  # one pixel per cell, exact
    return np.asarray(img < 128)


def _cell_runs(black: NDArray[np.bool_]) -> list[tuple[int, int, int, int]]:
    """Black cells merged into rectangles ``(row, col, n_rows, n_cols)``: horizontal runs per row, then
    runs with the same columns on consecutive rows stacked into one. Covers the black cells exactly."""
    open_runs: dict[tuple[int, int], list[int]] = {}  # (c0, c1) -> [row0, n_rows]
    out: list[tuple[int, int, int, int]] = []
    rows, cols = black.shape
    for r in range(rows + 1):
        runs: set[tuple[int, int]] = set()
        if r < rows:
            padded = np.concatenate([[False], black[r], [False]]).astype(np.int8)
            edges = np.flatnonzero(np.diff(padded))
            runs = {(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])}
        for key in list(open_runs):
            if key not in runs:
                r0, nr = open_runs.pop(key)
                out.append((r0, key[0], nr, key[1] - key[0]))
        for key in runs:
            if key in open_runs:
                open_runs[key][1] += 1
            else:
                open_runs[key] = [r, 1]
    return sorted(out)


def marker_rects(dictionary: str, marker_id: int, x_mm: float, y_mm: float, length_mm: float,
                 group: str | None = None) -> tuple[Rect, ...]:
    """Black rectangles of marker ``marker_id`` with its black square's top-left corner at ``(x_mm, y_mm)``
    and side ``length_mm``; runs of black cells are merged so a file stays small."""
    black = marker_cells(dictionary, marker_id)
    cell = length_mm / black.shape[0]
    g = f"marker-{marker_id}" if group is None else group
    return tuple(
        Rect(x_mm + c * cell, y_mm + r * cell, nc * cell, nr * cell, g) for r, c, nr, nc in _cell_runs(black)
    )


def _corner_marks(x0: float, y0: float, x1: float, y1: float) -> list[Line]:
    """Crop marks: at each corner of the box, two short lines on the extensions of its edges, outside it."""
    lines: list[Line] = []
    for x, sx in ((x0, -1.0), (x1, 1.0)):
        for y, sy in ((y0, -1.0), (y1, 1.0)):
            lines.append(Line(x + sx * _CUT_GAP_MM, y, x + sx * _CUT_EXT_MM, y))
            lines.append(Line(x, y + sy * _CUT_GAP_MM, x, y + sy * _CUT_EXT_MM))
    return lines


def _fit_label(text: str, width_mm: float, fallback: str | None = None) -> Text | None:
    """A label no wider than ``width_mm``, size <= _LABEL_MM; the ``fallback`` text if ``text`` would get
    smaller than 1.5 mm; None if even that would be under 1 mm."""
    for t, floor in ((text, 1.5), (fallback, 1.0)):
        if t is None:
            continue
        size = min(_LABEL_MM, width_mm * 1000.0 / max(1.0, text_width_mm(t, 1000.0)))
        if size >= floor:
            return Text(0.0, 0.0, t, size, "middle")
    return None


def _label_at(label: Text | None, x: float, y: float) -> list[Text]:
    if label is None:
        return []
    return [Text(x, y, label.text, label.size_mm, label.anchor)]


def _footer(page_w: float, page_h: float, margin: float, text: str) -> tuple[list[Line], list[Text]]:
    """Bottom band of the printable area: a description and a scale bar of a round length."""
    y_text = page_h - margin - _FOOTER_MM + 3.5
    y_bar = page_h - margin - 2.0
    usable = page_w - 2 * margin
    bar = 100.0 if usable >= 160 else 50.0 if usable >= 80 else 10.0 * max(1, int(usable / 2 / 10))
    x0 = margin
    lines = [
        Line(x0, y_bar, x0 + bar, y_bar, 0.3),
        Line(x0, y_bar - 1.5, x0, y_bar + 0.5, 0.3),
        Line(x0 + bar, y_bar - 1.5, x0 + bar, y_bar + 0.5, 0.3),
    ]
    size = min(2.5, usable * 1000.0 / max(1.0, text_width_mm(text, 1000.0)))
    texts = [
        Text(x0, y_text, text, size),
        Text(x0 + bar + 2.0, y_bar + 0.8, f"{_fmt_mm(bar)} mm: check with a ruler", 2.2),
    ]
    return lines, texts


def _too_small(what: str, need_w: float, need_h: float, page: tuple[float, float], margin: float) -> InputError:
    return InputError(
        f"{what} needs {need_w:.1f} x {need_h:.1f} mm but the page ({_fmt_mm(page[0])} x {_fmt_mm(page[1])} mm, "
        f"margin {_fmt_mm(margin)} mm) leaves {page[0] - 2 * margin:.1f} x {page[1] - 2 * margin - _FOOTER_MM:.1f} mm; "
        "use a smaller size, a smaller margin or a larger page"
    )


# ----- layouts -----------------------------------------------------------------------------------------
def marker_sheet(
    dictionary: str,
    ids: Sequence[int] | str,
    length_mm: float,
    page: PageSpec = "A4",
    margin_mm: float = 10.0,
    quiet_zone_cells: float = 1.0,
) -> list[Sheet]:
    """Single markers packed row by row, as many per page as fit, on as many pages as needed.

    Each marker: black square of side ``length_mm``, white quiet zone ``quiet_zone_cells`` (>= 1) cells
    wide, crop marks just outside that zone, a label such as ``6x6_250 #17  50.0 mm`` below it. Raises
    :class:`InputError` for a bad dictionary, ID, size or page, or when one marker doesn't fit the page.
    """
    name = canonical_name(dictionary)
    id_list = validate_ids(name, ids)
    length = _positive("length_mm", length_mm)
    margin = _non_negative("margin_mm", margin_mm)
    q = _quiet(quiet_zone_cells)
    pw, ph = page_size_mm(page)
    cells = get_dictionary(name).markerSize + 2
    zone = length * (1 + 2 * q / cells)  # quiet-zone square's side
    labels = [_fit_label(f"{name} #{i}  {_fmt_mm(length)} mm", zone - 1.0, f"#{i}") for i in id_list]
    label_band = max(_CUT_EXT_MM, _CUT_GAP_MM + 1.3 * max((t.size_mm for t in labels if t), default=0.0))
    slot_w = zone + 2 * _CUT_EXT_MM
    slot_h = _CUT_EXT_MM + zone + label_band
    area_w, area_h = pw - 2 * margin, ph - 2 * margin - _FOOTER_MM
    n_cols, n_rows = int(area_w // slot_w), int(area_h // slot_h)
    if n_cols < 1 or n_rows < 1:
        raise _too_small(f"a {_fmt_mm(length)} mm marker with its quiet zone, cut marks and label",
                         slot_w, slot_h, (pw, ph), margin)
    per_page = n_cols * n_rows
    n_pages = -(-len(id_list) // per_page)
    sheets: list[Sheet] = []
    for p in range(n_pages):
        page_ids = id_list[p * per_page:(p + 1) * per_page]
        used_cols = min(n_cols, len(page_ids))
        x_start = margin + (area_w - used_cols * slot_w) / 2
        rects: list[Rect] = []
        lines: list[Line] = []
        texts: list[Text] = []
        placed: list[PlacedMarker] = []
        for k, mid in enumerate(page_ids):
            r, c = divmod(k, n_cols)
            zx = x_start + c * slot_w + _CUT_EXT_MM
            zy = margin + r * slot_h + _CUT_EXT_MM
            mx, my = zx + (zone - length) / 2, zy + (zone - length) / 2
            rects.extend(marker_rects(name, mid, mx, my, length))
            lines.extend(_corner_marks(zx, zy, zx + zone, zy + zone))
            label = labels[p * per_page + k]
            if label is not None:
                texts.extend(_label_at(label, zx + zone / 2, zy + zone + _CUT_GAP_MM + 1.0 * label.size_mm))
            placed.append(PlacedMarker(name, mid, (mx + length / 2, my + length / 2), length))
        fl, ft = _footer(pw, ph, margin, f"robosight markers {name}, black square {_fmt_mm(length)} mm, "
                                         f"print at 100 % (actual size), page {p + 1}/{n_pages}")
        sheets.append(Sheet(pw, ph, tuple(rects), tuple(lines + fl), tuple(texts + ft), tuple(placed)))
    return sheets


def _board_ids(name: str, count: int, first_id: int, ids: Sequence[int] | str | None) -> list[int]:
    if ids is None:
        first = require_int("first_id", first_id, 0)
        return validate_ids(name, list(range(first, first + count)))
    out = validate_ids(name, ids)
    if len(out) != count:
        raise InputError(f"the board has {count} markers but {len(out)} ids were given")
    return out


def _board_sheet(page: PageSpec, margin_mm: float, board_w: float, board_h: float, qz: float,
                 title: str, what: str) -> tuple[tuple[float, float], float, float, Sheet]:
    """Page with the board's zone centred in the printable area: returns origin, page size and a sheet
    holding the crop marks, label and footer (rectangles to be added)."""
    margin = _non_negative("margin_mm", margin_mm)
    pw, ph = page_size_mm(page)
    label = _fit_label(title, board_w + 2 * qz)
    need_w = board_w + 2 * qz + 2 * _CUT_EXT_MM
    need_h = board_h + 2 * qz + 2 * _CUT_EXT_MM + (1.5 * label.size_mm if label else 0.0)
    area_w, area_h = pw - 2 * margin, ph - 2 * margin - _FOOTER_MM
    if need_w > area_w or need_h > area_h:
        raise _too_small(what, need_w, need_h, (pw, ph), margin)
    x0 = margin + (area_w - need_w) / 2 + _CUT_EXT_MM + qz
    y0 = margin + (area_h - need_h) / 2 + _CUT_EXT_MM + qz
    lines = _corner_marks(x0 - qz, y0 - qz, x0 + board_w + qz, y0 + board_h + qz)
    texts = _label_at(label, x0 + board_w / 2, y0 + board_h + qz + _CUT_GAP_MM + (label.size_mm if label else 0))
    fl, ft = _footer(pw, ph, margin, f"robosight {title}, print at 100 % (actual size)")
    return (x0, y0), pw, ph, Sheet(pw, ph, (), tuple(lines + fl), tuple(texts + ft))


def grid_board_sheet(
    dictionary: str,
    cols: int,
    rows: int,
    length_mm: float,
    separation_mm: float,
    first_id: int = 0,
    *,
    ids: Sequence[int] | str | None = None,
    page: PageSpec = "A4",
    margin_mm: float = 10.0,
    quiet_zone_cells: float = 1.0,
) -> Sheet:
    """``cv2.aruco.GridBoard((cols, rows), length, separation, dictionary, ids)`` on one page: marker ``k``
    (row-major from the top-left) has id ``first_id + k`` (or ``ids[k]``) and its black square's top-left
    corner at ``board_origin_mm + (c, r) * (length_mm + separation_mm)``. The board frame is OpenCV's:
    origin at the first marker's top-left corner, x right, y down the page, z into the paper."""
    name = canonical_name(dictionary)
    nc, nr = require_int("cols", cols, 1), require_int("rows", rows, 1)
    length = _positive("length_mm", length_mm)
    sep = _positive("separation_mm", separation_mm)
    id_list = _board_ids(name, nc * nr, first_id, ids)
    cells = get_dictionary(name).markerSize + 2
    qz = _quiet(quiet_zone_cells) * length / cells
    bw, bh = nc * length + (nc - 1) * sep, nr * length + (nr - 1) * sep
    title = (f"GridBoard {name} {nc}x{nr}, markers {_fmt_mm(length)} mm, separation {_fmt_mm(sep)} mm, "
             f"ids {id_list[0]}..{id_list[-1]}")
    (x0, y0), pw, ph, base = _board_sheet(page, margin_mm, bw, bh, qz, title,
                                          f"a {nc}x{nr} grid board of {_fmt_mm(length)} mm markers")
    rects: list[Rect] = []
    placed: list[PlacedMarker] = []
    for k, mid in enumerate(id_list):
        r, c = divmod(k, nc)
        mx, my = x0 + c * (length + sep), y0 + r * (length + sep)
        rects.extend(marker_rects(name, mid, mx, my, length))
        placed.append(PlacedMarker(name, mid, (mx + length / 2, my + length / 2), length))
    return Sheet(pw, ph, tuple(rects), base.lines, base.texts, tuple(placed), (x0, y0))


def charuco_black_squares(squares_x: int, squares_y: int, legacy_pattern: bool = False) -> NDArray[np.bool_]:
    """(squares_y, squares_x) bool, True for the black chessboard squares of a CharucoBoard, as OpenCV
    lays it out: the top-left square is black, except in the legacy pattern (OpenCV < 4.6) of a board
    with an even number of rows, where it is white. Markers sit in the white squares."""
    parity = np.add.outer(np.arange(squares_y), np.arange(squares_x)) % 2
    if legacy_pattern and squares_y % 2 == 0:
        return np.asarray(parity == 1)
    return np.asarray(parity == 0)


def charuco_board_sheet(
    dictionary: str,
    squares_x: int,
    squares_y: int,
    square_mm: float,
    marker_mm: float,
    first_id: int = 0,
    *,
    ids: Sequence[int] | str | None = None,
    legacy_pattern: bool = False,
    page: PageSpec = "A4",
    margin_mm: float = 10.0,
    quiet_zone_cells: float = 1.0,
) -> Sheet:
    """``cv2.aruco.CharucoBoard((squares_x, squares_y), square, marker, dictionary, ids)`` on one page
    (``setLegacyPattern(legacy_pattern)``): same squares, same marker ids in the same squares (row-major
    over the white squares), markers centred in their squares. The board frame is OpenCV's: origin at the
    chessboard's top-left corner, x right, y down the page. A white margin of ``quiet_zone_cells`` marker
    cells surrounds the board."""
    name = canonical_name(dictionary)
    sx, sy = require_int("squares_x", squares_x, 2), require_int("squares_y", squares_y, 2)
    sq = _positive("square_mm", square_mm)
    mk = _positive("marker_mm", marker_mm)
    if mk >= sq:
        raise InputError(f"marker_mm ({_fmt_mm(mk)}) must be smaller than square_mm ({_fmt_mm(sq)})")
    black = charuco_black_squares(sx, sy, legacy_pattern)
    white_rc = np.argwhere(~black)  # row-major, as OpenCV numbers the markers
    id_list = _board_ids(name, len(white_rc), first_id, ids)
    cells = get_dictionary(name).markerSize + 2
    qz = _quiet(quiet_zone_cells) * mk / cells
    title = (f"ChArUco {name} {sx}x{sy} squares {_fmt_mm(sq)} mm, markers {_fmt_mm(mk)} mm, "
             f"ids {id_list[0]}..{id_list[-1]}" + (", legacy pattern" if legacy_pattern else ""))
    (x0, y0), pw, ph, base = _board_sheet(page, margin_mm, sx * sq, sy * sq, qz, title,
                                          f"a {sx}x{sy} ChArUco board of {_fmt_mm(sq)} mm squares")
    rects = [Rect(x0 + c * sq, y0 + r * sq, sq, sq, "chessboard") for r, c in np.argwhere(black)]
    placed: list[PlacedMarker] = []
    off = (sq - mk) / 2
    for (r, c), mid in zip(white_rc, id_list):
        mx, my = x0 + c * sq + off, y0 + r * sq + off
        rects.extend(marker_rects(name, mid, mx, my, mk))
        placed.append(PlacedMarker(name, mid, (mx + mk / 2, my + mk / 2), mk))
    return Sheet(pw, ph, tuple(rects), base.lines, base.texts, tuple(placed), (x0, y0))


# ----- the cube ------------------------------------------------------------------------------------------
# The cross-shaped net, in face units on the page (column, row; row down), and the face each one folds
# onto. Folding keeps the printed side out: every face turns 90 degrees away from the viewer about its
# hinge with its parent, the centre face (+z) staying put.
#
#          [+y]
#     [-x] [+z] [+x]
#          [-y]
#          [-z]
_NET: dict[str, tuple[int, int, str | None]] = {
    "+z": (1, 1, None),
    "+y": (1, 0, "+z"),
    "-x": (0, 1, "+z"),
    "+x": (2, 1, "+z"),
    "-y": (1, 2, "+z"),
    "-z": (1, 3, "-y"),
}


def _rot90(axis: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation by +90 degrees about unit ``axis``: R v = (a.v) a + a x v."""
    a = axis / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.outer(a, a) + k


def _net_centre_m(face: str, cube_m: float) -> NDArray[np.float64]:
    """Face centre in the flat net frame: x right, y up the page, z out of the printed side, metres."""
    col, row, _ = _NET[face]
    return np.array([col * cube_m, -row * cube_m, 0.0])


def _fold(face: str, cube_m: float) -> NDArray[np.float64]:
    """4x4 taking flat-net coordinates of a point on ``face`` to its folded position (still in the net
    frame, the centre face fixed)."""
    parent = _NET[face][2]
    if parent is None:
        return np.eye(4)
    p_c, c_c = _net_centre_m(parent, cube_m), _net_centre_m(face, cube_m)
    u = (c_c - p_c) / cube_m  # in-page direction from the parent to this face
    hinge = (p_c + c_c) / 2
    rot = _rot90(np.cross([0.0, 0.0, 1.0], u))  # turns u into -z: away from the viewer
    fold = np.eye(4)
    fold[:3, :3] = rot
    fold[:3, 3] = hinge - rot @ hinge
    return _fold(parent, cube_m) @ fold


def cube_body(ids: Sequence[int], length_m: float, cube_m: float) -> dict[int, NDArray[np.float64]]:
    """``T_cube_marker`` (4x4, metres) of each of the six markers of :func:`cube_sheet`, keyed by id.

    ``ids`` are given in :data:`CUBE_FACES` order (+x, -x, +y, -y, +z, -z: the cube-frame axis each face's
    outward normal points along). Cube frame: origin at the cube centre; the +z face is the centre of the
    printed cross, +y above it, -x left, +x right, -y below and -z below that; x and y of the cube frame
    are right and up as the +z face is printed. Marker frame: origin at the marker centre (= face centre),
    x right and y up as printed, z out of the face. Raises :class:`InputError` unless there are six
    distinct ids and ``0 < length_m < cube_m``.
    """
    id_list = _cube_ids(ids)
    cube = _positive("cube_m", cube_m)
    length = _positive("length_m", length_m)
    if length >= cube:
        raise InputError(f"marker length {length} m does not fit on a {cube} m cube face")
    t_cube_net = np.eye(4)
    t_cube_net[:3, 3] = [-cube, cube, cube / 2]  # cube centre: c/2 behind the +z face, at (c, -c) in the net
    out: dict[int, NDArray[np.float64]] = {}
    for face, mid in zip(CUBE_FACES, id_list):
        t_net_marker = np.eye(4)
        t_net_marker[:3, 3] = _net_centre_m(face, cube)
        t = t_cube_net @ _fold(face, cube) @ t_net_marker
        t[:3, :3] = np.round(t[:3, :3])  # exact quarter turns; removes 1e-17 noise
        out[mid] = t
    return out


def _cube_ids(ids: Sequence[int] | str) -> list[int]:
    if isinstance(ids, str):
        ids = parse_ids(ids)
    id_list = [int(i) for i in ids]
    if len(id_list) != 6:
        raise InputError(f"a cube needs 6 marker ids (faces {', '.join(CUBE_FACES)}), got {len(id_list)}")
    _no_repeats(id_list)
    return id_list


def cube_sheet(
    dictionary: str,
    ids: Sequence[int] | str,
    length_mm: float,
    cube_mm: float,
    page: PageSpec = "A4",
    margin_mm: float = 10.0,
    quiet_zone_cells: float = 1.0,
) -> Sheet:
    """The cross-shaped net of a ``cube_mm`` cube with one ``length_mm`` marker centred on each face,
    solid cut outline and dashed fold lines; fold the printed side out. ``ids`` in :data:`CUBE_FACES`
    order; the poses of the folded markers are :func:`cube_body`. Raises :class:`InputError` when the
    marker and its quiet zone don't fit a face or the net doesn't fit the page."""
    name = canonical_name(dictionary)
    id_list = validate_ids(name, _cube_ids(ids))
    length = _positive("length_mm", length_mm)
    cube = _positive("cube_mm", cube_mm)
    cells = get_dictionary(name).markerSize + 2
    zone = length * (1 + 2 * _quiet(quiet_zone_cells) / cells)
    if zone > cube:
        raise InputError(f"a {_fmt_mm(length)} mm marker with its quiet zone needs {zone:.1f} mm but the cube face "
                         f"is {_fmt_mm(cube)} mm; use a smaller marker or a larger cube")
    margin = _non_negative("margin_mm", margin_mm)
    pw, ph = page_size_mm(page)
    title = f"cube {_fmt_mm(cube)} mm, {name} markers {_fmt_mm(length)} mm, ids {','.join(map(str, id_list))}"
    need_w, need_h = 3 * cube, 4 * cube + 2 * _LABEL_MM
    area_w, area_h = pw - 2 * margin, ph - 2 * margin - _FOOTER_MM
    if need_w > area_w or need_h > area_h:
        raise _too_small(f"the net of a {_fmt_mm(cube)} mm cube", need_w, need_h, (pw, ph), margin)
    x0 = margin + (area_w - need_w) / 2
    y0 = margin + (area_h - need_h) / 2
    rects: list[Rect] = []
    placed: list[PlacedMarker] = []
    texts: list[Text] = []
    lines: list[Line] = []
    occupied = {(col, row) for col, row, _ in _NET.values()}
    gap = (cube - length) / 2
    for face, mid in zip(CUBE_FACES, id_list):
        col, row, _ = _NET[face]
        fx, fy = x0 + col * cube, y0 + row * cube
        mx, my = fx + gap, fy + gap
        rects.extend(marker_rects(name, mid, mx, my, length))
        placed.append(PlacedMarker(name, mid, (fx + cube / 2, fy + cube / 2), length))
        room = (cube - zone) / 2  # white below the quiet zone, inside the face
        label = _fit_label(f"{face}  #{mid}", cube - 2.0)
        if label is not None and room >= 1.5:
            size = min(label.size_mm, 0.7 * room / _CAP_HEIGHT_EM)
            texts.append(Text(fx + cube / 2, fy + cube - (room - _CAP_HEIGHT_EM * size) / 2, label.text, size,
                              "middle"))
        # each edge: fold line if the neighbour across it is in the net, else cut line
        for (dc, dr), (ax, ay, bx, by) in (((0, -1), (0, 0, 1, 0)), ((0, 1), (0, 1, 1, 1)),
                                           ((-1, 0), (0, 0, 0, 1)), ((1, 0), (1, 0, 1, 1))):
            neighbour = (col + dc, row + dr) in occupied
            if neighbour and (dc, dr) in ((0, -1), (-1, 0)):
                continue  # shared edge: drawn once, by the face above / to the left
            seg = (fx + ax * cube, fy + ay * cube, fx + bx * cube, fy + by * cube)
            lines.append(Line(*seg, 0.25, 0.45, (2.0, 1.5)) if neighbour else Line(*seg, 0.25))
    texts.append(Text(x0 + need_w / 2, y0 + 4 * cube + 1.5 * _LABEL_MM, title,
                      min(_LABEL_MM, need_w * 1000 / text_width_mm(title, 1000.0)), "middle"))
    fl, ft = _footer(pw, ph, margin, "robosight cube net: cut the solid outline, fold the dashed lines "
                                     "printed side out; print at 100 % (actual size)")
    return Sheet(pw, ph, tuple(rects), tuple(lines + fl), tuple(texts + ft), tuple(placed))


# ----- writers -------------------------------------------------------------------------------------------
def _n(x: float) -> str:
    s = f"{x:.4f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def _xml(text: str) -> str:
    return _ascii(text).replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;").replace('"', "&quot;")


def to_svg(sheet: Sheet) -> str:
    """The sheet as an SVG document whose user unit is 1 mm (``width="210mm"`` ... ``viewBox="0 0 210
    297"``), so printing at 100 % gives exact sizes. One page; write one file per sheet."""
    w, h = _n(sheet.width_mm), _n(sheet.height_mm)
    out = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<svg xmlns="http://www.w3.org/2000/svg" version="1.1" width="{w}mm" height="{h}mm" '
        f'viewBox="0 0 {w} {h}">',
        f'<rect x="0" y="0" width="{w}" height="{h}" fill="#ffffff"/>',
        '<g fill="#000000" stroke="none" shape-rendering="crispEdges">',
    ]
    group: str | None = None
    for r in sheet.rects:
        if r.group != group:
            if group is not None:
                out.append("</g>")
            group = r.group
            out.append(f'<g id="{_xml(group)}">' if group else "<g>")
        out.append(f'<rect x="{_n(r.x_mm)}" y="{_n(r.y_mm)}" width="{_n(r.w_mm)}" height="{_n(r.h_mm)}"/>')
    if group is not None:
        out.append("</g>")
    out.append("</g>")
    out.append('<g fill="none" stroke-linecap="butt">')
    for ln in sheet.lines:
        level = int(round(255 * min(max(ln.gray, 0.0), 1.0)))
        dash = f' stroke-dasharray="{" ".join(_n(d) for d in ln.dash_mm)}"' if ln.dash_mm else ""
        out.append(f'<line x1="{_n(ln.x0_mm)}" y1="{_n(ln.y0_mm)}" x2="{_n(ln.x1_mm)}" y2="{_n(ln.y1_mm)}" '
                   f'stroke="#{level:02x}{level:02x}{level:02x}" stroke-width="{_n(ln.width_mm)}"{dash}/>')
    out.append("</g>")
    out.append('<g fill="#000000" font-family="Helvetica, Arial, sans-serif">')
    for t in sheet.texts:
        out.append(f'<text x="{_n(t.x_mm)}" y="{_n(t.y_mm)}" font-size="{_n(t.size_mm)}" '
                   f'text-anchor="{t.anchor}">{_xml(t.text)}</text>')
    out.append("</g>")
    out.append("</svg>")
    return "\n".join(out) + "\n"


def _pdf_string(text: str) -> str:
    return "(" + _ascii(text).replace("\\", "\\\\").replace("(", "\\(").replace(")", "\\)") + ")"


def _pdf_content(sheet: Sheet) -> bytes:
    k, page_h = PT_PER_MM, sheet.height_mm * PT_PER_MM
    ops: list[str] = ["0 g"]
    # y flips here: PDF user space has its origin at the bottom-left, y up
    ops.extend(f"{_n(r.x_mm * k)} {_n(page_h - (r.y_mm + r.h_mm) * k)} {_n(r.w_mm * k)} {_n(r.h_mm * k)} re"
               for r in sheet.rects)
    if sheet.rects:
        ops.append("f")
    for ln in sheet.lines:
        dash = " ".join(_n(d * k) for d in ln.dash_mm)
        ops.append(f"{_n(min(max(ln.gray, 0.0), 1.0))} G {_n(ln.width_mm * k)} w [{dash}] 0 d "
                   f"{_n(ln.x0_mm * k)} {_n(page_h - ln.y0_mm * k)} m {_n(ln.x1_mm * k)} {_n(page_h - ln.y1_mm * k)} l S")
    for t in sheet.texts:
        width = text_width_mm(t.text, t.size_mm)
        x = t.x_mm - {"start": 0.0, "middle": width / 2, "end": width}[t.anchor]
        ops.append(f"BT /F1 {_n(t.size_mm * k)} Tf {_n(x * k)} {_n(page_h - t.y_mm * k)} Td "
                   f"{_pdf_string(t.text)} Tj ET")
    return ("\n".join(ops) + "\n").encode("latin-1")


def to_pdf(sheets: Sheet | Sequence[Sheet]) -> bytes:
    """A vector PDF with one page per sheet: MediaBox = page size in points (mm * 72 / 25.4), black
    rectangles as ``re f``, text in the standard Helvetica font, Flate-compressed content streams, a
    classic cross-reference table. The catalog asks viewers not to scale when printing."""
    pages = [sheets] if isinstance(sheets, Sheet) else list(sheets)
    if not pages or not all(isinstance(s, Sheet) for s in pages):
        raise InputError("to_pdf needs one Sheet or a non-empty sequence of Sheets")
    n = len(pages)
    # object numbers: 1 catalog, 2 page tree, 3 font, then (page, content) per sheet
    page_nums = [4 + 2 * i for i in range(n)]
    objects: list[bytes] = [
        b"<< /Type /Catalog /Pages 2 0 R /ViewerPreferences << /PrintScaling /None >> >>",
        f"<< /Type /Pages /Kids [{' '.join(f'{p} 0 R' for p in page_nums)}] /Count {n} >>".encode(),
        b"<< /Type /Font /Subtype /Type1 /BaseFont /Helvetica /Encoding /WinAnsiEncoding >>",
    ]
    for s, pnum in zip(pages, page_nums):
        objects.append(f"<< /Type /Page /Parent 2 0 R /MediaBox [0 0 {_n(s.width_mm * PT_PER_MM)} "
                       f"{_n(s.height_mm * PT_PER_MM)}] /Resources << /Font << /F1 3 0 R >> >> "
                       f"/Contents {pnum + 1} 0 R >>".encode())
        data = zlib.compress(_pdf_content(s), 9)
        objects.append(f"<< /Length {len(data)} /Filter /FlateDecode >>\nstream\n".encode() + data
                       + b"\nendstream")
    out = bytearray(b"%PDF-1.6\n%\xe2\xe3\xcf\xd3\n")
    offsets: list[int] = []
    for i, body in enumerate(objects, start=1):
        offsets.append(len(out))
        out += f"{i} 0 obj\n".encode() + body + b"\nendobj\n"
    xref = len(out)
    out += f"xref\n0 {len(objects) + 1}\n0000000000 65535 f \n".encode()
    out += b"".join(f"{o:010d} 00000 n \n".encode() for o in offsets)
    out += f"trailer\n<< /Size {len(objects) + 1} /Root 1 0 R >>\nstartxref\n{xref}\n%%EOF\n".encode()
    return bytes(out)


def raster_size_px(sheet: Sheet, dpi: float) -> tuple[int, int]:
    """``(width_px, height_px)`` of the sheet at ``dpi``: ``round(mm / 25.4 * dpi)``."""
    d = _positive("dpi", dpi)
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
    if w * h > _MAX_PIXELS:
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
        text = _ascii(t.text)
        scale = _CAP_HEIGHT_EM * t.size_mm * s / ref_h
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


# ----- the one call the CLI makes ------------------------------------------------------------------------
_WRITERS = (".svg", ".pdf", ".png")


def generate(
    dictionary: str,
    ids: Sequence[int] | str | None,
    length_mm: float,
    out_path: str | Path,
    page: PageSpec = "A4",
    dpi: float = 300,
    layout: LayoutName = "sheet",
    *,
    margin_mm: float = 10.0,
    quiet_zone_cells: float = 1.0,
    cols: int | None = None,
    rows: int | None = None,
    separation_mm: float | None = None,
    square_mm: float | None = None,
    cube_mm: float | None = None,
    legacy_pattern: bool = False,
    overwrite: bool = False,
) -> list[Path]:
    """Build a layout and write it to ``out_path``; the suffix picks the writer (``.svg``, ``.pdf``,
    ``.png`` at ``dpi``). Returns the files written: one for PDF (all pages) or a single page; for a
    multi-page SVG or PNG one file per page, ``name-1.svg``, ``name-2.svg``...

    ``layout``: ``"sheet"`` (:func:`marker_sheet`, ``ids`` required), ``"grid"`` (:func:`grid_board_sheet`,
    needs ``cols``, ``rows``, ``separation_mm``; ``ids`` optional, default ``0..``), ``"charuco"``
    (:func:`charuco_board_sheet` with ``squares_x=cols``, ``squares_y=rows``, ``square_mm`` and
    ``marker_mm=length_mm``), ``"cube"`` (:func:`cube_sheet`, six ``ids``, ``cube_mm``). ``ids`` may be text
    for :func:`parse_ids`. Raises :class:`InputError` for any bad argument, before writing anything.
    """
    path = Path(out_path)
    suffix = path.suffix.lower()
    if suffix not in _WRITERS:
        raise InputError(f"unknown output type '{path.suffix or path.name}'; use a file name ending in "
                         f"{', '.join(_WRITERS)}")
    if suffix == ".png":
        _positive("dpi", dpi)

    def need(name: str, value: Any) -> Any:
        if value is None:
            raise InputError(f"layout '{layout}' needs {name}")
        return value

    sheets: list[Sheet]
    if layout == "sheet":
        sheets = marker_sheet(dictionary, need("ids", ids), length_mm, page, margin_mm, quiet_zone_cells)
    elif layout == "grid":
        sheets = [grid_board_sheet(dictionary, need("cols", cols), need("rows", rows), length_mm,
                                   need("separation_mm", separation_mm), ids=ids, page=page, margin_mm=margin_mm,
                                   quiet_zone_cells=quiet_zone_cells)]
    elif layout == "charuco":
        sheets = [charuco_board_sheet(dictionary, need("cols", cols), need("rows", rows),
                                      need("square_mm", square_mm), length_mm, ids=ids,
                                      legacy_pattern=legacy_pattern, page=page, margin_mm=margin_mm,
                                      quiet_zone_cells=quiet_zone_cells)]
    elif layout == "cube":
        sheets = [cube_sheet(dictionary, need("ids", ids), length_mm, need("cube_mm", cube_mm), page, margin_mm,
                             quiet_zone_cells)]
    else:
        raise InputError(f"unknown layout '{layout}'; use sheet, grid, charuco or cube")
    if suffix == ".png":
        for s in sheets:
            w, h = raster_size_px(s, dpi)
            if w * h > _MAX_PIXELS:
                raise InputError(f"{w} x {h} pixels at {dpi} dpi is too large; use a lower dpi")

    paths = [path] if suffix == ".pdf" or len(sheets) == 1 else [
        path.with_name(f"{path.stem}-{i}{path.suffix}") for i in range(1, len(sheets) + 1)]
    check_all_writable(paths, overwrite, make_parents=True)  # all of them before the first is written
    if suffix == ".pdf":
        atomic_write(path, to_pdf(sheets), overwrite)
        return [path]
    for s, p in zip(sheets, paths):
        atomic_write(p, to_svg(s) if suffix == ".svg" else to_png(s, dpi), overwrite)
    return paths
