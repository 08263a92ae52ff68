"""The pretrained YOLOX-Nano in ../shared/models on real photos, against the figures in its PROVENANCE."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from conftest import REAL_IMAGES, YOLOX_NANO

pytest.importorskip("onnxruntime", reason="ONNX tests need onnxruntime (pip install 'robosight[onnx]')")
if not YOLOX_NANO.is_file() or not (REAL_IMAGES / "bus.jpg").is_file():
    pytest.skip(f"shared model or images absent ({YOLOX_NANO}, {REAL_IMAGES})", allow_module_level=True)

from robosight.detect.onnx import OnnxDetector  # noqa: E402


@pytest.fixture(scope="module")
def detector():
    return OnnxDetector(YOLOX_NANO)


def test_bus_finds_the_bus_and_the_three_uncut_people(detector):
    det = detector(cv2.imread(str(REAL_IMAGES / "bus.jpg")))
    assert detector.layout == "yolox"
    bus = det.filter(classes=["bus"])
    assert len(bus) == 1 and bus.confidence[0] == pytest.approx(0.91, abs=0.006)
    people = det.filter(classes=["person"], min_confidence=0.5)
    np.testing.assert_allclose(sorted(people.confidence, reverse=True), [0.85, 0.81, 0.69], atol=0.006)
    # The three people stand on the pavement in front of the bus: boxes taller than wide, feet low.
    wh = people.xyxy[:, 2:] - people.xyxy[:, :2]
    assert np.all(wh[:, 1] > 2 * wh[:, 0] * 0.9) and np.all(people.xyxy[:, 3] > 800)
    assert set(det.names) <= {"bus", "person"}


def test_zidane_two_people_and_ties(detector):
    det = detector(cv2.imread(str(REAL_IMAGES / "zidane.jpg")))
    people = det.filter(classes=["person"])
    np.testing.assert_allclose(sorted(people.confidence, reverse=True), [0.85, 0.83], atol=0.006)
    ties = det.filter(classes=["tie"])
    np.testing.assert_allclose(sorted(ties.confidence, reverse=True)[:2], [0.47, 0.33], atol=0.006)
    # The centre of each of the two strongest ties lies inside a person's box (the lower half of it).
    for cx, cy in ties.filter(min_confidence=0.3).centre:
        x1, y1, x2, y2 = people.xyxy.T
        assert np.any((x1 <= cx) & (cx <= x2) & ((y1 + y2) / 2 <= cy) & (cy <= y2))
