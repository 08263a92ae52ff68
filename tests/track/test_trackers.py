"""SORT, ByteTrack, BoT-SORT and OC-SORT on synthetic scenes with known identities."""

from __future__ import annotations

import numpy as np
import pytest

from robosight.detect import Detections
from robosight.errors import InputError, ParameterError
from robosight.track import (
    CONFIRMED,
    LOST,
    OCSORT,
    SORT,
    TENTATIVE,
    BoTSORT,
    BoTSORTConfig,
    ByteTrack,
    ByteTrackConfig,
    DefaultTracker,
    OCSORTConfig,
    SORTConfig,
)

# Every tracker, configured to keep lost tracks 30 frames (SORT's reference default is 1).
TRACKERS = {
    "sort": lambda **kw: SORT(SORTConfig(**{"max_age": 30, **kw})),
    "bytetrack": lambda **kw: ByteTrack(ByteTrackConfig(**{"max_age": 30, **kw})),
    "botsort": lambda **kw: BoTSORT(BoTSORTConfig(**{"max_age": 30, **kw})),
    "ocsort": lambda **kw: OCSORT(OCSORTConfig(**{"max_age": 30, **kw})),
}


def frame_of(centres, size=(40.0, 100.0), conf=0.9, present=None):
    """Detections for objects at ``centres`` (K, 2); rows where ``present`` is False are left out."""
    c = np.asarray(centres, float)
    keep = np.ones(len(c), bool) if present is None else np.asarray(present)
    c = c[keep]
    half = np.asarray(size) / 2
    xyxy = np.hstack([c - half, c + half]).astype(np.float32)
    return Detections(
        xyxy=xyxy,
        confidence=np.full(len(c), conf, np.float32),
        class_id=np.zeros(len(c), np.int32),
        data={"truth": np.flatnonzero(keep)},
    )


def identities(outputs):
    """{truth index: set of tracker ids given to it} over all frames."""
    seen: dict[int, set[int]] = {}
    for out in outputs:
        for truth, tid in zip(out.data["truth"].tolist(), out.tracker_id.tolist()):
            seen.setdefault(truth, set()).add(tid)
    return seen


@pytest.mark.parametrize("name", TRACKERS)
def test_same_id_after_occlusion_up_to_max_age(name):
    tracker = TRACKERS[name]()
    gap = 25  # < max_age = 30
    outputs = []
    for t in range(80):
        centres = [[100 + 4 * t, 200], [600 - 3 * t, 450], [900, 100 + 2 * t]]
        present = [True, not (20 <= t < 20 + gap), True]
        outputs.append(tracker.update(frame_of(centres, present=present)))
    ids = identities(outputs)
    assert all(len(v) == 1 for v in ids.values()), ids
    assert len(set().union(*ids.values())) == 3


@pytest.mark.parametrize("name", TRACKERS)
def test_crossing_paths_keep_their_ids(name):
    tracker = TRACKERS[name]()
    outputs = []
    for t in range(60):
        # Two people walking towards each other on nearly the same line; they overlap around t = 30.
        centres = [[100 + 8 * t, 300], [580 - 8 * t, 310]]
        outputs.append(tracker.update(frame_of(centres)))
    ids = identities(outputs)
    assert ids[0] != ids[1] and all(len(v) == 1 for v in ids.values()), ids


@pytest.mark.parametrize("name", TRACKERS)
def test_ids_are_never_reused(name):
    tracker = TRACKERS[name](max_age=2) if name != "sort" else SORT(SORTConfig(max_age=2))
    all_ids: list[int] = []
    live: set[int] = set()
    for t in range(120):
        k = (t // 15) % 3  # objects appear and vanish in waves of 15 frames
        centres = [[100 + 150 * i + 2 * (t % 15), 300] for i in range(k + 1)] if t % 15 < 12 else []
        out = tracker.update(frame_of(np.reshape(centres, (-1, 2))))
        for tid in out.tracker_id.tolist():
            if tid not in live:
                all_ids.append(tid)
                live.add(tid)
    assert len(all_ids) == len(set(all_ids)) > 6
    assert all_ids == sorted(all_ids) and min(all_ids) == 1


@pytest.mark.parametrize("name", TRACKERS)
def test_input_is_not_modified_and_rows_are_carried(name):
    tracker = TRACKERS[name]()
    for t in range(6):
        det = frame_of([[100 + 5 * t, 200], [400, 300 - 2 * t]])
        det = Detections(
            xyxy=det.xyxy,
            confidence=det.confidence,
            class_id=det.class_id,
            mask=np.zeros((2, 8, 8), bool),
            data={"truth": det.data["truth"], "depth_m": np.array([1.5, 2.5])},
        )
        before = {k: np.copy(getattr(det, k)) for k in ("xyxy", "confidence", "class_id", "mask")}
        data_before = {k: v.copy() for k, v in det.data.items()}
        out = tracker.update(det)
        for k, v in before.items():
            np.testing.assert_array_equal(getattr(det, k), v)
        assert det.tracker_id is None and set(det.data) == set(data_before)
        for k, v in data_before.items():
            np.testing.assert_array_equal(det.data[k], v)
        assert out is not det
    idx = out.data["input_index"]
    assert len(out) == 2 and sorted(idx.tolist()) == [0, 1]
    np.testing.assert_array_equal(out.data["depth_m"], det.data["depth_m"][idx])
    assert out.mask is not None and out.mask.shape == (2, 8, 8)
    assert out.tracker_id is not None and out.tracker_id.dtype == np.int64


def test_instances_count_ids_separately_and_reset_restarts():
    a, b = DefaultTracker(), DefaultTracker()
    for t in range(4):
        out_a = a.update(frame_of([[100 + t, 100], [300, 300]]))
        out_b = b.update(frame_of([[200 + t, 100]]))
    assert sorted(out_a.tracker_id.tolist()) == [1, 2] and out_b.tracker_id.tolist() == [1]
    a.reset()
    assert a.frame_index == 0
    assert a.update(frame_of([[50, 50]])).tracker_id.tolist() == [1]


@pytest.mark.parametrize("name", TRACKERS)
def test_tentative_confirmed_lost_states(name):
    tracker = TRACKERS[name]()
    states = []
    for t in range(12):
        present = [t < 8]
        tracker.update(frame_of([[100 + 2 * t, 100]], present=present))
        states.append(tracker.track_states()["state"].tolist())
    assert states[7] == [CONFIRMED]
    assert states[9] == [LOST]
    late = TRACKERS[name]()
    for t in range(5):  # a track born after the first min_hits frames starts tentative
        late.update(frame_of(np.zeros((0, 2))) if t < 4 else frame_of([[100, 100]]))
    assert late.track_states()["state"].tolist() == [TENTATIVE]


@pytest.mark.parametrize("name", TRACKERS)
def test_empty_frames_and_wrong_input(name):
    tracker = TRACKERS[name]()
    out = tracker.update(Detections.empty())
    assert len(out) == 0 and out.tracker_id is not None
    with pytest.raises(InputError):
        tracker.update(np.zeros((1, 4)))  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "make",
    [
        lambda: SORTConfig(max_age=-1),
        lambda: SORTConfig(iou_threshold=1.5),
        lambda: ByteTrackConfig(min_hits=0),
        lambda: BoTSORTConfig(parametrization="xysr"),
        lambda: OCSORTConfig(delta_t=0),
        lambda: OCSORTConfig(output_box="middle"),
    ],
)
def test_bad_config_names_the_field(make):
    with pytest.raises(ParameterError):
        make()


def synthetic_crowd(n_objects=200, n_frames=60, seed=0):
    rng = np.random.default_rng(seed)
    wh = np.column_stack([rng.uniform(20, 50, n_objects), rng.uniform(50, 110, n_objects)])
    pos = rng.uniform([0, 0], [1920, 1080], (n_objects, 2))
    vel = rng.uniform(-3, 3, (n_objects, 2))
    for _ in range(n_frames):
        pos = pos + vel
        keep = rng.random(n_objects) > 0.05
        c = pos[keep] + rng.normal(0, 0.5, (int(keep.sum()), 2))
        xyxy = np.hstack([c - wh[keep] / 2, c + wh[keep] / 2]).astype(np.float32)
        yield Detections(
            xyxy=xyxy,
            confidence=rng.uniform(0.75, 1.0, len(c)).astype(np.float32),
            class_id=np.zeros(len(c), np.int32),
            data={"truth": np.flatnonzero(keep)},
        )


@pytest.mark.parametrize("name", TRACKERS)
def test_two_hundred_objects_keep_identities(name):
    tracker = TRACKERS[name]()
    outputs = [tracker.update(d) for d in synthetic_crowd()]
    ids = identities(outputs)
    switched = sum(len(v) > 1 for v in ids.values())
    assert len(ids) >= 195 and switched <= 4


def test_camera_motion_compensation_follows_a_panning_camera():
    cv2 = pytest.importorskip("cv2")
    pytest.importorskip("robosight.track.cmc")
    rng = np.random.default_rng(1)
    world = cv2.GaussianBlur(rng.integers(0, 255, (480, 1400, 3), np.uint8), (5, 5), 0)
    pan = 12  # px per frame: the scene slides left, the person stands still in the world
    plain, compensated = BoTSORT(), BoTSORT(BoTSORTConfig(cmc="sparse_flow"))
    outs_plain, outs_cmc = [], []
    for t in range(30):
        image = np.ascontiguousarray(world[:, pan * t : pan * t + 640])
        x = 500 - pan * t
        # Detected every 5th frame only, so the tracker must carry the track through the camera motion.
        det = frame_of([[x, 240]], present=[t % 5 == 0])
        outs_plain.append(plain.update(det, frame=image))
        outs_cmc.append(compensated.update(det, frame=image))
    assert len(identities(outs_cmc)[0]) == 1
    assert sum(len(o) for o in outs_cmc) == 6  # found again at every detection
    # Without compensation the 60 px jumps break the track: its later detections only start new
    # (tentative, never confirmed) tracks.
    assert sum(len(o) for o in outs_plain) < 6


@pytest.mark.parametrize("name", TRACKERS)
@pytest.mark.parametrize("output_box", ["detection", "filtered"])
def test_unvalidated_output_is_what_the_validating_constructor_would_build(name, output_box):
    """The trackers build their output with the trusted (unchecked) constructor; it must hold exactly what
    the public, validating one makes of the same arrays: dtypes, shapes, contiguity and values."""
    tracker = TRACKERS[name](output_box=output_box)
    for t in range(8):
        det = frame_of([[100 + 5 * t, 200], [400, 300 - 2 * t], [250, 250]], present=[True, t != 4, True])
        out = tracker.update(det)
        ref = Detections(
            xyxy=out.xyxy, confidence=out.confidence, class_id=out.class_id, tracker_id=out.tracker_id,
            mask=out.mask, data=out.data, class_names=out.class_names,
        )
        for field in ("xyxy", "confidence", "class_id", "tracker_id"):
            a, b = getattr(out, field), getattr(ref, field)
            assert a.dtype == b.dtype and a.shape == b.shape and a.flags.c_contiguous
            np.testing.assert_array_equal(a, b)
        assert set(out.data) == {"truth", "input_index"} and isinstance(out.class_names, tuple)
        assert len(out.data["input_index"]) == len(out)


def test_config_errors_name_the_field():
    import pytest

    from robosight.errors import ParameterError
    from robosight.track import OCSORT, BoTSORTConfig, ByteTrackConfig, OCSORTConfig

    with pytest.raises(ParameterError, match="cmc"):
        BoTSORTConfig(cmc="bogus")
    with pytest.raises(ParameterError, match="high_threshold"):
        ByteTrackConfig(high_threshold="x")  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="cmc.*OC-SORT"):
        OCSORT(OCSORTConfig(cmc="sparse_flow"))


_ALL_SWITCHES = {
    "buffer_ratio": 0.1, "height_iou": True, "second_stage_lost": True, "confirm_threshold": 0.95,
    "max_age_confidence_power": 4.0, "reupdate": True, "momentum": 0.2, "nsa_kalman": True,
}


@pytest.mark.parametrize(
    "name, over",
    [(name, over) for name in ("sort", "bytetrack", "botsort")
     for over in ({}, {"class_aware": True}, {"nsa_kalman": True}, {"output_box": "detection"})]
    + [(name, over) for name in ("bytetrack", "botsort")
       for over in ({"reupdate": True}, {"momentum": 0.2}, {"height_iou": True}, _ALL_SWITCHES)],
    ids=lambda o: str(o),
)
def test_column_form_and_full_covariances_give_the_same_bits(name, over):
    """Without camera-motion compensation the trackers keep their states in BoxKalman's column form; a
    configured ``cmc`` with no frames given keeps full covariances and the row-form filter but warps
    nothing. Every output and every track state must agree bit for bit (classes mixed, births, deaths,
    misses and a second, BYTE-stage confidence band)."""
    from robosight.bench.track import synthetic_frames

    fast, full = TRACKERS[name](**over), TRACKERS[name](cmc="sparse_flow", **over)
    assert fast._columns and not full._columns  # the two paths under test
    rng = np.random.default_rng(2)
    for d in synthetic_frames(25, 60)[0]:
        d = Detections(d.xyxy, np.where(rng.random(len(d)) < 0.2, 0.3, d.confidence).astype(np.float32),
                       rng.integers(0, 2, len(d)), data=d.data)
        a, b = fast.update(d), full.update(d)
        for field in ("xyxy", "confidence", "class_id", "tracker_id"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
        np.testing.assert_array_equal(a.data["input_index"], b.data["input_index"])
        sa, sb = fast.track_states(), full.track_states()
        for key in sa:
            np.testing.assert_array_equal(sa[key], sb[key])


@pytest.mark.parametrize("make", [lambda: SORT(SORTConfig(iou_threshold=0.0)),
                                  lambda: BoTSORT(BoTSORTConfig(match_threshold=0.0)),
                                  lambda: OCSORT(OCSORTConfig(iou_threshold=0.0))])
def test_zero_thresholds_keep_full_covariances(make):
    # A zero threshold lets a zero-area track be matched (its filter turns NaN, and NaN spreads differently
    # through the blocks).
    assert not make()._columns
