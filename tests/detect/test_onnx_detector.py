"""OnnxDetector end to end on hand-built models whose raw heads encode known boxes.

Each test places boxes in *original-image* pixels, encodes them into the raw output of a layout by
inverting the letterbox by hand, and checks the detector gives the same boxes back, with NMS, class
awareness and thresholds doing what they say."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from robosight.detect.onnx import OnnxDetector
from robosight.errors import FileFormatError, InputError

pytest.importorskip("onnxruntime", reason="ONNX tests need onnxruntime (pip install 'robosight[onnx]')")

IMAGE_HW = (480, 640)  # into a 320x320 input: scale 0.5, resized 240x320, 40 px of padding top and bottom
INPUT = 320
SCALE, PAD_X, PAD_Y = 0.5, 0.0, 40.0
NC = 3
NAMES = "{0: 'cup', 1: 'bottle', 2: 'person'}"
CELLS = (INPUT // 8) ** 2 + (INPUT // 16) ** 2 + (INPUT // 32) ** 2  # 2100


def to_input(xyxy):
    b = np.asarray(xyxy, np.float64)
    return b * SCALE + np.array([PAD_X, PAD_Y, PAD_X, PAD_Y])


def image():
    rng = np.random.default_rng(0)
    return rng.integers(0, 255, (*IMAGE_HW, 3), dtype=np.uint8)


# (box in image px, class, score): two overlapping cups (the weaker must go), a bottle on top of the
# first cup (another class: must stay), a person, and a faint box under the threshold.
BOXES = [
    ([100.0, 120.0, 260.0, 300.0], 0, 0.90),
    ([104.0, 124.0, 262.0, 304.0], 0, 0.60),
    ([102.0, 118.0, 258.0, 298.0], 1, 0.55),
    ([400.0, 50.0, 620.0, 470.0], 2, 0.80),
    ([10.0, 10.0, 60.0, 60.0], 1, 0.10),
]
EXPECTED = [0, 3, 2]  # by descending score, after class-aware NMS at IoU 0.7 and conf 0.25


def ultralytics_head(boxes=BOXES, nm=0, coefs=None):
    out = np.zeros((1, 4 + NC + nm, CELLS), np.float32)
    out[0, 4 : 4 + NC] = 0.01  # background scores everywhere, below conf
    for k, (box, cls, score) in enumerate(boxes):
        x1, y1, x2, y2 = to_input(box)
        a = 37 * k + 5  # any anchor index: ultralytics heads carry absolute pixels
        out[0, :4, a] = [(x1 + x2) / 2, (y1 + y2) / 2, x2 - x1, y2 - y1]
        out[0, 4 + cls, a] = score
        if nm:
            out[0, 4 + NC :, a] = coefs[k]
    return out


def check_boxes(det, boxes=BOXES, expected=EXPECTED, tol=1e-3):
    assert len(det) == len(expected)
    for row, k in enumerate(expected):
        np.testing.assert_allclose(det.xyxy[row], boxes[k][0], atol=tol)
        assert det.class_id[row] == boxes[k][1]
        assert det.confidence[row] == pytest.approx(boxes[k][2], abs=1e-6)


def test_ultralytics_layout_with_metadata_names(constant_model):
    path = constant_model({"output0": ultralytics_head()}, metadata={"names": NAMES, "imgsz": "[320, 320]"})
    det = OnnxDetector(path)
    assert det.layout == "ultralytics" and det.input_hw == (320, 320)
    assert det.class_names == ("cup", "bottle", "person")
    out = det(image())
    check_boxes(out)
    assert out.names == ["cup", "person", "bottle"]
    assert out.mask is None


def test_thresholds_classes_agnostic_and_max_det(constant_model):
    path = constant_model({"output0": ultralytics_head()}, metadata={"names": NAMES})
    check_boxes(OnnxDetector(path, conf=0.05)(image()), expected=[0, 3, 2, 4])
    check_boxes(OnnxDetector(path, conf=0.7)(image()), expected=[0, 3])
    check_boxes(OnnxDetector(path, classes=["person", 1])(image()), expected=[3, 2])
    # Agnostic NMS: the bottle now overlaps the higher-scored cup (IoU > 0.7) and goes.
    check_boxes(OnnxDetector(path, agnostic=True)(image()), expected=[0, 3])
    # A looser IoU keeps both cups.
    check_boxes(OnnxDetector(path, iou=0.95)(image()), expected=[0, 3, 1, 2])
    check_boxes(OnnxDetector(path, max_det=2)(image()), expected=[0, 3])
    with pytest.raises(InputError, match="unknown class name 'dog'"):
        OnnxDetector(path, classes=["dog"])


def test_yolov5_layout_scores_are_objectness_times_class(constant_model):
    a = 3 * CELLS
    out = np.zeros((1, a, 5 + NC), np.float32)
    for k, (box, cls, score) in enumerate(BOXES):
        x1, y1, x2, y2 = to_input(box)
        out[0, 11 * k + 3, :4] = [(x1 + x2) / 2, (y1 + y2) / 2, x2 - x1, y2 - y1]
        out[0, 11 * k + 3, 4] = np.sqrt(score)
        out[0, 11 * k + 3, 5 + cls] = np.sqrt(score)
    path = constant_model({"output": out})
    det = OnnxDetector(path, iou=0.7, names=["cup", "bottle", "person"])
    assert det.layout == "yolov5"
    check_boxes(det(image()), tol=2e-3)


def yolox_raw(boxes, input_hw, nc):
    """Encode image boxes into a raw YOLOX head (top-left letterbox, scale r, no padding offset)."""
    h, w = IMAGE_HW
    r = min(input_hw[0] / h, input_hw[1] / w)
    cells = []
    for s in (8, 16, 32):
        gh, gw = input_hw[0] // s, input_hw[1] // s
        cells += [(gx, gy, s) for gy in range(gh) for gx in range(gw)]
    out = np.zeros((1, len(cells), 5 + nc), np.float32)
    used = set()
    for box, cls, score in boxes:
        x1, y1, x2, y2 = np.asarray(box) * r
        cx, cy, bw, bh = (x1 + x2) / 2, (y1 + y2) / 2, x2 - x1, y2 - y1
        s = 32 if max(bw, bh) > 128 else 16  # put it on a plausible level
        offset = sum((input_hw[0] // t) * (input_hw[1] // t) for t in (8, 16, 32) if t < s)
        gx, gy = int(cx // s), int(cy // s)
        while (gx, gy, s) in used:
            gx += 1
        used.add((gx, gy, s))
        a = offset + gy * (input_hw[1] // s) + gx
        assert cells[a] == (gx, gy, s)
        out[0, a, :4] = [cx / s - gx, cy / s - gy, np.log(bw / s), np.log(bh / s)]
        out[0, a, 4] = np.sqrt(score)
        out[0, a, 5 + cls] = np.sqrt(score)
    return out


def test_yolox_raw_head_grid_decode(constant_model):
    out = yolox_raw(BOXES, (320, 320), NC)
    path = constant_model({"output": out})
    det = OnnxDetector(path, iou=0.7, names=["cup", "bottle", "person"])
    assert det.layout == "yolox" and det.spec.placement == "top_left" and not det.spec.rgb
    check_boxes(det(image()), tol=2e-3)


def test_end2end_layout(constant_model):
    out = np.zeros((1, 300, 6), np.float32)
    for k in (0, 3, 2):  # already suppressed by the model, in its own order
        box, cls, score = BOXES[k]
        out[0, k] = [*to_input(box), score, cls]
    path = constant_model({"output0": out}, metadata={"names": NAMES})
    det = OnnxDetector(path)
    assert det.layout == "end2end"
    got = det(image())
    assert sorted(got.class_id.tolist()) == [0, 1, 2]
    for row in range(len(got)):
        k = {0: 0, 1: 2, 2: 3}[int(got.class_id[row])]
        np.testing.assert_allclose(got.xyxy[row], BOXES[k][0], atol=1e-3)


def test_seg_masks_follow_prototypes(constant_model):
    """One prototype channel is +8 inside a rectangle (in proto pixels) and -8 outside; a detection with
    coefficient 1 must get that rectangle, mapped to the image and cut to its box."""
    mh = mw = INPUT // 4  # 80
    protos = np.full((1, 1, mh, mw), -8.0, np.float32)
    # proto rows 20..40 and cols 10..30 -> input 80..160 x 40..120 -> image y 80..240, x 80..240
    protos[0, 0, 20:40, 10:30] = 8.0
    boxes = [([60.0, 60.0, 200.0, 260.0], 0, 0.9), ([400.0, 50.0, 620.0, 470.0], 2, 0.8)]
    coefs = [[1.0], [1.0]]
    head = ultralytics_head(boxes, nm=1, coefs=coefs)
    path = constant_model({"output0": head, "output1": protos}, metadata={"names": NAMES})
    det = OnnxDetector(path)
    out = det(image())
    # The second box's mask is empty (the rectangle lies outside it): dropped, as Ultralytics does.
    assert out.mask is not None and out.mask.shape == (1, *IMAGE_HW)
    assert out.class_id.tolist() == [0]
    truth = np.zeros(IMAGE_HW, bool)
    truth[80:240, 80:240] = True
    truth0 = truth.copy()
    truth0[:, 200:] = False  # cut to the first box (x < 200)
    inter = (out.mask[0] & truth0).sum()
    union = (out.mask[0] | truth0).sum()
    assert inter / union > 0.97


def test_preprocessing_matches_letterbox_by_hand(constant_model):
    """The echoed network input equals the image resized to 320x240, padded 40 px grey 114 above and
    below, RGB, divided by 255."""
    path = constant_model({"output0": ultralytics_head()}, metadata={"names": NAMES}, echo_input=True)
    det = OnnxDetector(path)
    img = image()
    blob, box = det.preprocess(img)
    echo = det.infer(blob)[-1].reshape(1, 3, 320, 320)
    assert box.scale == 0.5 and (box.pad_x, box.pad_y) == (0.0, 40.0)
    expected = np.full((320, 320, 3), 114, np.uint8)
    expected[40:280] = cv2.resize(img, (320, 240), interpolation=cv2.INTER_LINEAR)
    expected = expected[..., ::-1].transpose(2, 0, 1)[None].astype(np.float32) / 255.0
    np.testing.assert_allclose(echo, expected, atol=1e-6)


def test_grey_and_bgra_inputs_give_the_same_boxes(constant_model):
    path = constant_model({"output0": ultralytics_head()}, metadata={"names": NAMES})
    det = OnnxDetector(path)
    grey = cv2.cvtColor(image(), cv2.COLOR_BGR2GRAY)
    check_boxes(det(grey))
    check_boxes(det(cv2.cvtColor(image(), cv2.COLOR_BGR2BGRA)))
    with pytest.raises(InputError, match="8-bit"):
        det(image().astype(np.float32))
    with pytest.raises(InputError, match="shape"):
        det(np.zeros((10, 10, 2), np.uint8))


def test_bad_model_inputs(constant_model, tmp_path):
    with pytest.raises(InputError, match="model file not found: .*nope.onnx"):
        OnnxDetector(tmp_path / "nope.onnx")
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"not a model")
    with pytest.raises(FileFormatError, match="junk.onnx"):
        OnnxDetector(junk)
    path = constant_model({"output0": ultralytics_head()}, metadata={"names": NAMES})
    with pytest.raises(InputError, match="fixed input of 320x320"):
        OnnxDetector(path, imgsz=640)
    with pytest.raises(InputError, match="2 class names given but .* has 3 classes"):
        OnnxDetector(path, names=["a", "b"])
    odd = constant_model({"output0": np.zeros((1, 7, 123), np.float32)}, name="odd.onnx")
    with pytest.raises(InputError, match="cannot tell the layout"):
        OnnxDetector(odd)


def test_names_file(constant_model, tmp_path):
    path = constant_model({"output0": ultralytics_head()})
    txt = tmp_path / "names.txt"
    txt.write_text("# my classes\ncup\nbottle\n\nperson\n")
    assert OnnxDetector(path, names=txt).class_names == ("cup", "bottle", "person")
    data_yaml = tmp_path / "data.yaml"
    data_yaml.write_text("path: .\nnames:\n  0: cup\n  1: bottle\n  2: person\n")
    assert OnnxDetector(path, names=data_yaml).class_names == ("cup", "bottle", "person")
    # No names anywhere and not 80 classes: ids as names.
    assert OnnxDetector(path).class_names == ("0", "1", "2")


def test_dynamic_input_uses_imgsz(constant_model):
    head = ultralytics_head()
    path = constant_model({"output0": head}, input_shape=(1, 3, "h", "w"), metadata={"names": NAMES})
    with pytest.raises(InputError, match="multiple of 32"):
        OnnxDetector(path, imgsz=300)
    det = OnnxDetector(path, imgsz=320)
    assert det.input_hw == (320, 320)
    check_boxes(det(image()))
