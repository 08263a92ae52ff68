"""Building blocks of the layouts: a marker's black cells as rectangles, crop marks, labels fitted to a
width, the footer with its scale bar, and the error for a page that is too small."""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.errors import InputError
from robosight.markers.dictionary import get_dictionary
from robosight.markers.printing.checks import PAGE_SIZES, PageSpec, page_orientations
from robosight.markers.printing.metrics import fmt_mm, text_width_mm
from robosight.markers.printing.sheet import LABEL_MM, Line, Rect, Text

CUT_GAP_MM = 1.0  # cut marks start this far outside the corner they mark, so they never touch the zone
_CUT_LEN_MM = 3.0
CUT_EXT_MM = CUT_GAP_MM + _CUT_LEN_MM
FOOTER_MM = 10.0  # footer band: one line of text and a scale bar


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


def corner_marks(x0: float, y0: float, x1: float, y1: float) -> list[Line]:
    """Crop marks: at each corner of the box, two short lines on the extensions of its edges, outside it."""
    lines: list[Line] = []
    for x, sx in ((x0, -1.0), (x1, 1.0)):
        for y, sy in ((y0, -1.0), (y1, 1.0)):
            lines.append(Line(x + sx * CUT_GAP_MM, y, x + sx * CUT_EXT_MM, y))
            lines.append(Line(x, y + sy * CUT_GAP_MM, x, y + sy * CUT_EXT_MM))
    return lines


def fit_label(text: str, width_mm: float, fallback: str | None = None) -> Text | None:
    """A label no wider than ``width_mm``, size <= LABEL_MM; the ``fallback`` text if ``text`` would get
    smaller than 1.5 mm; None if even that would be under 1 mm."""
    for t, floor in ((text, 1.5), (fallback, 1.0)):
        if t is None:
            continue
        size = min(LABEL_MM, width_mm * 1000.0 / max(1.0, text_width_mm(t, 1000.0)))
        if size >= floor:
            return Text(0.0, 0.0, t, size, "middle")
    return None


def label_at(label: Text | None, x: float, y: float) -> list[Text]:
    if label is None:
        return []
    return [Text(x, y, label.text, label.size_mm, label.anchor)]


def footer(page_w: float, page_h: float, margin: float, text: str) -> tuple[list[Line], list[Text]]:
    """Bottom band of the printable area: a description and a scale bar of a round length."""
    y_text = page_h - margin - FOOTER_MM + 3.5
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
        Text(x0 + bar + 2.0, y_bar + 0.8, f"{fmt_mm(bar)} mm: check with a ruler", 2.2),
    ]
    return lines, texts


def place_on_page(what: str, need_w: float, need_h: float, page: PageSpec, margin: float,
                  shrink: str) -> tuple[float, float]:
    """``(width_mm, height_mm)`` of the first of :func:`page_orientations` whose printable area (inside
    the margins, above the footer) holds ``need_w`` x ``need_h`` mm: upright if it fits, else turned.
    Raises :func:`too_small`'s error (``what`` needs ..., ``shrink`` says how to make it smaller)."""
    pages = page_orientations(page)
    for pw, ph in pages:
        if need_w <= pw - 2 * margin and need_h <= ph - 2 * margin - FOOTER_MM:
            return pw, ph
    raise too_small(what, need_w, need_h, pages, margin, shrink)


def _pages_that_fit(need_w: float, need_h: float, margin: float) -> list[str]:
    """Names of the named pages (smallest first) that hold the layout, upright or turned."""
    names = {"a3": "A3", "a4": "A4", "a5": "A5"}
    out = []
    for key, (w, h) in sorted(PAGE_SIZES.items(), key=lambda kv: kv[1][0] * kv[1][1]):
        if any(need_w <= pw - 2 * margin and need_h <= ph - 2 * margin - FOOTER_MM for pw, ph in ((w, h), (h, w))):
            out.append(names.get(key, key))
    return out


def _either(names: list[str]) -> str:
    return names[0] if len(names) == 1 else f"{', '.join(names[:-1])} or {names[-1]}"


def too_small(what: str, need_w: float, need_h: float, pages: list[tuple[float, float]], margin: float,
              shrink: str = "a smaller size") -> InputError:
    """The error for a layout of ``need_w`` x ``need_h`` mm that fits none of ``pages`` (the sizes
    tried, upright first): what it needs, what each page leaves, and what limits it -- the margin (then
    the largest margin that fits), the footer every page keeps, or the page itself -- with what to change."""
    pw, ph = pages[0]
    areas = [(w - 2 * margin, h - 2 * margin - FOOTER_MM) for w, h in pages]
    leaves = " and ".join(f"{aw:.1f} x {ah:.1f} mm{label}" for (aw, ah), label in
                          zip(areas, (" upright", " turned") if len(pages) > 1 else ("",)))
    head = (f"{what} needs {need_w:.1f} x {need_h:.1f} mm but the page ({fmt_mm(pw)} x {fmt_mm(ph)} mm, margin "
            f"{fmt_mm(margin)} mm, footer {FOOTER_MM:g} mm) leaves {leaves}")
    names = _pages_that_fit(need_w, need_h, margin)
    larger = "a larger page" + (f" (it fits {_either(names)})" if names else "")
    # The largest margin with which it would fit (negative: not even without a margin).
    best_margin = max(min((w - need_w) / 2, (h - FOOTER_MM - need_h) / 2) for w, h in pages)
    if best_margin >= 0:
        reason = f"it fits with a margin of at most {math.floor(best_margin * 10) / 10:g} mm"
        advice = f"use a smaller margin, {shrink} or {larger}"
    elif any(need_w <= w and need_h <= h for w, h in pages):
        reason = (f"even without a margin it does not fit above the {FOOTER_MM:g} mm footer (description and scale "
                  "bar) that every page keeps")
        advice = f"use {shrink} or {larger}"
    else:
        reason = "it is larger than the page itself"
        advice = f"use {shrink} or {larger}"
    return InputError(f"{head}: {reason}; {advice}")
