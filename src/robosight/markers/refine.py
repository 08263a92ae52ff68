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

# Sample positions along each side (away from the corners) and across it (scaled by the half-window).
# 12 x 11 samples fit corners as well as 16 x 21 did on the benchmark renders, in half the time.
_ALONG = np.linspace(0.12, 0.88, 12, dtype=np.float32)
_ACROSS = np.linspace(-1.0, 1.0, 11, dtype=np.float32)
_MID = 0.5 * (_ACROSS[1:] + _ACROSS[:-1])  # positions of the derivative samples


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
    cf = c.astype(np.float32)
    edge = np.roll(cf, -1, axis=1) - cf  # side k runs from corner k to corner k+1, (N,4,2)
    length = np.sqrt((edge * edge).sum(axis=-1))  # (N,4)
    nrm = np.stack([edge[..., 1], -edge[..., 0]], axis=-1) / np.maximum(length, 1e-9)[..., None]  # outward (y down)
    half = np.clip(0.4 * length.mean(axis=1) / cells_per_side, 0.75, 3.0).astype(np.float32)  # (N,)
    base = cf[:, :, None, :] + _ALONG[:, None] * edge[:, :, None, :]  # (N,4,A,2) points on the side
    step = (half[:, None, None] * nrm)[:, :, None, None, :] * _ACROSS[:, None]  # (N,4,1,K,2)
    rows = n * 4
    mx = (base[:, :, :, None, 0] + step[..., 0]).reshape(rows, -1)  # (N*4, A*K): one row per side
    my = (base[:, :, :, None, 1] + step[..., 1]).reshape(rows, -1)
    # remap wants maps under 32767 in each dimension: one row per side, its samples along the columns.
    vals = cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    vals = vals.reshape(n, 4, len(_ALONG), len(_ACROSS)).astype(np.float32)
    d = vals[..., 1:] - vals[..., :-1]  # derivative outward, (N,4,A,K-1)
    w = np.maximum(d, 0.0)
    w *= w
    wsum = w.sum(axis=-1)
    good = (wsum > 0) & (vals[..., -1] - vals[..., 0] > 10.0)
    shift = (w @ _MID) / np.where(good, wsum, 1.0) * half[:, None, None]  # (N,4,A), px along the normal
    e = base + np.where(good, shift, 0.0)[..., None] * nrm[:, :, None, :]  # (N,4,A,2) edge points
    # Straight lines live in the undistorted image; fit there (in pixels of the ideal pinhole camera).
    if camera is not None and camera.has_distortion:
        e = camera.ideal_pixels_fast(e.reshape(-1, 2)).reshape(e.shape)
    wts = np.where(good, np.sqrt(wsum), 0.0)
    wn = wts.sum(axis=-1)
    valid = (good.sum(axis=-1) >= 5).all(axis=1)
    mean = (wts[..., None] * e).sum(axis=2) / np.where(wn > 0, wn, 1.0)[..., None]  # (N,4,2) weighted centroid
    dx, dy = e[..., 0] - mean[..., 0, None], e[..., 1] - mean[..., 1, None]
    sxx, syy, sxy = (wts * dx * dx).sum(-1), (wts * dy * dy).sum(-1), (wts * dx * dy).sum(-1)
    theta = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)  # principal direction of the weighted scatter
    ax, ay = -np.sin(theta).astype(np.float64), np.cos(theta).astype(np.float64)  # line normal
    dist = ax * mean[..., 0] + ay * mean[..., 1]  # line: (ax, ay) . x = dist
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
    if camera is None or not camera.has_distortion:
        out[valid] = np.stack([x, y], axis=-1)[valid]
        return out, valid
    k = camera.K
    yn = (y[valid].ravel() - k[1, 2]) / k[1, 1]
    xn = (x[valid].ravel() - k[0, 2] - k[0, 1] * yn) / k[0, 0]
    out[valid] = camera.project(np.column_stack([xn, yn, np.ones(len(xn))])).reshape(-1, 4, 2)
    return out, valid


_W_ALONG = np.linspace(0.2, 0.8, 8, dtype=np.float32)
_W_ACROSS = np.linspace(-1.0, 1.0, 25, dtype=np.float32)


def edge_width_px(gray: NDArray[Any], corners_px: NDArray[np.float64], cells_per_side: int) -> NDArray[np.float64]:
    """The widest of the four sides' edge widths of each (N, 4, 2) quad, pixels (N,).

    A side's width is the dark-to-bright step across it divided by its steepest slope (the length of a
    linear ramp with the same step and slope): ~1.5-2.5 px for a sharp, slightly defocused edge, about
    the streak length for a side across the direction of motion blur. Sampled over one cell (at least
    5 px) on either side of the edge, at 8 places along each side; the median over places is kept."""
    c = np.asarray(corners_px, dtype=np.float64).reshape(-1, 4, 2)
    if len(c) == 0:
        return np.zeros(0)
    cf = c.astype(np.float32)
    edge = np.roll(cf, -1, axis=1) - cf
    length = np.sqrt((edge * edge).sum(axis=-1))
    nrm = np.stack([edge[..., 1], -edge[..., 0]], axis=-1) / np.maximum(length, 1e-9)[..., None]
    half = np.maximum(length.mean(axis=1) / cells_per_side, 5.0).astype(np.float32)
    base = cf[:, :, None, :] + _W_ALONG[:, None] * edge[:, :, None, :]
    step = (half[:, None, None] * nrm)[:, :, None, None, :] * _W_ACROSS[:, None]
    mx = (base[:, :, :, None, 0] + step[..., 0]).reshape(len(c) * 4, -1)
    my = (base[:, :, :, None, 1] + step[..., 1]).reshape(len(c) * 4, -1)
    vals = cv2.remap(np.ascontiguousarray(gray), mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    vals = vals.reshape(len(c), 4, len(_W_ALONG), len(_W_ACROSS)).astype(np.float32)
    d = np.maximum(np.diff(vals, axis=-1), 0.0)
    spacing = half[:, None, None] * float(_W_ACROSS[1] - _W_ACROSS[0])
    width = d.sum(axis=-1) / np.maximum(d.max(axis=-1), 1e-6) * spacing
    return np.median(width, axis=2).max(axis=1).astype(np.float64)
