"""Pascal VOC XML annotations (as LabelImg writes them) -> YOLO label files: :func:`voc_to_yolo`."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from robosight.detect.datasets.split import find_images
from robosight.detect.datasets.yolo import (
    ConversionReport,
    check_class_names,
    check_decimals,
    claim_label_file,
    label_text,
    xyxy_to_yolo,
)
from robosight.errors import FileFormatError, InputError
from robosight.files import atomic_write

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


def _check_images_exist(paths: list[Path], images_dir: Path) -> None:
    stems = {p.stem for p in find_images(images_dir)}
    for p in paths:
        if p.stem not in stems:
            raise InputError(f"{p}: no image named {p.stem}.* in {images_dir} (a VOC file is named after its image)")


def voc_to_yolo(
    xml: str | Path | Iterable[str | Path],
    out_labels_dir: str | Path,
    class_names: Sequence[str] | None = None,
    *,
    unknown: Literal["error", "skip"] = "error",
    include_difficult: bool = True,
    one_based: bool = False,
    decimals: int = 6,
    images_dir: str | Path | None = None,
) -> ConversionReport:
    """Convert Pascal VOC XML annotations (as LabelImg writes them) into YOLO label files.

    ``xml`` is one ``.xml`` file, a folder (its ``*.xml`` files, sorted by name, not recursive) or a list
    of files. Each file ``NAME.xml`` gives ``out_labels_dir/NAME.txt`` — named after the XML file, which
    LabelImg saves beside the image with the image's stem (the ``<filename>`` field is not used: it is
    often stale in renamed copies of a dataset). An annotation without objects gives an empty file. With
    ``images_dir``, every ``NAME.xml`` needs an image ``NAME.*`` among the images in it
    (:func:`~robosight.detect.datasets.find_images`).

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

    Raises :class:`InputError` for missing inputs, two files with the same stem or (with ``images_dir``)
    an annotation without its image, and
    :class:`FileFormatError` naming the file and field (``size/width``, ``object[2]/bndbox/xmin``, 1-based
    like XPath) for malformed XML. DTDs and entity declarations are refused; ElementTree never fetches
    external resources. Nothing is written unless every file is valid.
    """
    if unknown not in ("error", "skip"):
        raise InputError(f"unknown must be 'error' or 'skip', got {unknown!r}")
    d = check_decimals(decimals)
    paths = _xml_paths(xml)
    if images_dir is not None:
        _check_images_exist(paths, Path(images_dir))
    fixed = class_names is not None
    names: list[str] = list(check_class_names(class_names)) if class_names is not None else []
    index = {n: i for i, n in enumerate(names)}
    out = Path(out_labels_dir)

    parsed = []
    taken: dict[Path, object] = {}
    for p in paths:
        width, height, objects = _parse_voc(p, one_based)
        label_path = claim_label_file(out, p.stem, p, taken)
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
        atomic_write(label_path, label_text(cls[valid], cxcywh[valid], d), overwrite=True)  # fresh folder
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
