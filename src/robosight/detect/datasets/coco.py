"""A COCO instances JSON file -> YOLO label files: :func:`coco_to_yolo`."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath, PureWindowsPath
from typing import Any

import numpy as np
from numpy.typing import NDArray

from robosight.detect.datasets import yolo
from robosight.detect.datasets.split import find_images
from robosight.errors import FileFormatError, InputError
from robosight.files import atomic_write

# --------------------------------------------------------------------------------------------------
# COCO instances JSON -> YOLO
# --------------------------------------------------------------------------------------------------


def _coco_list(path: Path, data: dict[str, Any], key: str) -> list[dict[str, Any]]:
    value = data.get(key)
    if not isinstance(value, list):
        raise FileFormatError(path, key, f"missing or not a list (a COCO instances file has '{key}')")
    for i, item in enumerate(value):
        if not isinstance(item, dict):
            raise FileFormatError(path, f"{key}[{i}]", "must be an object")
    return value


def _coco_int(path: Path, item: dict[str, Any], key: str, field: str) -> int:
    value = item.get(key)
    if isinstance(value, bool) or not isinstance(value, int):
        raise FileFormatError(path, field, f"must be an integer, got {value!r}")
    return value


def _coco_number(path: Path, item: dict[str, Any], key: str, field: str) -> float:
    value = item.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise FileFormatError(path, field, f"must be a finite number, got {value!r}")
    return float(value)


def _read_json(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise InputError(f"COCO annotation file not found: {path}")
    try:
        data = json.loads(path.read_text(encoding="utf-8-sig"))
    except json.JSONDecodeError as exc:
        raise FileFormatError(path, None, f"not valid JSON: line {exc.lineno}, column {exc.colno}: {exc.msg}") from None
    except UnicodeDecodeError as exc:
        raise FileFormatError(path, None, f"not UTF-8 text: {exc}") from None
    if not isinstance(data, dict):
        raise FileFormatError(path, None, f"expected a JSON object at the top level, got {type(data).__name__}")
    return data


def _categories(path: Path, data: dict[str, Any]) -> tuple[dict[int, int], tuple[str, ...]]:
    """``(class id of each category id, class names)``: category ids in ascending order -> 0..K-1."""
    cat_names: dict[int, str] = {}
    for i, cat in enumerate(_coco_list(path, data, "categories")):
        cid = _coco_int(path, cat, "id", f"categories[{i}].id")
        name = cat.get("name")
        if not isinstance(name, str) or not name.strip():
            raise FileFormatError(path, f"categories[{i}].name", f"must be a non-empty string, got {name!r}")
        if cid in cat_names:
            raise FileFormatError(path, f"categories[{i}].id", f"duplicate category id {cid}")
        cat_names[cid] = name
    if not cat_names:
        raise FileFormatError(path, "categories", "is empty")
    sorted_ids = sorted(cat_names)
    try:
        class_names = yolo.check_class_names([cat_names[c] for c in sorted_ids], "category names")
    except InputError as exc:
        raise FileFormatError(path, "categories", str(exc)) from None
    return {cid: k for k, cid in enumerate(sorted_ids)}, class_names


def _image_name(path: Path, field: str, file_name: object, images: tuple[Path, set[str]] | None) -> PurePosixPath:
    """The image's ``file_name`` as a relative path that stays inside the images folder (never followed:
    only its last part names the image), and, with ``images`` (a folder and its image names), one of them."""
    if not isinstance(file_name, str) or "\0" in file_name or not PurePosixPath(file_name.replace("\\", "/")).stem:
        raise FileFormatError(path, field, f"must be a file name, got {file_name!r}")
    rel = PurePosixPath(file_name.replace("\\", "/"))
    if rel.is_absolute() or ".." in rel.parts or PureWindowsPath(file_name).drive:
        raise FileFormatError(
            path, field, f"must be a path inside the images folder (relative, without '..'), got {file_name!r}"
        )
    if images is not None and rel.name not in images[1]:
        raise FileFormatError(path, field, f"{file_name!r}: the image {rel.name!r} not found in {images[0]}")
    return rel


def _images(
    path: Path, data: dict[str, Any], out: Path, images_in: tuple[Path, set[str]] | None
) -> tuple[dict[int, int], list[Path], NDArray[np.float64]]:
    """``(row of each image id, label file of each row, (N, 2) width and height of each row)``."""
    images = _coco_list(path, data, "images")
    image_row: dict[int, int] = {}
    label_paths: list[Path] = []
    sizes = np.zeros((len(images), 2), dtype=np.float64)
    taken: dict[Path, object] = {}
    for i, img in enumerate(images):
        iid = _coco_int(path, img, "id", f"images[{i}].id")
        if iid in image_row:
            raise FileFormatError(path, f"images[{i}].id", f"duplicate image id {iid}")
        rel = _image_name(path, f"images[{i}].file_name", img.get("file_name"), images_in)
        w = _coco_number(path, img, "width", f"images[{i}].width")
        h = _coco_number(path, img, "height", f"images[{i}].height")
        if w <= 0 or h <= 0:
            raise FileFormatError(path, f"images[{i}]", f"width and height must be > 0, got {w:g} x {h:g}")
        image_row[iid] = i
        sizes[i] = (w, h)
        label_paths.append(yolo.claim_label_file(out, rel.stem, f"images[{i}] ({img['file_name']})", taken))
    return image_row, label_paths, sizes


def _bbox(path: Path, ann: dict[str, Any], i: int) -> tuple[float, float, float, float]:
    bbox = ann.get("bbox")
    if (
        not isinstance(bbox, list)
        or len(bbox) != 4
        or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in bbox)
    ):
        raise FileFormatError(path, f"annotations[{i}].bbox", f"must be [x, y, width, height] numbers, got {bbox!r}")
    x, y, bw, bh = (float(v) for v in bbox)
    return x, y, x + bw, y + bh


@dataclass
class _Boxes:
    rows: list[int] = field(default_factory=list)
    classes: list[int] = field(default_factory=list)
    xyxy: list[tuple[float, float, float, float]] = field(default_factory=list)
    n_crowd: int = 0


def _annotations(
    path: Path, data: dict[str, Any], image_row: dict[int, int], class_of: dict[int, int], include_crowd: bool
) -> _Boxes:
    boxes = _Boxes()
    for i, ann in enumerate(_coco_list(path, data, "annotations")):
        iid = _coco_int(path, ann, "image_id", f"annotations[{i}].image_id")
        if iid not in image_row:
            raise FileFormatError(path, f"annotations[{i}].image_id", f"no image has id {iid}")
        cid = _coco_int(path, ann, "category_id", f"annotations[{i}].category_id")
        if cid not in class_of:
            raise FileFormatError(path, f"annotations[{i}].category_id", f"no category has id {cid}")
        crowd = ann.get("iscrowd", 0)
        if isinstance(crowd, bool) or not isinstance(crowd, int) or crowd not in (0, 1):
            raise FileFormatError(path, f"annotations[{i}].iscrowd", f"must be 0 or 1, got {crowd!r}")
        xyxy = _bbox(path, ann, i)
        if crowd == 1 and not include_crowd:
            boxes.n_crowd += 1
            continue
        boxes.rows.append(image_row[iid])
        boxes.classes.append(class_of[cid])
        boxes.xyxy.append(xyxy)
    return boxes


def coco_to_yolo(
    json_path: str | Path,
    out_labels_dir: str | Path,
    *,
    include_crowd: bool = False,
    decimals: int = 6,
    images_dir: str | Path | None = None,
) -> yolo.ConversionReport:
    """Convert a COCO instances JSON file into YOLO label files; returns the report and, in it, the names.

    Every entry of ``images`` gets ``out_labels_dir/STEM.txt`` (``STEM`` from its ``file_name``, folders
    dropped), empty when it has no boxes. A ``file_name`` must be a relative path that stays inside the
    images folder: an absolute one, one with a drive or with a ``..`` part is refused (it is never
    followed; only its last part names the image). With ``images_dir``, that name must be one of the
    images in it (:func:`~robosight.detect.datasets.find_images`). Category ids need not be contiguous:
    they are remapped to ``0..K-1`` in ascending id order, and ``report.class_names[k]`` is the name of
    the k-th id. ``bbox`` is COCO's ``[x, y, w, h]`` in pixels from the image's top-left corner. Boxes are
    clipped to the image (``n_clipped``); boxes with no area left are skipped (``n_degenerate``).
    ``iscrowd=1`` annotations (a region of many objects) are skipped and counted in ``n_crowd`` unless
    ``include_crowd=True``.

    Raises :class:`InputError` when the file is missing and two images share a stem, and
    :class:`FileFormatError` naming the field (``annotations[3].bbox``, ``images[0].file_name``, 0-based)
    when the JSON is invalid, a required field is missing, an id is duplicated, an annotation refers to
    an unknown image or category, or an image's ``file_name`` leaves the images folder or (with
    ``images_dir``) is not in it. Nothing is written unless the whole file is valid.
    """
    d = yolo.check_decimals(decimals)
    path = Path(json_path)
    images_in = None if images_dir is None else (Path(images_dir), {p.name for p in find_images(images_dir)})
    data = _read_json(path)
    class_of, class_names = _categories(path, data)
    out = Path(out_labels_dir)
    image_row, label_paths, sizes = _images(path, data, out, images_in)
    boxes = _annotations(path, data, image_row, class_of, include_crowd)

    row = np.asarray(boxes.rows, dtype=np.int64)
    cls = np.asarray(boxes.classes, dtype=np.int64)
    cxcywh, valid, clipped = yolo.xyxy_to_yolo(boxes.xyxy, sizes[row, 0], sizes[row, 1])
    # Group the kept boxes by image (stable, so each file keeps the annotations' order).
    keep = np.flatnonzero(valid)
    keep = keep[np.argsort(row[keep], kind="stable")]
    starts = np.searchsorted(row[keep], np.arange(len(label_paths) + 1))

    out.mkdir(parents=True, exist_ok=True)
    for i, label_path in enumerate(label_paths):
        sel = keep[starts[i] : starts[i + 1]]
        atomic_write(label_path, yolo.label_text(cls[sel], cxcywh[sel], d), overwrite=True)  # fresh folder
    return yolo.ConversionReport(
        class_names=class_names,
        label_files=tuple(label_paths),
        n_boxes=int(keep.size),
        n_clipped=int(np.count_nonzero(clipped)),
        n_degenerate=int(np.count_nonzero(~valid)),
        n_crowd=boxes.n_crowd,
    )
