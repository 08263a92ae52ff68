"""Video mode: ROI tracking finds what full-frame detection finds; temporal disambiguation; smoothing."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from robosight.bench.scenes import frontal_sequence, tracking_scene
from robosight.errors import InputError
from robosight.geometry import Transform
from robosight.markers import AmbiguityResolver, MarkerDetector, MarkerTracker
from robosight.markers.filter import PoseFilter


def test_tracking_mode_finds_the_same_markers_and_corners_as_full_frame_search():
    scene = tracking_scene(n_frames=24)
    full, tracker = MarkerDetector("6x6_250"), MarkerTracker(MarkerDetector("6x6_250"), full_frame_every=10)
    for i in range(scene.n_frames):
        gray = cv2.cvtColor(scene.frame(i)[1].image, cv2.COLOR_BGR2GRAY)
        a, b = full(gray, scene.camera), tracker(gray, scene.camera)
        assert sorted(a.ids.tolist()) == sorted(b.ids.tolist())
        assert len(a) == 10
        ia, ib = np.argsort(a.ids), np.argsort(b.ids)
        assert np.abs(a.corners[ia] - b.corners[ib]).max() < 0.05
    assert tracker.roi_frames >= 18 and tracker.full_frames <= 6  # the ROI path is what ran


def test_tracking_mode_falls_back_to_the_full_frame_when_a_marker_jumps():
    scene = tracking_scene(n_frames=3)
    tracker = MarkerTracker(MarkerDetector("6x6_250"), full_frame_every=100)
    g0 = cv2.cvtColor(scene.frame(0)[1].image, cv2.COLOR_BGR2GRAY)
    assert len(tracker(g0, scene.camera)) == 10
    shifted = np.roll(g0, 200, axis=1)  # every marker jumps 200 px: predictions are all wrong
    found = tracker(shifted, scene.camera)
    assert tracker.full_frames == 2 and len(found) >= 8
    with pytest.raises(InputError):
        MarkerTracker(MarkerDetector(), full_frame_every=0)


def _flip_shares(distance_m, seed=0):
    resolver = AmbiguityResolver()
    single, resolved = [], []
    for i, T, pose in frontal_sequence(distance_m, seed=seed):
        single.append(np.degrees(T.distance_to(pose.T_cam_marker)[1]))
        resolved.append(np.degrees(T.distance_to(resolver.update([pose], i)[0].T_cam_marker)[1]))
    assert len(resolved) >= 85
    return np.mean(np.array(single) > 10), np.mean(np.array(resolved) > 10)


@pytest.mark.parametrize("distance_m", [0.7, 1.0])
def test_frontal_views_at_up_to_1m_flip_in_under_5_percent_of_frames(distance_m):
    single, resolved = _flip_shares(distance_m)
    assert resolved < 0.05 and resolved <= single


def test_at_1_5m_temporal_resolution_does_not_make_rotations_worse():
    # A 5 cm marker at 1.5 m is ~20 px: rotation is noise-limited and 5-18 % of frames stay >10 deg
    # off either way; the resolver must not add flips of its own.
    for seed in (0, 1):
        single, resolved = _flip_shares(1.5, seed)
        assert resolved <= single + 0.03


def _noisy(T, rng, sigma_m=0.001, sigma_rad=0.01):
    dR = Transform.from_rvec_tvec(rng.normal(0, sigma_rad, 3), [0, 0, 0]).rotation
    return Transform.from_rt(T.rotation @ dR, T.translation + rng.normal(0, sigma_m, 3))


def test_pose_filter_reduces_noise_follows_a_step_at_once_and_a_ramp_without_lag():
    rng = np.random.default_rng(0)
    f = PoseFilter()
    err_out, err_in = [], []
    for i in range(200):
        x = 0.5 if i < 100 else 0.55  # a 5 cm step at frame 100
        x += 0.1 * (i - 150) / 30 if i >= 150 else 0.0  # then a 10 cm/s ramp
        T = Transform.from_rpy(np.pi + 0.1, 0.05, 0.2, (x, 0.1, 1.0))
        m = _noisy(T, rng)
        err_out.append(f.update(m, i / 30).distance_to(T))
        err_in.append(m.distance_to(T))
    o, m = np.array(err_out), np.array(err_in)
    rms = lambda a: float(np.sqrt((a**2).mean()))  # noqa: E731
    assert rms(o[20:99, 0]) < 0.75 * rms(m[20:99, 0])  # smoother in translation
    assert rms(o[20:99, 1]) < 0.75 * rms(m[20:99, 1])  # ... and in rotation
    assert o[100, 0] < 0.005  # the step frame itself is already on the new pose (0 frames of lag)
    assert o[170:200, 0].mean() < 1.5 * m[170:200, 0].mean()  # no growing lag on the ramp


def test_pose_filter_restarts_after_a_gap_and_checks_its_settings():
    f = PoseFilter(max_gap_s=0.2)
    a = Transform.from_rpy(np.pi, 0, 0, (0, 0, 1))
    b = Transform.from_rpy(np.pi, 0, 0, (0.001, 0, 1))
    f.update(a, 0.0)
    assert f.update(b, 1.0) == b  # 1 s later: a fresh start returns the measurement
    with pytest.raises(InputError):
        PoseFilter(alpha=0)
