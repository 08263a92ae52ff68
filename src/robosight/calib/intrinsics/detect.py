"""Finding the pattern: :func:`detect_pattern` in one image, :func:`detect_views` in many, each found view
an :class:`Observation` (object points in the board frame, metres; image points, pixels)."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.calib.intrinsics.patterns import (
    ChessboardPattern,
    Pattern,
)
from robosight.calib.intrinsics.views import to_gray
from robosight.errors import InputError
from robosight.markers.charuco import CharucoBoard, detect_charuco

#: The fewest ChArUco corners a calibration view needs (a pose needs 4; a view that few adds little).
CHARUCO_MIN_CORNERS = 6

_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.001)


@dataclass(frozen=True)
class Observation:
    """One view in which the pattern was found.

    ``object_points`` (N, 3) board frame, metres; ``image_points`` (N, 2) pixels; ``ids`` (N,) ChArUco
    corner ids (None for a chessboard); ``image_size`` (width, height); ``sharpness`` the variance of the
    Laplacian inside the corners' bounding box (grey levels^2)."""

    name: str
    object_points: NDArray[np.float64]
    image_points: NDArray[np.float64]
    image_size: tuple[int, int]
    ids: NDArray[np.int32] | None = None
    sharpness: float = float("nan")

    @property
    def n_points(self) -> int:
        return len(self.image_points)


def _sharpness(gray: NDArray[np.uint8], uv: NDArray[np.float64]) -> float:
    h, w = gray.shape
    u0, v0 = np.floor(uv.min(axis=0)).astype(int) - 3
    u1, v1 = np.ceil(uv.max(axis=0)).astype(int) + 4
    u0, v0, u1, v1 = max(u0, 0), max(v0, 0), min(u1, w), min(v1, h)
    if u1 - u0 < 3 or v1 - v0 < 3:
        return 0.0
    return float(cv2.Laplacian(gray[v0:v1, u0:u1], cv2.CV_64F).var())


def detect_pattern(
    image: NDArray, pattern: Pattern, name: str = "image", min_corners: int = CHARUCO_MIN_CORNERS
) -> Observation | None:
    """Find ``pattern`` in ``image`` (grey or BGR); None if it is not found (ChArUco, found by
    :func:`robosight.markers.detect_charuco` without a camera: fewer than ``min_corners`` corners, or
    all on one line)."""
    gray = to_gray(image)
    h, w = gray.shape
    if isinstance(pattern, ChessboardPattern):
        size = (pattern.cols, pattern.rows)
        if pattern.sb:
            ok, corners = cv2.findChessboardCornersSB(  # type: ignore[call-overload]
                gray, size, cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY
            )
        else:
            ok, corners = cv2.findChessboardCorners(  # type: ignore[call-overload]
                gray, size, cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
            )
            if ok:
                corners = cv2.cornerSubPix(gray, corners, (11, 11), (-1, -1), _SUBPIX_CRITERIA)
        if not ok or corners is None:
            return None
        uv = np.asarray(corners, dtype=np.float64).reshape(-1, 2)
        return Observation(name, pattern.object_points, uv, (w, h), None, _sharpness(gray, uv))
    if isinstance(pattern, CharucoBoard):
        det = detect_charuco(gray, pattern)
        if not det.usable(min_corners):
            return None
        return Observation(name, det.object_points, det.corners, (w, h), det.ids, _sharpness(gray, det.corners))
    raise InputError(f"unknown pattern type {type(pattern).__name__}")


def detect_views(
    views: Iterable[tuple[str, NDArray]], pattern: Pattern
) -> tuple[list[Observation], list[tuple[str, bool, str]]]:
    """Detect ``pattern`` in every ``(name, image)``; returns the observations and a log of
    ``(name, found, reason)`` for every view. Views whose size differs from the first view's raise
    :class:`InputError` (one calibration is one camera at one resolution)."""
    observations: list[Observation] = []
    log: list[tuple[str, bool, str]] = []
    size: tuple[int, int] | None = None
    first = ""
    for name, image in views:
        h, w = np.asarray(image).shape[:2]
        if size is None:
            size, first = (w, h), name
        elif (w, h) != size:
            raise InputError(f"{name} is {w}x{h} pixels but {first} is {size[0]}x{size[1]}; "
                             "calibrate one resolution at a time")
        obs = detect_pattern(image, pattern, name)
        if obs is None:
            log.append((name, False, "pattern not found"))
        else:
            observations.append(obs)
            log.append((name, True, f"{obs.n_points} corners"))
    return observations, log
