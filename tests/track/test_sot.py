"""Single-object tracking: follows a textured target, re-detects after jumps, reports losses."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from robosight.detect.base import Detector
from robosight.detect.detections import Detections, box_iou
from robosight.errors import InputError
from robosight.synth.boxes import BoxScene
from robosight.track.sot import SingleObjectTracker, SotResult, available_kinds

BACKGROUND = BoxScene(0, 1, seed=21).render_frame(0).image
_rng = np.random.default_rng(0)
_cells = _rng.normal(0, 70, (10, 8, 3)).astype(np.float32) + np.array([200, 60, 30], np.float32)
PATCH = np.clip(cv2.resize(_cells, (48, 64), interpolation=cv2.INTER_NEAREST), 0, 255).astype(np.uint8)
PATCH[:3], PATCH[-3:], PATCH[:, :3], PATCH[:, -3:] = 15, 15, 15, 15


def _frame(x: int, y: int, draw: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """The background with the target's top-left corner at (x, y) (or without it), and its true box."""
    img = BACKGROUND.copy()
    if draw:
        img[y : y + 64, x : x + 48] = PATCH
    return img, np.array([x, y, x + 48, y + 64], float)


class TruthDetector:
    """A fake detector that returns the true box of the current frame (set by the test), or nothing."""

    class_names = ("target",)

    def __init__(self) -> None:
        self.box: np.ndarray | None = None
        self.calls = 0

    def __call__(self, image: np.ndarray) -> Detections:
        self.calls += 1
        if self.box is None:
            return Detections.empty(self.class_names)
        return Detections(self.box[None], np.array([0.9]), np.array([0]), class_names=self.class_names)


@pytest.fixture(scope="module")
def moving_scene():
    scene = BoxScene(
        1, 101, seed=3, boundary="bounce", speed_px=(2.0, 4.0), width_px=(50.0, 70.0), height_px=(60.0, 90.0),
        turn_prob=0.03,
    )
    return [scene.render_frame(i) for i in range(101)]


def _success(tracker: SingleObjectTracker, frames) -> float:
    tracker.init(frames[0].image, frames[0].xyxy[0])
    ious = [box_iou(tracker.update(f.image).xyxy[None], f.xyxy[:1])[0, 0] for f in frames[1:]]
    return float(np.mean(np.array(ious) >= 0.5))


def test_csrt_follows_a_moving_textured_target(moving_scene):
    assert _success(SingleObjectTracker("csrt"), moving_scene) >= 0.95


def test_smoothed_kcf_follows_a_moving_textured_target(moving_scene):
    assert _success(SingleObjectTracker("kcf", smooth=True), moving_scene) >= 0.95


@pytest.mark.parametrize("kind", available_kinds())
def test_every_available_kind_runs(kind, moving_scene):
    tracker = SingleObjectTracker(kind)
    tracker.init(moving_scene[0].image, moving_scene[0].xyxy[0])
    for f in moving_scene[1:6]:
        r = tracker.update(f.image)
        assert isinstance(r, SotResult) and r.xyxy.shape == (4,) and r.xyxy.dtype == np.float32
        assert r.source in ("tracker", "lost")


def test_redetection_recovers_after_the_target_teleports():
    det = TruthDetector()
    assert isinstance(det, Detector)
    tracker = SingleObjectTracker("csrt", redetect_every=5, detector=det)
    img, box = _frame(100, 100)
    tracker.init(img, box)
    ious, sources = [], []
    for i in range(1, 50):
        x, y = (100 + 3 * i, 100 + i) if i < 25 else (450 - 2 * (i - 25), 330)
        img, box = _frame(x, y)
        det.box = box
        r = tracker.update(img)
        ious.append(float(box_iou(r.xyxy[None], box[None])[0, 0]))
        sources.append(r.source)
    ious_a = np.array(ious)
    assert np.all(ious_a[:23] >= 0.5)  # before the jump (frame 25 is index 24)
    assert np.all(ious_a[24 + 5 :] >= 0.5)  # recovered within one re-detection period
    assert "detector" in sources[24:30]
    assert det.calls <= 50 // 5 + 2  # only every 5 frames while all is well


def test_loss_is_reported_when_the_target_vanishes_with_a_detector():
    det = TruthDetector()
    tracker = SingleObjectTracker("csrt", redetect_every=3, detector=det, lost_after_misses=2)
    img, box = _frame(100, 100)
    tracker.init(img, box)
    results = []
    for i in range(1, 40):
        visible = i < 20 or i >= 32
        x, y = (100 + 3 * i, 100 + i) if i < 20 else (400, 300)
        img, box = _frame(x, y, draw=visible)
        det.box = box if visible else None
        results.append(tracker.update(img))
    assert all(r.ok for r in results[:19])
    assert all(not r.ok and r.source == "lost" for r in results[19 + 6 : 31])  # two empty checks, 3 apart
    assert results[31].ok and results[31].source == "detector"  # re-acquired where it reappeared
    assert box_iou(results[-1].xyxy[None], np.array([[400, 300, 448, 364]]))[0, 0] >= 0.5


@pytest.mark.parametrize(
    "kind,params",
    [("csrt", {"psr_threshold": 0.06}), ("kcf", None), ("mosse", None), ("medianflow", None)],
)
def test_loss_is_reported_by_the_tracker_alone_when_the_target_vanishes(kind, params):
    if kind not in available_kinds():
        pytest.skip(f"{kind} not in this OpenCV")
    tracker = SingleObjectTracker(kind, params=params)
    img, box = _frame(100, 100)
    tracker.init(img, box)
    results = [tracker.update(_frame(100 + 3 * i, 100 + i, draw=i < 20)[0]) for i in range(1, 30)]
    assert all(r.ok for r in results[:15])
    assert not any(r.ok for r in results[22:])
    assert results[-1].source == "lost" and tracker.lost


def test_redetection_prefers_the_detection_overlapping_the_track():
    class TwoBoxes(TruthDetector):
        def __call__(self, image):
            self.calls += 1
            assert self.box is not None
            far = np.array([500, 20, 548, 84], float)
            return Detections(np.stack([far, self.box]), np.array([0.99, 0.6]), np.array([0, 0]))

    det = TwoBoxes()
    tracker = SingleObjectTracker("kcf", redetect_every=2, detector=det)
    img, box = _frame(100, 100)
    tracker.init(img, box)
    for i in range(1, 12):
        img, box = _frame(100 + 2 * i, 100)
        det.box = box
        r = tracker.update(img)
        assert box_iou(r.xyxy[None], box[None])[0, 0] >= 0.5


def test_bad_arguments_are_refused():
    with pytest.raises(InputError, match="csrt"):
        SingleObjectTracker("boosting")
    with pytest.raises(InputError, match="psr_threshold"):
        SingleObjectTracker("csrt", params={"psr": 0.1})
    if "mosse" in available_kinds():
        with pytest.raises(InputError, match="no params"):
            SingleObjectTracker("mosse", params={"sigma": 1.0})
    with pytest.raises(InputError, match="redetect_every"):
        SingleObjectTracker("csrt", redetect_every=0)
    tracker = SingleObjectTracker("kcf")
    with pytest.raises(InputError, match="before init"):
        tracker.update(BACKGROUND)
    with pytest.raises(InputError, match="x2 > x1"):
        tracker.init(BACKGROUND, [10, 10, 5, 20])
