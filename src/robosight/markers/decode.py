"""Second-chance decoding of marker candidates OpenCV rejected.

OpenCV reads a candidate's bits through its unrefined corners, which sit ~0.5 px inside the marker; on
small (15-25 px), blurred markers that misplaces the cell samples enough to misread bits. Here each
rejected quad is first refined (:mod:`robosight.markers.refine`), then its cells are sampled at their
centres through the refined homography, thresholded between the black border and the white quiet zone
around it, and identified against the dictionary with OpenCV's own error correction.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.camera import CameraModel
from robosight.markers.refine import refine_corners_edges

# Sample offsets inside a cell (fractions of a cell), a 3x3 grid over the cell's central half.
_CELL_SAMPLES = np.array([0.25, 0.5, 0.75])


def decode_candidates(
    gray: NDArray[Any],
    quads: NDArray[np.float64],
    dictionary: cv2.aruco.Dictionary,
    camera: CameraModel | None = None,
    max_correction_rate: float = 0.6,
    refine: bool = True,
    max_border_errors_rate: float = 0.2,
    min_contrast: float = 20.0,
) -> tuple[NDArray[np.int32], NDArray[np.float64]]:
    """Decode (M, 4, 2) candidate quads (OpenCV contour corners; pass ``refine=False`` if they are already
    refined). Returns ids (K,) and refined corners (K, 4, 2) in TL, TR, BR, BL order of the printed
    marker, for the candidates that decode."""
    if len(quads) == 0:
        return np.zeros(0, np.int32), np.zeros((0, 4, 2))
    bits = dictionary.markerSize
    cells = bits + 2
    quads = np.asarray(quads, np.float64)
    refined = refine_corners_edges(gray, quads, cells, camera) if refine else quads
    # Cell-centre sample points for cells -1 .. cells (a ring of quiet zone around the marker).
    idx = np.arange(-1, cells + 1)
    s = (idx[:, None] + _CELL_SAMPLES[None, :]).ravel()  # (cells+2)*3 coordinates in cell units
    gy, gx = np.meshgrid(s, s, indexing="ij")
    unit = np.stack([gx.ravel(), gy.ravel(), np.ones(gx.size)], axis=0)  # homogeneous, cell units
    square = np.array([[0, 0], [cells, 0], [cells, cells], [0, cells]], np.float64)
    img = np.ascontiguousarray(gray)
    ids, out = [], []
    n = cells + 2
    for quad in refined:
        H = cv2.getPerspectiveTransform(square.astype(np.float32), quad.astype(np.float32)).astype(np.float64)
        p = H @ unit
        uv = (p[:2] / p[2]).astype(np.float32)
        vals = cv2.remap(img, uv[0].reshape(1, -1), uv[1].reshape(1, -1), cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_REPLICATE).astype(np.float32).reshape(n, 3, n, 3).mean(axis=(1, 3))
        ring = np.concatenate([vals[0, :], vals[-1, :], vals[1:-1, 0], vals[1:-1, -1]])
        inner = vals[1:-1, 1:-1]  # the marker: border + bits
        border = np.concatenate([inner[0, :], inner[-1, :], inner[1:-1, 0], inner[1:-1, -1]])
        white, black = float(np.median(ring)), float(np.median(border))
        if white - black < min_contrast:
            continue
        thr = 0.5 * (white + black)
        if np.mean(border > thr) > max_border_errors_rate:
            continue
        data = (inner[1:-1, 1:-1] > thr).astype(np.uint8)
        ok, marker_id, rotation = dictionary.identify(data, max_correction_rate)
        if not ok:
            continue
        # Same corner rotation as OpenCV's detector applies after identify().
        ids.append(int(marker_id))
        out.append(np.roll(quad, rotation, axis=0))
    if not ids:
        return np.zeros(0, np.int32), np.zeros((0, 4, 2))
    return np.array(ids, np.int32), np.stack(out)
