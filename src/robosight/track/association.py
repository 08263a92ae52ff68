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

# The one IoU implementation lives with the box container; the trackers know it by this name.
from robosight.detect.detections import box_iou as iou_matrix

__all__ = [
    "NO_ROWS", "Match", "buffered_boxes", "direction_consistency", "direction_consistency_pairs", "height_iou",
    "height_iou_pairs", "iou_matrix", "linear_assignment", "matched_pairs", "momentum_terms", "nonzero_pairs",
    "unmatched",
]

Match = tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]]
"""(rows, cols, unmatched rows, unmatched cols)."""

NO_ROWS = np.zeros(0, dtype=np.intp)
"""No rows: the (0,) index array the matching functions and trackers return for "none"."""
# Below this many entries the solver is called directly: splitting off forced pairs costs more than it saves.
_DIRECT_SIZE = 400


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
    return _consistency(v[:, None], prev[:, None], d[None])


def direction_consistency_pairs(
    track_velocity: NDArray[np.float64], track_previous_xyxy: NDArray[np.float64], det_xyxy: NDArray[np.float64]
) -> NDArray[np.float64]:
    """:func:`direction_consistency` of K (track, detection) pairs only: row ``k`` of each (K, 2), (K, 4),
    (K, 4) float64 argument is one pair; returns (K,), the same numbers as the matrix's entries (the
    trackers need the term only where a pair passes the IoU gate: a few per track, not T × N)."""
    return _consistency(track_velocity, track_previous_xyxy, det_xyxy)


def momentum_terms(
    allowed: NDArray[np.bool_],
    track_velocity: NDArray[np.float64],
    track_previous_xyxy: NDArray[np.float64],
    det_xyxy: NDArray[np.float64],
    det_confidence: NDArray[np.float32],
    weight: float,
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float64]]:
    """OC-SORT's momentum term of a matching stage, only where ``allowed`` (detections × tracks) lets a
    pair through (the score of any other pair is never read): ``(rows, cols, term)`` with ``term`` =
    ``weight`` × the detection's confidence × :func:`direction_consistency` of the pair. The tracks'
    ``track_velocity`` (T, 2) and ``track_previous_xyxy`` (T, 4), the detections' ``det_xyxy`` (N, 4) and
    ``det_confidence`` (N,) are those of the stage's rows and columns."""
    di, ti = nonzero_pairs(allowed)
    if di.size == 0:
        return di, ti, np.zeros(0)
    dc = direction_consistency_pairs(track_velocity[ti], track_previous_xyxy[ti], det_xyxy[di])
    return di, ti, (weight * det_confidence[di]) * dc


def height_iou(a: NDArray[np.float32], b: NDArray[np.float32]) -> NDArray[np.float32]:
    """(N, M) IoU of the vertical extents [y1, y2] of boxes ``a`` (N, 4) and ``b`` (M, 4) (Hybrid-SORT's
    height-modulated IoU multiplies the box IoU by it: two boxes side by side at the same height keep 1)."""
    return _vertical_iou(a[:, 1:2], a[:, 3:4], b[None, :, 1], b[None, :, 3])


def height_iou_pairs(a: NDArray[np.float32], b: NDArray[np.float32]) -> NDArray[np.float32]:
    """:func:`height_iou` of K pairs, row ``k`` of ``a`` and of ``b`` (both (K, 4)): (K,), the matrix's
    entries."""
    return _vertical_iou(a[:, 1], a[:, 3], b[:, 1], b[:, 3])


def _vertical_iou(
    y1a: NDArray[np.float32], y2a: NDArray[np.float32], y1b: NDArray[np.float32], y2b: NDArray[np.float32]
) -> NDArray[np.float32]:
    inter = np.clip(np.minimum(y2a, y2b) - np.maximum(y1a, y1b), 0.0, None)
    union = np.maximum(y2a, y2b) - np.minimum(y1a, y1b)
    return (inter / np.maximum(union, np.float32(1e-6))).astype(np.float32, copy=False)


def buffered_boxes(boxes: NDArray[np.float32], ratio: float) -> NDArray[np.float32]:
    """xyxy boxes widened by ``ratio`` of their width (height) on each side (C-BIoU's buffer: the IoU of
    buffered boxes matches a fast object whose box no longer overlaps its prediction)."""
    wh = (boxes[:, 2:] - boxes[:, :2]) * np.float32(ratio)
    return np.concatenate([boxes[:, :2] - wh, boxes[:, 2:] + wh], axis=1)


def _consistency(v: NDArray[np.float64], prev: NDArray[np.float64], d: NDArray[np.float64]) -> NDArray[np.float64]:
    """The momentum term of arrays whose last axis is (dx, dy) / xyxy and whose leading axes broadcast."""
    pcx = (prev[..., 0] + prev[..., 2]) * 0.5
    pcy = (prev[..., 1] + prev[..., 3]) * 0.5
    dx = (d[..., 0] + d[..., 2]) * 0.5 - pcx
    dy = (d[..., 1] + d[..., 3]) * 0.5 - pcy
    norm = np.sqrt(dx * dx + dy * dy) + 1e-6
    cos = (v[..., 0] * dx + v[..., 1] * dy) / norm
    np.clip(cos, -1.0, 1.0, out=cos)
    angle = np.arccos(cos)
    out = (np.pi / 2 - np.abs(angle)) / np.pi
    out *= (v[..., 0] != 0) | (v[..., 1] != 0)  # no direction yet: 0
    return out


def previous_observation(
    hist_box: NDArray[np.float64], hist_frame: NDArray[np.int64], last_box: NDArray[np.float64], frame: int
) -> NDArray[np.float64]:
    """Per track, its observation from ``delta_t`` frames before ``frame``, else the oldest of the later
    ones, else its last box (OC-SORT's ``k_previous_obs``). ``hist_box`` (T, delta_t, 4) and
    ``hist_frame`` (T, delta_t) are rings of each track's last observations, slot = frame % delta_t
    (frame -1 = empty)."""
    d = hist_frame.shape[1]
    frames = frame - d + np.arange(d)
    slots = frames % d
    present = hist_frame[:, slots] == frames
    first = present.argmax(axis=1)
    prev = hist_box[np.arange(hist_box.shape[0]), slots[first]]
    none = ~present.any(axis=1)
    if none.any():
        prev[none] = last_box[none]
    return prev


def observed_direction(previous_xyxy: NDArray[np.float64], xyxy: NDArray[np.float64]) -> NDArray[np.float64]:
    """(K, 2) unit directions (dx, dy) from the centres of ``previous_xyxy`` to those of ``xyxy`` (both
    (K, 4)); about zero where the centres coincide (OC-SORT's ``speed_direction``)."""
    dx = (xyxy[:, 0] + xyxy[:, 2] - previous_xyxy[:, 0] - previous_xyxy[:, 2]) * 0.5
    dy = (xyxy[:, 1] + xyxy[:, 3] - previous_xyxy[:, 1] - previous_xyxy[:, 3]) * 0.5
    norm = np.sqrt(dx * dx + dy * dy) + 1e-6
    return np.stack([dx / norm, dy / norm], axis=1)


def linear_assignment(
    score: ArrayLike, threshold: float | NDArray[np.floating[Any]], gate: ArrayLike | None = None
) -> Match:
    """Optimal one-to-one matching of rows to columns maximising the summed ``score`` over the allowed
    pairs: those with ``gate >= threshold`` (``gate`` defaults to ``score``; OC-SORT gates on IoU but
    scores IoU plus a direction term). Allowed pairs whose score is not positive count as a tiny gain.
    ``threshold`` is a number or a 0-d array: the trackers pass their thresholds as 0-d float32 arrays,
    the comparison NumPy makes of a Python float with their float32 scores, at half the cost of the call.

    Returns ``(rows, cols, unmatched_rows, unmatched_cols)`` as int arrays (``rows[k]`` is matched to
    ``cols[k]``, sorted by row). When no row or column has two allowed partners the answer is read off
    directly; on large matrices, pairs forced by the threshold (a row whose only allowed column has only
    that row allowed) are taken without the solver, which runs on what is left only.
    """
    s = np.asarray(score)
    rows, cols = matched_pairs(s, threshold, gate)
    n, m = s.shape
    return rows, cols, unmatched(rows, n), unmatched(cols, m)


def matched_pairs(
    score: ArrayLike, threshold: float | NDArray[np.floating[Any]], gate: ArrayLike | None = None
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """The matched ``(rows, cols)`` of :func:`linear_assignment` alone, for callers that need not all of
    the unmatched rows and columns (:func:`unmatched` gives them)."""
    s = np.asarray(score)
    n, m = s.shape
    if n == 0 or m == 0:
        return NO_ROWS, NO_ROWS
    valid = (s if gate is None else np.asarray(gate)) >= threshold
    if n * m > _DIRECT_SIZE:
        return _match_large(s, valid)
    rows, cols = valid.nonzero()
    k = rows.shape[0]
    # Some row or column in two allowed pairs: the solver. Python sets rather than NumPy's row and
    # column counts: on these few pairs a tenth of the cost.
    if k and (len(set(rows.tolist())) < k or len(set(cols.tolist())) < k):
        return _hungarian(s, valid)
    return rows, cols


def nonzero_pairs(mask: NDArray[np.bool_]) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """``mask.nonzero()`` of a 2-D boolean array: the (rows, cols) of its True entries in row-major order.
    Above ``_DIRECT_SIZE`` entries through the flat indices, since NumPy's 2-D ``nonzero`` costs about
    ten times the 1-D one (70 against 7 µs on 200 × 200)."""
    n, m = mask.shape
    if n * m <= _DIRECT_SIZE:
        return mask.nonzero()  # type: ignore[return-value]
    flat = mask.ravel().nonzero()[0]
    rows = flat // m
    return rows, flat - rows * m


def unmatched(used: NDArray[np.intp], n: int) -> NDArray[np.intp]:
    """``range(n)`` without ``used`` (distinct indices), ascending."""
    if used.shape[0] == n:
        return NO_ROWS  # every one used (half the detection sides of MOT15's matches): no NumPy call
    if used.shape[0] == 0:
        return np.arange(n)
    free = np.empty(n, dtype=bool)  # empty + fill: half the cost of np.ones at these sizes
    free.fill(True)
    free[used] = False
    return free.nonzero()[0]


def _match_large(s: NDArray[Any], valid: NDArray[np.bool_]) -> tuple[NDArray[Any], NDArray[Any]]:
    """:func:`linear_assignment`'s matched pairs on a matrix of more than ``_DIRECT_SIZE`` entries."""
    row_count = np.add.reduce(valid, axis=1, dtype=np.intp)
    row_max = np.maximum.reduce(row_count)
    if row_max == 0:
        return NO_ROWS, NO_ROWS
    col_count = np.add.reduce(valid, axis=0, dtype=np.intp)
    if row_max == 1 and np.maximum.reduce(col_count) == 1:
        # No row or column has two allowed partners: every allowed pair is matched.
        return nonzero_pairs(valid)
    return _solve(s, valid, row_count, col_count)


def _solve(
    s: NDArray[Any], valid: NDArray[np.bool_], row_count: NDArray[np.intp], col_count: NDArray[np.intp]
) -> tuple[NDArray[Any], NDArray[Any]]:
    """The matching of a large matrix when some row or column has two allowed partners."""
    single = np.flatnonzero(row_count == 1)
    forced_r = NO_ROWS
    forced_c = NO_ROWS
    if single.size:
        c = valid.take(single, 0).argmax(axis=1)  # take(): a third of the cost of fancy indexing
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
    sub_r, sub_c = _hungarian(s.take(rr, 0).take(cc, 1), valid.take(rr, 0).take(cc, 1))
    all_r = np.concatenate([forced_r, rr[sub_r]])
    all_c = np.concatenate([forced_c, cc[sub_c]])
    order = np.argsort(all_r)
    return all_r[order], all_c[order]


def _hungarian(s: NDArray[Any], valid: NDArray[np.bool_]) -> tuple[NDArray[Any], NDArray[Any]]:
    n, m = s.shape
    if n == 1:
        j = int(np.argmax(np.where(valid[0], s[0], -np.inf)))
        return (np.zeros(1, np.intp), np.array([j])) if valid[0, j] else (NO_ROWS, NO_ROWS)
    if m == 1:
        i = int(np.argmax(np.where(valid[:, 0], s[:, 0], -np.inf)))
        return (np.array([i]), np.zeros(1, np.intp)) if valid[i, 0] else (NO_ROWS, NO_ROWS)
    # Disallowed pairs weigh 0 and are dropped afterwards, so the solver's complete matching restricted to
    # allowed pairs is a maximum-weight matching over them. np.where(valid, np.maximum(s, 1e-9), 0.0) as
    # float64 in two calls instead of three: the maximum in s's own precision (1e-9 a Python number),
    # written as float64 where allowed.
    w = np.zeros(s.shape)
    np.maximum(s, 1e-9, out=w, where=valid)
    r, c = linear_sum_assignment(w, maximize=True)
    keep = valid[r, c]
    return r[keep], c[keep]
