"""`robosight detect` and `robosight train prepare` end to end: files in, JSONL and images out."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from conftest import REAL_IMAGES, YOLOX_NANO

from robosight.cli import main

NAMES = "{0: 'cup', 1: 'bottle'}"


def head_for(boxes_input, cells=2100, nc=2):
    out = np.zeros((1, 4 + nc, cells), np.float32)
    for k, ((x1, y1, x2, y2), cls, score) in enumerate(boxes_input):
        out[0, :4, 10 + k] = [(x1 + x2) / 2, (y1 + y2) / 2, x2 - x1, y2 - y1]
        out[0, 4 + cls, 10 + k] = score
    return out


def test_detect_images_writes_jsonl_and_annotated_images(constant_model, tmp_path, capsys):
    # A 320x320 image into a 320x320 input: input pixels are image pixels.
    model = constant_model(
        {"output0": head_for([((10, 20, 110, 220), 0, 0.9), ((150, 30, 250, 90), 1, 0.6)])},
        metadata={"names": NAMES},
    )
    images = tmp_path / "images"
    images.mkdir()
    for name in ("a", "b"):
        cv2.imwrite(str(images / f"{name}.png"), np.full((320, 320, 3), 90, np.uint8))
    out = tmp_path / "out"
    code = main(["detect", str(images), "--model", str(model), "--out", str(out), "--classes", "cup",
                 "--no-progress"])
    assert code == 0
    lines = (out / "detections.jsonl").read_text().splitlines()
    header = json.loads(lines[0])["header"]
    assert header["format"] == "robosight.detections" and header["class_names"] == ["cup", "bottle"]
    records = [json.loads(x) for x in lines[1:]]
    assert len(records) == 2
    for rec in records:
        assert [o["class_name"] for o in rec["objects"]] == ["cup"]
        assert rec["objects"][0]["xyxy_px"] == [10.0, 20.0, 110.0, 220.0]
        assert rec["objects"][0]["confidence"] == pytest.approx(0.9)
    assert (out / "a_detections.png").is_file() and (out / "b_detections.png").is_file()
    assert "objects cup×2" in capsys.readouterr().out


@pytest.mark.parametrize(
    "args, message",
    [
        (["--model", "nope.onnx"], "model file not found: nope.onnx"),
        (["--model", "weights.bin"], "is not an .onnx file"),
        (["--model", "color:chartreuse"], "unknown colour|chartreuse"),
        (["--model", "hog", "--depth", "d.png"], "need --camera"),
    ],
)
def test_detect_bad_arguments_one_line_exit_2(tmp_path, capsys, args, message):
    img = tmp_path / "x.png"
    cv2.imwrite(str(img), np.zeros((64, 64, 3), np.uint8))
    code = main(["detect", str(img), *args, "--out", str(tmp_path / "o"), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("robosight: error:") and err.count("\n") == 1
    import re

    assert re.search(message, err), err


@pytest.mark.skipif(not YOLOX_NANO.is_file(), reason=f"shared model absent: {YOLOX_NANO}")
def test_detect_real_model_on_the_bus_photo(tmp_path):
    pytest.importorskip("onnxruntime")
    out = tmp_path / "out"
    assert main(["detect", str(REAL_IMAGES / "bus.jpg"), "--model", str(YOLOX_NANO), "--out", str(out),
                 "--classes", "bus", "--no-progress"]) == 0
    rec = json.loads((out / "detections.jsonl").read_text().splitlines()[1])
    assert [o["class_name"] for o in rec["objects"]] == ["bus"]
    assert rec["objects"][0]["confidence"] == pytest.approx(0.91, abs=0.006)


def test_train_prepare_from_voc(tmp_path, capsys):
    images, ann = tmp_path / "images", tmp_path / "ann"
    images.mkdir()
    ann.mkdir()
    for i in range(5):
        cv2.imwrite(str(images / f"im{i}.jpg"), np.zeros((100, 200, 3), np.uint8))
        (ann / f"im{i}.xml").write_text(
            "<annotation><filename>im.jpg</filename><size><width>200</width><height>100</height>"
            "<depth>3</depth></size><object><name>cup</name><bndbox><xmin>20</xmin><ymin>10</ymin>"
            "<xmax>60</xmax><ymax>50</ymax></bndbox></object></annotation>"
        )
    out = tmp_path / "ds"
    assert main(["train", "prepare", "--images", str(images), "--voc", str(ann), "--out", str(out)]) == 0
    import yaml

    data = yaml.safe_load((out / "data.yaml").read_text())
    assert data["names"] == {0: "cup"}
    train = sorted((out / "labels" / "train").glob("*.txt"))
    val = sorted((out / "labels" / "val").glob("*.txt"))
    assert len(train) == 4 and len(val) == 1
    # box 20..60 x 10..50 in a 200x100 image: centre (40, 30), size 40x40 -> 0.2 0.3 0.2 0.4
    assert train[0].read_text().split() == ["0", "0.200000", "0.300000", "0.200000", "0.400000"]
    assert "train 4 / val 1" in capsys.readouterr().out


def test_detect_with_depth_gives_metric_positions(constant_model, tmp_path):
    """A synthetic RGB-D render (known 3-D surface points, 10 % holes, noisy depth) and a model whose head
    returns the true boxes: the JSONL positions must land within 1 % of distance of the truth."""
    from robosight.camera import save_camera
    from robosight.synth.rgbd import random_rgbd_scene
    from robosight.synth.scenes import demo_camera

    cam = demo_camera()
    scene = random_rgbd_scene(cam, 3, np.random.default_rng(4))
    # 640x480 into a 640x640 input: scale 1, 80 px of padding above.
    head = head_for([((x1, y1 + 80, x2, y2 + 80), 0, 0.9 - 0.1 * k)
                     for k, (x1, y1, x2, y2) in enumerate(scene.xyxy)], cells=8400)
    model = constant_model({"output0": head}, input_shape=(1, 3, 640, 640), metadata={"names": NAMES})
    cv2.imwrite(str(tmp_path / "scene.png"), scene.image)
    cv2.imwrite(str(tmp_path / "scene_depth.png"), np.round(scene.depth * 1000).astype(np.uint16))
    save_camera(cam, tmp_path / "cam.yaml")
    out = tmp_path / "out"
    assert main(["detect", str(tmp_path / "scene.png"), "--model", str(model), "--depth",
                 str(tmp_path / "scene_depth.png"), "--camera", str(tmp_path / "cam.yaml"), "--out", str(out),
                 "--iou", "0.99", "--no-progress"]) == 0
    rec = json.loads((out / "detections.jsonl").read_text().splitlines()[1])
    assert len(rec["objects"]) == 3
    for k, obj in enumerate(rec["objects"]):
        truth = scene.surface_cam[k]
        err = np.linalg.norm(np.array(obj["position_cam_m"]) - truth) / np.linalg.norm(truth)
        assert err < 0.01, (k, obj["position_cam_m"], truth)
