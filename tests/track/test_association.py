"""IoU, direction consistency and the assignment solver on hand-made cases and against brute force."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from robosight.detect.detections import box_iou
from robosight.track.association import (
    direction_consistency,
    direction_consistency_pairs,
    iou_matrix,
    linear_assignment,
    nonzero_pairs,
)


def test_iou_matrix_hand_values():
    a = np.array([[0, 0, 10, 10], [0, 0, 2, 2]], float)
    b = np.array([[5, 0, 15, 10], [0, 0, 10, 10], [20, 20, 30, 30], [3, 3, 3, 3]], float)
    iou = iou_matrix(a, b)
    np.testing.assert_allclose(iou[0], [50 / 150, 1.0, 0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(iou[1], [0.0, 0.04, 0.0, 0.0], atol=1e-6)
    assert iou_matrix(np.zeros((0, 4)), b).shape == (0, 4)


def _reference_iou(a, b):
    """Pair by pair, in float64, written for clarity."""
    out = np.zeros((len(a), len(b)))
    for i, (ax1, ay1, ax2, ay2) in enumerate(a):
        for j, (bx1, by1, bx2, by2) in enumerate(b):
            inter = max(0.0, min(ax2, bx2) - max(ax1, bx1)) * max(0.0, min(ay2, by2) - max(ay1, by1))
            union = (ax2 - ax1) * (ay2 - ay1) + (bx2 - bx1) * (by2 - by1) - inter
            out[i, j] = inter / union if union > 0 else 0.0
    return out


@pytest.mark.parametrize("n", [30, 40])  # 30 x 30 takes the few-calls path, 40 x 40 the planar one
def test_iou_matrix_matches_a_pairwise_reference(n):
    rng = np.random.default_rng(n)
    a = rng.uniform(0, 100, (n, 4))
    a[:, 2:] += a[:, :2]
    b = a[rng.permutation(n)] + rng.normal(0, 5, (n, 4))
    b[:, 2:] = np.maximum(b[:, 2:], b[:, :2] + 1)
    np.testing.assert_allclose(iou_matrix(a, b), _reference_iou(a, b), atol=1e-5)
    assert iou_matrix is box_iou  # one implementation, used by trackers and detections alike


def test_optimal_not_greedy():
    # Greedy takes (0, 0) = 0.9 and leaves row 1 with nothing allowed; the optimum matches both.
    score = np.array([[0.9, 0.8], [0.7, 0.0]])
    rows, cols, free_r, free_c = linear_assignment(score, 0.3)
    assert rows.tolist() == [0, 1] and cols.tolist() == [1, 0]
    assert free_r.size == 0 and free_c.size == 0


@pytest.mark.parametrize(
    "score, threshold, want",
    [
        (np.array([[0.2, 0.1], [0.1, 0.25]]), 0.3, []),
        (np.array([[0.5, 0.0, 0.0], [0.0, 0.0, 0.6]]), 0.3, [(0, 0), (1, 2)]),
        (np.array([[0.31], [0.9], [0.4]]), 0.3, [(1, 0)]),
        (np.array([[0.31, 0.9, 0.4]]), 0.3, [(0, 1)]),
        (np.zeros((0, 3)), 0.3, []),
    ],
)
def test_crafted_cases(score, threshold, want):
    rows, cols, free_r, free_c = linear_assignment(score, threshold)
    assert list(zip(rows.tolist(), cols.tolist())) == want
    assert sorted(free_r.tolist() + rows.tolist()) == list(range(score.shape[0]))
    assert sorted(free_c.tolist() + cols.tolist()) == list(range(score.shape[1]))


def test_gate_separates_allowed_pairs_from_their_score():
    iou = np.array([[0.5, 0.2], [0.4, 0.6]])
    score = iou + np.array([[0.0, 1.0], [0.0, 0.0]])  # (0, 1) scores high but is gated out
    rows, cols, _, _ = linear_assignment(score, 0.3, gate=iou)
    assert list(zip(rows.tolist(), cols.tolist())) == [(0, 0), (1, 1)]


def brute_force_best(score, threshold):
    n, m = score.shape
    best = 0.0
    for perm in itertools.permutations(range(max(n, m)), n) if n <= m else []:
        total = sum(score[i, j] for i, j in enumerate(perm) if j < m and score[i, j] >= threshold)
        best = max(best, total)
    return best


@pytest.mark.parametrize("seed", range(20))
def test_small_random_matrices_are_optimal(seed):
    rng = np.random.default_rng(seed)
    n, m = rng.integers(1, 6), rng.integers(1, 6)
    if n > m:
        n, m = m, n
    score = np.where(rng.random((n, m)) < 0.5, rng.random((n, m)), 0.0)
    rows, cols, _, _ = linear_assignment(score, 0.3)
    assert np.all(score[rows, cols] >= 0.3)
    assert score[rows, cols].sum() == pytest.approx(brute_force_best(score, 0.3))


@pytest.mark.parametrize("seed", range(5))
def test_large_sparse_matrices_with_forced_pairs_are_optimal(seed):
    rng = np.random.default_rng(seed)
    n, m = 120, 130
    score = np.zeros((n, m))
    score[np.arange(n), rng.permutation(m)[:n]] = rng.uniform(0.3, 1.0, n)  # mostly forced pairs
    conflicts = rng.integers(0, n, 40), rng.integers(0, m, 40)
    score[conflicts] = rng.uniform(0.0, 1.0, 40)  # plus some contested ones
    rows, cols, free_r, free_c = linear_assignment(score, 0.3)
    w = np.where(score >= 0.3, score, 0.0)
    r, c = linear_sum_assignment(w, maximize=True)
    assert score[rows, cols].sum() == pytest.approx(w[r, c].sum())
    assert len(set(rows.tolist())) == rows.size and len(set(cols.tolist())) == cols.size
    assert np.all(np.diff(rows) > 0)
    assert free_r.size + rows.size == n and free_c.size + cols.size == m


def test_direction_consistency_signs():
    prev = np.array([[0, 0, 10, 10]] * 3, float)  # centre (5, 5)
    velocity = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 0.0]])  # right, left, unknown
    det = np.array([[10, 0, 20, 10], [0, 10, 10, 20]], float)  # right of it, below it
    d = direction_consistency(velocity, prev, det)
    np.testing.assert_allclose(d[0], [0.5, 0.0], atol=1e-3)
    np.testing.assert_allclose(d[1], [-0.5, 0.0], atol=1e-3)
    np.testing.assert_allclose(d[2], [0.0, 0.0])


def _iou_planar_reference(a, b):
    """The planar float32 IoU (the large-matrix path), written out for comparison."""
    at = np.array(np.asarray(a).reshape(-1, 4).T, dtype=np.float32)
    bt = np.array(np.asarray(b).reshape(-1, 4).T, dtype=np.float32)
    ax1, ay1, ax2, ay2 = at[0][:, None], at[1][:, None], at[2][:, None], at[3][:, None]
    bx1, by1, bx2, by2 = bt
    iw = np.maximum(np.minimum(ax2, bx2) - np.maximum(ax1, bx1), 0.0)
    ih = np.maximum(np.minimum(ay2, by2) - np.maximum(ay1, by1), 0.0)
    inter = iw * ih
    union = (ax2 - ax1) * (ay2 - ay1) + (bx2 - bx1) * (by2 - by1) - inter
    return inter / np.maximum(union, np.float32(1e-12))


@pytest.mark.parametrize("n, m", [(1, 1), (7, 9), (30, 30), (0, 5), (40, 60)])
def test_iou_small_and_planar_paths_give_the_same_bits(n, m):
    rng = np.random.default_rng(n * 100 + m)
    def boxes(k):
        xy = rng.uniform(0, 600, (k, 2))
        wh = rng.uniform(0, 80, (k, 2))
        wh[::5] = 0.0  # degenerate boxes: union 0 -> IoU 0
        return np.concatenate([xy, xy + wh], axis=1)
    a, b = boxes(n), boxes(m)
    got = iou_matrix(a, b)
    assert got.dtype == np.float32 and got.shape == (n, m)
    np.testing.assert_array_equal(got, _iou_planar_reference(a, b))


def test_direction_consistency_pairs_are_the_matrix_entries():
    rng = np.random.default_rng(3)
    t, n = 7, 9
    velocity = rng.normal(size=(t, 2))
    velocity /= np.linalg.norm(velocity, axis=1, keepdims=True)
    velocity[2] = 0.0  # a track without a direction yet
    xy = rng.uniform(0, 100, (t, 2))
    prev = np.concatenate([xy, xy + 10], axis=1)
    dxy = rng.uniform(0, 100, (n, 2))
    det = np.concatenate([dxy, dxy + 10], axis=1)
    full = direction_consistency(velocity, prev, det)
    ti, di = np.meshgrid(np.arange(t), np.arange(n), indexing="ij")
    ti, di = ti.ravel(), di.ravel()
    pairs = direction_consistency_pairs(velocity[ti], prev[ti], det[di])
    np.testing.assert_array_equal(pairs, full.ravel())  # the same numbers, bit for bit
    assert np.all(pairs[ti == 2] == 0.0)


@pytest.mark.parametrize("shape", [(3, 4), (20, 20), (21, 20), (200, 180), (0, 5), (5, 0)])
def test_nonzero_pairs_is_numpys_nonzero(shape):
    rng = np.random.default_rng(shape[0])
    mask = rng.random(shape) < 0.05
    for m in (mask, mask.T, mask[::2]):  # non-contiguous views too
        want = m.nonzero()
        got = nonzero_pairs(m)
        for g, w in zip(got, want):
            np.testing.assert_array_equal(g, w)
