"""Sub-pixel marker corners from edge lines: each side of the quad is located along its normal at the
peak of the dark-to-bright image gradient, fitted as a straight line in the *undistorted* image, and
adjacent lines are intersected. OpenCV's unrefined corners sit about 0.5 px inside the true edges (its
contours run through the centres of the dark boundary pixels); this removes that bias and most noise.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.camera import CameraModel

_ALONG = np.linspace(0.12, 0.88, 16)  # sample positions along each side (away from the corners)
_ACROSS = np.linspace(-1.0, 1.0, 21)  # across the side, scaled by the half-window


def refine_corners_edges(
    gray: NDArray[Any],
    corners_px: NDArray[np.float64],
    cells_per_side: int,
    camera: CameraModel | None = None,
    iterations: int = 2,
    max_shift_px: float = 3.0,
    initial_offset_px: float = 0.5,
) -> NDArray[np.float64]:
    """Refine (N, 4, 2) marker corners (distorted pixels, TL, TR, BR, BL) in grey image ``gray``.

    ``cells_per_side``: marker bits plus the two border cells (8 for 6x6). With ``camera``, sides are
    fitted as straight lines after undistortion (exact for a lens with distortion); without, in raw
    pixels. The search window across each
    side is 0.4 cell (clipped to 0.75-3 px) so that it never reaches the next bit edge. A marker whose fit
    fails or moves a corner more than ``max_shift_px`` keeps its input corners.

    ``initial_offset_px`` first moves every side outwards by that much: OpenCV's contour corners sit
    ~0.5 px inside the true edges, and starting the search window centred on the edge removes the
    truncation bias of the gradient centroid in few iterations. Pass 0 for corners from other sources.
    """
    c = np.asarray(corners_px, dtype=np.float64).reshape(-1, 4, 2)
    if len(c) == 0:
        return c.copy()
    img = np.ascontiguousarray(gray)  # uint8: remap's 8-bit rounding is far below sensor noise
    out = c.copy()
    cur = _offset_sides(c, initial_offset_px) if initial_offset_px else c.copy()
    ok = np.ones(len(c), dtype=bool)
    for _ in range(iterations):
        new, valid = _one_pass(img, cur, camera, cells_per_side)
        ok &= valid
        cur = np.where(valid[:, None, None], new, cur)
    shift = np.linalg.norm(cur - c, axis=2).max(axis=1)
    ok &= shift <= max_shift_px
    out[ok] = cur[ok]
    return out


def _offset_sides(c: NDArray[np.float64], d: float) -> NDArray[np.float64]:
    """Move every side of each quad outwards by ``d`` px (corners move along the bisectors)."""
    e = np.roll(c, -1, axis=1) - c
    e /= np.maximum(np.linalg.norm(e, axis=2, keepdims=True), 1e-9)
    n_next = np.stack([e[..., 1], -e[..., 0]], axis=-1)  # outward normal of the side leaving corner k
    n_prev = np.roll(n_next, 1, axis=1)  # ... of the side arriving at corner k
    denom = 1.0 + (n_prev * n_next).sum(axis=-1, keepdims=True)
    return c + d * (n_prev + n_next) / np.maximum(denom, 1e-3)


def _one_pass(img, c, camera, cells_per_side):
    n = len(c)
    p0 = c
    p1 = np.roll(c, -1, axis=1)
    edge = p1 - p0
    length = np.linalg.norm(edge, axis=2, keepdims=True)
    e = edge / np.maximum(length, 1e-9)
    normal = np.stack([e[..., 1], -e[..., 0]], axis=-1)  # outward for TL,TR,BR,BL in image (y down)
    side = length[..., 0].mean(axis=1)
    half = np.clip(0.4 * side / cells_per_side, 0.75, 3.0)  # (N,)
    base = p0[:, :, None, :] + _ALONG[None, None, :, None] * edge[:, :, None, :]  # (N,4,A,2)
    off = half[:, None, None, None] * _ACROSS[None, None, None, :]  # (N,1,1,K)
    pts = base[..., None, :] + off[..., None] * normal[:, :, None, None, :]  # (N,4,A,K,2)
    # remap wants maps under 32767 in each dimension: one row per side, its samples along the columns.
    flat = pts.reshape(n * 4, -1, 2).astype(np.float32)
    vals = cv2.remap(img, flat[..., 0], flat[..., 1], cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REPLICATE).reshape(pts.shape[:-1]).astype(np.float32)
    d = np.diff(vals, axis=-1)  # derivative outward, (N,4,A,K-1)
    w = np.clip(d, 0.0, None)
    w = w * w
    mid = 0.5 * (off[..., 1:] + off[..., :-1])
    wsum = w.sum(axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        shift = (w * mid).sum(axis=-1) / wsum  # (N,4,A) along the normal
    contrast = vals[..., -1] - vals[..., 0]
    good = (wsum > 0) & (contrast > 10.0)
    edge_pts = base + np.nan_to_num(shift)[..., None] * normal[:, :, None, :]
    # Straight lines live in the undistorted image; fit there.
    if camera is not None:
        xy = camera.normalize_fast(edge_pts.reshape(-1, 2))
        ideal = (xy @ camera.K[:2, :2].T + camera.K[:2, 2]).reshape(edge_pts.shape)
    else:
        ideal = edge_pts
    wts = good.astype(np.float64) * np.nan_to_num(np.sqrt(wsum))
    wn = wts.sum(axis=-1, keepdims=True)
    valid = (good.sum(axis=-1) >= 5).all(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = (wts[..., None] * ideal).sum(axis=2) / wn  # (N,4,2)
    dx = ideal - mean[:, :, None, :]
    cov = np.einsum("nea,neai,neaj->neij", wts, dx, dx)
    cov = np.nan_to_num(cov)
    _, vecs = np.linalg.eigh(cov)
    direction = vecs[..., :, 1]  # principal direction (N,4,2)
    nrm = np.stack([-direction[..., 1], direction[..., 0]], axis=-1)
    dist = (nrm * mean).sum(axis=-1)  # line: nrm . x = dist
    # Corner k is the intersection of side k-1 (ending at k) and side k (starting at k).
    a1, b1 = np.roll(nrm, 1, axis=1), np.roll(dist, 1, axis=1)
    a2, b2 = nrm, dist
    det = a1[..., 0] * a2[..., 1] - a1[..., 1] * a2[..., 0]
    valid &= (np.abs(det) > 1e-3).all(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        x = (b1 * a2[..., 1] - b2 * a1[..., 1]) / det
        y = (a1[..., 0] * b2 - a2[..., 0] * b1) / det
    corners_ideal = np.stack([x, y], axis=-1)
    valid &= np.all(np.isfinite(corners_ideal), axis=(1, 2))
    out = c.copy()
    if valid.any() and camera is None:
        out[valid] = corners_ideal[valid]
    elif valid.any():
        ci = corners_ideal[valid].reshape(-1, 2)
        k = camera.K
        yn = (ci[:, 1] - k[1, 2]) / k[1, 1]
        xn = (ci[:, 0] - k[0, 2] - k[0, 1] * yn) / k[0, 0]
        out[valid] = camera.project(np.column_stack([xn, yn, np.ones(len(ci))])).reshape(-1, 4, 2)
    return out, valid
