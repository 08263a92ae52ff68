"""Camera-motion compensation on a panning camera: it estimates every frame's motion and removes most of
the ID switches the camera's motion causes (same tracker, same rendered frames and detections). Its cost
per frame is a row of `robosight bench track`, not a test (no wall-clock asserts)."""

from __future__ import annotations

import numpy as np

from robosight.bench.track import id_switches, panning_scene
from robosight.track import BoTSORTConfig, DefaultTracker
from robosight.track.cmc import CameraMotionEstimator

N_FRAMES = 120


def _idsw(cmc: str | None, images, dets) -> int:
    tracker = DefaultTracker(BoTSORTConfig(cmc=cmc))
    pairs = []
    for d, img in zip(dets, images):
        out = tracker.update(d, frame=img)
        pairs.append((out.data["truth_id"], out.tracker_id))
    return id_switches(pairs)


def test_id_switches_counts_changes_of_a_true_objects_track_id():
    a = np.array
    frames = [
        (a([1, 2, -1]), a([10, 20, 30])),
        (a([1, 2]), a([10, 21])),  # 2 switches to 21
        (a([2]), a([21])),  # 1 unseen: not a switch
        (a([1, 2, -1]), a([10, 20, 20])),  # 2 switches back to 20; the false positive is ignored
        (a([1]), a([11])),  # 1 switches to 11
    ]
    assert id_switches(frames) == 3


def test_cmc_at_least_halves_id_switches_on_a_panning_camera(capsys):
    images, dets, desc = panning_scene(N_FRAMES, seed=0)
    assert images[0].shape == (480, 640, 3)
    without = _idsw(None, images, dets)
    with_cmc = _idsw("sparse_flow", images, dets)
    with capsys.disabled():
        print(f"\n[{desc}] ID switches without CMC {without}, with CMC {with_cmc}")
    assert without >= 30  # the camera motion really breaks tracks here
    assert with_cmc <= 0.5 * without


def test_cmc_costs_no_id_switch_on_a_still_camera_and_removes_those_of_a_shaking_one():
    # CMC is on by default in `track run`: on a fixed camera it must find (near) identity motion and
    # leave the tracks as they were; a 3 px shake already breaks small boxes' tracks without it.
    images, dets, _ = panning_scene(N_FRAMES, seed=0, camera="still")
    est = CameraMotionEstimator("sparse_flow")
    moves = np.array([est(img, exclude_xyxy=d.xyxy) for d, img in zip(dets, images)])
    error = np.abs(moves - np.eye(2, 3))
    assert error[:, :, :2].max() < 0.005 and error[:, :, 2].max() < 0.5  # rotation/scale, shift (px)
    assert _idsw("sparse_flow", images, dets) <= _idsw(None, images, dets)
    images, dets, _ = panning_scene(N_FRAMES, seed=0, camera="shake")
    without = _idsw(None, images, dets)
    assert without >= 30 and _idsw("sparse_flow", images, dets) <= 0.25 * without


def test_cmc_estimates_every_frame_of_the_panning_scene():
    # The per-frame cost is measured by `robosight bench track` (panning scene), as a ratio to the tracker's
    # update without CMC in the same run; a test asserts behaviour only.
    images, dets, _ = panning_scene(60, seed=1)
    est = CameraMotionEstimator("sparse_flow")
    moves = [est(img, exclude_xyxy=d.xyxy) for d, img in zip(dets, images)]
    assert est.failures == 0 and est.frames == 60
    assert np.array_equal(moves[0], np.eye(2, 3))  # nothing to compare the first frame with
    # the camera pans (20, 5) px/frame with 5 px of shake: every later frame moves, about that much
    shift = np.array([m[:, 2] for m in moves[1:]])
    assert np.all(np.abs(shift).max(axis=1) > 1.0)
    assert 10.0 < np.median(np.abs(shift[:, 0])) < 30.0


def test_bench_panning_reports_the_cmc_cost_against_the_tracker_without_cmc():
    from robosight.bench.track import (
        TrackBenchResult,
        bench_panning,
        format_track_report,
    )

    p = bench_panning(12, seed=0, repeats=2)
    assert p.repeats == 2 and p.frames == 12
    for v in (p.cmc_best_ms, p.tracker_best_ms_without, p.tracker_best_ms_with, p.cmc_ratio, p.with_cmc_ratio):
        assert np.isfinite(v) and v > 0
    assert p.cmc_ratio == p.cmc_best_ms / p.tracker_best_ms_without
    text = format_track_report(TrackBenchResult([], p, {"machine": "test"}, []))
    assert "| CMC alone (CameraMotionEstimator, sparse_flow, 640x480) |" in text
    assert "tracker without CMC (cmc=None): the baseline" in text and "× tracker without CMC" in text
