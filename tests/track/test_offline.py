"""Offline gap interpolation and GSI smoothing (robosight.track.offline), on synthetic ground truth."""

from __future__ import annotations

import numpy as np
import pytest

from robosight.detect import Detections
from robosight.errors import InputError, ParameterError
from robosight.track import BoTSORT, BoTSORTConfig
from robosight.track.offline import gsi_length_scale, interpolate_tracks


def truth_box(track: int, f: int) -> np.ndarray:
    """Track ``track`` walking at constant velocity: its xyxy box in frame ``f``."""
    x, y = 40.0 + 150 * track + 3.0 * f, 60.0 + 40 * track + 0.5 * f
    return np.array([x, y, x + 30 + 0.1 * f, y + 80 + 0.2 * f])


def frames_with_holes(n_frames: int, holes: dict[int, set[int]], noise: float = 0.0, seed: int = 0
                      ) -> list[Detections]:
    """Tracker-style output: tracks 0..len(holes)-1 (ids 10, 11, ...) in every frame but their holes."""
    rng = np.random.default_rng(seed)
    out = []
    for f in range(n_frames):
        rows = [k for k in sorted(holes) if f not in holes[k]]
        xyxy = np.array([truth_box(k, f) for k in rows]).reshape(-1, 4)
        xyxy = xyxy + rng.normal(0, noise, xyxy.shape)
        out.append(Detections(xyxy.astype(np.float32), np.full(len(rows), 0.8, np.float32),
                              np.zeros(len(rows), np.int32), tracker_id=np.array(rows, np.int64) + 10,
                              data={"input_index": np.arange(len(rows))}))
    return out


def test_a_hole_is_filled_with_the_true_boxes_and_the_ids_kept():
    frames = frames_with_holes(30, {0: set(range(10, 16)), 1: set()})
    out = interpolate_tracks(frames, max_gap=10)
    assert len(out) == 30
    for f in range(10, 16):
        d = out[f]
        assert sorted(d.tracker_id.tolist()) == [10, 11]
        filled = d.data["interpolated"]
        assert filled.tolist() == [False, True]  # input rows first, filled rows after
        assert d.tracker_id[filled].tolist() == [10]
        assert d.data["input_index"][filled].tolist() == [-1]
        np.testing.assert_allclose(d.xyxy[filled][0], truth_box(0, f), atol=1e-3)
    # Frames without holes are unchanged.
    for f in (0, 9, 16, 29):
        np.testing.assert_array_equal(out[f].xyxy, frames[f].xyxy)
        np.testing.assert_array_equal(out[f].tracker_id, frames[f].tracker_id)
        assert not out[f].data["interpolated"].any()


def test_no_box_is_invented_beyond_max_gap_or_outside_a_track():
    # Track 10: a 4-frame hole (filled) and an 8-frame hole (longer than max_gap 5, left open); it
    # starts at frame 3 and ends at frame 35; track 11 is always there.
    holes = {0: {0, 1, 2, *range(8, 12), *range(20, 28), *range(36, 40)}, 1: set()}
    frames = frames_with_holes(40, holes)
    out = interpolate_tracks(frames, max_gap=5)
    has_10 = [bool((d.tracker_id == 10).any()) for d in out]
    expected = [not (f in {0, 1, 2} or 20 <= f < 28 or f >= 36) for f in range(40)]
    assert has_10 == expected
    assert sum(int(d.data["interpolated"].sum()) for d in out) == 4
    # max_gap 0 fills nothing.
    out0 = interpolate_tracks(frames, max_gap=0)
    assert [len(d) for d in out0] == [len(d) for d in frames]


def test_the_input_is_not_modified():
    frames = frames_with_holes(20, {0: {5, 6}})
    before = [d.xyxy.copy() for d in frames]
    interpolate_tracks(frames, max_gap=5, smooth=10.0)
    for d, b in zip(frames, before):
        np.testing.assert_array_equal(d.xyxy, b)


def test_gaussian_smoothing_brings_noisy_boxes_closer_to_the_truth():
    holes = {0: set(range(20, 26)), 1: set(range(40, 44))}
    frames = frames_with_holes(80, holes, noise=2.0, seed=3)
    lin = interpolate_tracks(frames, max_gap=10)
    gsi = interpolate_tracks(frames, max_gap=10, smooth=10.0)

    def errors(out):
        e = []
        for f, d in enumerate(out):
            for k, tid in enumerate(d.tracker_id.tolist()):
                e.append(np.abs(d.xyxy[k] - truth_box(tid - 10, f)).mean())
        return np.array(e)

    e_lin, e_gsi = errors(lin), errors(gsi)
    assert e_lin.size == e_gsi.size == 160  # every hole filled, both ways
    assert e_gsi.mean() < 0.8 * e_lin.mean()
    # Same ids per frame.
    for a, b in zip(lin, gsi):
        assert sorted(a.tracker_id.tolist()) == sorted(b.tracker_id.tolist())


def test_smoothing_keeps_a_constant_velocity_track_exact():
    frames = frames_with_holes(50, {0: {10, 11, 12}})
    out = interpolate_tracks(frames, max_gap=5, smooth=10.0)
    for f, d in enumerate(out):
        np.testing.assert_allclose(d.xyxy[0], truth_box(0, f), atol=0.05)


def test_gsi_length_scale_follows_strongsort():
    assert gsi_length_scale(1000) == pytest.approx(0.1)  # long tracks: the lower clip 1 / tau
    assert gsi_length_scale(100) == pytest.approx(10 * np.log(10))
    assert gsi_length_scale(1) == pytest.approx(10 * np.log(1000))


def test_bad_input_is_refused():
    good = frames_with_holes(5, {0: set()})
    no_ids = Detections(np.zeros((1, 4), np.float32), np.ones(1, np.float32), np.zeros(1, np.int32))
    with pytest.raises(InputError, match="tracker_id"):
        interpolate_tracks([*good, no_ids])
    twice = Detections(np.zeros((2, 4), np.float32), np.ones(2, np.float32), np.zeros(2, np.int32),
                       tracker_id=np.array([3, 3]))
    with pytest.raises(InputError, match="twice"):
        interpolate_tracks([twice])
    with pytest.raises(InputError, match="Detections"):
        interpolate_tracks([np.zeros((1, 4))])  # type: ignore[list-item]
    for bad in (-1, 2.5, True):
        with pytest.raises(ParameterError, match="max_gap"):
            interpolate_tracks(good, max_gap=bad)  # type: ignore[arg-type]
    for bad in (0, -1.0, float("nan"), True):
        with pytest.raises(ParameterError, match="smooth"):
            interpolate_tracks(good, smooth=bad)  # type: ignore[arg-type]
    assert interpolate_tracks([]) == []


def test_filled_boxes_of_a_real_tracker_cover_occluded_objects():
    """BoT-SORT on a synthetic scene with pillars: the boxes filled into a track's holes lie on the true
    object that track follows."""
    from robosight.synth.boxes import BoxScene

    scene = BoxScene(12, 200, image_size=(800, 450), seed=1, boundary="bounce", n_occluders=3,
                     width_px=(20.0, 40.0), height_px=(40.0, 90.0), speed_px=(1.0, 3.0), turn_prob=0.0)
    rng = np.random.default_rng(1)
    dets = [scene.detections(i, rng, miss_rate=0.1, fp_rate=0.2, box_noise_px=1.0) for i in range(200)]
    tracker = BoTSORT(BoTSORTConfig())
    out = [tracker.update(d) for d in dets]
    # Each track's true object: the most frequent truth id of its detections.
    votes: dict[int, list[int]] = {}
    for d in out:
        for tid, t in zip(d.tracker_id.tolist(), d.data["truth_id"].tolist()):
            votes.setdefault(tid, []).append(t)
    owner = {tid: max(set(v), key=v.count) for tid, v in votes.items()}
    filled = interpolate_tracks(out, max_gap=20)
    ious = []
    for f, d in enumerate(filled):
        truth = scene.truth(f)
        for k in np.flatnonzero(d.data["interpolated"]):
            t = owner[int(d.tracker_id[k])]
            if t < 0 or t not in truth.ids:
                continue
            b, g = d.xyxy[k], truth.xyxy[truth.ids.tolist().index(t)]
            iw = max(0.0, min(b[2], g[2]) - max(b[0], g[0]))
            ih = max(0.0, min(b[3], g[3]) - max(b[1], g[1]))
            inter = iw * ih
            ious.append(inter / ((b[2] - b[0]) * (b[3] - b[1]) + (g[2] - g[0]) * (g[3] - g[1]) - inter))
    assert len(ious) >= 50
    assert np.median(ious) > 0.7 and np.mean(np.array(ious) > 0.5) > 0.9


def test_evaluate_mot_scores_the_post_processed_tracks(tmp_path):
    pytest.importorskip("trackeval")
    from functools import partial

    from robosight.track.evaluate import evaluate_mot

    # One person walking right; the detector misses frames 8-12.
    seq = tmp_path / "Toy-01"
    (seq / "gt").mkdir(parents=True)
    (seq / "det").mkdir()
    (seq / "seqinfo.ini").write_text("[Sequence]\nname=Toy-01\nimDir=img1\nframeRate=25\nseqLength=30\n"
                                     "imWidth=640\nimHeight=480\nimExt=.jpg\n")
    gt = [f"{f},1,{50 + 4 * f},100,40,100,1,-1,-1,-1" for f in range(1, 31)]
    det = [f"{f},-1,{50 + 4 * f},100,40,100,0.9,-1,-1,-1" for f in range(1, 31) if not 8 <= f <= 12]
    (seq / "gt" / "gt.txt").write_text("\n".join(gt) + "\n")
    (seq / "det" / "det.txt").write_text("\n".join(det) + "\n")
    online = evaluate_mot(tmp_path, BoTSORT)
    offline = evaluate_mot(tmp_path, BoTSORT, postprocess=partial(interpolate_tracks, max_gap=10))
    assert online.combined["FN"] == 5 and offline.combined["FN"] == 0
    assert offline.combined["HOTA"] > online.combined["HOTA"]
    with pytest.raises(InputError, match="postprocess"):
        evaluate_mot(tmp_path, BoTSORT, postprocess=3)  # type: ignore[arg-type]
