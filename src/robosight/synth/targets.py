"""Planar targets the renderer can place in a scene: markers now, boards and textures later.

A target's frame follows the marker convention of :mod:`robosight.geometry`: origin at the centre of the
texture, x to the right and y up as printed, z out of the printed face. Texture row 0 is the top edge
(+y), column 0 the left edge (-x).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.errors import InputError
from robosight.markers.dictionary import get_dictionary

#: Printed-paper grey levels: ink is not pure black, paper not pure white.
INK_LEVEL = 25
PAPER_LEVEL = 230


@dataclass(frozen=True)
class PlanarTarget:
    """A flat textured rectangle ``width_m`` x ``height_m`` with named ground-truth keypoints.

    ``texture``: (Ht, Wt) ``uint8`` grey, covering the whole rectangle. ``keypoints_m``: (K, 3) points in
    the target frame (z = 0) whose pixel positions the renderer reports exactly (e.g. marker corners).
    """

    name: str
    texture: NDArray[Any]  # (Ht, Wt) uint8, checked at construction
    width_m: float
    height_m: float
    keypoints_m: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    marker_id: int | None = None
    marker_length_m: float | None = None

    def __post_init__(self) -> None:
        tex = np.asarray(self.texture)
        if tex.ndim != 2 or tex.dtype != np.uint8 or min(tex.shape) < 1:
            raise InputError(f"target texture must be a 2-D uint8 grey image, got {tex.dtype} {tex.shape}")
        if not (self.width_m > 0 and self.height_m > 0):
            raise InputError("target width_m and height_m must be positive (metres)")
        kp = np.asarray(self.keypoints_m, dtype=np.float64).reshape(-1, 3)
        object.__setattr__(self, "keypoints_m", kp)

    def outline_m(self, points_per_edge: int = 8) -> NDArray[np.float64]:
        """Points along the rectangle's border in the target frame, (4 * points_per_edge, 3)."""
        w, h = self.width_m / 2, self.height_m / 2
        s = np.linspace(-1.0, 1.0, points_per_edge, endpoint=False)
        top = np.column_stack([s * w, np.full_like(s, h)])
        right = np.column_stack([np.full_like(s, w), -s * h])
        bottom = np.column_stack([-s * w, np.full_like(s, -h)])
        left = np.column_stack([np.full_like(s, -w), s * h])
        xy = np.vstack([top, right, bottom, left])
        return np.column_stack([xy, np.zeros(len(xy))])


def marker_corners_m(marker_length_m: float) -> NDArray[np.float64]:
    """The 4 outer corners of a marker's black square in its own frame, OpenCV order (TL, TR, BR, BL)."""
    h = marker_length_m / 2
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


def marker_target(
    dictionary: str,
    marker_id: int,
    marker_length_m: float,
    quiet_zone_cells: float = 1.0,
    texels_per_cell: int = 16,
) -> PlanarTarget:
    """A printed marker: ``marker_length_m`` is the side of the black square (OpenCV's meaning),
    surrounded by a white quiet zone ``quiet_zone_cells`` cells wide. Keypoints are its 4 corners."""
    if not marker_length_m > 0:
        raise InputError("marker_length_m must be positive (metres)")
    d = get_dictionary(dictionary)
    cells = d.markerSize + 2
    if not 0 <= marker_id < d.bytesList.shape[0]:
        raise InputError(f"marker id {marker_id} is not in dictionary {dictionary}")
    img = cv2.aruco.generateImageMarker(d, marker_id, cells)  # one pixel per cell, exact
    q = int(round(quiet_zone_cells * texels_per_cell))
    tex = cv2.resize(img, (cells * texels_per_cell,) * 2, interpolation=cv2.INTER_NEAREST)
    tex = cv2.copyMakeBorder(tex, q, q, q, q, cv2.BORDER_CONSTANT, value=255)
    tex = np.where(tex > 127, PAPER_LEVEL, INK_LEVEL).astype(np.uint8)
    side_m = marker_length_m * tex.shape[0] / (cells * texels_per_cell)
    return PlanarTarget(
        name=f"marker_{marker_id}",
        texture=tex,
        width_m=side_m,
        height_m=side_m,
        keypoints_m=marker_corners_m(marker_length_m),
        marker_id=marker_id,
        marker_length_m=marker_length_m,
    )


def chessboard_target(
    cols: int, rows: int, square_m: float, texels_per_square: int = 32, margin_squares: float = 0.5
) -> PlanarTarget:
    """A chessboard of ``cols`` x ``rows`` squares; keypoints are the (cols-1)(rows-1) inner corners,
    row-major from the top-left, as OpenCV's findChessboardCorners orders them for a frontal view."""
    sq = texels_per_square
    pattern = (np.add.outer(np.arange(rows), np.arange(cols)) % 2 == 0)
    tex = np.kron(pattern, np.ones((sq, sq), dtype=bool))
    tex = np.where(tex, INK_LEVEL, PAPER_LEVEL).astype(np.uint8)
    m = int(round(margin_squares * sq))
    tex = cv2.copyMakeBorder(tex, m, m, m, m, cv2.BORDER_CONSTANT, value=PAPER_LEVEL)
    w_m = square_m * tex.shape[1] / sq
    h_m = square_m * tex.shape[0] / sq
    xs = (np.arange(1, cols) - cols / 2) * square_m
    ys = (rows / 2 - np.arange(1, rows)) * square_m
    gx, gy = np.meshgrid(xs, ys)
    kp = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
    return PlanarTarget(f"chessboard_{cols}x{rows}", tex, w_m, h_m, kp)


def flat_target(name: str, width_m: float, height_m: float, level: int = 128, seed: int = 0,
                texture_px: int = 64) -> PlanarTarget:
    """A plain, slightly mottled grey card (an occluder or a distractor)."""
    rng = np.random.default_rng(seed)
    noise = cv2.GaussianBlur(rng.normal(0.0, 25.0, (texture_px, texture_px)), (0, 0), 3)
    tex = np.clip(level + noise, 0, 255).astype(np.uint8)
    return PlanarTarget(name, tex, width_m, height_m)
