"""BoxKalman against analytic constant-velocity motion and the textbook Kalman equations."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robosight.errors import InputError
from robosight.track.kalman import BoxKalman

PARAMS = ["xyah", "xywh"]


def moving_boxes(t: int) -> np.ndarray:
    """Two boxes moving at exactly constant velocity; the second grows at a constant rate keeping its
    aspect ratio (constant in both parametrizations)."""
    x0 = np.array([[10.0, 20.0, 50.0, 120.0], [300.0, 100.0, 340.0, 180.0]])
    v = np.array([[3.0, -1.0, 3.0, -1.0], [-2.0, 0.5, -1.0, 2.5]])
    return x0 + t * v


@pytest.mark.parametrize("param", PARAMS)
def test_constant_velocity_is_learned_and_prediction_error_vanishes(param):
    kf = BoxKalman(param)
    mean, cov = kf.initiate(moving_boxes(0))
    errors = []
    for t in range(1, 60):
        mean, cov = kf.predict(mean, cov)
        errors.append(np.abs(kf.to_xyxy(mean) - moving_boxes(t)).max())
        mean, cov = kf.update(mean, cov, moving_boxes(t))
    assert errors[0] > 1.0  # zero initial velocity: the first prediction is off
    assert errors[-1] < 0.05
    assert errors[-1] < errors[5] < errors[0]
    np.testing.assert_allclose(mean[0, 4:6], [3.0, -1.0], atol=1e-2)
    np.testing.assert_allclose(mean[1, 4:6], [-1.5, 1.5], atol=1e-2)  # centre velocity of box 2


@pytest.mark.parametrize("param", PARAMS)
def test_update_equals_textbook_equations_with_correlated_covariance(param):
    kf = BoxKalman(param)
    rng = np.random.default_rng(3)
    boxes = moving_boxes(0)
    mean, cov = kf.initiate(boxes)
    for t in range(1, 4):
        mean, cov = kf.predict(mean, cov)
        mean, cov = kf.update(mean, cov, moving_boxes(t) + rng.normal(0, 1, (2, 4)))
    rot = np.eye(8)
    c, s = np.cos(0.3), np.sin(0.3)
    rot[0, 0] = rot[1, 1] = rot[4, 4] = rot[5, 5] = c
    rot[0, 1] = rot[4, 5] = -s
    rot[1, 0] = rot[5, 4] = s
    cov = rot @ cov @ rot.T  # cross terms, as camera-motion compensation makes
    mean, cov = kf.predict(mean, cov)
    z_pred, s_mat = kf.project(mean, cov)
    meas = kf.to_measurement(moving_boxes(4))
    h = np.hstack([np.eye(4), np.zeros((4, 4))])
    gain = cov @ h.T @ np.linalg.inv(s_mat)
    want_mean = mean + np.einsum("tij,tj->ti", gain, meas - z_pred)
    want_cov = cov - gain @ s_mat @ gain.transpose(0, 2, 1)
    got_mean, got_cov = kf.update(mean, cov, moving_boxes(4))
    np.testing.assert_allclose(got_mean, want_mean, atol=1e-9)
    np.testing.assert_allclose(got_cov, want_cov, atol=1e-9)


@settings(max_examples=30, deadline=None)
@given(
    param=st.sampled_from(PARAMS),
    seed=st.integers(0, 10_000),
    steps=st.integers(1, 12),
)
def test_covariance_stays_symmetric_positive_definite(param, seed, steps):
    rng = np.random.default_rng(seed)
    kf = BoxKalman(param)
    xy = rng.uniform(0, 500, (5, 2))
    wh = rng.uniform(5, 200, (5, 2))
    boxes = np.hstack([xy, xy + wh])
    mean, cov = kf.initiate(boxes)
    for _ in range(steps):
        mean, cov = kf.predict(mean, cov)
        if rng.random() < 0.7:
            boxes = boxes + rng.normal(0, 2, boxes.shape)
            boxes[:, 2:] = np.maximum(boxes[:, 2:], boxes[:, :2] + 1)
            mean, cov = kf.update(mean, cov, boxes)
        np.testing.assert_allclose(cov, cov.transpose(0, 2, 1), atol=1e-9)
        assert np.linalg.eigvalsh(cov).min() > 0


@pytest.mark.parametrize("param", PARAMS)
def test_tracks_are_filtered_independently(param):
    kf = BoxKalman(param)
    boxes = moving_boxes(0)
    mean, cov = kf.initiate(boxes)
    mean, cov = kf.predict(mean, cov)
    both = kf.update(mean, cov, moving_boxes(1))
    one = kf.update(mean[1:], cov[1:], moving_boxes(1)[1:])
    np.testing.assert_allclose(both[0][1:], one[0])
    np.testing.assert_allclose(both[1][1:], one[1])


@pytest.mark.parametrize("param", PARAMS)
def test_inputs_are_not_modified_and_boxes_round_trip(param):
    kf = BoxKalman(param)
    boxes = moving_boxes(0)
    mean, cov = kf.initiate(boxes)
    np.testing.assert_allclose(kf.to_xyxy(mean), boxes)
    m0, c0 = mean.copy(), cov.copy()
    m1, c1 = kf.predict(mean, cov)
    kf.update(m1, c1, boxes)
    kf.project(m1, c1)
    np.testing.assert_array_equal(mean, m0)
    np.testing.assert_array_equal(cov, c0)
    assert m1 is not mean and c1 is not cov


@pytest.mark.parametrize("param", PARAMS)
def test_shrinking_box_prediction_stays_valid(param):
    kf = BoxKalman(param)
    mean, cov = kf.initiate(np.array([[0.0, 0.0, 10.0, 10.0]]))
    mean = mean.copy()
    mean[0, 6:8] = -50.0  # size velocity that would invert the box
    mean, _ = kf.predict(mean, cov)
    box = kf.to_xyxy(mean)[0]
    assert box[2] >= box[0] and box[3] >= box[1]


def test_empty_batches_and_bad_input():
    kf = BoxKalman()
    mean, cov = kf.initiate(np.zeros((0, 4)))
    assert mean.shape == (0, 8) and cov.shape == (0, 8, 8)
    mean, cov = kf.predict(mean, cov)
    assert kf.update(mean, cov, np.zeros((0, 4)))[0].shape == (0, 8)
    with pytest.raises(InputError):
        BoxKalman("xysr")  # type: ignore[arg-type]
    with pytest.raises(InputError):
        kf.initiate(np.zeros((3, 5)))
    m, c = kf.initiate(moving_boxes(0))
    with pytest.raises(InputError):
        kf.update(m, c, moving_boxes(0)[:1])


def textbook_update(param, mean, cov, boxes, noise_scale=None, wp=1.0 / 20):
    """The Kalman update written out: H = [I 0], R = diag(std²) (DeepSORT's measurement noise: ``wp``
    times the height, or the width for x and w in xywh; a fixed 0.1 for the aspect ratio in xyah),
    K = P Hᵀ (H P Hᵀ + R)⁻¹, x + K (z - H x), P - K S Kᵀ."""
    w, h = boxes[:, 2] - boxes[:, 0], boxes[:, 3] - boxes[:, 1]
    z = np.stack([boxes[:, 0] + w / 2, boxes[:, 1] + h / 2, w / h if param == "xyah" else w, h], axis=1)
    size_w, size_h = mean[:, 2], mean[:, 3]
    if param == "xyah":
        std = np.stack([wp * size_h, wp * size_h, np.full_like(size_h, 0.1), wp * size_h], axis=1)
    else:
        std = np.stack([wp * size_w, wp * size_h, wp * size_w, wp * size_h], axis=1)
    var = std**2 * (1.0 if noise_scale is None else noise_scale[:, None])
    hm = np.hstack([np.eye(4), np.zeros((4, 4))])
    s = hm @ cov @ hm.T + np.stack([np.diag(v) for v in var])
    gain = cov @ hm.T @ np.linalg.inv(s)
    new_mean = mean + np.einsum("tij,tj->ti", gain, z - mean[:, :4])
    return new_mean, cov - gain @ s @ gain.transpose(0, 2, 1)


def random_states(rng, param, n, blocks):
    """``n`` random states with positive sizes and random symmetric positive definite covariances: full
    8×8 ones, or (``blocks``) ones that are zero outside the COV_BLOCKS, as the trackers' are."""
    mean = np.concatenate([rng.uniform(50, 500, (n, 2)),
                           np.stack([rng.uniform(0.3, 1.0, n) if param == "xyah" else rng.uniform(10, 80, n),
                                     rng.uniform(20, 150, n)], axis=1),
                           rng.normal(0, 2, (n, 4))], axis=1)
    a = rng.normal(0, 3, (n, 8, 8))
    if blocks:
        keep = np.zeros((8, 8), bool)
        for i in range(4):
            keep[np.ix_([i, i + 4], [i, i + 4])] = True
        a = a * keep
    cov = a @ a.transpose(0, 2, 1) + 0.5 * np.eye(8)
    boxes_c = mean[:, :2] + rng.normal(0, 3, (n, 2))
    wh = np.stack([mean[:, 2] * mean[:, 3] if param == "xyah" else mean[:, 2], mean[:, 3]], axis=1)
    wh = wh * rng.uniform(0.9, 1.1, (n, 2))
    return mean, cov, np.concatenate([boxes_c - wh / 2, boxes_c + wh / 2], axis=1)


@pytest.mark.parametrize("param", PARAMS)
@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("nsa", [False, True])
def test_update_equals_the_textbook_update_in_both_covariance_forms(param, seed, nsa):
    """update against the written-out equations: full covariances (T, 8, 8) and block-structured ones
    given in the block form (T, 16), with and without a per-box noise scale."""
    from robosight.track.kalman import COV_BLOCKS

    rng = np.random.default_rng(seed)
    kf = BoxKalman(param)
    scale = rng.uniform(0.05, 1.0, 7) if nsa else None
    mean, cov, boxes = random_states(rng, param, 7, blocks=False)
    want_m, want_p = textbook_update(param, mean, cov, boxes, scale)
    got_m, got_p = kf.update(mean, cov, boxes, scale)
    np.testing.assert_allclose(got_m, want_m, rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(got_p, want_p, rtol=1e-10, atol=1e-9)

    mean, cov, boxes = random_states(rng, param, 7, blocks=True)
    want_m, want_p = textbook_update(param, mean, cov, boxes, scale)
    got_m, got_blocks = kf.update(mean, cov.reshape(-1, 64)[:, COV_BLOCKS], boxes, scale)
    got_p = np.zeros((7, 64))
    got_p[:, COV_BLOCKS] = got_blocks
    np.testing.assert_allclose(got_m, want_m, rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(got_p.reshape(7, 8, 8), want_p, rtol=1e-10, atol=1e-9)


@pytest.mark.parametrize("param", PARAMS)
@pytest.mark.parametrize("nsa", [False, True])
def test_block_form_and_unchecked_update_give_the_full_updates_bits_and_keep_the_zeros(param, nsa):
    """The trackers update only the covariance's 2×2 position/velocity blocks (COV_BLOCKS), unchecked;
    over a history of predictions and updates that gives exactly the checked full update's states, and
    the rest of the covariance stays zero."""
    from robosight.track.kalman import COV_BLOCKS

    rng = np.random.default_rng(11)
    kf = BoxKalman(param)
    xy = rng.uniform(0, 500, (5, 2))
    boxes = np.concatenate([xy, xy + rng.uniform(5, 60, (5, 2))], axis=1)
    mean, cov = kf.initiate(boxes)
    fast_m, fast_p = kf.initiate(boxes, check=False)
    np.testing.assert_array_equal(fast_m, mean)
    np.testing.assert_array_equal(fast_p, cov)
    outside = np.ones(64, bool)
    outside[COV_BLOCKS] = False
    for _ in range(12):
        mean, cov = kf.predict(mean, cov)
        fast_m, fast_p = kf.predict(fast_m, fast_p)
        boxes = boxes + rng.normal(0, 3, boxes.shape)
        scale = rng.uniform(0.05, 1.0, 5) if nsa else None
        m_in, p_in = mean, cov
        kept = m_in.copy(), p_in.copy()
        mean, cov = kf.update(m_in, p_in, boxes, scale)
        unchecked = kf.update(m_in, p_in, boxes, scale, check=False)
        np.testing.assert_array_equal(m_in, kept[0])  # neither writes into its inputs
        np.testing.assert_array_equal(p_in, kept[1])
        np.testing.assert_array_equal(unchecked[0], mean)
        np.testing.assert_array_equal(unchecked[1], cov)
        flat = fast_p.reshape(-1, 64)
        blocks_in = flat[:, COV_BLOCKS]
        before = blocks_in.copy(), fast_m.copy()
        fast_m, flat[:, COV_BLOCKS] = kf.update(fast_m, blocks_in, boxes, scale, check=False)
        np.testing.assert_array_equal(blocks_in, before[0])  # the block form does not write its inputs
        np.testing.assert_array_equal(fast_m, mean)
        np.testing.assert_array_equal(fast_p, cov)
        assert not fast_p.reshape(-1, 64)[:, outside].any()
        checked = kf.update(before[1], before[0], boxes, scale)
        np.testing.assert_array_equal(checked[0], mean)
        np.testing.assert_array_equal(checked[1], flat[:, COV_BLOCKS])


@pytest.mark.parametrize("param", PARAMS)
def test_to_xyxy_into_an_array_equals_the_cast_boxes(param):
    rng = np.random.default_rng(3)
    kf = BoxKalman(param)
    mean, cov, boxes = random_states(rng, param, 6, blocks=True)
    mean, _ = kf.update(mean, cov, boxes)
    out = np.empty((6, 4), np.float32)
    assert kf.to_xyxy(mean, out=out) is out
    np.testing.assert_array_equal(out, kf.to_xyxy(mean).astype(np.float32))


def test_update_refuses_a_covariance_of_neither_form():
    kf = BoxKalman()
    mean, cov = kf.initiate(moving_boxes(0))
    with pytest.raises(InputError, match="cov"):
        kf.update(mean, cov.reshape(2, 64), moving_boxes(0))
    assert kf.update(mean[:0], np.zeros((0, 16)), np.zeros((0, 4)))[1].shape == (0, 16)


@pytest.mark.parametrize("param", PARAMS)
@pytest.mark.parametrize("nsa", [False, True])
def test_column_form_gives_the_row_forms_bits(param, nsa):
    """The trackers' column form (states one column per track, covariances as their blocks) over a
    history of births, predictions, updates of random subsets and shrinking boxes: every state,
    measurement and box is the row form's, bit for bit, and nothing is written into an input."""
    from robosight.track.kalman import COV_BLOCKS

    rng = np.random.default_rng(5)
    kf = BoxKalman(param)
    n = 9
    xy = rng.uniform(0, 500, (n, 2))
    boxes = np.concatenate([xy, xy + rng.uniform(5, 60, (n, 2))], axis=1)
    z_c = kf.measure_columns(np.ascontiguousarray(boxes.T))
    np.testing.assert_array_equal(z_c, kf.to_measurement(boxes).T)
    mean, cov = kf.initiate(boxes)
    mean_c, blocks_c = kf.initiate_columns(z_c)

    def same() -> None:
        np.testing.assert_array_equal(mean_c, mean.T)
        np.testing.assert_array_equal(blocks_c, cov.reshape(-1, 64)[:, COV_BLOCKS].T)
        np.testing.assert_array_equal(kf.to_xyxy_columns(mean_c), kf.to_xyxy(mean).astype(np.float32))

    same()
    shrinking = False
    for step in range(30):
        kept = mean_c.copy(), blocks_c.copy()
        mean, cov = kf.predict(mean, cov)
        new_c = kf.predict_columns(mean_c, blocks_c)
        np.testing.assert_array_equal(mean_c, kept[0])
        np.testing.assert_array_equal(blocks_c, kept[1])
        mean_c, blocks_c = new_c
        same()
        boxes = boxes + rng.normal(0, 3, boxes.shape)
        if step % 10 == 4:  # a box that collapses: its size velocity would turn the size negative
            boxes[0, 2:] = boxes[0, :2] + 0.1
        boxes[:, 2:] = np.maximum(boxes[:, 2:], boxes[:, :2] + 0.1)
        shrinking |= bool((mean[:, 2:4] + mean[:, 6:8] <= 0).any())
        trk = np.flatnonzero(rng.random(n) < 0.7)
        scale = rng.uniform(0.05, 1.0, trk.size) if nsa else None
        mean[trk], cov[trk] = kf.update(mean[trk], cov[trk], boxes[trk], scale)
        z_c = kf.measure_columns(np.ascontiguousarray(boxes.T))
        mean_c[:, trk], blocks_c[:, trk] = kf.update_columns(mean_c[:, trk], blocks_c[:, trk], z_c[:, trk], scale)
        same()
    assert shrinking  # the zeroing of predict was exercised
