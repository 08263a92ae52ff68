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


# --------------------------------------------------------------------------------------------------
# train prepare: all or nothing (an error leaves --out exactly as it was)
# --------------------------------------------------------------------------------------------------


def _coco_doc(names, boxes_for=(0,)) -> dict:
    return {
        "images": [{"id": i, "file_name": n, "width": 64, "height": 48} for i, n in enumerate(names)],
        "annotations": [{"id": k + 1, "image_id": i, "category_id": 1, "bbox": [8, 8, 16, 16]}
                        for k, i in enumerate(boxes_for)],
        "categories": [{"id": 1, "name": "thing"}],
    }


@pytest.fixture
def prep(tmp_path):
    """A workspace: good images (and a non-image file), COCO files good and bad, folders of bad images."""
    ws = tmp_path / "ws"
    images = ws / "imgs"
    images.mkdir(parents=True)
    for i in range(4):
        cv2.imwrite(str(images / f"a{i}.jpg"), np.full((48, 64, 3), 40 * i, np.uint8))
    (images / "notes.txt").write_text("not an image")
    jpeg = cv2.imencode(".jpg", np.random.default_rng(0).integers(0, 255, (48, 64, 3), dtype=np.uint8))[1].tobytes()
    bad = ws / "badimgs"
    bad.mkdir()
    for name in ("g0.png", "g1.png"):
        cv2.imwrite(str(bad / name), np.zeros((48, 64, 3), np.uint8))
    (bad / "empty.jpg").write_bytes(b"")
    (bad / "trunc.jpg").write_bytes(jpeg[: len(jpeg) // 2])
    (bad / "text.png").write_text("hello, not a PNG")
    (bad / "rand.png").write_bytes(np.random.default_rng(1).integers(0, 255, 4096, dtype=np.uint8).tobytes())
    (ws / "empty").mkdir()
    docs = {
        "coco.json": _coco_doc([f"a{i}.jpg" for i in range(4)], boxes_for=(0, 1)),
        "coco3.json": _coco_doc([f"a{i}.jpg" for i in range(3)]),
        "coco_bad.json": {"images": 5, "annotations": "x", "categories": None},
        "coco_escape.json": _coco_doc(["../../../../etc/passwd"]),
        "coco_absolute.json": _coco_doc(["a0.jpg", "/etc/passwd"]),
        "coco_ghost.json": _coco_doc(["a0.jpg", "ghost.jpg"]),
        "coco_badimgs.json": _coco_doc(["g0.png", "g1.png"]),
    }
    for name, doc in docs.items():
        (ws / name).write_text(json.dumps(doc))
    return ws


def _tree(folder):
    """Every path under ``folder`` with its bytes (None for a folder): compared byte for byte."""
    return {str(p.relative_to(folder)): (None if p.is_dir() else p.read_bytes()) for p in sorted(folder.rglob("*"))}


def _prepare(ws, *args, images="imgs"):
    return main(["train", "prepare", "--images", str(ws / images), "--out", str(ws / "out"),
                 *[str(ws / a) if a.endswith(".json") else a for a in args]])


def _one_error_line(capsys):
    err = capsys.readouterr().err
    assert err.startswith("robosight: error:") and err.count("\n") == 1, err
    assert "Traceback" not in err
    return err


BAD_PREPARE = {
    "coco-not-instances": ("imgs", ["--coco", "coco_bad.json"], r"field 'categories': missing or not a list"),
    "coco-path-escapes": ("imgs", ["--coco", "coco_escape.json"], r"images\[0\]\.file_name.*\.\./\.\./\.\./\.\./etc/passwd"),
    "coco-path-absolute": ("imgs", ["--coco", "coco_absolute.json"], r"images\[1\]\.file_name.*/etc/passwd"),
    "coco-image-missing": ("imgs", ["--coco", "coco_ghost.json"], r"images\[1\]\.file_name.*ghost\.jpg.*not found in"),
    "images-empty-folder": ("empty", ["--coco", "coco.json"], r"no images .* in .*empty"),
    "images-unreadable": ("badimgs", ["--coco", "coco_badimgs.json"], r"empty\.jpg: the file is empty.*4 of 6 image"),
    "classes-with-coco": ("imgs", ["--coco", "coco.json", "--classes", "thing"], r"--classes .*--voc"),
    "neither-voc-nor-coco": ("imgs", [], r"exactly one of --voc and --coco"),
    **{f"val-fraction-{v}": ("imgs", ["--coco", "coco.json", "--val-fraction", v], r"--val-fraction .*\(0, 1\)")
       for v in ["0", "1", "-1", "nan", "inf", "-inf", "1e308"]},
}


@pytest.mark.parametrize("previous", [True, False], ids=["over-a-previous-data-set", "into-a-new-folder"])
@pytest.mark.parametrize("case", list(BAD_PREPARE))
def test_train_prepare_bad_input_is_one_line_exit_2_and_leaves_out_as_it_was(prep, capsys, case, previous):
    images, args, message = BAD_PREPARE[case]
    if previous:
        assert _prepare(prep, "--coco", "coco.json") == 0
        (prep / "out" / "runs").mkdir()
        (prep / "out" / "runs" / "best.pt").write_bytes(b"weights")
        args = [*args, "--overwrite"]
    capsys.readouterr()
    before = _tree(prep)
    code = _prepare(prep, *args, images=images)
    err = _one_error_line(capsys)
    assert code == 2
    import re

    assert re.search(message, err), err
    assert _tree(prep) == before  # the previous data set byte for byte; no new folder, no temporary left


def test_train_prepare_without_overwrite_refuses_a_previous_data_set(prep, capsys):
    assert _prepare(prep, "--coco", "coco.json") == 0
    before = _tree(prep)
    capsys.readouterr()
    assert _prepare(prep, "--coco", "coco3.json") == 2
    assert "exists" in _one_error_line(capsys) and _tree(prep) == before


@pytest.mark.parametrize("bad", ["empty.jpg", "trunc.jpg", "text.png", "rand.png"])
def test_train_prepare_names_an_unreadable_image(prep, capsys, bad):
    folder = prep / "one_bad"
    folder.mkdir()
    for name in ("g0.png", "g1.png", bad):
        (folder / name).write_bytes((prep / "badimgs" / name).read_bytes())
    assert _prepare(prep, "--coco", "coco_badimgs.json", images="one_bad") == 2
    err = _one_error_line(capsys)
    assert f"one_bad/{bad}:" in err and "1 of 3 image" in err
    assert not (prep / "out").exists()


def test_train_prepare_copies_only_images_and_overwrite_replaces_only_the_data_set(prep, capsys):
    import yaml

    out = prep / "out"
    assert _prepare(prep, "--coco", "coco.json") == 0
    assert sorted(p.name for p in (out / "images").rglob("*") if p.is_file()) == [f"a{i}.jpg" for i in range(4)]
    assert sorted(p.name for p in (out / "all_labels").iterdir()) == [f"a{i}.txt" for i in range(4)]
    (out / "runs").mkdir()
    (out / "runs" / "best.pt").write_bytes(b"weights")  # 'train run' writes beside data.yaml: never touched
    (out / "labels" / "train.cache").write_bytes(b"stale")
    assert _prepare(prep, "--coco", "coco3.json", "--overwrite", "--seed", "3") == 0
    # a3 is no longer annotated: its old label is gone, it is a background image now
    assert sorted(p.name for p in (out / "all_labels").iterdir()) == ["a0.txt", "a1.txt", "a2.txt"]
    assert not (out / "labels" / "train.cache").exists()
    assert (out / "runs" / "best.pt").read_bytes() == b"weights"
    assert yaml.safe_load((out / "data.yaml").read_text())["path"] == str(out.resolve())
    assert sorted(p.name for p in prep.iterdir() if p.name.startswith(".")) == []  # no temporary folder left
    assert "1 without labels (background)" in capsys.readouterr().out
