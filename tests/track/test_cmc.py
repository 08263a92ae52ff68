"""Camera-motion compensation recovers known image motions; the box and Kalman-state warps agree."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from robosight.errors import InputError
from robosight.synth.boxes import BoxScene
from robosight.track.cmc import CameraMotionEstimator, state_warp_matrix, warp_boxes, warp_kalman_states

W, H = 640, 480


def _texture(h: int, w: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    n = rng.normal(0, 1, (h, w)).astype(np.float32)
    img = cv2.GaussianBlur(n, (0, 0), 2.0) * 3 + cv2.GaussianBlur(n, (0, 0), 8.0) * 10
    img = cv2.normalize(img, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    return cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)


def _similarity(deg: float, tx: float, ty: float, centre=(W / 2, H / 2), scale: float = 1.0) -> np.ndarray:
    """Corner-convention affine: rotate/scale by ``deg``/``scale`` about ``centre``, then translate."""
    a = np.deg2rad(deg)
    r = scale * np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    c = np.asarray(centre, float)
    return np.hstack([r, (c - r @ c + (tx, ty))[:, None]])


def _warp_image(img: np.ndarray, affine_corner: np.ndarray) -> np.ndarray:
    """``img`` moved by a corner-convention affine (cv2.warpAffine works in pixel-centre coordinates)."""
    t = np.array([[1, 0, 0.5], [0, 1, 0.5], [0, 0, 1.0]])
    m = (np.linalg.inv(t) @ np.vstack([affine_corner, [0, 0, 1]]) @ t)[:2]
    return cv2.warpAffine(img, m, (img.shape[1], img.shape[0]), flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)


def _max_error_px(est: np.ndarray, true: np.ndarray) -> float:
    """Largest displacement difference over the image (corners and centre), px."""
    pts = np.array([[0, 0], [W, 0], [0, H], [W, H], [W / 2, H / 2]], float)
    return float(np.abs(pts @ est[:, :2].T + est[:, 2] - (pts @ true[:, :2].T + true[:, 2])).max())


def _angle_deg(a: np.ndarray) -> float:
    return float(np.degrees(np.arctan2(a[1, 0], a[0, 0])))


BIG = _texture(H + 200, W + 200, seed=1)
BASE = BIG[100 : 100 + H, 100 : 100 + W].copy()


@pytest.mark.parametrize(
    "deg,tx,ty",
    [(0.0, 3.7, -2.2), (1.5, -4.3, 1.1), (-2.5, 0.4, 6.8), (0.6, 0.0, 0.0), (0.0, 12.5, 8.25)],
)
@pytest.mark.parametrize("model", ["similarity", "affine"])
def test_known_shift_and_rotation_is_recovered_within_0p2_px_and_0p1_deg(deg, tx, ty, model):
    true = _similarity(deg, tx, ty)
    est = CameraMotionEstimator(model=model)
    assert np.array_equal(est(BASE), np.eye(2, 3))  # first frame
    got = est(_warp_image(BASE, true))
    assert got.shape == (2, 3) and got.dtype == np.float64
    assert _max_error_px(got, true) < 0.2
    assert abs(_angle_deg(got) - deg) < 0.1
    assert est.failures == 0


def test_static_frames_give_the_identity():
    est = CameraMotionEstimator()
    for _ in range(5):
        a = est(BASE)
        assert np.abs(a - np.eye(2, 3)).max() < 1e-3
    assert est.failures == 0 and est.frames == 5


def test_orb_method_recovers_a_shift_roughly():
    true = _similarity(1.0, 5.0, -3.0)
    est = CameraMotionEstimator("orb")
    est(BASE)
    assert _max_error_px(est(_warp_image(BASE, true)), true) < 2.0


def test_featureless_frames_fail_to_identity_and_are_counted():
    est = CameraMotionEstimator()
    flat = np.full((H, W, 3), 128, np.uint8)
    assert np.array_equal(est(flat), np.eye(2, 3))
    assert np.array_equal(est(flat), np.eye(2, 3))
    assert est.failures == 1  # the first frame is not a failure


def test_moving_object_inside_excluded_box_does_not_bias_the_estimate():
    true = _similarity(0.0, 2.0, 1.0)
    prev = BASE.copy()
    cur = _warp_image(BASE, true)
    # a large independently moving textured object, shifted by (25, 0) px instead of (2, 1)
    obj = _texture(200, 260, seed=5)
    prev[100:300, 100:360] = obj
    cur[101:301, 127:387] = obj
    boxes = np.array([[90, 90, 400, 310]], np.float32)
    est = CameraMotionEstimator()
    est(prev, exclude_xyxy=boxes)
    assert _max_error_px(est(cur, exclude_xyxy=boxes), true) < 0.2


def test_panning_rendered_scene_is_tracked_over_many_frames():
    scene = BoxScene(6, 40, seed=2, camera_velocity_px=(3.0, -1.5), camera_rotation_deg=0.15, camera_shake_px=0.7)
    est = CameraMotionEstimator()
    errors = []
    for i in range(40):
        frame = scene.render_frame(i)
        got = est(frame.image, exclude_xyxy=frame.xyxy)
        if i:
            errors.append(_max_error_px(got, frame.camera_affine))
    assert est.failures == 0
    assert np.median(errors) < 0.15 and max(errors) < 0.25


def test_bad_inputs_are_refused():
    with pytest.raises(InputError, match="sparse_flow"):
        CameraMotionEstimator("sift")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="model"):
        CameraMotionEstimator(model="homography")  # type: ignore[arg-type]
    est = CameraMotionEstimator()
    est(BASE)
    with pytest.raises(InputError, match="size changed"):
        est(BASE[:200])
    with pytest.raises(InputError, match="8-bit"):
        est(BASE.astype(np.float32))


# --- warps ------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "affine,box,expected",
    [
        # pure translation
        (_similarity(0, 5, -3, centre=(0, 0)), [10, 20, 30, 60], [15, 17, 35, 57]),
        # 90 degrees about the origin: centre (20, 40) -> (-40, 20); w, h unchanged (not swapped)
        (_similarity(90, 0, 0, centre=(0, 0)), [10, 20, 30, 60], [-50, 0, -30, 40]),
        # scale 2 about the origin: everything doubles
        (_similarity(0, 0, 0, centre=(0, 0), scale=2.0), [10, 20, 30, 60], [20, 40, 60, 120]),
        # anisotropic scale (x3, y0.5) + translation
        (np.array([[3.0, 0, 1], [0, 0.5, 2]]), [10, 20, 30, 60], [31, 12, 91, 32]),
    ],
)
def test_warp_boxes_hand_worked_cases(affine, box, expected):
    np.testing.assert_allclose(warp_boxes([box], affine)[0], expected, atol=1e-4)


def test_warp_boxes_enclose_gives_the_box_around_rotated_corners():
    a = _similarity(90, 0, 0, centre=(0, 0))
    np.testing.assert_allclose(warp_boxes([[10, 20, 30, 60]], a, enclose=True)[0], [-60, 10, -20, 30], atol=1e-4)


def _state_to_xyxy(mean, parametrization):
    w = mean[:, 2] * mean[:, 3] if parametrization == "xyah" else mean[:, 2]
    h = mean[:, 3]
    return np.column_stack([mean[:, 0] - w / 2, mean[:, 1] - h / 2, mean[:, 0] + w / 2, mean[:, 1] + h / 2])


@pytest.mark.parametrize("parametrization", ["xyah", "xywh"])
@pytest.mark.parametrize(
    "affine",
    [_similarity(3.0, 4.0, -2.0), _similarity(-1.0, 0.5, 0.5, scale=1.05), np.array([[1.1, 0.05, 3], [-0.02, 0.9, -1]])],
)
def test_state_warp_agrees_with_box_warp_and_moves_velocity_without_translation(parametrization, affine):
    rng = np.random.default_rng(0)
    t = 6
    boxes = np.column_stack([rng.uniform(0, 500, t), rng.uniform(0, 400, t)])
    boxes = np.hstack([boxes, boxes + rng.uniform(10, 80, (t, 2))])
    w, h = boxes[:, 2] - boxes[:, 0], boxes[:, 3] - boxes[:, 1]
    third = w / h if parametrization == "xyah" else w
    vel = rng.normal(0, 2, (t, 4))
    mean = np.column_stack([(boxes[:, 0] + boxes[:, 2]) / 2, (boxes[:, 1] + boxes[:, 3]) / 2, third, h, vel])
    a_mat = rng.normal(size=(t, 8, 8))
    cov = a_mat @ a_mat.transpose(0, 2, 1) + np.eye(8)
    mean0, cov0 = mean.copy(), cov.copy()
    m2, p2 = warp_kalman_states(mean, cov, affine, parametrization)
    assert np.array_equal(mean, mean0) and np.array_equal(cov, cov0)  # inputs untouched
    np.testing.assert_allclose(_state_to_xyxy(m2, parametrization), warp_boxes(boxes, affine), atol=1e-3)
    # the centre velocity is rotated/scaled, not translated
    np.testing.assert_allclose(m2[:, 4:6], vel[:, :2] @ affine[:, :2].T, atol=1e-9)
    # covariance: F P F^T, still symmetric positive definite
    f, _ = state_warp_matrix(affine, parametrization)
    np.testing.assert_allclose(p2, f @ cov @ f.T, atol=1e-9)
    assert np.all(np.linalg.eigvalsh(p2) > 0)
    if parametrization == "xyah" and np.allclose(affine[:, :2] @ affine[:, :2].T, affine[0, 0] ** 2 + affine[1, 0] ** 2):
        np.testing.assert_allclose(m2[:, 2], mean[:, 2])  # a similarity keeps the aspect


def test_state_warp_with_the_kalman_filters_own_conversion():
    kalman = pytest.importorskip("robosight.track.kalman")
    kf = kalman.BoxKalman("xyah")
    boxes = np.array([[100, 120, 160, 260], [300, 50, 330, 90]], float)
    mean, cov = kf.initiate(boxes)
    affine = _similarity(2.0, -6.0, 3.0)
    m2, _ = warp_kalman_states(mean, cov, affine, "xyah")
    np.testing.assert_allclose(kf.to_xyxy(m2), warp_boxes(boxes, affine), atol=1e-3)


def test_warp_kalman_states_refuses_wrong_shapes():
    with pytest.raises(InputError, match="mean"):
        warp_kalman_states(np.zeros((2, 7)), np.zeros((2, 8, 8)), np.eye(2, 3))
    with pytest.raises(InputError, match="cov"):
        warp_kalman_states(np.zeros((2, 8)), np.zeros((3, 8, 8)), np.eye(2, 3))
    with pytest.raises(InputError, match="affine"):
        warp_boxes([[0, 0, 1, 1]], np.eye(3))
