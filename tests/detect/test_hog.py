"""OpenCV HOG people detector on real photos (skipped when absent) and synthetic edge cases."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from robosight.detect import Detector, box_iou
from robosight.detect.hog import HogPeopleDetector
from robosight.errors import InputError

REAL = Path(__file__).resolve().parents[3] / "shared" / "data" / "real" / "images"  # <repo>/../shared
BUS, ZIDANE = REAL / "bus.jpg", REAL / "zidane.jpg"

# Whole-body person boxes in bus.jpg (810 x 1080), xyxy pixels, checked by eye on the image (the fourth,
# cut-off person at the left edge is left out).
BUS_PEOPLE = np.array([[48, 398, 245, 905], [219, 407, 345, 857], [670, 380, 810, 877]], np.float32)


def _read(path: Path) -> np.ndarray:
    if not path.is_file():
        pytest.skip(f"real test image not present at {path} (see shared/data/real/PROVENANCE.md)")
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert img is not None, path
    return img


@pytest.fixture(scope="module")
def detector() -> HogPeopleDetector:
    return HogPeopleDetector()


@pytest.fixture(scope="module")
def bus(detector):
    img = _read(BUS)
    return img, detector(img)


def _sane(dets, shape) -> None:
    h, w = shape[:2]
    assert dets.class_names == ("person",)
    assert np.all(dets.class_id == 0)
    assert np.all(dets.xyxy >= 0) and np.all(dets.xyxy[:, [0, 2]] <= w) and np.all(dets.xyxy[:, [1, 3]] <= h)
    assert np.all(dets.xyxy[:, 2] > dets.xyxy[:, 0]) and np.all(dets.xyxy[:, 3] > dets.xyxy[:, 1])
    assert np.all((dets.confidence > 0) & (dets.confidence < 1))
    assert list(dets.confidence) == sorted(dets.confidence, reverse=True)
    assert dets.data["svm_margin"].shape == (len(dets),)
    # not absurd: no box covers most of the image
    assert np.all(dets.box_area < 0.8 * w * h)


def test_finds_a_person_in_the_bus_photo(bus) -> None:
    img, dets = bus
    assert img.shape == (1080, 810, 3)
    _sane(dets, img.shape)
    assert len(dets) >= 1
    assert box_iou(dets.xyxy, BUS_PEOPLE).max() >= 0.3
    assert len(dets) <= 10


def test_nms_leaves_no_heavily_overlapping_boxes(bus) -> None:
    _, dets = bus
    iou = box_iou(dets.xyxy, dets.xyxy)
    np.fill_diagonal(iou, 0.0)
    assert np.all(iou <= 0.45 + 1e-6)


def test_confidence_is_a_monotone_map_of_the_svm_margin(bus) -> None:
    _, dets = bus
    m = dets.data["svm_margin"].astype(np.float64)
    np.testing.assert_allclose(dets.confidence, 1 / (1 + np.exp(-m / 0.5)), rtol=1e-5)


def test_boxes_are_mapped_back_from_the_downscaled_image(detector) -> None:
    img = _read(BUS)
    small = cv2.resize(img, (405, 540), interpolation=cv2.INTER_AREA)
    ref = HogPeopleDetector(max_width=None)(small)  # what the detector sees after downscaling
    big = HogPeopleDetector(max_width=405)(img)
    assert len(ref) >= 1 and len(big) == len(ref)
    np.testing.assert_allclose(big.xyxy, np.minimum(ref.xyxy * 2.0, [810, 1080, 810, 1080]), atol=2.0)


def test_grey_input_is_accepted(detector) -> None:
    img = _read(BUS)
    grey = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    for g in (grey, grey[:, :, None]):
        dets = detector(g)
        _sane(dets, img.shape)
        assert box_iou(dets.xyxy, BUS_PEOPLE).max() >= 0.3


def test_zidane_photo_gives_only_sane_boxes(detector) -> None:
    # Close-up, cropped upper bodies: outside what the 64x128 pedestrian model finds, so only sanity.
    img = _read(ZIDANE)
    _sane(detector(img), img.shape)


@pytest.mark.parametrize("value", [0, 127, 255])
def test_blank_image_has_no_detections(detector, value: int) -> None:
    dets = detector(np.full((480, 640, 3), value, np.uint8))
    assert len(dets) == 0 and dets.class_names == ("person",)
    assert dets.data["svm_margin"].shape == (0,)


def test_image_smaller_than_the_window_has_no_detections(detector) -> None:
    assert len(detector(np.zeros((100, 50, 3), np.uint8))) == 0


def test_is_a_detector(detector) -> None:
    assert isinstance(detector, Detector)


@pytest.mark.parametrize(
    "image",
    [
        np.zeros((480, 640, 3), np.float32),
        np.zeros((480, 640, 4), np.uint8),
        np.zeros((480, 640, 3, 1), np.uint8),
        np.zeros((0, 640), np.uint8),
        "bus.jpg",
    ],
    ids=["float32", "bgra", "4d", "empty", "str"],
)
def test_bad_image_is_an_input_error(detector, image) -> None:
    with pytest.raises(InputError):
        detector(image)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"scale": 1.0},
        {"nms_iou": 0.0},
        {"nms_iou": 1.5},
        {"win_stride": (0, 8)},
        {"win_stride": 8},
        {"max_width": 10},
        {"margin_scale": 0.0},
        {"hit_threshold": float("nan")},
    ],
)
def test_bad_parameters_are_input_errors(kwargs) -> None:
    with pytest.raises(InputError):
        HogPeopleDetector(**kwargs)
