"""Building blocks of the layouts: a marker's black cells as rectangles, crop marks, labels fitted to a
width, the footer with its scale bar, and the error for a page that is too small."""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.errors import InputError
from robosight.markers.dictionary import get_dictionary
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


def too_small(what: str, need_w: float, need_h: float, page: tuple[float, float], margin: float) -> InputError:
    return InputError(
        f"{what} needs {need_w:.1f} x {need_h:.1f} mm but the page ({fmt_mm(page[0])} x {fmt_mm(page[1])} mm, "
        f"margin {fmt_mm(margin)} mm) leaves {page[0] - 2 * margin:.1f} x {page[1] - 2 * margin - FOOTER_MM:.1f} mm; "
        "use a smaller size, a smaller margin or a larger page"
    )
