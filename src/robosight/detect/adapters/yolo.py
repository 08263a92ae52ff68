"""Decoders for the output layouts of YOLO-family ONNX exports, vectorized over anchors.

Each decoder turns one image's raw output into :class:`Candidates` (boxes in *network-input* pixels,
scores, class ids, optional mask coefficients) that passed the confidence threshold, before NMS.

Layouts (``A`` anchors/cells, ``nc`` classes, ``nm`` mask coefficients):

- ``ultralytics``: ``(1, 4 + nc [+ nm], A)``: cx, cy, w, h in input pixels, then class probabilities
  (already sigmoid), then mask coefficients for ``-seg`` models (YOLOv8, YOLO11 and later detect heads,
  and YOLOv5u/v9 exported by Ultralytics). Score = max class probability.
- ``end2end``: ``(1, K, 6 [+ nm])``: x1, y1, x2, y2, score, class (NMS-free heads such as YOLOv10/YOLO26).
- ``yolov5``: ``(1, A, 5 + nc [+ nm])``: cx, cy, w, h, objectness, class probabilities (original
  YOLOv5/v7 exports, 3 anchors per cell). Score = objectness x class probability.
- ``yolox``: ``(1, A, 5 + nc)`` raw YOLOX head on grids of strides 8, 16, 32 (row-major):
  ``cx = (o0 + gx) s``, ``cy = (o1 + gy) s``, ``w = exp(o2) s``, ``h = exp(o3) s``; score = obj x cls.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from robosight.errors import InputError

Layout = Literal["ultralytics", "end2end", "yolov5", "yolox"]
LAYOUTS: tuple[str, ...] = ("ultralytics", "end2end", "yolov5", "yolox")
STRIDES = (8, 16, 32)


@dataclass(frozen=True)
class Candidates:
    """Boxes that passed the confidence threshold, in network-input pixels (xyxy float32)."""

    xyxy: NDArray[np.float32]
    score: NDArray[np.float32]
    class_id: NDArray[np.int32]
    mask_coef: NDArray[np.float32] | None = None


def grid_cells(input_hw: tuple[int, int], strides: tuple[int, ...] = STRIDES) -> int:
    """Number of cells of a stride-8/16/32 grid for an input of (h, w) (ceil division)."""
    h, w = input_hw
    return sum(-(-h // s) * -(-w // s) for s in strides)


def infer_layout(output_shape: tuple[int, ...], input_hw: tuple[int, int], nm: int = 0) -> Layout:
    """Guess the layout of a ``(1, a, b)`` output for an input of ``input_hw``; :class:`InputError` when
    no known layout fits (then pass ``layout=`` explicitly)."""
    if len(output_shape) != 3:
        raise InputError(f"cannot decode a detection output of shape {tuple(output_shape)}: expected 3-D")
    _, a, b = (int(v) for v in output_shape)
    cells = grid_cells(input_hw)
    if b == cells and a > 4 + nm:
        return "ultralytics"
    if a == cells and b > 5 + nm:
        return "yolox"
    if a == 3 * cells and b > 5 + nm:
        return "yolov5"
    if b == 6 + nm and a <= 1000:
        return "end2end"
    raise InputError(
        f"cannot tell the layout of detection output {tuple(output_shape)} for input {input_hw} "
        f"({cells} grid cells at strides 8/16/32); pass layout= one of {', '.join(LAYOUTS)}"
    )


def _xywh_to_xyxy(cx, cy, w, h) -> NDArray[np.float32]:  # type: ignore[no-untyped-def]
    hw, hh = w * np.float32(0.5), h * np.float32(0.5)
    return np.stack([cx - hw, cy - hh, cx + hw, cy + hh], axis=1).astype(np.float32, copy=False)


def _class_filter(cls: NDArray[np.int32], classes: NDArray[np.int32] | None) -> NDArray[np.bool_] | None:
    return None if classes is None else np.isin(cls, classes)


def decode_ultralytics(
    out: NDArray[np.float32], nc: int, conf: float, classes: NDArray[np.int32] | None = None
) -> Candidates:
    """``(1, 4 + nc [+ nm], A)`` -> candidates with max class probability ``> conf``."""
    x = out[0]
    probs = x[4 : 4 + nc]
    best = probs.max(axis=0)  # (A,) - reduce before transposing: only candidates are gathered
    idx = np.flatnonzero(best > np.float32(conf))
    if idx.size:
        cls = probs[:, idx].argmax(axis=0).astype(np.int32)
        keep = _class_filter(cls, classes)
        if keep is not None:
            idx, cls = idx[keep], cls[keep]
    else:
        cls = np.zeros(0, np.int32)
    box = x[:4, idx]
    coef = x[4 + nc :, idx].T.astype(np.float32) if x.shape[0] > 4 + nc else None
    return Candidates(
        _xywh_to_xyxy(box[0], box[1], box[2], box[3]), best[idx].astype(np.float32), cls, coef
    )


def decode_end2end(
    out: NDArray[np.float32], nc: int, conf: float, classes: NDArray[np.int32] | None = None
) -> Candidates:
    """``(1, K, 6 [+ nm])`` already-suppressed boxes -> those with score ``> conf``."""
    x = out[0]
    keep = x[:, 4] > np.float32(conf)
    cls = x[:, 5].astype(np.int32)
    extra = _class_filter(cls, classes)
    if extra is not None:
        keep &= extra
    x, cls = x[keep], cls[keep]
    coef = x[:, 6:].astype(np.float32) if x.shape[1] > 6 else None
    return Candidates(np.ascontiguousarray(x[:, :4], dtype=np.float32), x[:, 4].astype(np.float32), cls, coef)


def _decode_objectness(
    x: NDArray[np.float32], nc: int, conf: float, classes: NDArray[np.int32] | None
) -> tuple[NDArray[np.intp], NDArray[np.float32], NDArray[np.int32]]:
    obj = x[:, 4]
    # score = obj * cls <= obj, so obj > conf is a cheap exact pre-filter.
    idx = np.flatnonzero(obj > np.float32(conf))
    probs = x[idx, 5 : 5 + nc]
    cls = probs.argmax(axis=1).astype(np.int32)
    score = (probs[np.arange(idx.size), cls] * obj[idx]).astype(np.float32)
    keep = score > np.float32(conf)
    extra = _class_filter(cls, classes)
    if extra is not None:
        keep &= extra
    return idx[keep], score[keep], cls[keep]


def decode_yolov5(
    out: NDArray[np.float32], nc: int, conf: float, classes: NDArray[np.int32] | None = None
) -> Candidates:
    """``(1, A, 5 + nc [+ nm])`` -> candidates with objectness x class probability ``> conf``."""
    x = out[0]
    idx, score, cls = _decode_objectness(x, nc, conf, classes)
    c = x[idx]
    coef = c[:, 5 + nc :].astype(np.float32) if x.shape[1] > 5 + nc else None
    return Candidates(_xywh_to_xyxy(c[:, 0], c[:, 1], c[:, 2], c[:, 3]), score, cls, coef)


_GRID_CACHE: dict[tuple[int, int], tuple[NDArray[np.float32], NDArray[np.float32]]] = {}


def _yolox_grid(input_hw: tuple[int, int]) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """(A, 2) cell offsets and (A,) strides, cached per input size (pure: depends only on the size)."""
    if input_hw not in _GRID_CACHE:
        h, w = input_hw
        grids, strides = [], []
        for s in STRIDES:
            gh, gw = -(-h // s), -(-w // s)
            yy, xx = np.mgrid[0:gh, 0:gw]
            grids.append(np.stack([xx.ravel(), yy.ravel()], axis=1))
            strides.append(np.full(gh * gw, s))
        _GRID_CACHE[input_hw] = (
            np.concatenate(grids).astype(np.float32),
            np.concatenate(strides).astype(np.float32),
        )
    return _GRID_CACHE[input_hw]


def decode_yolox(
    out: NDArray[np.float32],
    nc: int,
    conf: float,
    classes: NDArray[np.int32] | None = None,
    input_hw: tuple[int, int] = (416, 416),
) -> Candidates:
    """Raw YOLOX head ``(1, A, 5 + nc)`` -> candidates with obj x cls ``> conf`` (grid-decoded boxes)."""
    x = out[0]
    grid, stride = _yolox_grid(input_hw)
    if grid.shape[0] != x.shape[0]:
        raise InputError(
            f"YOLOX output has {x.shape[0]} cells but an input of {input_hw} has {grid.shape[0]}"
        )
    idx, score, cls = _decode_objectness(x, nc, conf, classes)
    c, g, s = x[idx], grid[idx], stride[idx]
    cx = (c[:, 0] + g[:, 0]) * s
    cy = (c[:, 1] + g[:, 1]) * s
    w = np.exp(c[:, 2]) * s
    h = np.exp(c[:, 3]) * s
    return Candidates(_xywh_to_xyxy(cx, cy, w, h), score, cls, None)


def decode(
    layout: Layout,
    out: NDArray[np.float32],
    nc: int,
    conf: float,
    classes: NDArray[np.int32] | None,
    input_hw: tuple[int, int],
) -> Candidates:
    """Dispatch to the decoder of ``layout``."""
    if layout == "ultralytics":
        return decode_ultralytics(out, nc, conf, classes)
    if layout == "end2end":
        return decode_end2end(out, nc, conf, classes)
    if layout == "yolov5":
        return decode_yolov5(out, nc, conf, classes)
    if layout == "yolox":
        return decode_yolox(out, nc, conf, classes, input_hw)
    raise InputError(f"unknown layout {layout!r}; use one of {', '.join(LAYOUTS)}")
