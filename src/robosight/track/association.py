"""Matching tracks to detections: IoU matrices, direction consistency, and an assignment solver that skips
the Hungarian algorithm wherever the answer is forced.

All functions are pure and vectorized. Scores are "higher is better" (IoU-like); a pair is only allowed
when its score is at least the threshold. :func:`linear_assignment` returns the matching that maximises
the total score over allowed pairs (an optimal assignment, not a greedy one).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import linear_sum_assignment

Match = tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]]
"""(rows, cols, unmatched rows, unmatched cols)."""

_EMPTY = np.zeros(0, dtype=np.intp)
# Below this many entries the solver is called directly: splitting off forced pairs costs more than it saves.
_DIRECT_SIZE = 400
# Up to this many pairs :func:`iou_matrix` takes the few-calls path; above it the planar one (cache-friendly).
_SMALL_IOU = 1024
_TINY = np.float32(1e-12)


def iou_matrix(a: ArrayLike, b: ArrayLike) -> NDArray[np.float32]:
    """IoU (N, M) between xyxy boxes ``a`` (N, 4) and ``b`` (M, 4); 0 where the union is 0.

    Computed in float32 (1e-3 px resolution at 10,000 px): at 200 × 200 boxes the float64 temporaries
    no longer fit in cache and the matrix takes three times as long."""
    a32 = np.asarray(a, dtype=np.float32).reshape(-1, 4)
    b32 = np.asarray(b, dtype=np.float32).reshape(-1, 4)
    if a32.shape[0] * b32.shape[0] <= _SMALL_IOU:
        return _iou_small(a32, b32)
    at = np.array(a32.T)
    bt = np.array(b32.T)
    ax1, ay1, ax2, ay2 = at[0][:, None], at[1][:, None], at[2][:, None], at[3][:, None]
    bx1, by1, bx2, by2 = bt
    iw = np.minimum(ax2, bx2)
    iw -= np.maximum(ax1, bx1)
    np.maximum(iw, 0.0, out=iw)
    ih = np.minimum(ay2, by2)
    ih -= np.maximum(ay1, by1)
    np.maximum(ih, 0.0, out=ih)
    iw *= ih
    union = (ax2 - ax1) * (ay2 - ay1) + (bx2 - bx1) * (by2 - by1)
    union -= iw
    np.maximum(union, _TINY, out=union)
    iw /= union
    return iw


def _iou_small(a32: NDArray[np.float32], b32: NDArray[np.float32]) -> NDArray[np.float32]:
    """:func:`iou_matrix` of float32 (N, 4), (M, 4) boxes with x and y handled together: fewer NumPy calls
    (what small matrices cost), the same float32 operations in the same order, so the same bits."""
    wh = np.minimum(a32[:, None, 2:], b32[None, :, 2:])
    wh -= np.maximum(a32[:, None, :2], b32[None, :, :2])
    np.maximum(wh, 0.0, out=wh)
    inter = wh[..., 0] * wh[..., 1]
    sa = a32[:, 2:] - a32[:, :2]
    sb = b32[:, 2:] - b32[:, :2]
    union = (sa[:, 0] * sa[:, 1])[:, None] + sb[:, 0] * sb[:, 1]
    union -= inter
    np.maximum(union, _TINY, out=union)
    inter /= union
    return inter


def direction_consistency(
    track_velocity: ArrayLike, track_previous_xyxy: ArrayLike, det_xyxy: ArrayLike
) -> NDArray[np.float64]:
    """OC-SORT's observation-centric momentum term (T, N), in [-0.5, 0.5].

    ``track_velocity`` (T, 2) is each track's unit direction of motion (dx, dy) between two of its past
    observations (zero where unknown); ``track_previous_xyxy`` (T, 4) is the observation it was measured
    from. For each detection the direction from that observation's centre to the detection's centre is
    compared with the track's: 0.5 when they agree, -0.5 when opposite, 0 at right angles or when the track
    has no direction yet.
    """
    v = np.asarray(track_velocity, dtype=np.float64).reshape(-1, 2)
    prev = np.asarray(track_previous_xyxy, dtype=np.float64).reshape(-1, 4)
    d = np.asarray(det_xyxy, dtype=np.float64).reshape(-1, 4)
    pcx = (prev[:, 0:1] + prev[:, 2:3]) * 0.5
    pcy = (prev[:, 1:2] + prev[:, 3:4]) * 0.5
    dx = (d[:, 0] + d[:, 2]) * 0.5 - pcx
    dy = (d[:, 1] + d[:, 3]) * 0.5 - pcy
    norm = np.sqrt(dx * dx + dy * dy) + 1e-6
    cos = (v[:, 0:1] * dx + v[:, 1:2] * dy) / norm
    np.clip(cos, -1.0, 1.0, out=cos)
    angle = np.arccos(cos)
    out = (np.pi / 2 - np.abs(angle)) / np.pi
    known = (v[:, 0] != 0) | (v[:, 1] != 0)
    out *= known[:, None]
    return out


def linear_assignment(score: ArrayLike, threshold: float, gate: ArrayLike | None = None) -> Match:
    """Optimal one-to-one matching of rows to columns maximising the summed ``score`` over the allowed
    pairs: those with ``gate >= threshold`` (``gate`` defaults to ``score``; OC-SORT gates on IoU but
    scores IoU plus a direction term). Allowed pairs whose score is not positive count as a tiny gain.

    Returns ``(rows, cols, unmatched_rows, unmatched_cols)`` as int arrays (``rows[k]`` is matched to
    ``cols[k]``, sorted by row). When no row or column has two allowed partners the answer is read off
    directly; on large matrices, pairs forced by the threshold (a row whose only allowed column has only
    that row allowed) are taken without the solver, which runs on what is left only.
    """
    s = np.asarray(score)
    n, m = s.shape
    if n == 0 or m == 0:
        return _EMPTY, _EMPTY, np.arange(n), np.arange(m)  # type: ignore[return-value]
    valid = (s if gate is None else np.asarray(gate)) >= threshold
    row_count = np.add.reduce(valid, axis=1, dtype=np.intp)
    row_max = np.maximum.reduce(row_count)
    if row_max == 0:
        return _EMPTY, _EMPTY, np.arange(n), np.arange(m)  # type: ignore[return-value]
    col_count = np.add.reduce(valid, axis=0, dtype=np.intp)
    if row_max == 1 and np.maximum.reduce(col_count) == 1:
        # No row or column has two allowed partners: every allowed pair is matched.
        rows, cols = valid.nonzero()
        return rows, cols, (row_count == 0).nonzero()[0], (col_count == 0).nonzero()[0]
    rows, cols = _solve(s, valid, row_count, col_count)
    if rows.size == 0:
        return _EMPTY, _EMPTY, np.arange(n), np.arange(m)  # type: ignore[return-value]
    row_free = np.empty(n, dtype=bool)  # empty + fill: half the cost of np.ones at these sizes
    row_free.fill(True)
    row_free[rows] = False
    col_free = np.empty(m, dtype=bool)
    col_free.fill(True)
    col_free[cols] = False
    return rows, cols, row_free.nonzero()[0], col_free.nonzero()[0]  # type: ignore[return-value]


def _solve(
    s: NDArray[Any], valid: NDArray[np.bool_], row_count: NDArray[np.intp], col_count: NDArray[np.intp]
) -> tuple[NDArray[Any], NDArray[Any]]:
    """The matching when some row or column has two allowed partners."""
    n, m = s.shape
    if n * m <= _DIRECT_SIZE:
        return _hungarian(s, valid)
    single = np.flatnonzero(row_count == 1)
    forced_r = _EMPTY
    forced_c = _EMPTY
    if single.size:
        c = valid[single].argmax(axis=1)
        ok = col_count[c] == 1
        forced_r, forced_c = single[ok], c[ok]
    rest_r = row_count > 0
    rest_r[forced_r] = False
    rest_c = col_count > 0
    rest_c[forced_c] = False
    if not rest_r.any() or not rest_c.any():
        order = np.argsort(forced_r)
        return forced_r[order], forced_c[order]
    rr = np.flatnonzero(rest_r)
    cc = np.flatnonzero(rest_c)
    sub_r, sub_c = _hungarian(s[rr][:, cc], valid[rr][:, cc])
    all_r = np.concatenate([forced_r, rr[sub_r]])
    all_c = np.concatenate([forced_c, cc[sub_c]])
    order = np.argsort(all_r)
    return all_r[order], all_c[order]


def _hungarian(s: NDArray[Any], valid: NDArray[np.bool_]) -> tuple[NDArray[Any], NDArray[Any]]:
    n, m = s.shape
    if n == 1:
        j = int(np.argmax(np.where(valid[0], s[0], -np.inf)))
        return (np.zeros(1, np.intp), np.array([j])) if valid[0, j] else (_EMPTY, _EMPTY)
    if m == 1:
        i = int(np.argmax(np.where(valid[:, 0], s[:, 0], -np.inf)))
        return (np.array([i]), np.zeros(1, np.intp)) if valid[i, 0] else (_EMPTY, _EMPTY)
    # Disallowed pairs weigh 0 and are dropped afterwards, so the solver's complete matching restricted to
    # allowed pairs is a maximum-weight matching over them.
    w = np.where(valid, np.maximum(s, 1e-9), 0.0).astype(np.float64, copy=False)
    r, c = linear_sum_assignment(w, maximize=True)
    keep = valid[r, c]
    return r[keep], c[keep]
