"""Training helpers: VOC/COCO -> YOLO labels against hand-computed numbers, splits, data.yaml, and the
offline guards of train_yolo (no ultralytics needed except for the one real-training test)."""

from __future__ import annotations

import importlib.util
import json
import os
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from robosight.detect.datasets import prepare as prepare_module
from robosight.detect.training import (
    coco_to_yolo,
    find_images,
    prepare_dataset,
    read_yolo_labels,
    split_dataset,
    train_yolo,
    voc_to_yolo,
    write_data_yaml,
    xyxy_to_yolo,
    yolo_to_xyxy,
)
from robosight.errors import FileFormatError, InputError, MissingDependencyError, RobosightError

# --------------------------------------------------------------------------------------------------
# fixtures
# --------------------------------------------------------------------------------------------------


def voc_xml(filename: str, width: int, height: int, objects: list[tuple]) -> str:
    """LabelImg-style XML; objects are (name, xmin, ymin, xmax, ymax[, difficult])."""
    parts = [
        "<annotation>",
        "  <folder>images</folder>",
        f"  <filename>{filename}</filename>",
        f"  <size><width>{width}</width><height>{height}</height><depth>3</depth></size>",
        "  <segmented>0</segmented>",
    ]
    for obj in objects:
        name, x1, y1, x2, y2 = obj[:5]
        difficult = obj[5] if len(obj) > 5 else 0
        parts += [
            "  <object>",
            f"    <name>{name}</name><pose>Unspecified</pose><truncated>0</truncated>",
            f"    <difficult>{difficult}</difficult>",
            f"    <bndbox><xmin>{x1}</xmin><ymin>{y1}</ymin><xmax>{x2}</xmax><ymax>{y2}</ymax></bndbox>",
            "  </object>",
        ]
    parts.append("</annotation>")
    return "\n".join(parts) + "\n"


def write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    return path


def lines(path: Path) -> list[str]:
    return path.read_text(encoding="utf-8").splitlines()


@pytest.fixture
def voc_dir(tmp_path: Path) -> Path:
    d = tmp_path / "voc"
    write(d / "a.xml", voc_xml("a.jpg", 500, 400, [("cat", 50, 100, 150, 300), ("dog", 0, 0, 500, 400)]))
    write(
        d / "b.xml",
        voc_xml(
            "b.jpg",
            500,
            400,
            [
                ("cat", -20, 350, 100, 450),  # partly outside: clipped
                ("bird", 520, 10, 560, 50),  # wholly outside: degenerate
                ("dog", 10, 10, 10, 50),  # zero width: degenerate
                ("dog", 100, 100, 200, 200, 1),  # difficult
            ],
        ),
    )
    write(d / "c.xml", voc_xml("c.jpg", 500, 400, []))  # background image
    return d


# --------------------------------------------------------------------------------------------------
# VOC
# --------------------------------------------------------------------------------------------------


def test_voc_boxes_match_hand_computed_yolo_numbers(voc_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "labels"
    report = voc_to_yolo(voc_dir, out)
    # 500 x 400: (50,100)-(150,300) -> centre (100, 200) / (500, 400), size (100, 200) / (500, 400)
    assert lines(out / "a.txt") == ["0 0.200000 0.500000 0.200000 0.500000", "1 0.500000 0.500000 1.000000 1.000000"]
    # (-20,350)-(100,450) clipped to (0,350)-(100,400): centre (50, 375), size (100, 50)
    assert lines(out / "b.txt") == ["0 0.100000 0.937500 0.200000 0.125000", "1 0.300000 0.375000 0.200000 0.250000"]
    assert (out / "c.txt").read_text() == ""
    assert report.class_names == ("cat", "dog", "bird")  # first-seen order, skipped boxes included
    assert report.label_files == (out / "a.txt", out / "b.txt", out / "c.txt")
    assert (report.n_boxes, report.n_clipped, report.n_degenerate, report.n_difficult) == (4, 1, 2, 0)
    assert report.n_images == 3 and report.n_skipped == 2


def test_voc_difficult_boxes_can_be_skipped_and_counted(voc_dir: Path, tmp_path: Path) -> None:
    report = voc_to_yolo(voc_dir, tmp_path / "labels", include_difficult=False)
    assert lines(tmp_path / "labels" / "b.txt") == ["0 0.100000 0.937500 0.200000 0.125000"]
    assert (report.n_boxes, report.n_difficult, report.n_degenerate) == (3, 1, 2)


def test_voc_given_class_list_fixes_ids(voc_dir: Path, tmp_path: Path) -> None:
    report = voc_to_yolo(voc_dir, tmp_path / "labels", class_names=["dog", "cat", "bird"])
    assert report.class_names == ("dog", "cat", "bird")
    assert [ln.split()[0] for ln in lines(tmp_path / "labels" / "a.txt")] == ["1", "0"]


def test_voc_unknown_class_is_an_error_naming_file_and_field(voc_dir: Path, tmp_path: Path) -> None:
    with pytest.raises(FileFormatError) as info:
        voc_to_yolo(voc_dir, tmp_path / "labels", class_names=["cat", "bird"])
    assert info.value.path == str(voc_dir / "a.xml")
    assert info.value.field == "object[2]/name"
    assert "'dog'" in str(info.value) and "unknown='skip'" in str(info.value)
    assert not (tmp_path / "labels").exists()  # nothing written before the whole input is checked


def test_voc_unknown_class_can_be_skipped_and_counted(voc_dir: Path, tmp_path: Path) -> None:
    report = voc_to_yolo(voc_dir, tmp_path / "labels", class_names=["cat"], unknown="skip")
    assert report.class_names == ("cat",)
    assert lines(tmp_path / "labels" / "a.txt") == ["0 0.200000 0.500000 0.200000 0.500000"]
    # a: dog; b: bird, dog, dog -> 4 unknown; b's cat clipped and kept
    assert (report.n_boxes, report.n_unknown_class, report.n_clipped, report.n_degenerate) == (2, 4, 1, 0)


def test_voc_one_based_coordinates_cover_the_whole_image(tmp_path: Path) -> None:
    xml = write(tmp_path / "full.xml", voc_xml("full.jpg", 500, 400, [("x", 1, 1, 500, 400)]))
    voc_to_yolo(xml, tmp_path / "labels", one_based=True)
    assert lines(tmp_path / "labels" / "full.txt") == ["0 0.500000 0.500000 1.000000 1.000000"]


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ("<annotation><size><width>5", None),  # not well-formed
        ("<voc><size><width>5</width><height>5</height></size></voc>", "annotation"),
        ("<annotation><filename>a.jpg</filename></annotation>", "size"),
        ("<annotation><size><height>5</height></size></annotation>", "size/width"),
        ("<annotation><size><width>five</width><height>5</height></size></annotation>", "size/width"),
        ("<annotation><size><width>0</width><height>0</height></size></annotation>", "size"),
        (
            (
                "<annotation><size><width>5</width><height>5</height></size>"
                "<object><name>a</name><bndbox><xmin>1</xmin><ymin>1</ymin><xmax>2</xmax><ymax>2</ymax></bndbox>"
                "</object><object><name>b</name><bndbox><xmin>1</xmin><ymin>1</ymin><xmax>2</xmax></bndbox>"
                "</object></annotation>"
            ),
            "object[2]/bndbox/ymax",
        ),
        (
            (
                "<annotation><size><width>5</width><height>5</height></size><object>"
                "<bndbox><xmin>1</xmin><ymin>1</ymin><xmax>2</xmax><ymax>2</ymax></bndbox></object></annotation>"
            ),
            "object[1]/name",
        ),
        (
            '<?xml version="1.0"?><!DOCTYPE a [<!ENTITY e "x">]><annotation>&e;</annotation>',
            None,
        ),
    ],
)
def test_malformed_voc_xml_raises_file_format_error_naming_file_and_field(
    tmp_path: Path, text: str, field: str | None
) -> None:
    bad = write(tmp_path / "broken.xml", text)
    with pytest.raises(FileFormatError) as info:
        voc_to_yolo(bad, tmp_path / "labels")
    assert info.value.path == str(bad)
    assert info.value.field == field
    assert "broken.xml" in str(info.value)


def test_voc_missing_input_and_stem_collisions_are_input_errors(tmp_path: Path) -> None:
    with pytest.raises(InputError):
        voc_to_yolo(tmp_path / "nope.xml", tmp_path / "labels")
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="no .xml files"):
        voc_to_yolo(tmp_path / "empty", tmp_path / "labels")
    a = write(tmp_path / "x" / "img.xml", voc_xml("img.jpg", 10, 10, []))
    b = write(tmp_path / "y" / "img.xml", voc_xml("img.jpg", 10, 10, []))
    with pytest.raises(InputError, match="img.txt"):
        voc_to_yolo([a, b], tmp_path / "labels")


# --------------------------------------------------------------------------------------------------
# box maths
# --------------------------------------------------------------------------------------------------


def test_yolo_round_trip_is_exact_where_six_decimals_represent_the_values(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    w, h = 500, 400  # x / 500 and (x1 + x2) / 1000 need 3 decimals, y / 400 and y / 800 need 5
    x = np.sort(rng.integers(0, w + 1, size=(50, 2)), axis=1)
    y = np.sort(rng.integers(0, h + 1, size=(50, 2)), axis=1)
    keep = (x[:, 1] > x[:, 0]) & (y[:, 1] > y[:, 0])
    original = np.stack([x[keep, 0], y[keep, 0], x[keep, 1], y[keep, 1]], axis=1).astype(np.float64)
    boxes = [("ab"[i % 2], *map(int, row)) for i, row in enumerate(original)]
    xml = write(tmp_path / "rt.xml", voc_xml("rt.jpg", w, h, boxes))
    report = voc_to_yolo(xml, tmp_path / "labels")
    assert report.n_boxes == len(boxes) and report.n_clipped == 0
    _, cxcywh = read_yolo_labels(tmp_path / "labels" / "rt.txt")
    np.testing.assert_allclose(yolo_to_xyxy(cxcywh, w, h), original, rtol=1e-6, atol=1e-9)


def test_yolo_round_trip_error_is_within_the_six_decimal_quantization_for_any_size() -> None:
    rng = np.random.default_rng(7)
    w, h = 637.0, 479.0
    xy1 = rng.uniform(0, [w - 50, h - 50], size=(200, 2))
    xyxy = np.concatenate([xy1, xy1 + rng.uniform(1, 50, size=(200, 2))], axis=1)
    cxcywh, valid, clipped = xyxy_to_yolo(xyxy, w, h)
    assert valid.all() and not clipped.any()
    np.testing.assert_allclose(yolo_to_xyxy(cxcywh, w, h), xyxy, rtol=1e-12, atol=1e-9)
    rounded = np.round(cxcywh, 6)
    # each normalized value is off by <= 0.5e-6; a corner is centre -/+ half size: <= 1e-6 of the image size
    err = np.abs(yolo_to_xyxy(rounded, w, h) - xyxy)
    assert np.all(err[:, [0, 2]] <= 1e-6 * w + 1e-9) and np.all(err[:, [1, 3]] <= 1e-6 * h + 1e-9)


def test_xyxy_to_yolo_clips_and_flags_boxes_per_image_size() -> None:
    xyxy = [[-10, -10, 10, 10], [5, 5, 5, 9], [0, 0, 20, 40], [30, 0, 40, 10]]
    cxcywh, valid, clipped = xyxy_to_yolo(xyxy, [20, 20, 20, 20], [40, 40, 40, 40])
    assert valid.tolist() == [True, False, True, False]
    assert clipped.tolist() == [True, False, False, False]
    np.testing.assert_allclose(cxcywh[0], [0.25, 0.125, 0.5, 0.25])
    np.testing.assert_allclose(cxcywh[2], [0.5, 0.5, 1.0, 1.0])
    with pytest.raises(InputError):
        xyxy_to_yolo([[0, 0, 1]], 10, 10)
    with pytest.raises(InputError):
        xyxy_to_yolo([[0, 0, 1, 1]], 0, 10)


def test_read_yolo_labels_names_the_bad_line(tmp_path: Path) -> None:
    p = write(tmp_path / "l.txt", "0 0.5 0.5 0.1 0.1\n\n1 0.5 0.5 1.5 0.1\n")
    with pytest.raises(FileFormatError) as info:
        read_yolo_labels(p)
    assert info.value.field == "line 3"
    empty = write(tmp_path / "e.txt", "")
    cid, box = read_yolo_labels(empty)
    assert cid.shape == (0,) and box.shape == (0, 4)


# --------------------------------------------------------------------------------------------------
# COCO
# --------------------------------------------------------------------------------------------------


def coco_doc() -> dict:
    return {
        "images": [
            {"id": 7, "file_name": "frames/a.jpg", "width": 640, "height": 480},
            {"id": 8, "file_name": "b.png", "width": 640, "height": 480},
        ],
        "categories": [
            {"id": 3, "name": "car", "supercategory": "vehicle"},
            {"id": 1, "name": "person"},
            {"id": 10, "name": "bike"},
        ],
        "annotations": [
            {"id": 1, "image_id": 7, "category_id": 3, "bbox": [64, 48, 128, 96], "iscrowd": 0, "area": 1},
            {"id": 2, "image_id": 7, "category_id": 10, "bbox": [320, 240, 320, 240], "iscrowd": 0},
            {"id": 3, "image_id": 7, "category_id": 1, "bbox": [0, 0, 100, 100], "iscrowd": 1},
            {"id": 4, "image_id": 7, "category_id": 1, "bbox": [600, 400, 100, 100]},  # clipped
            {"id": 5, "image_id": 7, "category_id": 1, "bbox": [10, 10, 0, 5]},  # degenerate
        ],
    }


def test_coco_boxes_and_remapped_category_ids_match_hand_computed_numbers(tmp_path: Path) -> None:
    js = write(tmp_path / "instances.json", json.dumps(coco_doc()))
    out = tmp_path / "labels"
    report = coco_to_yolo(js, out)
    # ids 1, 3, 10 -> 0, 1, 2 in ascending id order
    assert report.class_names == ("person", "car", "bike")
    assert lines(out / "a.txt") == [
        "1 0.200000 0.200000 0.200000 0.200000",  # (64+64)/640, (48+48)/480, 128/640, 96/480
        "2 0.750000 0.750000 0.500000 0.500000",  # (320+160)/640, (240+120)/480
        "0 0.968750 0.916667 0.062500 0.166667",  # clipped to (600,400)-(640,480)
    ]
    assert (out / "b.txt").read_text() == ""
    assert report.label_files == (out / "a.txt", out / "b.txt")
    assert (report.n_boxes, report.n_clipped, report.n_degenerate, report.n_crowd) == (3, 1, 1, 1)


def test_coco_crowd_boxes_can_be_kept(tmp_path: Path) -> None:
    js = write(tmp_path / "instances.json", json.dumps(coco_doc()))
    report = coco_to_yolo(js, tmp_path / "labels", include_crowd=True)
    assert report.n_crowd == 0 and report.n_boxes == 4
    assert "0 0.078125 0.104167 0.156250 0.208333" in lines(tmp_path / "labels" / "a.txt")


def _broken(change) -> dict:
    doc = coco_doc()
    change(doc)
    return doc


@pytest.mark.parametrize(
    ("doc", "field"),
    [
        (_broken(lambda d: d.pop("images")), "images"),
        (_broken(lambda d: d["annotations"][1].update(category_id=2)), "annotations[1].category_id"),
        (_broken(lambda d: d["annotations"][0].update(image_id=99)), "annotations[0].image_id"),
        (_broken(lambda d: d["annotations"][2].update(bbox=[1, 2, 3])), "annotations[2].bbox"),
        (_broken(lambda d: d["categories"].append({"id": 3, "name": "again"})), "categories[3].id"),
        (_broken(lambda d: d["categories"].append({"id": 4, "name": "car"})), "categories"),
        (_broken(lambda d: d["images"][1].pop("width")), "images[1].width"),
        (_broken(lambda d: d["images"][1].update(id=7)), "images[1].id"),
    ],
)
def test_malformed_coco_raises_file_format_error_naming_the_field(tmp_path: Path, doc: dict, field: str) -> None:
    js = write(tmp_path / "bad.json", json.dumps(doc))
    with pytest.raises(FileFormatError) as info:
        coco_to_yolo(js, tmp_path / "labels")
    assert info.value.path == str(js) and info.value.field == field


def test_coco_invalid_json_is_a_file_format_error(tmp_path: Path) -> None:
    js = write(tmp_path / "bad.json", '{"images": [}')
    with pytest.raises(FileFormatError, match="not valid JSON"):
        coco_to_yolo(js, tmp_path / "labels")


# --------------------------------------------------------------------------------------------------
# split and data.yaml
# --------------------------------------------------------------------------------------------------


def make_images(tmp_path: Path, n: int, unlabeled: int = 0) -> tuple[Path, Path]:
    images, labels = tmp_path / "imgs", tmp_path / "lbls"
    images.mkdir()
    labels.mkdir()
    for i in range(n):
        cv2.imwrite(str(images / f"img_{i:03d}.png"), np.full((8, 8, 3), i, dtype=np.uint8))
        if i >= unlabeled:
            write(labels / f"img_{i:03d}.txt", f"0 0.5 0.5 0.{i % 9 + 1} 0.2\n")
    write(images / "notes.txt", "not an image")
    return images, labels


def split_names(out: Path) -> dict[str, set[str]]:
    dirs = [f"{kind}/{split}" for kind in ("images", "labels") for split in ("train", "val")]
    return {d: {p.stem for p in (out / d).iterdir()} for d in dirs}


def test_split_is_seeded_complete_disjoint_and_of_the_right_size(tmp_path: Path) -> None:
    images, labels = make_images(tmp_path, 50)
    a = split_dataset(images, labels, tmp_path / "a", val_fraction=0.2, seed=0)
    b = split_dataset(images, labels, tmp_path / "b", val_fraction=0.2, seed=0)
    c = split_dataset(images, labels, tmp_path / "c", val_fraction=0.2, seed=1)
    assert (a.train, a.val) == (b.train, b.val)
    assert set(a.val) != set(c.val)
    assert (a.n_train, a.n_val) == (40, 10) and (c.n_train, c.n_val) == (40, 10)
    everything = {f"img_{i:03d}.png" for i in range(50)}
    assert set(a.train) | set(a.val) == everything and not set(a.train) & set(a.val)
    on_disk = split_names(tmp_path / "a")
    assert on_disk["images/val"] == on_disk["labels/val"] == {Path(n).stem for n in a.val}
    assert on_disk["images/train"] == on_disk["labels/train"] == {Path(n).stem for n in a.train}
    some = a.val[0]
    assert (tmp_path / "a" / "labels" / "val" / some.replace(".png", ".txt")).read_text() == (
        labels / some.replace(".png", ".txt")
    ).read_text()


@pytest.mark.parametrize(("n", "fraction", "n_val"), [(10, 0.25, 3), (3, 0.01, 1), (3, 0.99, 2), (7, 0.5, 4)])
def test_split_val_count_is_rounded_and_keeps_both_splits_non_empty(
    tmp_path: Path, n: int, fraction: float, n_val: int
) -> None:
    images, labels = make_images(tmp_path, n)
    report = split_dataset(images, labels, tmp_path / "out", val_fraction=fraction)
    assert report.n_val == n_val and report.n_train == n - n_val


def test_images_without_labels_become_background_or_are_skipped_or_refused(tmp_path: Path) -> None:
    images, labels = make_images(tmp_path, 10, unlabeled=2)
    write(labels / "ghost.txt", "0 0.5 0.5 0.1 0.1\n")
    report = split_dataset(images, labels, tmp_path / "bg")
    assert report.background == ("img_000.png", "img_001.png")
    assert report.orphan_labels == ("ghost.txt",)
    assert report.n_train + report.n_val == 10
    for name in report.background:
        split = "val" if name in report.val else "train"
        assert (tmp_path / "bg" / "labels" / split / name.replace(".png", ".txt")).read_text() == ""
    skipped = split_dataset(images, labels, tmp_path / "skip", missing_label="skip")
    assert skipped.skipped == ("img_000.png", "img_001.png") and skipped.n_train + skipped.n_val == 8
    with pytest.raises(InputError, match="img_000"):
        split_dataset(images, labels, tmp_path / "err", missing_label="error")


def test_split_symlinks_images_and_refuses_a_used_out_dir_unless_overwrite(tmp_path: Path) -> None:
    images, labels = make_images(tmp_path, 6)
    out = tmp_path / "out"
    report = split_dataset(images, labels, out, link="symlink")
    linked = out / "images" / "train" / report.train[0]
    assert linked.is_symlink() and linked.resolve() == (images / report.train[0]).resolve()
    with pytest.raises(InputError, match="overwrite=True"):
        split_dataset(images, labels, out, seed=5)
    write(out / "labels" / "train.cache", "stale")
    again = split_dataset(images, labels, out, seed=5, overwrite=True)
    assert not (out / "labels" / "train.cache").exists()
    assert split_names(out)["images/val"] == {Path(n).stem for n in again.val}


@pytest.mark.parametrize("fraction", [0, 1, -0.1, 1.5, True])
def test_split_rejects_val_fractions_outside_the_open_unit_interval(tmp_path: Path, fraction: float) -> None:
    images, labels = make_images(tmp_path, 5)
    with pytest.raises(InputError, match="val_fraction"):
        split_dataset(images, labels, tmp_path / "out", val_fraction=fraction)


def test_data_yaml_parses_back_to_ultralytics_fields(tmp_path: Path) -> None:
    path = write_data_yaml(tmp_path / "ds", ["cat", "dog: big", "ünï"])
    assert path == tmp_path / "ds" / "data.yaml"
    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    assert data == {
        "path": str((tmp_path / "ds").resolve()),
        "train": "images/train",
        "val": "images/val",
        "names": {0: "cat", 1: "dog: big", 2: "ünï"},
    }
    with pytest.raises(InputError, match="duplicate"):
        write_data_yaml(tmp_path / "ds", ["a", "a"])
    with pytest.raises(InputError):
        write_data_yaml(tmp_path / "ds", [])


def test_data_yaml_can_name_the_folder_it_will_be_moved_to(tmp_path: Path) -> None:
    path = write_data_yaml(tmp_path / "staging", ["cat"], root=tmp_path / "final")
    assert yaml.safe_load(path.read_text(encoding="utf-8"))["path"] == str((tmp_path / "final").resolve())


# --------------------------------------------------------------------------------------------------
# which files are images, and that they are readable
# --------------------------------------------------------------------------------------------------


def test_find_images_uses_the_project_suffixes_and_refuses_formats_ultralytics_cannot_train_on(
    tmp_path: Path,
) -> None:
    d = tmp_path / "imgs"
    d.mkdir()
    for name in ("b.PNG", "a.jpg", "c.webp"):
        cv2.imwrite(str(d / name.lower()), np.zeros((4, 4, 3), np.uint8))
    os.replace(d / "b.png", d / "b.PNG")
    write(d / "notes.txt", "x")
    write(d / "photo.heic", "not one robosight reads")
    (d / "sub.jpg").mkdir()
    assert [p.name for p in find_images(d)] == ["a.jpg", "b.PNG", "c.webp"]
    cv2.imwrite(str(d / "grey.pgm"), np.zeros((4, 4), np.uint8))
    with pytest.raises(InputError, match=r"grey\.pgm.*Ultralytics does not train on \.pgm"):
        find_images(d)


def test_split_refuses_unreadable_images_before_touching_a_previous_split(tmp_path: Path) -> None:
    images, labels = make_images(tmp_path, 4)
    out = tmp_path / "out"
    split_dataset(images, labels, out)
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    (images / "img_001.png").write_bytes((images / "img_001.png").read_bytes()[:40])  # cut short
    with pytest.raises(InputError, match=r"img_001\.png: truncated PNG.*1 of 4 image"):
        split_dataset(images, labels, out, overwrite=True)
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before


# --------------------------------------------------------------------------------------------------
# annotations must name images inside the images folder
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["../x.jpg", "a/../../x.jpg", "/etc/passwd", "..\\x.jpg", "C:\\data\\x.jpg", "C:x.jpg"])
def test_coco_file_names_that_leave_the_images_folder_are_refused(tmp_path: Path, name: str) -> None:
    doc = coco_doc()
    doc["images"][1]["file_name"] = name
    js = write(tmp_path / "bad.json", json.dumps(doc))
    with pytest.raises(FileFormatError) as info:
        coco_to_yolo(js, tmp_path / "labels")
    assert info.value.field == "images[1].file_name" and repr(name) in str(info.value)
    assert not (tmp_path / "labels").exists()


def test_coco_images_must_be_in_the_images_folder_matched_by_file_name(tmp_path: Path) -> None:
    js = write(tmp_path / "instances.json", json.dumps(coco_doc()))  # frames/a.jpg and b.png
    images = tmp_path / "imgs"
    images.mkdir()
    cv2.imwrite(str(images / "a.jpg"), np.zeros((4, 4, 3), np.uint8))
    cv2.imwrite(str(images / "b.jpg"), np.zeros((4, 4, 3), np.uint8))  # same stem, not the named file
    with pytest.raises(FileFormatError) as info:
        coco_to_yolo(js, tmp_path / "labels", images_dir=images)
    assert info.value.field == "images[1].file_name" and "'b.png' not found in" in str(info.value)
    assert not (tmp_path / "labels").exists()
    os.replace(images / "b.jpg", images / "b.png")
    report = coco_to_yolo(js, tmp_path / "labels", images_dir=images)  # folders in file_name are dropped
    assert report.n_images == 2


def test_voc_files_need_an_image_of_their_stem_in_the_images_folder(voc_dir: Path, tmp_path: Path) -> None:
    images = tmp_path / "imgs"
    images.mkdir()
    for name in ("a.jpg", "b.png"):
        cv2.imwrite(str(images / name), np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(InputError, match=r"c\.xml.*no image named c\.\*"):
        voc_to_yolo(voc_dir, tmp_path / "labels", images_dir=images)
    assert not (tmp_path / "labels").exists()
    cv2.imwrite(str(images / "c.bmp"), np.zeros((4, 4, 3), np.uint8))
    assert voc_to_yolo(voc_dir, tmp_path / "labels", images_dir=images).n_images == 3


# --------------------------------------------------------------------------------------------------
# prepare_dataset: all or nothing
# --------------------------------------------------------------------------------------------------


def _tree(folder: Path) -> dict[str, bytes | None]:
    return {str(p.relative_to(folder)): (None if p.is_dir() else p.read_bytes()) for p in sorted(folder.rglob("*"))}


@pytest.fixture
def coco_set(tmp_path: Path) -> tuple[Path, Path, Path]:
    images, labels = make_images(tmp_path, 5)
    doc = {"images": [{"id": i, "file_name": f"img_{i:03d}.png", "width": 8, "height": 8} for i in range(5)],
           "annotations": [{"id": 1, "image_id": 2, "category_id": 4, "bbox": [1, 1, 4, 4]}],
           "categories": [{"id": 4, "name": "dot"}]}
    return images, write(tmp_path / "coco.json", json.dumps(doc)), tmp_path / "ds"


def test_prepare_dataset_writes_a_complete_data_set(coco_set: tuple[Path, Path, Path]) -> None:
    images, js, out = coco_set
    report = prepare_dataset(images, out, coco=js, val_fraction=0.4, seed=2)
    assert (report.split.n_train, report.split.n_val) == (3, 2) and report.split.out_dir == out
    assert report.data_yaml == out / "data.yaml" and report.conversion.class_names == ("dot",)
    assert report.conversion.label_files == tuple(out / "all_labels" / f"img_{i:03d}.txt" for i in range(5))
    assert sorted(p.name for p in out.iterdir()) == ["all_labels", "data.yaml", "images", "labels"]
    assert [p.name for p in out.parent.iterdir() if p.name.startswith(".")] == []


@pytest.mark.parametrize("fail_at", [1, 4, 9, 12])
def test_prepare_dataset_puts_the_previous_data_set_back_when_the_swap_fails(
    coco_set: tuple[Path, Path, Path], monkeypatch: pytest.MonkeyPatch, fail_at: int
) -> None:
    images, js, out = coco_set
    prepare_dataset(images, out, coco=js)
    write(out / "labels" / "val.cache", "ultralytics cache")
    before = _tree(out.parent)
    moves = []
    real_move = prepare_module._move

    def failing_move(src: Path, dst: Path) -> None:
        moves.append((src, dst))
        if len(moves) == fail_at:
            raise OSError(28, "No space left on device")
        real_move(src, dst)

    monkeypatch.setattr(prepare_module, "_move", failing_move)
    with pytest.raises(OSError, match="No space"):
        prepare_dataset(images, out, coco=js, seed=9, overwrite=True)
    assert _tree(out.parent) == before


def test_prepare_dataset_keeps_the_previous_files_when_they_cannot_be_put_back(
    coco_set: tuple[Path, Path, Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    images, js, out = coco_set
    prepare_dataset(images, out, coco=js)
    old_yaml = (out / "data.yaml").read_bytes()
    real_move = prepare_module._move
    moves = []

    def move_then_disk_gone(src: Path, dst: Path) -> None:
        moves.append(src)
        if len(moves) > 3:
            raise OSError(5, "Input/output error")
        real_move(src, dst)

    monkeypatch.setattr(prepare_module, "_move", move_then_disk_gone)
    with pytest.raises(RobosightError, match=r"not every previous file could be put back.*kept in") as info:
        prepare_dataset(images, out, coco=js, overwrite=True)
    kept = Path(str(info.value).rsplit("kept in ", 1)[1])
    assert kept.is_dir() and (kept / "0").is_dir()  # all_labels, moved aside, not deleted
    assert (out / "data.yaml").read_bytes() == old_yaml  # not reached yet: still in place


def test_prepare_dataset_refuses_inputs_inside_what_it_replaces(coco_set: tuple[Path, Path, Path]) -> None:
    images, js, out = coco_set
    prepare_dataset(images, out, coco=js)
    before = _tree(out.parent)
    with pytest.raises(InputError, match="inside"):
        prepare_dataset(out / "images" / "train", out, coco=js, overwrite=True)
    with pytest.raises(InputError, match="exactly one of voc and coco"):
        prepare_dataset(images, out, overwrite=True)
    with pytest.raises(InputError, match="class_names"):
        prepare_dataset(images, out, coco=js, class_names=["dot"], overwrite=True)
    with pytest.raises(InputError, match="val_fraction"):
        prepare_dataset(images, out, coco=js, val_fraction=float("nan"), overwrite=True)
    assert _tree(out.parent) == before


# --------------------------------------------------------------------------------------------------
# train_yolo guards
# --------------------------------------------------------------------------------------------------


@pytest.fixture
def isolated_yolo_env(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    # train_yolo sets these as defaults; registering them with monkeypatch restores them afterwards.
    for var in ("YOLO_OFFLINE", "YOLO_AUTOINSTALL"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("YOLO_CONFIG_DIR", str(tmp_path / "yolo_config"))


def test_train_without_ultralytics_raises_missing_dependency_naming_the_extra(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, isolated_yolo_env: None
) -> None:
    data = write_data_yaml(tmp_path / "ds", ["a"])
    font = write(tmp_path / "font.ttf", "not really a font")
    monkeypatch.setitem(sys.modules, "ultralytics", None)
    with pytest.raises(MissingDependencyError, match=r"robosight\[ultralytics\]"):
        train_yolo(data, "yolo11n.yaml", epochs=1, font_path=font)
    assert os.environ["YOLO_OFFLINE"] == "1" and os.environ["YOLO_AUTOINSTALL"] == "false"


@pytest.mark.parametrize(
    ("model", "match"),
    [
        ("yolo11n.pt", "never downloads"),
        ("weights/missing.pt", "never downloads"),
        ("https://example.com/yolo11n.pt", "URL"),
        ("somewhere/custom.yaml", "not found"),
        ("yolo11n", r"\.pt weights file or an architecture \.yaml"),
    ],
)
def test_train_refuses_models_it_would_have_to_download_before_importing_ultralytics(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, isolated_yolo_env: None, model: str, match: str
) -> None:
    data = write_data_yaml(tmp_path / "ds", ["a"])
    monkeypatch.chdir(tmp_path)
    monkeypatch.setitem(sys.modules, "ultralytics", None)  # importing it would raise MissingDependencyError
    with pytest.raises(InputError, match=match):
        train_yolo(data, model, epochs=1)


def test_train_validates_its_arguments(tmp_path: Path, isolated_yolo_env: None) -> None:
    data = write_data_yaml(tmp_path / "ds", ["a"])
    with pytest.raises(InputError, match="data_yaml"):
        train_yolo(tmp_path / "missing.yaml")
    with pytest.raises(InputError, match="epochs"):
        train_yolo(data, epochs=0)
    with pytest.raises(InputError, match="font_path"):
        train_yolo(data, font_path=tmp_path / "no.ttf")
    with pytest.raises(InputError, match="own arguments"):
        train_yolo(data, font_path=data, data="other.yaml")


# --------------------------------------------------------------------------------------------------
# real training (only where ultralytics is installed)
# --------------------------------------------------------------------------------------------------


def make_rectangle_dataset(root: Path, n: int = 16, size: int = 64, seed: int = 0) -> Path:
    """n images of one red or blue rectangle on grey, with YOLO labels (class 0 red, 1 blue)."""
    rng = np.random.default_rng(seed)
    images, labels = root / "raw" / "images", root / "raw" / "labels"
    images.mkdir(parents=True)
    labels.mkdir(parents=True)
    for i in range(n):
        img = np.full((size, size, 3), 128, dtype=np.uint8)
        w, h = rng.integers(16, 40, size=2)
        x1, y1 = rng.integers(0, size - w), rng.integers(0, size - h)
        cls = i % 2
        img[y1 : y1 + h, x1 : x1 + w] = (0, 0, 255) if cls == 0 else (255, 0, 0)
        cv2.imwrite(str(images / f"r{i:02d}.png"), img)
        cxcywh, _, _ = xyxy_to_yolo([[x1, y1, x1 + w, y1 + h]], size, size)
        c = cxcywh[0]
        write(labels / f"r{i:02d}.txt", f"{cls} {c[0]:.6f} {c[1]:.6f} {c[2]:.6f} {c[3]:.6f}\n")
    split_dataset(images, labels, root / "ds", val_fraction=0.25, seed=0)
    return write_data_yaml(root / "ds", ["red", "blue"])


@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec("ultralytics") is None, reason="ultralytics is not installed")
def test_one_epoch_of_training_from_scratch_writes_best_pt_offline(
    tmp_path: Path, isolated_yolo_env: None
) -> None:
    data = make_rectangle_dataset(tmp_path)
    t0 = time.perf_counter()
    best = train_yolo(data, "yolo11n.yaml", epochs=1, imgsz=64, batch=8, project=tmp_path / "runs", name="t")
    elapsed = time.perf_counter() - t0
    assert best == tmp_path / "runs" / "t" / "weights" / "best.pt" and best.stat().st_size > 100_000
    assert (tmp_path / "yolo_config" / "Ultralytics" / "Arial.ttf").is_file()
    print(f"1-epoch training took {elapsed:.1f} s")
