"""Class-name lists: reading them from model metadata or a names file, and the COCO 80 list."""

from __future__ import annotations

import ast
from pathlib import Path

from robosight.errors import FileFormatError, InputError

# The 80 COCO detection classes in the order every COCO-trained YOLO/YOLOX model uses.
COCO80: tuple[str, ...] = (
    "person", "bicycle", "car", "motorcycle", "airplane", "bus", "train", "truck", "boat",
    "traffic light", "fire hydrant", "stop sign", "parking meter", "bench", "bird", "cat", "dog",
    "horse", "sheep", "cow", "elephant", "bear", "zebra", "giraffe", "backpack", "umbrella", "handbag",
    "tie", "suitcase", "frisbee", "skis", "snowboard", "sports ball", "kite", "baseball bat",
    "baseball glove", "skateboard", "surfboard", "tennis racket", "bottle", "wine glass", "cup", "fork",
    "knife", "spoon", "bowl", "banana", "apple", "sandwich", "orange", "broccoli", "carrot", "hot dog",
    "pizza", "donut", "cake", "chair", "couch", "potted plant", "bed", "dining table", "toilet", "tv",
    "laptop", "mouse", "remote", "keyboard", "cell phone", "microwave", "oven", "toaster", "sink",
    "refrigerator", "book", "clock", "vase", "scissors", "teddy bear", "hair drier", "toothbrush",
)  # fmt: skip


def names_from_mapping(value: object, where: str) -> tuple[str, ...]:
    """Names from ``{0: 'a', 1: 'b'}`` (ids must be 0..K-1) or ``['a', 'b']``; ``where`` names the
    source for the error message."""
    if isinstance(value, dict):
        try:
            ids = sorted(int(k) for k in value)
        except (TypeError, ValueError) as exc:
            raise InputError(f"{where}: class ids must be integers: {exc}") from exc
        if ids != list(range(len(ids))):
            raise InputError(f"{where}: class ids must be 0..{len(ids) - 1} without gaps, got {ids[:10]}")
        by_id = {int(k): v for k, v in value.items()}
        return tuple(str(by_id[i]) for i in ids)
    if isinstance(value, (list, tuple)):
        return tuple(str(v) for v in value)
    raise InputError(f"{where}: class names must be a list or an id->name mapping")


def names_from_metadata(metadata: dict[str, str]) -> tuple[str, ...] | None:
    """Class names stored by Ultralytics' exporter (``names`` = a Python dict literal), or None."""
    text = metadata.get("names")
    if not text:
        return None
    try:
        value = ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return None
    return names_from_mapping(value, "model metadata 'names'")


def load_names_file(path: str | Path) -> tuple[str, ...]:
    """Names from a file: YAML/JSON with a ``names`` list or mapping (e.g. an Ultralytics ``data.yaml``),
    or plain text with one name per line (blank lines and ``#`` comments ignored)."""
    from robosight.fileformat import load_yaml_mapping, read_text_file

    p, text = read_text_file(path, "class names file")
    if p.suffix.lower() in (".yaml", ".yml", ".json"):
        data = load_yaml_mapping(p, text, "class names")
        if "names" not in data:
            raise FileFormatError(p, "names", "missing: expected a list or an id -> name mapping")
        try:
            return names_from_mapping(data["names"], f"{p}: names")
        except InputError as exc:
            raise FileFormatError(p, "names", str(exc).split(": ", 2)[-1]) from exc
    lines = [ln.strip() for ln in text.splitlines()]
    names = tuple(ln for ln in lines if ln and not ln.startswith("#"))
    if not names:
        raise FileFormatError(p, None, "no class names in file (expected one name per line)")
    return names
