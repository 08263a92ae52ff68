"""Calibration patterns: :class:`ChessboardPattern` here, and ChArUco boards as
:class:`robosight.markers.CharucoBoard` (board geometry, metres).

Board frames are OpenCV's: see the :mod:`robosight.calib.intrinsics` package docstring.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from robosight.errors import MAX_BOARD_SIDE, require_int, require_length_m
from robosight.markers.charuco import CharucoBoard


# ====================================================================================================
# Patterns
# ====================================================================================================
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
        object.__setattr__(self, "cols", require_int("cols (inner corners per row)", self.cols, 2, MAX_BOARD_SIDE))
        object.__setattr__(self, "rows", require_int("rows (inner corners per column)", self.rows, 2, MAX_BOARD_SIDE))
        object.__setattr__(self, "square_m", require_length_m("square_m", self.square_m))

    @property
    def object_points(self) -> NDArray[np.float64]:
        """(cols*rows, 3) corners in the board frame, row-major as OpenCV returns them, metres."""
        g = np.mgrid[0 : self.cols, 0 : self.rows].T.reshape(-1, 2) * self.square_m
        return np.column_stack([g, np.zeros(len(g))])

    def describe(self) -> str:
        return f"chessboard {self.cols}x{self.rows} inner corners, square {self.square_m:g} m"


Pattern = ChessboardPattern | CharucoBoard
"""What a view is searched for: a chessboard, or a ChArUco board (the one description,
:class:`robosight.markers.CharucoBoard`)."""
