"""ChArUco boards: the one description (:class:`CharucoBoard`) and the one detector
(:func:`detect_charuco`), used by the board pose (:func:`~robosight.markers.solve_charuco_pose`),
intrinsic calibration and hand-eye calibration alike.

Board frame: OpenCV's (``board.getChessboardCorners()``): origin at the chessboard's top-left outer corner,
x to the right, y down as printed, z into the board; metres. Pixels are the library's (OpenCV's):
``(0, 0)`` is the centre of the top-left pixel.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, cast

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.camera import CameraModel
from robosight.checks import as_gray
from robosight.errors import MAX_BOARD_SIDE, InputError, require_int, require_length_m
from robosight.markers.dictionary import get_dictionary

#: The fewest chessboard corners from which a board pose (or a calibration view) is computed.
MIN_CHARUCO_CORNERS = 4


@dataclass(frozen=True)
class CharucoBoard:
    """A ChArUco board: ``squares_x`` x ``squares_y`` chessboard squares ``square_length_m`` wide, with
    markers ``marker_length_m`` wide (the black square, OpenCV's meaning) from ``dictionary`` (any name
    :func:`~robosight.markers.get_dictionary` knows) in the white squares, ids ``0..`` row-major, as
    ``cv2.aruco.CharucoBoard``. ``legacy_pattern`` as ``CharucoBoard.setLegacyPattern`` (boards printed
    before OpenCV 4.6 with an even row count).

    Raises :class:`InputError` on fewer than 2 squares per side, a non-positive size, a marker not
    smaller than its square, or an unknown dictionary. Files describe it with :meth:`from_mapping`.
    """

    squares_x: int
    squares_y: int
    square_length_m: float
    marker_length_m: float
    dictionary: str = "6x6_250"
    legacy_pattern: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "squares_x", require_int("squares_x", self.squares_x, 2, MAX_BOARD_SIDE))
        object.__setattr__(self, "squares_y", require_int("squares_y", self.squares_y, 2, MAX_BOARD_SIDE))
        object.__setattr__(self, "square_length_m", require_length_m("square_length_m", self.square_length_m))
        object.__setattr__(self, "marker_length_m", require_length_m("marker_length_m", self.marker_length_m))
        object.__setattr__(self, "legacy_pattern", bool(self.legacy_pattern))
        if self.marker_length_m >= self.square_length_m:
            raise InputError(f"marker_length_m ({self.marker_length_m:g} m) must be smaller than "
                             f"square_length_m ({self.square_length_m:g} m)")
        self.opencv()  # fails early on an unknown dictionary

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any]) -> CharucoBoard:
        """The board a YAML/JSON mapping describes: ``{type: charuco, squares: [x, y], square_length_m,
        marker_length_m, dictionary, legacy_pattern}``. The older spellings ``squares_x``/``squares_y``,
        ``square_m`` and ``marker_m`` are read too. ``type``, when present, must be ``charuco``;
        ``dictionary`` is required. :class:`InputError` naming what is missing or wrong."""
        if not isinstance(data, Mapping):
            raise InputError(f"a ChArUco board is a mapping, got {type(data).__name__}")
        kind = data.get("type", "charuco")
        if kind != "charuco":
            raise InputError(f"a ChArUco board has type: charuco, got type: {kind!r}")
        shape = ("{type: charuco, squares: [squares_x, squares_y], square_length_m, marker_length_m, "
                 "dictionary}")

        def pick(*names: str) -> Any:
            for n in names:
                if n in data:
                    return data[n]
            raise InputError(f"a ChArUco board needs {names[0]}: {shape}")

        if "squares" in data:
            squares = data["squares"]
            if isinstance(squares, (str, bytes)) or not hasattr(squares, "__len__") or len(squares) != 2:
                raise InputError(f"ChArUco squares must be [squares_x, squares_y], got {squares!r}")
            sx, sy = squares
        else:
            sx, sy = pick("squares_x"), pick("squares_y")
        return cls(sx, sy, pick("square_length_m", "square_m"), pick("marker_length_m", "marker_m"),
                   pick("dictionary"), bool(data.get("legacy_pattern", False)))

    def to_mapping(self) -> dict[str, Any]:
        """The mapping :meth:`from_mapping` reads back (current spellings)."""
        return {"type": "charuco", "squares": [self.squares_x, self.squares_y],
                "square_length_m": self.square_length_m, "marker_length_m": self.marker_length_m,
                "dictionary": self.dictionary, "legacy_pattern": self.legacy_pattern}

    def opencv(self) -> cv2.aruco.CharucoBoard:
        """The ``cv2.aruco.CharucoBoard`` (one shared instance per description: do not modify it)."""
        return _opencv_board(self)

    @property
    def object_points(self) -> NDArray[np.float64]:
        """((squares_x-1)*(squares_y-1), 3) chessboard corners in the board frame, metres, by corner id."""
        return np.asarray(self.opencv().getChessboardCorners(), dtype=np.float64)

    def describe(self) -> str:
        return (f"ChArUco {self.squares_x}x{self.squares_y} squares, square {self.square_length_m:g} m, "
                f"marker {self.marker_length_m:g} m, {self.dictionary}")


@functools.lru_cache(maxsize=16)
def _opencv_board(spec: CharucoBoard) -> cv2.aruco.CharucoBoard:
    if not isinstance(spec.dictionary, str) or not spec.dictionary:
        raise InputError(f"dictionary must be a dictionary name, got {spec.dictionary!r}")
    try:
        d = get_dictionary(spec.dictionary)
    except (KeyError, ValueError, cv2.error) as exc:
        if isinstance(exc, InputError):
            raise
        raise InputError(f"unknown marker dictionary '{spec.dictionary}' (e.g. 6x6_250, 4x4_50)") from None
    try:
        b = cv2.aruco.CharucoBoard((spec.squares_x, spec.squares_y), spec.square_length_m, spec.marker_length_m, d)
    except cv2.error as exc:
        raise InputError(f"cannot build the ChArUco board: {' '.join(str(exc).split())}") from None
    b.setLegacyPattern(bool(spec.legacy_pattern))
    return b


@dataclass(frozen=True, eq=False)
class CharucoDetection:
    """What :func:`detect_charuco` found in one image.

    * ``ids`` (N,) int32: chessboard corner ids (OpenCV's, row-major over the inner corners);
    * ``corners`` (N, 2) float64: their pixels; ``object_points`` (N, 3) float64: the same corners in the
      board frame, metres;
    * ``marker_ids`` (M,) int32 and ``marker_corners`` (M, 4, 2) float64: the board's markers seen (ids not
      on the board are dropped), corners TL, TR, BR, BL in pixels;
    * ``collinear``: True when the corners lie on one line (or there are fewer than 3): no pose, no view;
    * ``image_size``: (width, height) pixels.
    """

    ids: NDArray[np.int32]
    corners: NDArray[np.float64]
    object_points: NDArray[np.float64]
    marker_ids: NDArray[np.int32]
    marker_corners: NDArray[np.float64]
    collinear: bool
    image_size: tuple[int, int]

    @property
    def n_corners(self) -> int:
        return len(self.ids)

    def usable(self, min_corners: int = MIN_CHARUCO_CORNERS) -> bool:
        """At least ``max(min_corners, 4)`` corners, not all on one line."""
        return self.n_corners >= max(int(min_corners), MIN_CHARUCO_CORNERS) and not self.collinear


def detect_charuco(
    image: NDArray[Any], board: CharucoBoard | cv2.aruco.CharucoBoard, camera: CameraModel | None = None
) -> CharucoDetection:
    """Detect ``board`` in ``image`` (uint8 grey, BGR or BGRA) with ``cv2.aruco.CharucoDetector``: the
    markers, then the chessboard corners interpolated between them, by the ``camera``'s K and
    distortion when a pinhole ``camera`` is given, by local homographies otherwise (no camera, or a
    fisheye one). Always returns a :class:`CharucoDetection` (empty when nothing is seen); check
    :meth:`CharucoDetection.usable` before using it. :class:`InputError` on an image of another dtype
    or shape."""
    gray = as_gray(image)
    cv_board = board.opencv() if isinstance(board, CharucoBoard) else board
    if not isinstance(cv_board, cv2.aruco.CharucoBoard):
        raise InputError(f"board must be a CharucoBoard, got {type(board).__name__}")
    params = cv2.aruco.CharucoParameters()
    if camera is not None and camera.model == "pinhole":
        params.cameraMatrix = camera.K
        params.distCoeffs = camera.dist if camera.dist.size else np.zeros(4)
    ch_corners, ch_ids, m_corners, m_ids = cv2.aruco.CharucoDetector(cv_board, params).detectBoard(gray)
    ids = np.zeros(0, np.int32) if ch_ids is None else np.asarray(ch_ids, dtype=np.int32).reshape(-1)
    uv = (np.zeros((0, 2)) if ch_corners is None or len(ids) == 0
          else np.asarray(ch_corners, dtype=np.float64).reshape(-1, 2))
    obj = np.asarray(cv_board.getChessboardCorners(), dtype=np.float64)[cast(NDArray[np.intp], ids)]
    collinear = len(ids) < 3 or bool(cv_board.checkCharucoCornersCollinear(ids))
    if m_ids is None or len(m_ids) == 0:
        mids, mcorners = np.zeros(0, np.int32), np.zeros((0, 4, 2))
    else:
        mids = np.asarray(m_ids, dtype=np.int32).reshape(-1)
        mcorners = np.asarray(m_corners, dtype=np.float64).reshape(-1, 4, 2)
        on_board = np.isin(mids, np.asarray(cv_board.getIds()).reshape(-1))
        mids, mcorners = mids[on_board], mcorners[on_board]
    h, w = gray.shape
    return CharucoDetection(ids, uv, obj, mids, mcorners, collinear, (w, h))
