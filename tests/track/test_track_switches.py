"""The off-by-default BoT-SORT / ByteTrack switches measured in docs/bench/track.md ("Ablation,
cross-validated"): buffered IoU, the second stage on lost tracks, confident birth, confidence-scaled
max_age, OC-SORT's re-update and its momentum."""

from __future__ import annotations

import numpy as np
import pytest

from robosight.detect import Detections
from robosight.errors import ParameterError
from robosight.track import BoTSORT, BoTSORTConfig

SWITCHES = [
    {"buffer_ratio": 0.2},
    {"height_iou": True},
    {"second_stage_lost": True},
    {"confirm_threshold": 0.9},
    {"max_age_confidence_power": 4.0},
    {"reupdate": True},
    {"momentum": 0.2},
]


def box(cx, cy=100.0, w=20.0, h=40.0, conf=0.9):
    return Detections(np.array([[cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2]], np.float32),
                      np.array([conf], np.float32), np.zeros(1, np.int32))


def run(cfg, frames):
    tr = BoTSORT(cfg)
    return tr, [tr.update(d) for d in frames]


def test_switches_at_their_off_values_change_nothing():
    from robosight.bench.track import synthetic_frames

    frames = synthetic_frames(20, 80)[0]
    off = BoTSORTConfig(buffer_ratio=0.0, height_iou=False, second_stage_lost=False, confirm_threshold=None,
                        max_age_confidence_power=0.0, reupdate=False, momentum=0.0)
    _, a = run(BoTSORTConfig(confirm_threshold=None), frames)
    _, b = run(off, frames)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.xyxy, y.xyxy)
        np.testing.assert_array_equal(x.tracker_id, y.tracker_id)


@pytest.mark.parametrize("over", SWITCHES, ids=lambda o: next(iter(o)))
def test_each_switch_runs_and_keeps_identities_on_a_crowd(over):
    from robosight.bench.track import id_switches, synthetic_frames

    frames = synthetic_frames(30, 80)[0]
    _, outs = run(BoTSORTConfig(**over), frames)
    assert sum(len(o) for o in outs) > 0.8 * sum(len(d) for d in frames)
    assert id_switches([(o.data["truth_id"], o.tracker_id) for o in outs]) <= 8  # the default: 2


def test_buffered_iou_matches_a_fast_box_that_does_not_overlap_its_prediction():
    # A box that jumps by more than its width after a steady start: plain IoU is 0, the buffer overlaps.
    frames = [box(100.0 + 2 * i) for i in range(10)] + [box(100.0 + 2 * 9 + 26)]
    _, plain = run(BoTSORTConfig(), frames)
    _, buffered = run(BoTSORTConfig(buffer_ratio=0.3, match_threshold=0.05), frames)
    assert len(plain[-1]) == 0  # a new, tentative track
    assert buffered[-1].tracker_id.tolist() == buffered[-2].tracker_id.tolist()


def test_buffered_boxes_grow_by_the_ratio_of_their_own_size_on_each_side():
    from robosight.track.association import buffered_boxes

    boxes = np.array([[10, 20, 30, 60], [0, 0, 0, 0]], np.float32)  # 20 x 40, and a point
    np.testing.assert_array_equal(buffered_boxes(boxes, 0.25), [[5, 10, 35, 70], [0, 0, 0, 0]])
    assert buffered_boxes(boxes, 0.25).dtype == np.float32


def test_height_iou_is_the_iou_of_the_vertical_extents():
    from robosight.track.association import height_iou

    a = np.array([[0, 0, 10, 100], [0, 50, 10, 100]], np.float32)
    b = np.array([[500, 0, 510, 100], [0, 200, 10, 300]], np.float32)
    np.testing.assert_allclose(height_iou(a, b), [[1.0, 0.0], [0.5, 0.0]])


def test_height_iou_of_pairs_is_the_matrix_entries():
    from robosight.track.association import height_iou, height_iou_pairs

    rng = np.random.default_rng(5)
    xy = rng.uniform(0, 200, (9, 2)).astype(np.float32)
    a = np.concatenate([xy, xy + rng.uniform(5, 80, (9, 2)).astype(np.float32)], axis=1)
    b = a[::-1] + np.float32(3.0)
    i, j = np.meshgrid(np.arange(9), np.arange(9), indexing="ij")
    np.testing.assert_array_equal(height_iou_pairs(a[i.ravel()], b[j.ravel()]), height_iou(a, b).ravel())


def test_confident_detection_confirms_a_track_at_once():
    frames = [Detections.empty()] * 5 + [box(100.0, conf=0.95), box(102.0, conf=0.95)]
    _, plain = run(BoTSORTConfig(confirm_threshold=None), frames)
    _, conf = run(BoTSORTConfig(confirm_threshold=0.9), frames)
    _, default = run(BoTSORTConfig(), frames)  # off by default: the min_hits rule
    assert len(default[5]) == 0
    assert len(plain[5]) == 0 and len(plain[6]) == 0
    assert len(conf[5]) == 1 and conf[6].tracker_id.tolist() == conf[5].tracker_id.tolist()
    _, weak = run(BoTSORTConfig(confirm_threshold=0.99), frames)
    assert len(weak[5]) == 0


def test_low_confidence_tracks_die_sooner_with_the_confidence_power():
    steady = [box(100.0 + i, conf=0.75) for i in range(10)]
    frames = steady + [Detections.empty()] * 12
    plain, _ = run(BoTSORTConfig(), frames)
    scaled, _ = run(BoTSORTConfig(max_age_confidence_power=4.0), frames)  # 30 × 0.75⁴ ≈ 9.5 frames
    assert len(plain.track_states()["tracker_id"]) == 1
    assert len(scaled.track_states()["tracker_id"]) == 0


def test_reupdate_replaces_the_velocity_drifted_on_while_lost():
    # Moves right at 4 px/frame, is lost for 5 frames in which it stops, and is found again short of its
    # prediction (wide boxes, so the prediction still overlaps).
    frames = [box(100.0 + 4 * i, w=60.0) for i in range(10)] + [Detections.empty()] * 5 + [box(140.0, w=60.0)]
    plain, out_plain = run(BoTSORTConfig(), frames)
    oru, out_oru = run(BoTSORTConfig(reupdate=True), frames)
    assert len(out_plain[-1]) == len(out_oru[-1]) == 1  # found again, same ID
    assert out_oru[-1].tracker_id.tolist() == out_oru[9].tracker_id.tolist()
    v_plain = plain.track_states()["mean"][0, 4]
    v_oru = oru.track_states()["mean"][0, 4]
    assert 0 < v_oru < v_plain  # the re-update saw the stop (slow velocity noise: it moves a little)


def test_reupdate_with_camera_motion_compensation():
    from robosight.bench.track import id_switches, panning_scene

    images, dets, _ = panning_scene()
    tr = BoTSORT(BoTSORTConfig(cmc="sparse_flow", reupdate=True))
    outs = [tr.update(d, images[i]) for i, d in enumerate(dets[:60])]
    assert id_switches([(o.data["truth_id"], o.tracker_id) for o in outs]) <= 2


def test_momentum_never_refuses_a_pair_the_iou_allows():
    # Moving right 6 px/frame (x = 154 at frame 9, predicted ~160), then found at x = 134, behind even the
    # observation 3 frames back (136): the direction term is -0.5, so IoU x confidence (~0.21) plus
    # momentum x -0.5 is negative; the IoU x confidence gate alone (>= 0.2) decides whether it may match.
    frames = [box(100.0 + 6 * i, w=40.0) for i in range(10)] + [box(134.0, w=40.0, conf=1.0)]
    for momentum in (0.0, 1.0):
        _, outs = run(BoTSORTConfig(momentum=momentum), frames)
        assert outs[-1].tracker_id.tolist() == outs[9].tracker_id.tolist() != []


def test_momentum_with_camera_motion_compensation():
    from robosight.bench.track import id_switches, panning_scene

    images, dets, _ = panning_scene()
    tr = BoTSORT(BoTSORTConfig(cmc="sparse_flow", momentum=0.2))
    outs = [tr.update(d, images[i]) for i, d in enumerate(dets[:60])]
    assert id_switches([(o.data["truth_id"], o.tracker_id) for o in outs]) <= 2


@pytest.mark.parametrize("field,value", [
    ("momentum", -0.2), ("momentum", True), ("momentum_delta_t", 0), ("momentum_delta_t", 2.0),
    ("buffer_ratio", -0.1), ("buffer_ratio", True), ("max_age_confidence_power", float("inf")),
    ("second_stage_lost", 1), ("height_iou", 1), ("reupdate", "yes"), ("confirm_threshold", 1.5), ("confirm_threshold", True),
])
def test_bad_switch_values_name_the_field(field, value):
    with pytest.raises(ParameterError, match=field):
        BoTSORTConfig(**{field: value})
