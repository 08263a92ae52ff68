"""Second-chance decoding of marker candidates OpenCV rejected.

OpenCV reads a candidate's bits through its unrefined corners, which sit ~0.5 px inside the marker; on
small (15-25 px), blurred markers that misplaces the cell samples enough to misread bits. Here each
rejected quad is first refined (:mod:`robosight.markers.refine`), then its cells are sampled at their
centres through the refined homography, thresholded between the black border and the white quiet zone
around it, and identified against the dictionary with OpenCV's own error correction.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.camera import CameraModel
from robosight.markers.refine import refine_corners_edges

# Sample offsets inside a cell (fractions of a cell), a 3x3 grid over the cell's central half.
_CELL_SAMPLES = np.array([0.25, 0.5, 0.75])


@lru_cache(maxsize=16)
def _cell_grid(cells: int) -> tuple[NDArray[np.float64], NDArray[np.float32]]:
    """Homogeneous sample points (3, P) in cell units for cells -1 .. ``cells``, and the unit square."""
    idx = np.arange(-1, cells + 1)
    s = (idx[:, None] + _CELL_SAMPLES[None, :]).ravel()
    gy, gx = np.meshgrid(s, s, indexing="ij")
    unit = np.stack([gx.ravel(), gy.ravel(), np.ones(gx.size)], axis=0)
    square = np.array([[0, 0], [cells, 0], [cells, cells], [0, cells]], np.float32)
    return unit, square


def square_to_quads(quads: NDArray[np.float64]) -> NDArray[np.float64]:
    """Homographies (M, 3, 3) taking the unit square's corners (0, 0), (1, 0), (1, 1), (0, 1) to each
    of the (M, 4, 2) quads' four corners (Heckbert's closed form; one vectorised step for all quads,
    where ``cv2.getPerspectiveTransform`` solves an 8x8 system per quad)."""
    q = np.asarray(quads, np.float64).reshape(-1, 4, 2)
    x, y = q[..., 0], q[..., 1]
    sx, sy = x[:, 0] - x[:, 1] + x[:, 2] - x[:, 3], y[:, 0] - y[:, 1] + y[:, 2] - y[:, 3]
    dx1, dx2, dy1, dy2 = x[:, 1] - x[:, 2], x[:, 3] - x[:, 2], y[:, 1] - y[:, 2], y[:, 3] - y[:, 2]
    den = dx1 * dy2 - dx2 * dy1
    den = np.where(np.abs(den) > 1e-12, den, 1e-12)  # a degenerate quad: a finite, useless answer
    g = (sx * dy2 - dx2 * sy) / den
    h = (dx1 * sy - sx * dy1) / den
    H = np.empty((len(q), 3, 3))
    H[:, 0, 0], H[:, 0, 1], H[:, 0, 2] = x[:, 1] - x[:, 0] + g * x[:, 1], x[:, 3] - x[:, 0] + h * x[:, 3], x[:, 0]
    H[:, 1, 0], H[:, 1, 1], H[:, 1, 2] = y[:, 1] - y[:, 0] + g * y[:, 1], y[:, 3] - y[:, 0] + h * y[:, 3], y[:, 0]
    H[:, 2, 0], H[:, 2, 1], H[:, 2, 2] = g, h, 1.0
    return H


def _cell_levels(gray: NDArray[Any], quads: NDArray[np.float64], cells: int) -> NDArray[np.float32]:
    """Mean grey level of every cell from -1 to ``cells`` (a ring of quiet zone around the marker) for
    each (M, 4, 2) quad, sampled through the quad's homography: (M, cells + 2, cells + 2)."""
    unit, _ = _cell_grid(cells)
    H = square_to_quads(quads) @ np.diag([1.0 / cells, 1.0 / cells, 1.0])  # cell units -> pixels
    p = H @ unit  # (M, 3, P)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = (p[:, 0] / p[:, 2]).astype(np.float32)
        v = (p[:, 1] / p[:, 2]).astype(np.float32)
    u, v = np.nan_to_num(u, nan=-1e4), np.nan_to_num(v, nan=-1e4)
    vals = cv2.remap(np.ascontiguousarray(gray), u, v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    n = cells + 2
    return vals.astype(np.float32).reshape(len(quads), n, 3, n, 3).mean(axis=(2, 4))


def _screen(levels: NDArray[np.float32], min_contrast: float, max_border_errors_rate: float):
    """Threshold between the white ring and the black border; which candidates look like a marker."""
    ring = np.concatenate([levels[:, 0, :], levels[:, -1, :], levels[:, 1:-1, 0], levels[:, 1:-1, -1]], axis=1)
    inner = levels[:, 1:-1, 1:-1]
    border = np.concatenate([inner[:, 0, :], inner[:, -1, :], inner[:, 1:-1, 0], inner[:, 1:-1, -1]], axis=1)
    white = np.median(ring, axis=1)
    black = np.median(border, axis=1)
    thr = 0.5 * (white + black)
    ok = (white - black >= min_contrast) & ((border > thr[:, None]).mean(axis=1) <= max_border_errors_rate)
    return ok, thr, inner


def screen_candidates(
    gray: NDArray[Any], quads: NDArray[np.float64], cells: int, white_range: tuple[float, float] = (0.0, 1.0)
) -> NDArray[np.bool_]:
    """Which (M, 4, 2) unrefined candidates show a dark border inside a bright ring (lenient) and a share
    of white bits inside that some code of the dictionary could have: ``white_range`` (see
    :func:`white_bit_range`) widened by half its distance to 0 and 1, so a few misread bits still pass.
    Plain dark squares (a chessboard's, a ChArUco board's) fail that test and are not refined."""
    if len(quads) == 0:
        return np.zeros(0, bool)
    levels = _cell_levels(gray, quads, cells)
    ok, thr, inner = _screen(levels, 10.0, 0.5)
    lo, hi = white_range
    white = (inner[:, 1:-1, 1:-1] > thr[:, None, None]).mean(axis=(1, 2))
    return ok & (white >= 0.5 * lo) & (white <= 1.0 - 0.5 * (1.0 - hi))


def count_marker_like(gray: NDArray[Any], quads: NDArray[np.float64]) -> int:
    """How many (M, 4, 2) candidates look like a square marker of *any* dictionary: a dark band just
    inside the edge, a bright ring just outside, and some white inside, sampled on a 12-cell grid (whose
    outer cell lies inside the border and whose ring inside the quiet zone of every dictionary). OpenCV
    often keeps the quiet zone's outline rather than the black square's, so each quad is also tried
    shrunk to 80 % (a 10-cell quiet-zone outline around an 8-cell marker) and to 67 % (a looser outline)."""
    if len(quads) == 0:
        return 0
    hit = np.zeros(len(quads), bool)
    centre = quads.mean(axis=1, keepdims=True)
    for scale in (1.0, 0.8, 0.67):
        ok, thr, inner = _screen(_cell_levels(gray, centre + scale * (quads - centre), 12), 10.0, 0.5)
        white = (inner[:, 1:-1, 1:-1] > thr[:, None, None]).mean(axis=(1, 2))
        hit |= ok & (white >= 0.05) & (white <= 0.95)
    return int(hit.sum())


@lru_cache(maxsize=32)
def _white_bit_range(dictionary_bytes: bytes, shape: tuple[int, ...], marker_size: int) -> tuple[float, float]:
    d = cv2.aruco.Dictionary(np.frombuffer(dictionary_bytes, np.uint8).reshape(shape), marker_size)
    white = [(cv2.aruco.generateImageMarker(d, i, marker_size + 2)[1:-1, 1:-1] > 127).mean()
             for i in range(shape[0])]
    return float(min(white)), float(max(white))


def white_bit_range(dictionary: cv2.aruco.Dictionary) -> tuple[float, float]:
    """The least and largest share of white data bits over every code of ``dictionary`` (every
    predefined dictionary lies within 0.125-0.875)."""
    b = np.ascontiguousarray(dictionary.bytesList)
    return _white_bit_range(b.tobytes(), b.shape, int(dictionary.markerSize))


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
    marker, for the candidates that decode.

    A lenient look through the unrefined corners first discards candidates with no dark border inside a
    bright ring (most of them: boxes and blobs of the background), so only plausible ones are refined.
    """
    quads = np.asarray(quads, np.float64).reshape(-1, 4, 2)
    if len(quads) == 0:
        return np.zeros(0, np.int32), np.zeros((0, 4, 2))
    cells = dictionary.markerSize + 2
    if refine:
        quads = quads[screen_candidates(gray, quads, cells, white_bit_range(dictionary))]
        if len(quads) == 0:
            return np.zeros(0, np.int32), np.zeros((0, 4, 2))
        quads = refine_corners_edges(gray, quads, cells, camera)
    ok, thr, inner = _screen(_cell_levels(gray, quads, cells), min_contrast, max_border_errors_rate)
    ids, out = [], []
    for k in np.flatnonzero(ok):
        data = (inner[k, 1:-1, 1:-1] > thr[k]).astype(np.uint8)
        found, marker_id, rotation = dictionary.identify(data, max_correction_rate)
        if found:
            ids.append(int(marker_id))
            out.append(np.roll(quads[k], rotation, axis=0))  # OpenCV's corner rotation after identify()
    if not ids:
        return np.zeros(0, np.int32), np.zeros((0, 4, 2))
    return np.array(ids, np.int32), np.stack(out)
