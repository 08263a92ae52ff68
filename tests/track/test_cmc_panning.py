"""Camera-motion compensation on a panning camera: cheap enough per 640x480 frame, and it removes most of
the ID switches the camera's motion causes (same tracker, same rendered frames and detections)."""

from __future__ import annotations

import time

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


def test_cmc_costs_at_most_3_ms_per_640x480_frame(capsys):
    images, dets, _ = panning_scene(60, seed=1)
    # Best of three passes per frame: the cost of the work, not of whatever else shares the machine.
    per_frame = np.full(len(images), np.inf)
    for _ in range(3):
        est = CameraMotionEstimator("sparse_flow")
        for i, (d, img) in enumerate(zip(dets, images)):
            t0 = time.perf_counter()
            est(img, exclude_xyxy=d.xyxy)
            per_frame[i] = min(per_frame[i], (time.perf_counter() - t0) * 1e3)
        assert est.failures == 0
    median = float(np.median(per_frame[1:]))
    with capsys.disabled():
        print(f"\nCMC sparse_flow 640x480: median {median:.2f} ms/frame (best of 3 per frame)")
    assert median <= 3.0
