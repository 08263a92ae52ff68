"""The layout model of a printed page: a :class:`Sheet` of vector items in **millimetres**, origin at
the page's top-left corner, x to the right and y *down* the page (as SVG and OpenCV images count).
Layout functions build sheets (pure, no I/O); the writers turn a sheet into a file's content."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from robosight.errors import InputError
from robosight.markers.printing.checks import finite_positive

MM_PER_INCH = 25.4
PT_PER_MM = 72.0 / MM_PER_INCH

_LINE_MM = 0.2
LABEL_MM = 3.0  # label font size (em), shrunk when a label would be wider than its marker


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
    size_mm: float = LABEL_MM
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
        if not (finite_positive(self.width_mm) and finite_positive(self.height_mm)):
            raise InputError(f"page size must be positive millimetres, got {self.width_mm} x {self.height_mm}")
