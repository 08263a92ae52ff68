"""Calibration patterns: :class:`ChessboardPattern` and :class:`CharucoPattern` (board geometry, metres).

Board frames are OpenCV's: see the :mod:`robosight.calib.intrinsics` package docstring.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.errors import InputError, require_int


# ====================================================================================================
# Patterns
# ====================================================================================================
def _positive(name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a positive number (metres), got {value!r}") from None
    if not np.isfinite(v) or v <= 0:
        raise InputError(f"{name} must be a positive number (metres), got {value!r}")
    return v


@dataclass(frozen=True)
class ChessboardPattern:
    """A chessboard with ``cols`` x ``rows`` *inner* corners and squares ``square_m`` metres wide.

    ``sb=True`` detects with ``cv2.findChessboardCornersSB`` (sector-based, more accurate corners);
    otherwise ``cv2.findChessboardCorners`` refined by ``cv2.cornerSubPix`` in an 11x11 window.
    Raises :class:`InputError` on fewer than 2 corners per side or a non-positive square size.
    """

    cols: int
    rows: int
    square_m: float
    sb: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "cols", require_int("cols (inner corners per row)", self.cols, 2))
        object.__setattr__(self, "rows", require_int("rows (inner corners per column)", self.rows, 2))
        object.__setattr__(self, "square_m", _positive("square_m", self.square_m))

    @property
    def object_points(self) -> NDArray[np.float64]:
        """(cols*rows, 3) corners in the board frame, row-major as OpenCV returns them, metres."""
        g = np.mgrid[0 : self.cols, 0 : self.rows].T.reshape(-1, 2) * self.square_m
        return np.column_stack([g, np.zeros(len(g))])

    def describe(self) -> str:
        return f"chessboard {self.cols}x{self.rows} inner corners, square {self.square_m:g} m"


@dataclass(frozen=True)
class CharucoPattern:
    """A ChArUco board of ``squares_x`` x ``squares_y`` squares (``square_m``), markers ``marker_m`` wide
    from ``dictionary`` (any name :func:`robosight.markers.get_dictionary` knows). ``legacy_pattern``
    as ``cv2.aruco.CharucoBoard.setLegacyPattern``. Raises :class:`InputError` on bad sizes or an
    unknown dictionary."""

    squares_x: int
    squares_y: int
    square_m: float
    marker_m: float
    dictionary: str = "6x6_250"
    legacy_pattern: bool = False
    min_corners: int = 6

    def __post_init__(self) -> None:
        object.__setattr__(self, "squares_x", require_int("squares_x", self.squares_x, 2))
        object.__setattr__(self, "squares_y", require_int("squares_y", self.squares_y, 2))
        object.__setattr__(self, "square_m", _positive("square_m", self.square_m))
        object.__setattr__(self, "marker_m", _positive("marker_m", self.marker_m))
        if self.marker_m >= self.square_m:
            raise InputError(f"marker_m ({self.marker_m:g}) must be smaller than square_m ({self.square_m:g})")
        self.board()  # fails early on an unknown dictionary

    def board(self) -> cv2.aruco.CharucoBoard:
        from robosight.markers import get_dictionary

        if not isinstance(self.dictionary, str) or not self.dictionary:
            raise InputError(f"dictionary must be a dictionary name, got {self.dictionary!r}")
        try:
            d = get_dictionary(self.dictionary)
        except (KeyError, ValueError, cv2.error) as exc:
            if isinstance(exc, InputError):
                raise
            raise InputError(f"unknown marker dictionary '{self.dictionary}' (e.g. 6x6_250, 4x4_50)") from None
        try:
            b = cv2.aruco.CharucoBoard((self.squares_x, self.squares_y), self.square_m, self.marker_m, d)
        except cv2.error as exc:
            raise InputError(f"cannot build the ChArUco board: {' '.join(str(exc).split())}") from None
        b.setLegacyPattern(bool(self.legacy_pattern))
        return b

    def describe(self) -> str:
        return (f"ChArUco {self.squares_x}x{self.squares_y} squares, square {self.square_m:g} m, "
                f"marker {self.marker_m:g} m, {self.dictionary}")


Pattern = ChessboardPattern | CharucoPattern
