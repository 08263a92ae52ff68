"""The YOLO detection label format and the pieces every conversion to it shares.

The dataset format is Ultralytics': one text file per image (same stem, ``labels/`` beside ``images/``),
one line per box ``class cx cy w h``, all four normalized by the image's width and height to [0, 1],
``(cx, cy)`` the box centre. Pixel boxes follow the library convention (see
:mod:`robosight.detect.detections`): ``(0, 0)`` is the top-left *corner* of the top-left pixel, so a box
over pixel columns 10..19 is ``x1 = 10, x2 = 20``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robosight.checks import require_shape
from robosight.detect.detections import as_xyxy
from robosight.errors import FileFormatError, InputError, require_int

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
    require_shape("cxcywh", c, ("N", 4))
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


def label_text(class_id: NDArray[np.int64], cxcywh: NDArray[np.float64], decimals: int) -> str:
    lines = [
        f"{int(c)} {r[0]:.{decimals}f} {r[1]:.{decimals}f} {r[2]:.{decimals}f} {r[3]:.{decimals}f}"
        for c, r in zip(class_id, cxcywh, strict=True)
    ]
    return "".join(line + "\n" for line in lines)


def check_decimals(decimals: int) -> int:
    d = require_int("decimals", decimals, 1)
    if d > 17:
        raise InputError(f"decimals must be at most 17, got {d}")
    return d


def claim_label_file(out_dir: Path, stem: str, source: object, taken: dict[Path, object]) -> Path:
    path = out_dir / f"{stem}.txt"
    if path in taken:
        raise InputError(
            f"{source} and {taken[path]} both map to the label file {path.name}; "
            "Ultralytics pairs images and labels by file stem, so rename one of the images"
        )
    taken[path] = source
    return path


def check_class_names(class_names: Iterable[str], what: str = "class_names") -> tuple[str, ...]:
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
