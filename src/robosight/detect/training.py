"""Training a custom YOLO detector: dataset conversion, splitting, ``data.yaml`` and an offline trainer.

The dataset format is Ultralytics': one text file per image (same stem, ``labels/`` beside ``images/``),
one line per box ``class cx cy w h``, all four normalized by the image's width and height to [0, 1],
``(cx, cy)`` the box centre. Pixel boxes follow the library convention (see
:mod:`robosight.detect.detections`): ``(0, 0)`` is the top-left *corner* of the top-left pixel, so a box
over pixel columns 10..19 is ``x1 = 10, x2 = 20``.

Typical flow::

    report = voc_to_yolo("annotations/", "dataset_raw/labels")         # or coco_to_yolo(...)
    split = split_dataset("photos/", "dataset_raw/labels", "dataset", val_fraction=0.2, seed=0)
    data_yaml = write_data_yaml("dataset", report.class_names)
    best_pt = train_yolo(data_yaml, model="yolo11n.yaml", epochs=50, imgsz=640)

Nothing here touches the network: :func:`train_yolo` imports ultralytics lazily, switches its online
features off, and refuses a weights name that is not a local file instead of downloading it.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import math
import os
import shutil
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import yaml
from numpy.typing import ArrayLike, NDArray

from robosight.detect.base import set_ultralytics_offline_env
from robosight.detect.detections import as_xyxy
from robosight.errors import (
    FileFormatError,
    InputError,
    MissingDependencyError,
    RobosightError,
    require_int,
)
from robosight.files import atomic_write

__all__ = [
    "IMAGE_SUFFIXES",
    "ConversionReport",
    "SplitReport",
    "coco_to_yolo",
    "read_yolo_labels",
    "split_dataset",
    "train_yolo",
    "voc_to_yolo",
    "write_data_yaml",
    "xyxy_to_yolo",
    "yolo_to_xyxy",
]

#: Image file suffixes (lower case) that Ultralytics trains on; :func:`split_dataset` picks these up.
IMAGE_SUFFIXES = frozenset(
    {".avif", ".bmp", ".dng", ".heic", ".heif", ".jp2", ".jpeg", ".jpg", ".mpo", ".png", ".tif", ".tiff", ".webp"}
)


# --------------------------------------------------------------------------------------------------
# Reports
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ConversionReport:
    """What a conversion to YOLO labels wrote and what it dropped.

    - ``class_names``: the names the written class ids index (id ``i`` is ``class_names[i]``);
    - ``label_files``: one ``.txt`` per image, in input order (an image without boxes gets an empty file,
      which Ultralytics treats as a background image);
    - ``n_boxes``: boxes written;
    - ``n_clipped``: written boxes that reached outside the image and were clipped to it;
    - ``n_degenerate``: boxes skipped because they had no area inside the image (after clipping);
    - ``n_difficult``: VOC ``difficult`` boxes skipped (0 when they are kept);
    - ``n_crowd``: COCO ``iscrowd`` boxes skipped (0 when they are kept);
    - ``n_unknown_class``: VOC boxes skipped because their name was not in the given ``class_names``.
    """

    class_names: tuple[str, ...]
    label_files: tuple[Path, ...]
    n_boxes: int
    n_clipped: int = 0
    n_degenerate: int = 0
    n_difficult: int = 0
    n_crowd: int = 0
    n_unknown_class: int = 0

    @property
    def n_images(self) -> int:
        """Label files written (one per image)."""
        return len(self.label_files)

    @property
    def n_skipped(self) -> int:
        """Boxes in the input that were not written, for any reason."""
        return self.n_degenerate + self.n_difficult + self.n_crowd + self.n_unknown_class


@dataclass(frozen=True)
class SplitReport:
    """Where :func:`split_dataset` put each image (file names, sorted).

    ``background`` lists images that had no label file and were given an empty one (they are also in
    ``train`` or ``val``); ``skipped`` lists images left out because they had no label file
    (``missing_label="skip"``); ``orphan_labels`` lists label files with no image (ignored).
    """

    out_dir: Path
    train: tuple[str, ...]
    val: tuple[str, ...]
    background: tuple[str, ...] = ()
    skipped: tuple[str, ...] = ()
    orphan_labels: tuple[str, ...] = ()

    @property
    def n_train(self) -> int:
        return len(self.train)

    @property
    def n_val(self) -> int:
        return len(self.val)


# --------------------------------------------------------------------------------------------------
# Box maths (vectorized over N)
# --------------------------------------------------------------------------------------------------


def _size_arrays(width: ArrayLike, height: ArrayLike, n: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    w = np.broadcast_to(np.asarray(width, dtype=np.float64), (n,))
    h = np.broadcast_to(np.asarray(height, dtype=np.float64), (n,))
    if not (np.all(np.isfinite(w)) and np.all(np.isfinite(h)) and np.all(w > 0) and np.all(h > 0)):
        raise InputError("image width and height must be finite and > 0")
    return w, h


def xyxy_to_yolo(
    xyxy: ArrayLike, width: ArrayLike, height: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_]]:
    """Pixel boxes ``xyxy`` (N, 4) to normalized YOLO ``cxcywh`` (N, 4), clipping them to the image.

    ``width`` and ``height`` are pixels, scalars or (N,) arrays (one image size per box). Returns
    ``(cxcywh, valid, clipped)``: ``valid`` (N,) is False for boxes with no area inside the image (their
    ``cxcywh`` row is meaningless and must be skipped); ``clipped`` (N,) is True for valid boxes that
    reached outside the image. Raises :class:`InputError` on a wrong shape, non-finite values or a
    non-positive image size.
    """
    b = as_xyxy(xyxy, np.float64)
    w, h = _size_arrays(width, height, b.shape[0])
    x1 = np.clip(b[:, 0], 0.0, w)
    y1 = np.clip(b[:, 1], 0.0, h)
    x2 = np.clip(b[:, 2], 0.0, w)
    y2 = np.clip(b[:, 3], 0.0, h)
    valid = (x2 > x1) & (y2 > y1)
    changed = (x1 != b[:, 0]) | (y1 != b[:, 1]) | (x2 != b[:, 2]) | (y2 != b[:, 3])
    cxcywh = np.stack([(x1 + x2) / (2.0 * w), (y1 + y2) / (2.0 * h), (x2 - x1) / w, (y2 - y1) / h], axis=1)
    return cxcywh, valid, changed & valid


def yolo_to_xyxy(cxcywh: ArrayLike, width: ArrayLike, height: ArrayLike) -> NDArray[np.float64]:
    """Normalized YOLO ``cxcywh`` (N, 4) to pixel ``xyxy`` (N, 4) float64 for an image of ``width`` ×
    ``height`` pixels (scalars or (N,) arrays). Raises :class:`InputError` on a wrong shape."""
    c = np.asarray(cxcywh, dtype=np.float64)
    if c.size == 0:
        c = c.reshape(0, 4)
    if c.ndim != 2 or c.shape[1] != 4:
        raise InputError(f"cxcywh must have shape (N, 4), got {np.shape(cxcywh)}")
    w, h = _size_arrays(width, height, c.shape[0])
    half_w = c[:, 2] * w / 2.0
    half_h = c[:, 3] * h / 2.0
    cx = c[:, 0] * w
    cy = c[:, 1] * h
    return np.stack([cx - half_w, cy - half_h, cx + half_w, cy + half_h], axis=1)


def read_yolo_labels(path: str | Path) -> tuple[NDArray[np.int32], NDArray[np.float64]]:
    """``(class_id (N,) int32, cxcywh (N, 4) float64)`` from a YOLO detection label file (empty file: N = 0).

    Raises :class:`InputError` when the file is missing and :class:`FileFormatError` (naming the line)
    when a line is not ``class cx cy w h`` with an integer class >= 0 and four numbers in [0, 1].
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"label file not found: {p}")
    ids: list[int] = []
    rows: list[list[float]] = []
    for lineno, line in enumerate(p.read_text(encoding="utf-8-sig").splitlines(), start=1):
        parts = line.split()
        if not parts:
            continue
        field = f"line {lineno}"
        if len(parts) != 5:
            raise FileFormatError(p, field, f"expected 'class cx cy w h' (5 values), got {len(parts)}")
        try:
            cid = int(parts[0])
            vals = [float(v) for v in parts[1:]]
        except ValueError:
            raise FileFormatError(p, field, f"not numbers: {line.strip()!r}") from None
        if cid < 0 or not all(math.isfinite(v) and 0.0 <= v <= 1.0 for v in vals):
            raise FileFormatError(p, field, "class must be >= 0 and cx, cy, w, h in [0, 1]")
        ids.append(cid)
        rows.append(vals)
    return np.asarray(ids, dtype=np.int32), np.asarray(rows, dtype=np.float64).reshape(-1, 4)


def _label_text(class_id: NDArray[np.int64], cxcywh: NDArray[np.float64], decimals: int) -> str:
    lines = [
        f"{int(c)} {r[0]:.{decimals}f} {r[1]:.{decimals}f} {r[2]:.{decimals}f} {r[3]:.{decimals}f}"
        for c, r in zip(class_id, cxcywh, strict=True)
    ]
    return "".join(line + "\n" for line in lines)


def _check_decimals(decimals: int) -> int:
    d = require_int("decimals", decimals, 1)
    if d > 17:
        raise InputError(f"decimals must be at most 17, got {d}")
    return d


def _claim_label_file(out_dir: Path, stem: str, source: object, taken: dict[Path, object]) -> Path:
    path = out_dir / f"{stem}.txt"
    if path in taken:
        raise InputError(
            f"{source} and {taken[path]} both map to the label file {path.name}; "
            "Ultralytics pairs images and labels by file stem, so rename one of the images"
        )
    taken[path] = source
    return path


def _check_class_names(class_names: Iterable[str], what: str = "class_names") -> tuple[str, ...]:
    if isinstance(class_names, str):
        raise InputError(f"{what} must be a sequence of names, not one string")
    names = tuple(class_names)
    for n in names:
        if not isinstance(n, str) or not n.strip():
            raise InputError(f"{what} must be non-empty strings, got {n!r}")
    if len(set(names)) != len(names):
        dupes = sorted({n for n in names if names.count(n) > 1})
        raise InputError(f"{what} has duplicate names: {dupes}")
    return names


# --------------------------------------------------------------------------------------------------
# Pascal VOC (LabelImg) -> YOLO
# --------------------------------------------------------------------------------------------------


def _xml_paths(xml: str | Path | Iterable[str | Path]) -> list[Path]:
    if isinstance(xml, (str, Path)):
        p = Path(xml)
        if p.is_dir():
            paths = sorted(q for q in p.iterdir() if q.is_file() and q.suffix.lower() == ".xml")
            if not paths:
                raise InputError(f"no .xml files in {p}")
            return paths
        paths = [p]
    else:
        paths = [Path(q) for q in xml]
        if not paths:
            raise InputError("no VOC XML files given")
    for q in paths:
        if not q.is_file():
            raise InputError(f"VOC XML file not found: {q}")
    return paths


def _xml_number(path: Path, elem: ET.Element, tag: str, field: str) -> float:
    child = elem.find(tag)
    if child is None or child.text is None or not child.text.strip():
        raise FileFormatError(path, field, "missing")
    try:
        value = float(child.text.strip())
    except ValueError:
        raise FileFormatError(path, field, f"not a number: {child.text.strip()!r}") from None
    if not math.isfinite(value):
        raise FileFormatError(path, field, f"not a finite number: {child.text.strip()!r}")
    return value


@dataclass(frozen=True)
class _VocObject:
    name: str
    xyxy: tuple[float, float, float, float]
    difficult: bool


def _parse_voc(path: Path, one_based: bool) -> tuple[float, float, list[_VocObject]]:
    data = path.read_bytes()
    # ElementTree does not fetch external entities, but it does expand internal ones; annotation files
    # never need a DTD, so refusing one rules out entity-expansion bombs in hand-me-down datasets.
    if b"<!DOCTYPE" in data or b"<!ENTITY" in data:
        raise FileFormatError(path, None, "DTDs and entity declarations are not allowed in VOC annotation files")
    try:
        root = ET.fromstring(data)
    except ET.ParseError as exc:
        raise FileFormatError(path, None, f"not well-formed XML: {exc}") from None
    if root.tag != "annotation":
        raise FileFormatError(path, "annotation", f"root element must be <annotation>, got <{root.tag}>")
    size = root.find("size")
    if size is None:
        raise FileFormatError(path, "size", "missing (the image width and height are needed to normalize boxes)")
    width = _xml_number(path, size, "width", "size/width")
    height = _xml_number(path, size, "height", "size/height")
    if width <= 0 or height <= 0:
        raise FileFormatError(
            path, "size", f"width and height must be > 0, got {width:g} x {height:g} (re-save it in LabelImg)"
        )
    objects = []
    for i, obj in enumerate(root.findall("object"), start=1):
        where = f"object[{i}]"
        name_elem = obj.find("name")
        if name_elem is None or name_elem.text is None or not name_elem.text.strip():
            raise FileFormatError(path, f"{where}/name", "missing")
        box = obj.find("bndbox")
        if box is None:
            raise FileFormatError(path, f"{where}/bndbox", "missing")
        x1, y1, x2, y2 = (_xml_number(path, box, t, f"{where}/bndbox/{t}") for t in ("xmin", "ymin", "xmax", "ymax"))
        if one_based:
            # VOC devkit: inclusive 1-based pixel indices, so the left/top edge is one pixel before xmin/ymin.
            x1 -= 1.0
            y1 -= 1.0
        difficult = False
        diff_elem = obj.find("difficult")
        if diff_elem is not None and diff_elem.text is not None and diff_elem.text.strip():
            text = diff_elem.text.strip()
            if text not in {"0", "1"}:
                raise FileFormatError(path, f"{where}/difficult", f"must be 0 or 1, got {text!r}")
            difficult = text == "1"
        objects.append(_VocObject(name_elem.text.strip(), (x1, y1, x2, y2), difficult))
    return width, height, objects


def voc_to_yolo(
    xml: str | Path | Iterable[str | Path],
    out_labels_dir: str | Path,
    class_names: Sequence[str] | None = None,
    *,
    unknown: Literal["error", "skip"] = "error",
    include_difficult: bool = True,
    one_based: bool = False,
    decimals: int = 6,
) -> ConversionReport:
    """Convert Pascal VOC XML annotations (as LabelImg writes them) into YOLO label files.

    ``xml`` is one ``.xml`` file, a folder (its ``*.xml`` files, sorted by name, not recursive) or a list
    of files. Each file ``NAME.xml`` gives ``out_labels_dir/NAME.txt`` — named after the XML file, which
    LabelImg saves beside the image with the image's stem (the ``<filename>`` field is not used: it is
    often stale in renamed copies of a dataset). An annotation without objects gives an empty file.

    Classes: with ``class_names=None`` the list is built in the order names first appear (files in the
    order above, objects in document order, skipped boxes included so ids do not depend on clipping). With
    ``class_names`` given, a name not in it raises :class:`FileFormatError` (``unknown="error"``) or is
    skipped and counted in ``n_unknown_class`` (``unknown="skip"``).

    Boxes: ``xmin``..``ymax`` are read as pixel-edge coordinates, as LabelImg writes them and as its own
    YOLO export reads them; ``one_based=True`` treats them as the VOC devkit's inclusive 1-based pixel
    indices instead (``xmin - 1``). Boxes are clipped to the image (counted in ``n_clipped``); boxes with
    no area left are skipped (``n_degenerate``). ``difficult=1`` boxes are kept unless
    ``include_difficult=False`` (then counted in ``n_difficult``). Values are written with ``decimals``
    decimals (6: at most 0.5e-6 of the image size off).

    Raises :class:`InputError` for missing inputs or two files with the same stem, and
    :class:`FileFormatError` naming the file and field (``size/width``, ``object[2]/bndbox/xmin``, 1-based
    like XPath) for malformed XML. DTDs and entity declarations are refused; ElementTree never fetches
    external resources.
    """
    if unknown not in ("error", "skip"):
        raise InputError(f"unknown must be 'error' or 'skip', got {unknown!r}")
    d = _check_decimals(decimals)
    paths = _xml_paths(xml)
    fixed = class_names is not None
    names: list[str] = list(_check_class_names(class_names)) if class_names is not None else []
    index = {n: i for i, n in enumerate(names)}
    out = Path(out_labels_dir)

    parsed = []
    taken: dict[Path, object] = {}
    for p in paths:
        width, height, objects = _parse_voc(p, one_based)
        label_path = _claim_label_file(out, p.stem, p, taken)
        for i, obj in enumerate(objects, start=1):
            if obj.name not in index:
                if fixed and unknown == "error":
                    raise FileFormatError(
                        p, f"object[{i}]/name", f"class {obj.name!r} is not in class_names {names}; "
                        "add it or pass unknown='skip'"
                    )
                if not fixed:
                    index[obj.name] = len(names)
                    names.append(obj.name)
        parsed.append((label_path, width, height, objects))

    out.mkdir(parents=True, exist_ok=True)
    files: list[Path] = []
    n_boxes = n_clipped = n_degenerate = n_difficult = n_unknown = 0
    for label_path, width, height, objects in parsed:
        known = [o for o in objects if o.name in index]
        n_unknown += len(objects) - len(known)
        if not include_difficult:
            n_difficult += sum(o.difficult for o in known)
            known = [o for o in known if not o.difficult]
        cls = np.asarray([index[o.name] for o in known], dtype=np.int64)
        cxcywh, valid, clipped = xyxy_to_yolo([o.xyxy for o in known], width, height)
        n_degenerate += int(np.count_nonzero(~valid))
        n_clipped += int(np.count_nonzero(clipped))
        n_boxes += int(np.count_nonzero(valid))
        atomic_write(label_path, _label_text(cls[valid], cxcywh[valid], d), overwrite=True)  # fresh folder
        files.append(label_path)
    return ConversionReport(
        class_names=tuple(names),
        label_files=tuple(files),
        n_boxes=n_boxes,
        n_clipped=n_clipped,
        n_degenerate=n_degenerate,
        n_difficult=n_difficult,
        n_unknown_class=n_unknown,
    )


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


def coco_to_yolo(
    json_path: str | Path,
    out_labels_dir: str | Path,
    *,
    include_crowd: bool = False,
    decimals: int = 6,
) -> ConversionReport:
    """Convert a COCO instances JSON file into YOLO label files; returns the report and, in it, the names.

    Every entry of ``images`` gets ``out_labels_dir/STEM.txt`` (``STEM`` from its ``file_name``, folders
    dropped), empty when it has no boxes. Category ids need not be contiguous: they are remapped to
    ``0..K-1`` in ascending id order, and ``report.class_names[k]`` is the name of the k-th id. ``bbox`` is
    COCO's ``[x, y, w, h]`` in pixels from the image's top-left corner. Boxes are clipped to the image
    (``n_clipped``); boxes with no area left are skipped (``n_degenerate``). ``iscrowd=1`` annotations (a
    region of many objects) are skipped and counted in ``n_crowd`` unless ``include_crowd=True``.

    Raises :class:`InputError` when the file is missing or two images share a stem, and
    :class:`FileFormatError` naming the field (``annotations[3].bbox``, 0-based) when the JSON is invalid,
    a required field is missing, an id is duplicated or an annotation refers to an unknown image or
    category.
    """
    d = _check_decimals(decimals)
    path = Path(json_path)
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

    categories = _coco_list(path, data, "categories")
    cat_names: dict[int, str] = {}
    for i, cat in enumerate(categories):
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
    class_of = {cid: k for k, cid in enumerate(sorted_ids)}
    try:
        class_names = _check_class_names([cat_names[c] for c in sorted_ids], "category names")
    except InputError as exc:
        raise FileFormatError(path, "categories", str(exc)) from None

    images = _coco_list(path, data, "images")
    out = Path(out_labels_dir)
    image_row: dict[int, int] = {}
    label_paths: list[Path] = []
    sizes = np.zeros((len(images), 2), dtype=np.float64)
    taken: dict[Path, object] = {}
    for i, img in enumerate(images):
        iid = _coco_int(path, img, "id", f"images[{i}].id")
        if iid in image_row:
            raise FileFormatError(path, f"images[{i}].id", f"duplicate image id {iid}")
        file_name = img.get("file_name")
        if not isinstance(file_name, str) or not Path(file_name).stem:
            raise FileFormatError(path, f"images[{i}].file_name", f"must be a file name, got {file_name!r}")
        w = _coco_number(path, img, "width", f"images[{i}].width")
        h = _coco_number(path, img, "height", f"images[{i}].height")
        if w <= 0 or h <= 0:
            raise FileFormatError(path, f"images[{i}]", f"width and height must be > 0, got {w:g} x {h:g}")
        image_row[iid] = i
        sizes[i] = (w, h)
        stem = Path(file_name.replace("\\", "/")).stem
        label_paths.append(_claim_label_file(out, stem, f"images[{i}] ({file_name})", taken))

    annotations = _coco_list(path, data, "annotations")
    rows: list[int] = []
    classes: list[int] = []
    boxes: list[tuple[float, float, float, float]] = []
    n_crowd = 0
    for i, ann in enumerate(annotations):
        iid = _coco_int(path, ann, "image_id", f"annotations[{i}].image_id")
        if iid not in image_row:
            raise FileFormatError(path, f"annotations[{i}].image_id", f"no image has id {iid}")
        cid = _coco_int(path, ann, "category_id", f"annotations[{i}].category_id")
        if cid not in class_of:
            raise FileFormatError(path, f"annotations[{i}].category_id", f"no category has id {cid}")
        crowd = ann.get("iscrowd", 0)
        if isinstance(crowd, bool) or not isinstance(crowd, int) or crowd not in (0, 1):
            raise FileFormatError(path, f"annotations[{i}].iscrowd", f"must be 0 or 1, got {crowd!r}")
        bbox = ann.get("bbox")
        if (
            not isinstance(bbox, list)
            or len(bbox) != 4
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in bbox)
        ):
            raise FileFormatError(
                path, f"annotations[{i}].bbox", f"must be [x, y, width, height] numbers, got {bbox!r}"
            )
        if crowd == 1 and not include_crowd:
            n_crowd += 1
            continue
        x, y, bw, bh = (float(v) for v in bbox)
        rows.append(image_row[iid])
        classes.append(class_of[cid])
        boxes.append((x, y, x + bw, y + bh))

    row = np.asarray(rows, dtype=np.int64)
    cls = np.asarray(classes, dtype=np.int64)
    cxcywh, valid, clipped = xyxy_to_yolo(boxes, sizes[row, 0], sizes[row, 1])
    # Group the kept boxes by image (stable, so each file keeps the annotations' order).
    keep = np.flatnonzero(valid)
    keep = keep[np.argsort(row[keep], kind="stable")]
    starts = np.searchsorted(row[keep], np.arange(len(images) + 1))

    out.mkdir(parents=True, exist_ok=True)
    for i, label_path in enumerate(label_paths):
        sel = keep[starts[i] : starts[i + 1]]
        atomic_write(label_path, _label_text(cls[sel], cxcywh[sel], d), overwrite=True)  # fresh folder
    return ConversionReport(
        class_names=class_names,
        label_files=tuple(label_paths),
        n_boxes=int(keep.size),
        n_clipped=int(np.count_nonzero(clipped)),
        n_degenerate=int(np.count_nonzero(~valid)),
        n_crowd=n_crowd,
    )


# --------------------------------------------------------------------------------------------------
# Train/val split and data.yaml
# --------------------------------------------------------------------------------------------------


def _split_key(seed: int, name: str) -> bytes:
    # A hash rather than a NumPy permutation: the same on every platform and NumPy version, and adding
    # images to a folder leaves the others where they were (only the val count shifts).
    return hashlib.sha256(f"{seed}\0{name}".encode()).digest()


def _place(src: Path, dst: Path, link: str) -> None:
    if link == "copy":
        shutil.copy2(src, dst)
    elif link == "symlink":
        os.symlink(src.resolve(), dst)
    else:
        os.link(src, dst)


def split_dataset(
    images_dir: str | Path,
    labels_dir: str | Path,
    out_dir: str | Path,
    val_fraction: float = 0.2,
    seed: int = 0,
    *,
    link: Literal["copy", "symlink", "hardlink"] = "copy",
    missing_label: Literal["background", "skip", "error"] = "background",
    overwrite: bool = False,
) -> SplitReport:
    """Split images and their YOLO labels into ``out_dir/images/{train,val}`` and ``out_dir/labels/{train,val}``.

    Images are the files directly in ``images_dir`` with an image suffix (:data:`IMAGE_SUFFIXES`, any
    case); the label of ``NAME.jpg`` is ``labels_dir/NAME.txt``. Every image goes to exactly one split:
    ``round(val_fraction * n)`` of them (at least 1, at most ``n - 1``) to ``val``, chosen by a seeded hash
    of the file name — the same seed and files give the same split on any machine, a different seed a
    different one. Images are copied, symlinked (absolute targets) or hard-linked (``link``); label files
    are always copied.

    An image without a label file is, by ``missing_label``: given an empty label file (``"background"``,
    the default — Ultralytics trains on it as an image with no objects; listed in
    ``report.background``), left out (``"skip"``, listed in ``report.skipped``) or an :class:`InputError`
    (``"error"``). Label files without an image are ignored and listed in ``report.orphan_labels``.

    Raises :class:`InputError` for a missing folder, ``val_fraction`` outside (0, 1), fewer than 2 images,
    two images with the same stem, or an ``out_dir`` whose split folders already hold files (pass
    ``overwrite=True`` to delete those four folders and Ultralytics' ``labels/{train,val}.cache`` first).
    """
    images_dir, labels_dir, out = Path(images_dir), Path(labels_dir), Path(out_dir)
    for what, p in (("images_dir", images_dir), ("labels_dir", labels_dir)):
        if not p.is_dir():
            raise InputError(f"{what} is not a folder: {p}")
    if isinstance(val_fraction, bool) or not isinstance(val_fraction, (int, float)) or not 0 < val_fraction < 1:
        raise InputError(f"val_fraction must be a number in (0, 1), got {val_fraction!r}")
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise InputError(f"seed must be an integer, got {seed!r}")
    if link not in ("copy", "symlink", "hardlink"):
        raise InputError(f"link must be 'copy', 'symlink' or 'hardlink', got {link!r}")
    if missing_label not in ("background", "skip", "error"):
        raise InputError(f"missing_label must be 'background', 'skip' or 'error', got {missing_label!r}")

    images = sorted(p for p in images_dir.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)
    by_stem: dict[str, Path] = {}
    for p in images:
        if p.stem in by_stem:
            raise InputError(
                f"{by_stem[p.stem].name} and {p.name} share the stem {p.stem!r}; "
                "Ultralytics pairs images and labels by stem, so rename one"
            )
        by_stem[p.stem] = p
    background: list[str] = []
    skipped: list[str] = []
    usable: list[Path] = []
    for p in images:
        if (labels_dir / f"{p.stem}.txt").is_file():
            usable.append(p)
        elif missing_label == "error":
            raise InputError(f"no label file {labels_dir / (p.stem + '.txt')} for image {p.name}")
        elif missing_label == "skip":
            skipped.append(p.name)
        else:
            background.append(p.name)
            usable.append(p)
    orphans = sorted(
        q.name for q in labels_dir.iterdir() if q.is_file() and q.suffix == ".txt" and q.stem not in by_stem
    )
    n = len(usable)
    if n < 2:
        raise InputError(f"need at least 2 images to split, found {n} in {images_dir}")
    n_val = min(max(math.floor(val_fraction * n + 0.5), 1), n - 1)
    order = sorted(usable, key=lambda p: _split_key(seed, p.name))
    val_set = {p.name for p in order[:n_val]}

    split_dirs = [out / kind / split for kind in ("images", "labels") for split in ("train", "val")]
    busy = [d for d in split_dirs if d.exists() and (not d.is_dir() or any(d.iterdir()))]
    if busy and not overwrite:
        raise InputError(f"{busy[0]} already holds files; pass overwrite=True to replace the split in {out}")
    for d in split_dirs:
        if d.is_symlink() or d.is_file():
            d.unlink()
        elif d.is_dir():
            shutil.rmtree(d)
        d.mkdir(parents=True, exist_ok=True)
    for split in ("train", "val"):
        cache = out / "labels" / f"{split}.cache"
        if cache.is_file():
            cache.unlink()

    no_label = set(background)
    for p in usable:
        split = "val" if p.name in val_set else "train"
        _place(p, out / "images" / split / p.name, link)
        dst_label = out / "labels" / split / f"{p.stem}.txt"
        if p.name in no_label:
            atomic_write(dst_label, "", overwrite=True)
        else:
            shutil.copyfile(labels_dir / f"{p.stem}.txt", dst_label)
    return SplitReport(
        out_dir=out,
        train=tuple(sorted(p.name for p in usable if p.name not in val_set)),
        val=tuple(sorted(val_set)),
        background=tuple(background),
        skipped=tuple(skipped),
        orphan_labels=tuple(orphans),
    )


def write_data_yaml(
    out_dir: str | Path,
    class_names: Sequence[str],
    train: str = "images/train",
    val: str = "images/val",
    *,
    filename: str = "data.yaml",
    overwrite: bool = False,
) -> Path:
    """Write an Ultralytics dataset file ``out_dir/filename`` (atomically; an existing one is refused
    unless ``overwrite``) and return its path.

    Content: ``path`` (``out_dir`` made absolute, so Ultralytics does not resolve it against its own
    datasets folder), ``train`` and ``val`` (relative to ``path``), and ``names`` as ``{id: name}``.
    Raises :class:`InputError` for empty, non-string or duplicate class names.
    """
    names = _check_class_names(class_names)
    if not names:
        raise InputError("class_names is empty; a detector needs at least one class")
    for what, value in (("train", train), ("val", val)):
        if not isinstance(value, str) or not value:
            raise InputError(f"{what} must be a non-empty path string, got {value!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    content = {"path": str(out.resolve()), "train": train, "val": val, "names": dict(enumerate(names))}
    target = out / filename
    atomic_write(target, yaml.safe_dump(content, sort_keys=False, allow_unicode=True), overwrite)
    return target


# --------------------------------------------------------------------------------------------------
# Offline ultralytics training
# --------------------------------------------------------------------------------------------------


def _import_ultralytics(purpose: str) -> Any:
    """``ultralytics``, imported with robosight's offline settings (:func:`set_ultralytics_offline_env`);
    :class:`MissingDependencyError` naming ``purpose`` when it is not installed."""
    set_ultralytics_offline_env()
    try:
        import ultralytics
    except ImportError as exc:
        raise MissingDependencyError(package="ultralytics", extra="ultralytics", purpose=purpose) from exc
    return ultralytics


def _local_font(font_path: str | Path | None) -> Path | None:
    """A TrueType font on this machine: ``font_path``, matplotlib's DejaVu Sans, or a system font."""
    if font_path is not None:
        p = Path(font_path)
        if not p.is_file():
            raise InputError(f"font_path not found: {p}")
        return p
    spec = importlib.util.find_spec("matplotlib")  # no import: only its bundled font file is wanted
    if spec is not None and spec.origin is not None:
        p = Path(spec.origin).parent / "mpl-data" / "fonts" / "ttf" / "DejaVuSans.ttf"
        if p.is_file():
            return p
    for root in (Path("/usr/share/fonts"), Path("/usr/local/share/fonts"), Path("C:/Windows/Fonts")):
        if root.is_dir():
            fonts = sorted(root.rglob("*.ttf"), key=lambda f: (f.name != "DejaVuSans.ttf", str(f)))
            if fonts:
                return fonts[0]
    return None


def _check_model(model: str | Path) -> str:
    text = str(model)
    suffix = Path(text).suffix.lower()
    if "://" in text:
        raise InputError(f"model must be a local file or an architecture .yaml name, not a URL: {text}")
    if suffix == ".pt":
        p = Path(text).expanduser()
        if not p.is_file():
            raise InputError(
                f"weights file not found: {p} (robosight never downloads weights; put the .pt file there, "
                "or train from scratch with an architecture such as 'yolo11n.yaml')"
            )
        return str(p.resolve())
    if suffix in (".yaml", ".yml"):
        p = Path(text).expanduser()
        if p.is_file():
            return str(p.resolve())
        if len(p.parts) > 1:
            raise InputError(f"model architecture file not found: {p}")
        return text  # a name shipped inside ultralytics (yolo11n.yaml), resolved there
    raise InputError(f"model must be a local .pt weights file or an architecture .yaml, got {text!r}")


def train_yolo(
    data_yaml: str | Path,
    model: str | Path = "yolo11n.yaml",
    *,
    epochs: int = 100,
    imgsz: int = 640,
    batch: int = 16,
    device: str = "cpu",
    workers: int = 0,
    project: str | Path | None = None,
    name: str = "train",
    font_path: str | Path | None = None,
    seed: int = 0,
    plots: bool = False,
    amp: bool = False,
    exist_ok: bool = False,
    **overrides: Any,
) -> Path:
    """Train an Ultralytics YOLO detector on ``data_yaml`` offline; return the path of ``best.pt``.

    ``model`` is a local ``.pt`` file (fine-tuning; a ``.pt`` that does not exist is an
    :class:`InputError`, never a download) or an architecture ``.yaml`` — a local file or a name
    ultralytics ships, such as ``yolo11n.yaml`` (from scratch). Runs go to ``project/name`` (``project``
    defaults to ``runs`` beside ``data_yaml``; an existing ``name`` gets a number appended unless
    ``exist_ok``). ``overrides`` are passed to ``ultralytics.YOLO.train`` as they are (``patience``,
    ``lr0``, ...).

    Offline measures, applied before ultralytics is imported (defaults only: variables already set win,
    and an ultralytics imported earlier in the process keeps the settings it read then):
    ``YOLO_OFFLINE=1`` (no connectivity checks, analytics or hub), ``YOLO_AUTOINSTALL=false`` (no pip
    installs) and ``YOLO_CONFIG_DIR`` in the user cache (``$XDG_CACHE_HOME/robosight/ultralytics``).
    Ultralytics checks for ``Arial.ttf`` in its config folder on every dataset check and downloads it when
    missing; a local font (``font_path``, else matplotlib's DejaVu Sans, else a system ``.ttf``) is
    copied there under that name first. ``amp`` is forced off on the CPU; on a GPU ``amp=True`` makes
    ultralytics run its AMP self-check, which wants ``yolo26n.pt`` in its weights folder (offline it is
    skipped with a warning). Third-party loggers that ultralytics enables when their packages are
    installed (wandb, mlflow, ...) follow their own settings.

    Raises :class:`MissingDependencyError` when ultralytics is not installed (``robosight[ultralytics]``),
    :class:`InputError` for a missing ``data_yaml``, a bad model name, bad numbers or no local font, and
    :class:`RobosightError` when training ends without a ``best.pt``.
    """
    data = Path(data_yaml).expanduser()
    if not data.is_file():
        raise InputError(f"data_yaml not found: {data}")
    model_arg = _check_model(model)
    epochs = require_int("epochs", epochs, 1)
    imgsz = require_int("imgsz", imgsz, 32)
    batch = require_int("batch", batch, 1)
    workers = require_int("workers", workers, 0)
    if not isinstance(name, str) or not name or "/" in name or "\\" in name:
        raise InputError(f"name must be a plain folder name, got {name!r}")
    font = _local_font(font_path)
    if font is None:
        raise InputError(
            "no local TrueType font found for ultralytics' plots (it would download Arial.ttf); pass font_path="
        )
    run_root = Path(project).expanduser() if project is not None else data.parent / "runs"
    reserved = {"data", "model", "epochs", "imgsz", "batch", "device", "workers", "project", "name"} & set(overrides)
    if reserved:
        raise InputError(f"pass {sorted(reserved)} as train_yolo's own arguments, not as overrides")

    ultralytics = _import_ultralytics("training a detector")
    from ultralytics.utils import USER_CONFIG_DIR

    config_dir = Path(USER_CONFIG_DIR)
    config_dir.mkdir(parents=True, exist_ok=True)
    for wanted in ("Arial.ttf", "Arial.Unicode.ttf"):
        if not (config_dir / wanted).exists():
            shutil.copyfile(font, config_dir / wanted)

    try:
        yolo = ultralytics.YOLO(model_arg, task="detect")
    except FileNotFoundError as exc:
        raise InputError(f"model {model_arg!r} not found locally or among ultralytics' architectures: {exc}") from None
    on_cpu = str(device).strip().lower() == "cpu"
    yolo.train(
        data=str(data.resolve()),
        epochs=epochs,
        imgsz=imgsz,
        batch=batch,
        device=device,
        workers=workers,
        project=str(run_root.resolve()),
        name=name,
        exist_ok=exist_ok,
        seed=seed,
        plots=plots,
        amp=bool(amp) and not on_cpu,
        **overrides,
    )
    trainer = yolo.trainer
    best = Path(trainer.best) if trainer is not None else None
    if best is None or not best.is_file():
        raise RobosightError(f"ultralytics training finished without writing best.pt (expected {best})")
    return best


def export_onnx(weights: str | Path, imgsz: int = 640, opset: int | None = None) -> Path:
    """Export an Ultralytics ``.pt`` to ONNX (static input ``imgsz``, no simplifier, so nothing needs to
    be installed or downloaded) for :class:`robosight.detect.onnx.OnnxDetector`; returns the ``.onnx``
    path (beside the weights). Needs ``robosight[ultralytics]`` and the ``onnx`` package."""
    path = Path(weights).expanduser()
    if not path.is_file() or path.suffix.lower() != ".pt":
        raise InputError(f"weights not found or not a .pt file: {path}")
    imgsz = require_int("imgsz", imgsz, 32)
    ultralytics = _import_ultralytics("exporting to ONNX")
    kwargs: dict[str, Any] = {"format": "onnx", "imgsz": imgsz, "simplify": False, "dynamic": False}
    if opset is not None:
        kwargs["opset"] = int(opset)
    out = ultralytics.YOLO(str(path)).export(**kwargs)
    return Path(out)
