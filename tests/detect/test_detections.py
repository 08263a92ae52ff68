"""The Detections container, box IoU, NMS and letterbox geometry, against hand-worked cases."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robosight.detect import Detections, box_iou
from robosight.detect.letterbox import apply_letterbox, plan_letterbox
from robosight.detect.nms import nms
from robosight.errors import InputError

NAMES = ("person", "cup", "bottle")


def sample(n=4, with_mask=False):
    xyxy = np.array([[0, 0, 10, 10], [5, 5, 15, 25], [20, 0, 30, 4], [0, 0, 2, 1]][:n], np.float32)
    mask = None
    if with_mask:
        mask = np.zeros((n, 30, 40), bool)
        for i, (x1, y1, x2, y2) in enumerate(xyxy.astype(int)):
            mask[i, y1:y2, x1:x2] = True
    return Detections(
        xyxy=xyxy,
        confidence=np.array([0.9, 0.5, 0.3, 0.7][:n]),
        class_id=np.array([0, 1, 2, 1][:n]),
        mask=mask,
        data={"depth_m": np.arange(n, dtype=np.float64)},
        class_names=NAMES,
    )


def test_construction_dtypes_and_validation():
    d = sample()
    assert d.xyxy.dtype == np.float32 and d.confidence.dtype == np.float32 and d.class_id.dtype == np.int32
    assert len(d) == 4 and d.names == ["person", "cup", "bottle", "cup"]
    with pytest.raises(InputError, match=r"xyxy must have shape \(N, 4\)"):
        Detections(np.zeros((3, 3)), np.zeros(3), np.zeros(3))
    with pytest.raises(InputError, match=r"confidence must have shape \(2,\)"):
        Detections(np.zeros((2, 4)), np.zeros(3), np.zeros(2))
    with pytest.raises(InputError, match="x1 <= x2"):
        Detections(np.array([[5, 0, 1, 1]]), [0.5], [0])
    with pytest.raises(InputError, match="finite"):
        Detections(np.array([[0, 0, np.nan, 1]]), [0.5], [0])
    with pytest.raises(InputError, match=r"mask must have shape \(1, H, W\)"):
        Detections(np.array([[0, 0, 1, 1]]), [0.5], [0], mask=np.zeros((2, 4, 4), bool))
    with pytest.raises(InputError, match=r"data\['z'\] must have length 1"):
        Detections(np.array([[0, 0, 1, 1]]), [0.5], [0], data={"z": np.zeros(2)})
    e = Detections.empty(NAMES)
    assert len(e) == 0 and e.xyxy.shape == (0, 4) and e.class_names == NAMES


def test_unchecked_holds_the_arrays_it_is_given_and_equals_the_checked_container():
    d = sample(with_mask=True)
    ids = np.array([7, 8, 9, 10], np.int64)
    u = Detections.unchecked(d.xyxy, d.confidence, d.class_id, ids, d.mask, dict(d.data), d.class_names)
    checked = Detections(d.xyxy, d.confidence, d.class_id, ids, d.mask, dict(d.data), d.class_names)
    assert u.xyxy is d.xyxy and u.tracker_id is ids  # nothing copied
    for field in ("xyxy", "confidence", "class_id", "tracker_id", "mask"):
        np.testing.assert_array_equal(getattr(u, field), getattr(checked, field))
    assert u.names == checked.names and u[1:3].data["depth_m"].tolist() == [1.0, 2.0]


def test_indexing_by_int_slice_bool_and_index_arrays():
    d = sample(with_mask=True)
    one = d[1]
    assert len(one) == 1 and one.class_id[0] == 1 and one.mask.shape == (1, 30, 40)
    assert d[-1].data["depth_m"][0] == 3
    np.testing.assert_array_equal(d[1:3].class_id, [1, 2])
    np.testing.assert_array_equal(d[d.confidence > 0.6].data["depth_m"], [0, 3])
    np.testing.assert_array_equal(d[np.array([3, 0])].class_id, [1, 0])
    assert len(d[np.array([], dtype=int)]) == 0
    assert len(d[[]]) == 0
    with pytest.raises(IndexError):
        d[4]
    with pytest.raises(InputError, match="boolean index must have shape"):
        d[np.array([True, False])]


def test_methods_never_write_into_the_callers_arrays():
    xyxy = np.array([[0, 0, 10, 10], [1, 1, 2, 2]], np.float32)
    conf = np.array([0.9, 0.1], np.float32)
    d = Detections(xyxy, conf, np.array([0, 1], np.int32))
    d.filter(min_confidence=0.5)
    d.with_fields(tracker_id=np.array([7, 8]))
    d[0]
    np.testing.assert_array_equal(xyxy, [[0, 0, 10, 10], [1, 1, 2, 2]])
    assert d.tracker_id is None


def test_filter_by_confidence_and_class_names_or_ids():
    d = sample()
    np.testing.assert_array_equal(d.filter(min_confidence=0.5).class_id, [0, 1, 1])
    np.testing.assert_array_equal(d.filter(classes=["cup"]).confidence, np.float32([0.5, 0.7]))
    np.testing.assert_array_equal(d.filter(classes=[2, "person"]).class_id, [0, 2])
    np.testing.assert_array_equal(d.filter(classes=["1"]).class_id, [1, 1])  # ids given as text (CLI)
    assert len(d.filter(min_confidence=0.6, classes=["cup"])) == 1
    with pytest.raises(InputError, match="unknown class name 'dog'.*person, cup, bottle"):
        d.filter(classes=["dog"])


def test_concatenate():
    d = sample(with_mask=True)
    both = Detections.concatenate([d[:2], d[2:]])
    np.testing.assert_array_equal(both.xyxy, d.xyxy)
    np.testing.assert_array_equal(both.mask, d.mask)
    np.testing.assert_array_equal(both.data["depth_m"], d.data["depth_m"])
    assert len(Detections.concatenate([])) == 0
    with pytest.raises(InputError, match="only some have mask"):
        Detections.concatenate([d, sample()])
    other = Detections(d.xyxy, d.confidence, d.class_id, class_names=("a", "b", "c"))
    with pytest.raises(InputError, match="different class_names"):
        Detections.concatenate([sample(), other.with_data(depth_m=np.zeros(4))])


def test_area_centre_and_iou_hand_worked():
    d = sample(with_mask=True)
    np.testing.assert_allclose(d.box_area, [100, 200, 40, 2])
    np.testing.assert_allclose(d.area, [100, 200, 40, 2])  # masks fill their boxes exactly
    np.testing.assert_allclose(d.centre, [[5, 5], [10, 15], [25, 2], [1, 0.5]])
    iou = d.iou(d)
    # boxes 0 and 1: intersection 5x5 = 25, union 100 + 200 - 25 = 275
    assert iou[0, 1] == pytest.approx(25 / 275)
    assert iou[0, 2] == 0.0
    np.testing.assert_allclose(np.diag(iou), 1.0)
    assert box_iou(np.zeros((1, 4)), np.zeros((1, 4)))[0, 0] == 0.0  # two empty boxes: 0, not NaN


def reference_nms(xyxy, scores, iou_thr):
    """The textbook greedy algorithm, written for clarity."""
    order = list(np.argsort(-scores, kind="stable"))
    keep = []
    while order:
        i = order.pop(0)
        keep.append(i)
        order = [j for j in order if box_iou(xyxy[i], xyxy[j])[0, 0] <= iou_thr]
    return keep


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 60), st.floats(0.1, 0.9))
def test_nms_equals_textbook_greedy_on_random_boxes(seed, n, thr):
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0, 100, (n, 2))
    wh = rng.uniform(5, 60, (n, 2))
    boxes = np.hstack([xy, xy + wh]).astype(np.float32)
    scores = rng.permutation(n).astype(np.float32) / n + 0.01  # distinct, so the order is unique
    assert nms(boxes, scores, thr).tolist() == reference_nms(boxes, scores, thr)


def test_nms_class_aware_and_max_det():
    boxes = np.array([[0, 0, 10, 10], [0, 0, 10, 10], [1, 1, 10, 10]], np.float32)
    scores = np.array([0.9, 0.8, 0.7], np.float32)
    assert nms(boxes, scores, 0.5).tolist() == [0]
    assert nms(boxes, scores, 0.5, class_id=np.array([0, 1, 0])).tolist() == [0, 1]
    assert nms(boxes, scores, 0.5, class_id=np.array([0, 1, 2]), max_det=2).tolist() == [0, 1]
    assert nms(np.zeros((0, 4)), np.zeros(0), 0.5).tolist() == []


@pytest.mark.parametrize(
    "image_hw, input_hw, scale, pad_x, pad_y, resized",
    [
        ((480, 640), (640, 640), 1.0, 0, 80, (480, 640)),
        ((1080, 810), (640, 640), 640 / 1080, 80, 0, (640, 480)),
        ((720, 1280), (320, 320), 0.25, 0, 70, (180, 320)),
        # w * r = 480.59 -> 481 px wide, 159 px of padding: 79 left (round(79.4)), 80 right
        ((1000, 751), (640, 640), 0.64, 79, 0, (640, 481)),
    ],
)
def test_centre_letterbox_hand_worked(image_hw, input_hw, scale, pad_x, pad_y, resized):
    box = plan_letterbox(image_hw, input_hw, "centre")
    assert box.scale == pytest.approx(scale)
    assert (box.pad_x, box.pad_y, box.resized_size) == (pad_x, pad_y, resized)
    img = np.zeros((*image_hw, 3), np.uint8)
    out = apply_letterbox(img, box)
    assert out.shape == (*input_hw, 3)
    assert out[0, 0, 0] == (114 if (pad_x or pad_y) else 0)


def test_top_left_letterbox_truncates_and_pads_right_bottom():
    box = plan_letterbox((1080, 810), (416, 416), "top_left")
    assert box.resized_size == (416, int(810 * 416 / 1080)) == (416, 312)
    assert (box.pad_x, box.pad_y) == (0, 0)
    img = np.full((1080, 810, 3), 7, np.uint8)
    out = apply_letterbox(img, box)
    assert out[:, :312].max() == 7 and (out[:, 312:] == 114).all()


@settings(max_examples=50, deadline=None)
@given(st.integers(50, 2000), st.integers(50, 2000), st.sampled_from(["centre", "top_left"]))
def test_letterbox_box_round_trip(h, w, placement):
    box = plan_letterbox((h, w), (640, 640), placement)
    rng = np.random.default_rng(h * 7 + w)
    xy = rng.uniform(0, 0.5, (5, 2)) * [w, h]
    boxes = np.hstack([xy, xy + rng.uniform(1, 0.5 * min(h, w), (5, 2))]).astype(np.float64)
    assert box.scale_x == box.resized_size[1] / w and box.scale_y == box.resized_size[0] / h
    assert abs(box.scale_x - box.scale) * w < 1 and abs(box.scale_y - box.scale) * h < 1  # whole pixels
    inp = boxes * [box.scale_x, box.scale_y, box.scale_x, box.scale_y] + [box.pad_x, box.pad_y] * 2
    back = box.boxes_to_image(inp)
    np.testing.assert_allclose(back, np.clip(boxes, 0, [w, h, w, h]), rtol=1e-5, atol=1e-3)


def test_class_ids_out_of_range_are_refused():
    d = sample()
    with pytest.raises(InputError, match="class id 99 is out of range .*0..2"):
        d.filter(classes=[99])
    with pytest.raises(InputError, match="class id -1"):
        d.filter(classes=["-1"])
