"""Marker detection: OpenCV's ArUco detector, wrapped to return one vectorized container."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.camera import CameraModel
from robosight.errors import InputError
from robosight.markers.dictionary import get_dictionary
from robosight.markers.refine import refine_corners_edges

CornerRefinement = Literal["edges", "none", "subpix", "contour", "apriltag"]

_REFINE = {
    "edges": cv2.aruco.CORNER_REFINE_NONE,  # then robosight's edge-line fit (markers.refine)
    "none": cv2.aruco.CORNER_REFINE_NONE,
    "subpix": cv2.aruco.CORNER_REFINE_SUBPIX,
    "contour": cv2.aruco.CORNER_REFINE_CONTOUR,
    "apriltag": cv2.aruco.CORNER_REFINE_APRILTAG,
}


@dataclass(frozen=True)
class MarkerDetections:
    """N detected markers: ``ids`` (N,) int32 and ``corners`` (N, 4, 2) float64 distorted pixels,
    ordered top-left, top-right, bottom-right, bottom-left of the printed marker."""

    ids: NDArray[Any]  # (N,) int32 after construction
    corners: NDArray[Any]  # (N, 4, 2) float64 after construction

    def __post_init__(self) -> None:
        ids = np.asarray(self.ids, dtype=np.int32).reshape(-1)
        corners = np.asarray(self.corners, dtype=np.float64).reshape(-1, 4, 2)
        if len(ids) != len(corners):
            raise InputError(f"{len(ids)} ids but {len(corners)} corner quads")
        object.__setattr__(self, "ids", ids)
        object.__setattr__(self, "corners", corners)

    @classmethod
    def empty(cls) -> MarkerDetections:
        return cls(np.zeros(0, np.int32), np.zeros((0, 4, 2)))

    def __len__(self) -> int:
        return len(self.ids)

    def __getitem__(self, index: int | slice | NDArray) -> MarkerDetections:
        idx = np.atleast_1d(np.arange(len(self))[index])
        return MarkerDetections(self.ids[idx], self.corners[idx])

    @property
    def side_px(self) -> NDArray[np.float64]:
        """Mean side length of each quad in pixels, (N,)."""
        d = np.linalg.norm(self.corners - np.roll(self.corners, -1, axis=1), axis=2)
        return d.mean(axis=1)


class MarkerDetector:
    """Detects square fiducials of one dictionary in BGR or grey images.

    ``corner_refinement``: ``"edges"`` (default: OpenCV's candidates, then each side fitted as a sub-pixel
    line, see :mod:`robosight.markers.refine`), or one of OpenCV's own: ``"apriltag"`` (accurate, ~15x
    slower), ``"subpix"``, ``"contour"``, ``"none"`` (corners biased ~0.5 px inwards).
    Markers whose ID appears more than once in a frame are all kept.

    Detector parameters differ from OpenCV's defaults in two places, chosen on the demo scene (small,
    blurred markers): 8 pixels per cell when reading bits, and an error-correction rate of 0.8.
    """

    def __init__(self, dictionary: str = "6x6_250", corner_refinement: CornerRefinement = "edges") -> None:
        if corner_refinement not in _REFINE:
            raise InputError(
                f"unknown corner_refinement '{corner_refinement}' (valid: {', '.join(_REFINE)})"
            )
        self.dictionary = dictionary
        self.corner_refinement = corner_refinement
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = _REFINE[corner_refinement]
        params.perspectiveRemovePixelPerCell = 8
        params.errorCorrectionRate = 0.8
        self._cells = get_dictionary(dictionary).markerSize + 2
        self._detector = cv2.aruco.ArucoDetector(get_dictionary(dictionary), params)

    def __call__(self, image: NDArray[np.uint8], camera: CameraModel | None = None) -> MarkerDetections:
        """Detect markers in ``image``. ``camera`` (optional) lets the edge refinement undistort."""
        if image.ndim == 3:
            gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        elif image.ndim == 2:
            gray = image
        else:
            raise InputError(f"image must be (H, W) grey or (H, W, 3) BGR, got shape {image.shape}")
        corners, ids, _ = self._detector.detectMarkers(gray)
        if ids is None or len(ids) == 0:
            return MarkerDetections.empty()
        quads = np.stack([c.reshape(4, 2) for c in corners]).astype(np.float64)
        if self.corner_refinement == "edges":
            quads = refine_corners_edges(gray, quads, self._cells, camera)
        return MarkerDetections(ids.reshape(-1), quads)
