"""Synthetic box scenes: ground truth follows the stated motion, and rendered objects are where it says."""

from __future__ import annotations

import numpy as np
import pytest

from robosight.detect.detections import box_iou
from robosight.errors import InputError
from robosight.synth.boxes import BoxScene, detections_for


def _tracks(scene: BoxScene) -> dict[int, dict[int, np.ndarray]]:
    """truth id -> {frame: box}."""
    out: dict[int, dict[int, np.ndarray]] = {}
    for i in range(len(scene)):
        t = scene.truth(i)
        for tid, box in zip(t.ids, t.xyxy):
            out.setdefault(int(tid), {})[i] = box.astype(np.float64)
    return out


def _inside(box: np.ndarray, w: int = 640, h: int = 480, margin: float = 1.0) -> bool:
    return bool(box[0] > margin and box[1] > margin and box[2] < w - margin and box[3] < h - margin)


def test_same_seed_same_scene_and_another_seed_another():
    a, b, c = (BoxScene(8, 30, seed=s, n_occluders=2) for s in (4, 4, 5))
    for i in (0, 10, 29):
        ta, tb = a.truth(i), b.truth(i)
        assert np.array_equal(ta.xyxy, tb.xyxy) and np.array_equal(ta.ids, tb.ids)
    assert not np.array_equal(a.truth(10).xyxy, c.truth(10).xyxy)


def test_noise_free_objects_move_at_constant_velocity():
    scene = BoxScene(6, 40, seed=1, accel_noise_px=0.0, turn_prob=0.0, initial_fraction=1.0)
    checked = 0
    for frames in _tracks(scene).values():
        idx = sorted(i for i, b in frames.items() if _inside(b))
        for i in idx:
            if i + 1 in frames and i + 2 in frames and _inside(frames[i + 2]):
                second = frames[i + 2] - 2 * frames[i + 1] + frames[i]
                assert np.abs(second).max() < 1e-3
                checked += 1
    assert checked > 50


@pytest.mark.parametrize("rotation_deg", [0.0, 0.3])
def test_static_objects_move_in_the_image_exactly_by_the_camera_affine(rotation_deg):
    scene = BoxScene(
        6, 30, seed=3, speed_px=(0.0, 0.0), accel_noise_px=0.0, initial_fraction=1.0,
        camera_velocity_px=(2.5, -1.0), camera_rotation_deg=rotation_deg, camera_shake_px=0.8,
    )
    checked = 0
    for i in range(1, 30):
        prev, cur = scene.truth(i - 1), scene.truth(i)
        a = cur.camera_affine
        for tid, box in zip(cur.ids, cur.xyxy):
            j = np.flatnonzero(prev.ids == tid)
            if len(j) == 0 or not (_inside(box) and _inside(prev.xyxy[j[0]])):
                continue
            pb = prev.xyxy[j[0]].astype(np.float64)
            centre_prev = (pb[:2] + pb[2:]) / 2
            centre_cur = (box[:2].astype(np.float64) + box[2:]) / 2
            np.testing.assert_allclose(a[:, :2] @ centre_prev + a[:, 2], centre_cur, atol=1e-3)
            if rotation_deg == 0.0:
                np.testing.assert_allclose(box - pb, np.tile(a[:, 2], 2), atol=1e-3)
            checked += 1
    assert checked > 60


def test_objects_enter_and_leave_and_never_come_back():
    scene = BoxScene(20, 150, seed=7, initial_fraction=0.3, speed_px=(3.0, 6.0))
    tracks = _tracks(scene)
    first = [min(f) for f in tracks.values()]
    last = [max(f) for f in tracks.values()]
    assert any(f > 0 for f in first), "some objects should enter after frame 0"
    assert any(lf < 149 for lf in last), "some objects should leave before the end"
    for frames in tracks.values():
        idx = sorted(frames)
        assert idx == list(range(idx[0], idx[-1] + 1)), "presence must be one contiguous run"
    for i in range(0, 150, 10):
        t = scene.truth(i)
        assert np.all(t.xyxy[:, :2] >= 0) and np.all(t.xyxy[:, 2] <= 640) and np.all(t.xyxy[:, 3] <= 480)
        assert len(np.unique(t.ids)) == len(t.ids)


def test_bounce_keeps_every_object_in_view_for_the_whole_sequence():
    scene = BoxScene(4, 120, seed=2, boundary="bounce", speed_px=(4.0, 8.0))
    assert all(len(scene.truth(i)) == 4 for i in range(120))


def test_crossing_pairs_meet():
    scene = BoxScene(0, 120, seed=11, n_crossing_pairs=3, accel_noise_px=0.0)
    tracks = _tracks(scene)
    for p in range(3):
        a, b = tracks[2 * p + 1], tracks[2 * p + 2]
        common = sorted(set(a) & set(b))
        best = max(float(box_iou(a[i][None], b[i][None])[0, 0]) for i in common)
        assert best > 0.2


def test_scripted_occlusion_hides_an_object_for_exactly_k_frames():
    scene = BoxScene(3, 30, seed=0, boundary="bounce", occlusions=[(2, 10, 5)])
    vis = [float(scene.truth(i).visibility[scene.truth(i).ids == 2][0]) for i in range(30)]
    hidden = [i for i, v in enumerate(vis) if v == 0.0]
    assert hidden == list(range(10, 15))
    assert 2 in scene.truth(12).ids and 2 not in scene.truth(12).visible(0.5).ids


def test_pillars_hide_objects_passing_behind_them():
    kw = dict(seed=5, boundary="bounce", speed_px=(4.0, 6.0))
    with_pillars = BoxScene(6, 100, n_occluders=4, occluder_width_px=(60.0, 80.0), **kw)
    without = BoxScene(6, 100, **kw)  # the pillars are drawn last: same object motion
    vis = np.stack([with_pillars.truth(i).visibility for i in range(100)])
    vis_free = np.stack([without.truth(i).visibility for i in range(100)])
    assert np.all((vis >= 0) & (vis <= 1))
    assert np.all(vis <= vis_free + 1e-6)
    assert ((vis < 0.5) & (vis_free == 1)).mean() > 0.02  # a noticeable share hidden by a pillar
    hidden_runs = np.diff(np.concatenate([[0], (vis < 0.5).any(axis=1).astype(int), [0]]))
    assert (hidden_runs == 1).sum() >= 1 and (hidden_runs == -1).sum() >= 1  # hidden, then seen again


def test_perfect_detector_returns_the_visible_truth():
    scene = BoxScene(8, 10, seed=1, boundary="bounce", n_occluders=2)
    t = scene.truth(5)
    det = detections_for(t, np.random.default_rng(0), miss_rate=0.0, fp_rate=0.0, box_noise_px=0.0)
    vis = t.visible(0.5)
    order = np.argsort(det.data["truth_id"])
    assert np.array_equal(det.data["truth_id"][order], np.sort(vis.ids))
    np.testing.assert_allclose(det.xyxy[order], vis.xyxy[np.argsort(vis.ids)], atol=1e-4)


def test_noisy_detector_statistics():
    scene = BoxScene(10, 200, seed=3, boundary="bounce")
    rng = np.random.default_rng(1)
    n_true = n_hit = n_fp = 0
    errors = []
    for i in range(200):
        t = scene.truth(i).visible(0.5)
        det = scene.detections(i, rng, miss_rate=0.2, fp_rate=1.0, box_noise_px=3.0)
        tid = det.data["truth_id"]
        n_true += len(t)
        n_hit += int((tid >= 0).sum())
        n_fp += int((tid < 0).sum())
        for row in np.flatnonzero(tid >= 0):
            errors.append(det.xyxy[row] - t.xyxy[t.ids == tid[row]][0])
        assert np.all((det.confidence >= 0) & (det.confidence <= 1))
    assert abs(n_hit / n_true - 0.8) < 0.03
    assert abs(n_fp / 200 - 1.0) < 0.2
    # clipping at the image border shrinks the spread a little
    assert 2.0 < float(np.std(np.concatenate(errors))) < 3.3


def test_rendered_objects_are_where_the_truth_says():
    kw = dict(seed=9, camera_velocity_px=(2.0, 1.0), camera_rotation_deg=0.2)
    scene = BoxScene(8, 30, boundary="bounce", **kw)
    empty = BoxScene(0, 30, **kw)  # same camera path and seed: the same background
    for i in (0, 17, 29):
        frame = scene.render_frame(i)
        assert frame.image.shape == (480, 640, 3) and frame.image.dtype == np.uint8
        np.testing.assert_allclose(frame.camera_affine, scene.camera_affine(i))
        diff = np.abs(frame.image.astype(int) - empty.render_frame(i).image.astype(int)).max(axis=2) > 0
        in_boxes = np.zeros_like(diff)
        for x1, y1, x2, y2 in frame.xyxy:
            in_boxes[int(np.floor(y1)) : int(np.ceil(y2)), int(np.floor(x1)) : int(np.ceil(x2))] = True
        assert not np.any(diff & ~in_boxes), "object pixels outside every truth box"
        vis = scene.truth(i).visibility
        for (x1, y1, x2, y2), v in zip(frame.xyxy, vis):
            if v < 1:
                continue
            inner = diff[int(np.ceil(y1)) + 2 : int(y2) - 2, int(np.ceil(x1)) + 2 : int(x2) - 2]
            # under a camera roll the box encloses a rotated rectangle; its inner part is the object
            assert inner.mean() > 0.8


def test_rendering_is_deterministic():
    a = BoxScene(5, 5, seed=4, n_occluders=2).render_frame(3).image
    b = BoxScene(5, 5, seed=4, n_occluders=2).render_frame(3).image
    assert np.array_equal(a, b)


def test_bad_parameters_are_refused():
    with pytest.raises(InputError):
        BoxScene(-1)
    with pytest.raises(InputError, match="boundary"):
        BoxScene(3, boundary="wrap")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="speed_px"):
        BoxScene(3, speed_px=(5.0, 1.0))
    with pytest.raises(InputError, match="occlusions"):
        BoxScene(3, occlusions=[(9, 0, 3)])
    with pytest.raises(InputError, match="out of range"):
        BoxScene(3, 10).truth(10)
