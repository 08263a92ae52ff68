"""Tracklet linking by motion (robosight.track.offline.link_tracklets, offline_postprocess), on synthetic
ground truth: objects at constant velocity whose tracks a tracker broke in two."""

from __future__ import annotations

import numpy as np
import pytest

from robosight.detect import Detections
from robosight.errors import InputError, ParameterError
from robosight.track.offline import link_tracklets, offline_postprocess


def box(x: float, y: float, h: float = 80.0) -> list[float]:
    return [x, y, x + 0.4 * h, y + h]


def tracks(n_frames: int, pieces: list[tuple[int, int, int, tuple[float, float, float, float]]]) -> list[Detections]:
    """Tracker-style output of ``pieces``: (tracker id, first frame, last frame, (x0, y0, vx, vy)), each the
    object at x0 + vx f, y0 + vy f in frame f."""
    out = []
    for f in range(n_frames):
        rows = [(tid, box(x0 + vx * f, y0 + vy * f)) for tid, a, b, (x0, y0, vx, vy) in pieces if a <= f <= b]
        xyxy = np.array([r[1] for r in rows], np.float32).reshape(-1, 4)
        out.append(Detections(xyxy, np.full(len(rows), 0.9, np.float32), np.zeros(len(rows), np.int32),
                              tracker_id=np.array([r[0] for r in rows], np.int64),
                              data={"truth": np.array([r[0] % 100 for r in rows])}))
    return out


def ids_by_frame(frames: list[Detections]) -> list[list[int]]:
    return [sorted(d.tracker_id.tolist()) if len(d) else [] for d in frames]


def test_two_walkers_occluded_for_30_frames_get_their_own_ids_back():
    a, b = (100.0, 100.0, 3.0, 0.0), (100.0, 300.0, 2.0, 1.0)
    frames = tracks(100, [(1, 0, 39, a), (2, 0, 44, b), (101, 70, 99, a), (102, 75, 99, b)])
    out = link_tracklets(frames)
    assert ids_by_frame(out)[80] == [1, 2]
    for d in out:  # each row keeps its object's id: 101 -> 1, 102 -> 2
        if len(d):
            np.testing.assert_array_equal(d.tracker_id, d.data["truth"])
    assert ids_by_frame(frames)[80] == [101, 102]  # the input is not modified


def test_a_far_start_a_long_gap_or_a_different_height_is_not_linked():
    a = (100.0, 100.0, 3.0, 0.0)
    far = (600.0, 100.0, 3.0, 0.0)
    frames = tracks(200, [(1, 0, 39, a), (2, 50, 99, far)])
    assert ids_by_frame(link_tracklets(frames))[60] == [2]
    frames = tracks(200, [(1, 0, 39, a), (2, 130, 199, a)])  # 90 frames missing > max_gap 80
    assert ids_by_frame(link_tracklets(frames))[150] == [2]
    assert ids_by_frame(link_tracklets(frames, max_gap=90))[150] == [1]
    tall = [Detections(d.xyxy * np.array([1, 1, 1, 2], np.float32) if d.tracker_id.tolist() == [2] else d.xyxy,
                       d.confidence, d.class_id, tracker_id=d.tracker_id) if len(d) else d
            for d in tracks(100, [(1, 0, 39, a), (2, 50, 99, a)])]
    assert ids_by_frame(link_tracklets(tall))[60] == [2]  # twice as tall: another object


def test_tracks_overlapping_in_time_are_never_joined():
    a = (100.0, 100.0, 3.0, 0.0)
    frames = tracks(80, [(1, 0, 40, a), (2, 40, 79, a)])  # both in frame 40
    assert ids_by_frame(link_tracklets(frames))[60] == [2]


def test_a_chain_takes_the_first_id():
    a = (100.0, 100.0, 2.0, 0.0)
    frames = tracks(150, [(1, 0, 29, a), (2, 45, 79, a), (3, 95, 149, a)])
    out = link_tracklets(frames)
    assert {tuple(x) for x in ids_by_frame(out) if x} == {(1,)}


def test_distinct_refuses_a_guess_between_two_close_candidates():
    # Two walkers side by side, 30 px apart (less than a box height), both lost and found again 12 px
    # nearer each other: each one's own continuation is nearest, but the other's is nearly as near.
    a, b = (100.0, 100.0, 3.0, 0.0), (100.0, 130.0, 3.0, 0.0)
    a2, b2 = (100.0, 112.0, 3.0, 0.0), (100.0, 118.0, 3.0, 0.0)
    frames = tracks(100, [(1, 0, 39, a), (2, 0, 39, b), (101, 60, 99, a2), (102, 60, 99, b2)])
    assert ids_by_frame(link_tracklets(frames, distinct=None))[70] == [1, 2]  # nearest: right here
    assert ids_by_frame(link_tracklets(frames))[70] == [101, 102]  # but not distinct enough to say


def test_offline_postprocess_links_then_fills_the_hole_under_one_id():
    a = (100.0, 100.0, 3.0, 0.0)
    frames = tracks(60, [(1, 0, 19, a), (2, 30, 59, a)])  # 10 frames missing
    out = offline_postprocess(frames, max_gap=20, smooth=None)
    assert all(ids_by_frame(out)[f] == [1] for f in range(60))
    np.testing.assert_allclose(out[25].xyxy[0], box(100.0 + 3.0 * 25, 100.0), atol=1e-3)
    plain = offline_postprocess(frames, max_gap=20, smooth=None, link=False)
    assert ids_by_frame(plain)[25] == [] and ids_by_frame(plain)[40] == [2]


def test_linking_cuts_id_switches_behind_pillars():
    """30 objects walking behind 4 pillars (the synthetic check of bench track-cv): the default tracker's
    tracks, linked, switch ids less often against the truth."""
    from robosight.bench.track import id_switches
    from robosight.bench.track_cv import occlusion_frames
    from robosight.track import BoTSORT

    tracker = BoTSORT()
    outs = [tracker.update(d) for d in occlusion_frames()]
    linked = link_tracklets(outs)
    before = id_switches([(d.data["truth_id"], d.tracker_id) for d in outs])
    after = id_switches([(d.data["truth_id"], d.tracker_id) for d in linked])
    n_ids = len({int(i) for d in linked for i in d.tracker_id})
    assert after < before
    assert n_ids < len({int(i) for d in outs for i in d.tracker_id})


def test_bad_input():
    frames = tracks(10, [(1, 0, 9, (0.0, 0.0, 1.0, 0.0))])
    for kw in ({"max_gap": -1}, {"max_gap": 2.5}, {"max_distance": -1.0}, {"max_distance": float("nan")},
               {"max_height_ratio": 0.5}, {"distinct": 0.0}, {"distinct": 1.5}, {"distinct": True}):
        with pytest.raises(ParameterError):
            link_tracklets(frames, **kw)
    untracked = Detections(np.zeros((1, 4), np.float32) + [0, 0, 1, 1], np.ones(1, np.float32), np.zeros(1, np.int32))
    with pytest.raises(InputError, match="frame 1"):
        link_tracklets([frames[0], untracked])
    assert link_tracklets([]) == []
    assert ids_by_frame(link_tracklets([Detections.empty()] * 3)) == [[], [], []]
