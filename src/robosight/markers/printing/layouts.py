"""Layouts of markers and boards on pages (pure, no I/O): :func:`marker_sheet` (single markers,
as many pages as needed), :func:`grid_board_sheet` (OpenCV's GridBoard) and :func:`charuco_board_sheet`
(OpenCV's CharucoBoard). The cube net is :mod:`robosight.markers.printing.cube`."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from robosight.errors import MAX_BOARD_SIDE, InputError, require_int
from robosight.markers.dictionary import canonical_name, get_dictionary
from robosight.markers.printing.checks import (
    PageSpec,
    require_non_negative,
    require_positive,
    require_quiet_zone,
    validate_ids,
)
from robosight.markers.printing.metrics import fmt_mm
from robosight.markers.printing.parts import (
    CUT_EXT_MM,
    CUT_GAP_MM,
    FOOTER_MM,
    corner_marks,
    fit_label,
    footer,
    label_at,
    marker_rects,
    place_on_page,
)
from robosight.markers.printing.sheet import Line, PlacedMarker, Rect, Sheet, Text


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
    length = require_positive("length_mm", length_mm)
    margin = require_non_negative("margin_mm", margin_mm)
    q = require_quiet_zone(quiet_zone_cells)
    cells = get_dictionary(name).markerSize + 2
    zone = length * (1 + 2 * q / cells)  # quiet-zone square's side
    labels = [fit_label(f"{name} #{i}  {fmt_mm(length)} mm", zone - 1.0, f"#{i}") for i in id_list]
    label_band = max(CUT_EXT_MM, CUT_GAP_MM + 1.3 * max((t.size_mm for t in labels if t), default=0.0))
    slot_w = zone + 2 * CUT_EXT_MM
    slot_h = CUT_EXT_MM + zone + label_band
    pw, ph = place_on_page(f"a {fmt_mm(length)} mm marker with its quiet zone, cut marks and label",
                           slot_w, slot_h, page, margin, "a smaller marker")
    area_w, area_h = pw - 2 * margin, ph - 2 * margin - FOOTER_MM
    n_cols, n_rows = int(area_w // slot_w), int(area_h // slot_h)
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
            zx = x_start + c * slot_w + CUT_EXT_MM
            zy = margin + r * slot_h + CUT_EXT_MM
            mx, my = zx + (zone - length) / 2, zy + (zone - length) / 2
            rects.extend(marker_rects(name, mid, mx, my, length))
            lines.extend(corner_marks(zx, zy, zx + zone, zy + zone))
            label = labels[p * per_page + k]
            if label is not None:
                texts.extend(label_at(label, zx + zone / 2, zy + zone + CUT_GAP_MM + 1.0 * label.size_mm))
            placed.append(PlacedMarker(name, mid, (mx + length / 2, my + length / 2), length))
        fl, ft = footer(pw, ph, margin, f"robosight markers {name}, black square {fmt_mm(length)} mm, "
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
                 title: str, what: str, shrink: str) -> tuple[tuple[float, float], float, float, Sheet]:
    """Page with the board's zone centred in the printable area (the page upright, or turned where the
    board fits only that way): returns origin, page size and a sheet holding the crop marks, label and
    footer (rectangles to be added)."""
    margin = require_non_negative("margin_mm", margin_mm)
    label = fit_label(title, board_w + 2 * qz)
    need_w = board_w + 2 * qz + 2 * CUT_EXT_MM
    need_h = board_h + 2 * qz + 2 * CUT_EXT_MM + (1.5 * label.size_mm if label else 0.0)
    pw, ph = place_on_page(what, need_w, need_h, page, margin, shrink)
    area_w, area_h = pw - 2 * margin, ph - 2 * margin - FOOTER_MM
    x0 = margin + (area_w - need_w) / 2 + CUT_EXT_MM + qz
    y0 = margin + (area_h - need_h) / 2 + CUT_EXT_MM + qz
    lines = corner_marks(x0 - qz, y0 - qz, x0 + board_w + qz, y0 + board_h + qz)
    texts = label_at(label, x0 + board_w / 2, y0 + board_h + qz + CUT_GAP_MM + (label.size_mm if label else 0))
    fl, ft = footer(pw, ph, margin, f"robosight {title}, print at 100 % (actual size)")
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
    origin at the first marker's top-left corner, x right, y down the page, z into the paper. A named
    ``page`` is turned to landscape where the board fits only that way."""
    name = canonical_name(dictionary)
    nc, nr = require_int("cols", cols, 1, MAX_BOARD_SIDE), require_int("rows", rows, 1, MAX_BOARD_SIDE)
    length = require_positive("length_mm", length_mm)
    sep = require_positive("separation_mm", separation_mm)
    id_list = _board_ids(name, nc * nr, first_id, ids)
    cells = get_dictionary(name).markerSize + 2
    qz = require_quiet_zone(quiet_zone_cells) * length / cells
    bw, bh = nc * length + (nc - 1) * sep, nr * length + (nr - 1) * sep
    title = (f"GridBoard {name} {nc}x{nr}, markers {fmt_mm(length)} mm, separation {fmt_mm(sep)} mm, "
             f"ids {id_list[0]}..{id_list[-1]}")
    (x0, y0), pw, ph, base = _board_sheet(page, margin_mm, bw, bh, qz, title,
                                          f"a {nc}x{nr} grid board of {fmt_mm(length)} mm markers",
                                          "smaller markers, a smaller separation, fewer markers")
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
    cells surrounds the board. A named ``page`` is turned to landscape where the board fits only that way."""
    name = canonical_name(dictionary)
    sx, sy = (require_int("squares_x", squares_x, 2, MAX_BOARD_SIDE),
              require_int("squares_y", squares_y, 2, MAX_BOARD_SIDE))
    sq = require_positive("square_mm", square_mm)
    mk = require_positive("marker_mm", marker_mm)
    if mk >= sq:
        raise InputError(f"marker_mm ({fmt_mm(mk)}) must be smaller than square_mm ({fmt_mm(sq)})")
    black = charuco_black_squares(sx, sy, legacy_pattern)
    white_rc = np.argwhere(~black)  # row-major, as OpenCV numbers the markers
    id_list = _board_ids(name, len(white_rc), first_id, ids)
    cells = get_dictionary(name).markerSize + 2
    qz = require_quiet_zone(quiet_zone_cells) * mk / cells
    title = (f"ChArUco {name} {sx}x{sy} squares {fmt_mm(sq)} mm, markers {fmt_mm(mk)} mm, "
             f"ids {id_list[0]}..{id_list[-1]}" + (", legacy pattern" if legacy_pattern else ""))
    (x0, y0), pw, ph, base = _board_sheet(page, margin_mm, sx * sq, sy * sq, qz, title,
                                          f"a {sx}x{sy} ChArUco board of {fmt_mm(sq)} mm squares",
                                          "smaller squares, fewer squares")
    rects = [Rect(x0 + c * sq, y0 + r * sq, sq, sq, "chessboard") for r, c in np.argwhere(black)]
    placed: list[PlacedMarker] = []
    off = (sq - mk) / 2
    for (r, c), mid in zip(white_rc, id_list):
        mx, my = x0 + c * sq + off, y0 + r * sq + off
        rects.extend(marker_rects(name, mid, mx, my, mk))
        placed.append(PlacedMarker(name, mid, (mx + mk / 2, my + mk / 2), mk))
    return Sheet(pw, ph, tuple(rects), base.lines, base.texts, tuple(placed), (x0, y0))
