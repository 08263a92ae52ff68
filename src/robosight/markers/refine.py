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
    edge = c[:, [1, 2, 3, 0]] - c  # side k runs from corner k to corner k+1
    length = np.sqrt((edge * edge).sum(axis=-1))  # (N,4)
    inv = 1.0 / np.maximum(length, 1e-9)
    nx, ny = edge[..., 1] * inv, -edge[..., 0] * inv  # outward normal for TL,TR,BR,BL (y down)
    half = np.clip(0.4 * length.mean(axis=1) / cells_per_side, 0.75, 3.0)  # (N,)
    bx = c[:, :, 0, None] + _ALONG * edge[:, :, 0, None]  # (N,4,A)
    by = c[:, :, 1, None] + _ALONG * edge[:, :, 1, None]
    off = half[:, None, None, None] * _ACROSS  # (N,1,1,K)
    mx = (bx[..., None] + off * nx[:, :, None, None]).astype(np.float32)  # (N,4,A,K)
    my = (by[..., None] + off * ny[:, :, None, None]).astype(np.float32)
    # remap wants maps under 32767 in each dimension: one row per side, its samples along the columns.
    vals = cv2.remap(img, mx.reshape(n * 4, -1), my.reshape(n * 4, -1), cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REPLICATE).reshape(mx.shape).astype(np.float32)
    d = np.diff(vals, axis=-1)  # derivative outward, (N,4,A,K-1)
    w = np.maximum(d, 0.0)
    w *= w
    wsum = w.sum(axis=-1)
    good = (wsum > 0) & (vals[..., -1] - vals[..., 0] > 10.0)
    mid = 0.5 * (off[..., 1:] + off[..., :-1])
    shift = np.where(good, (w * mid).sum(axis=-1) / np.where(good, wsum, 1.0), 0.0)  # (N,4,A)
    ex = bx + shift * nx[..., None]
    ey = by + shift * ny[..., None]
    # Straight lines live in the undistorted image; fit there.
    if camera is not None:
        xy = camera.normalize_fast(np.column_stack([ex.ravel(), ey.ravel()]))
        k = camera.K
        ex = (k[0, 0] * xy[:, 0] + k[0, 1] * xy[:, 1] + k[0, 2]).reshape(bx.shape)
        ey = (k[1, 1] * xy[:, 1] + k[1, 2]).reshape(bx.shape)
    wts = np.where(good, np.sqrt(np.where(good, wsum, 0.0)), 0.0)
    wn = wts.sum(axis=-1)
    valid = (good.sum(axis=-1) >= 5).all(axis=1)
    wn_safe = np.where(wn > 0, wn, 1.0)
    mxl = (wts * ex).sum(axis=-1) / wn_safe  # weighted centroid of each side's edge points (N,4)
    myl = (wts * ey).sum(axis=-1) / wn_safe
    dx, dy = ex - mxl[..., None], ey - myl[..., None]
    sxx, syy, sxy = (wts * dx * dx).sum(-1), (wts * dy * dy).sum(-1), (wts * dx * dy).sum(-1)
    theta = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)  # principal direction of the weighted scatter
    ax, ay = -np.sin(theta), np.cos(theta)  # line normal
    dist = ax * mxl + ay * myl  # line: (ax, ay) . x = dist
    # Corner k is the intersection of side k-1 (ending at k) and side k (starting at k).
    prev = [3, 0, 1, 2]
    a1x, a1y, b1 = ax[:, prev], ay[:, prev], dist[:, prev]
    det = a1x * ay - a1y * ax
    valid &= (np.abs(det) > 1e-3).all(axis=1)
    det = np.where(np.abs(det) > 1e-3, det, 1.0)
    x = (b1 * ay - dist * a1y) / det
    y = (a1x * dist - ax * b1) / det
    valid &= np.isfinite(x).all(axis=1) & np.isfinite(y).all(axis=1)
    out = c.copy()
    if not valid.any():
        return out, valid
    if camera is None:
        out[valid] = np.stack([x, y], axis=-1)[valid]
        return out, valid
    k = camera.K
    yn = (y[valid].ravel() - k[1, 2]) / k[1, 1]
    xn = (x[valid].ravel() - k[0, 2] - k[0, 1] * yn) / k[0, 0]
    out[valid] = camera.project(np.column_stack([xn, yn, np.ones(len(xn))])).reshape(-1, 4, 2)
    return out, valid
