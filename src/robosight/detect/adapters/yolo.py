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

Scores (``scores=``, see :mod:`robosight.detect.adapters.scores`): every decoder takes the score channels
as probabilities by default, because each family's reference exporter puts the sigmoid in the graph
(Ultralytics' detect heads, YOLOv5's ``Detect`` head, YOLOv10/YOLO26 end-to-end heads, and YOLOX's
``export_onnx.py``, which sigmoids objectness and class scores). A probability outside [0, 1] (beyond
:data:`~robosight.detect.adapters.scores.SCORE_TOLERANCE`) or NaN is therefore a broken or mis-declared
export and raises :class:`~robosight.errors.FrameError`, checked over *all* score channels of the frame,
not only those above the threshold, so a logit head is caught even on a frame whose logits happen to be
small. ``scores="logits"`` (for heads exported without the sigmoid) applies the sigmoid instead; NaN is
still an error. Candidate confidences are thus always in [0, 1].

Boxes of candidates that are not finite or have a negative width or height are a
:class:`~robosight.errors.FrameError` too; an end-to-end head's class value must be a whole number in
``0..nc-1``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from robosight.detect.adapters.scores import (
    ScoreKind,
    as_confidence,
    require_no_nan,
    require_probabilities,
    sigmoid,
)
from robosight.errors import FrameError, InputError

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


@dataclass(frozen=True)
class DecodeOptions:
    """What every layout's decoder is told besides the raw output: the model has ``nc`` classes; keep the
    candidates whose confidence is ``> conf``, of ``classes`` only (class ids; None: every class), reading
    the score channels as ``scores`` (see the module). ``input_hw``: the network input (h, w), which only
    the raw YOLOX head needs (its grid cells); the other layouts carry input pixels already."""

    nc: int
    conf: float
    classes: NDArray[np.int32] | None = None
    scores: ScoreKind = "probability"
    input_hw: tuple[int, int] = (416, 416)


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


def decode_ultralytics(out: NDArray[np.float32], options: DecodeOptions) -> Candidates:
    """``(1, 4 + nc [+ nm], A)`` -> candidates with max class probability ``> conf``; :class:`FrameError`
    for scores that are not probabilities (see the module docstring)."""
    nc, conf, classes, scores = options.nc, options.conf, options.classes, options.scores
    x = out[0]
    probs = x[4 : 4 + nc]
    raw_best = probs.max(axis=0)  # (A,) - reduce before transposing: only candidates are gathered
    if scores == "logits":
        require_no_nan(raw_best, "class scores")  # max propagates a NaN of any class
        best = sigmoid(raw_best)  # monotone: the best logit is the best probability
    else:
        require_probabilities(probs, "class scores")
        best = np.clip(raw_best, 0.0, 1.0).astype(np.float32, copy=False)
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


def decode_end2end(out: NDArray[np.float32], options: DecodeOptions) -> Candidates:
    """``(1, K, 6 [+ nm])`` already-suppressed boxes -> those with score ``> conf``; :class:`FrameError`
    for scores that are not probabilities and for a kept row whose class is not a whole number in
    ``0..nc-1``."""
    nc = options.nc
    x = out[0]
    score = as_confidence(x[:, 4], options.scores, "scores")
    keep = score > np.float32(options.conf)
    raw_cls = x[keep, 5]
    whole = np.isfinite(raw_cls) & (raw_cls == np.round(raw_cls)) & (raw_cls >= 0) & (raw_cls <= nc - 1)
    if not whole.all():
        bad = float(raw_cls[~whole][0])
        raise FrameError(f"class values must be whole numbers in 0..{nc - 1}, got {bad:g}")
    cls = np.zeros(x.shape[0], np.int32)
    cls[keep] = raw_cls.astype(np.int32)
    extra = _class_filter(cls, options.classes)
    if extra is not None:
        keep &= extra
    x, cls, score = x[keep], cls[keep], score[keep]
    coef = x[:, 6:].astype(np.float32) if x.shape[1] > 6 else None
    return Candidates(np.ascontiguousarray(x[:, :4], dtype=np.float32), score, cls, coef)


def _decode_objectness(
    x: NDArray[np.float32], options: DecodeOptions
) -> tuple[NDArray[np.intp], NDArray[np.float32], NDArray[np.int32]]:
    """(anchor index, objectness x class score, class) of the candidates of a ``(A, 5 + nc ...)`` head."""
    nc, conf, classes, scores = options.nc, options.conf, options.classes, options.scores
    channels = x[:, 4 : 5 + nc]
    if scores == "logits":
        require_no_nan(channels, "objectness and class scores")
        obj = sigmoid(x[:, 4])
    else:
        require_probabilities(channels, "objectness and class scores")
        obj = np.clip(x[:, 4], 0.0, 1.0).astype(np.float32, copy=False)
    # score = obj * cls <= obj, so obj > conf is a cheap exact pre-filter.
    idx = np.flatnonzero(obj > np.float32(conf))
    probs = x[idx, 5 : 5 + nc]
    cls = probs.argmax(axis=1).astype(np.int32)  # argmax of logits = argmax of their sigmoids
    best = probs[np.arange(idx.size), cls]
    best = sigmoid(best) if scores == "logits" else np.clip(best, 0.0, 1.0)
    score = (best * obj[idx]).astype(np.float32)
    keep = score > np.float32(conf)
    extra = _class_filter(cls, classes)
    if extra is not None:
        keep &= extra
    return idx[keep], score[keep], cls[keep]


def decode_yolov5(out: NDArray[np.float32], options: DecodeOptions) -> Candidates:
    """``(1, A, 5 + nc [+ nm])`` -> candidates with objectness x class probability ``> conf``;
    :class:`FrameError` for scores that are not probabilities."""
    nc = options.nc
    x = out[0]
    idx, score, cls = _decode_objectness(x, options)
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


def decode_yolox(out: NDArray[np.float32], options: DecodeOptions) -> Candidates:
    """Raw YOLOX head ``(1, A, 5 + nc)`` -> candidates with obj x cls ``> conf`` (grid-decoded boxes for
    the input ``options.input_hw``); :class:`FrameError` for scores that are not probabilities."""
    input_hw = options.input_hw
    x = out[0]
    grid, stride = _yolox_grid(input_hw)
    if grid.shape[0] != x.shape[0]:
        raise InputError(
            f"YOLOX output has {x.shape[0]} cells but an input of {input_hw} has {grid.shape[0]}"
        )
    idx, score, cls = _decode_objectness(x, options)
    c, g, s = x[idx], grid[idx], stride[idx]
    cx = (c[:, 0] + g[:, 0]) * s
    cy = (c[:, 1] + g[:, 1]) * s
    with np.errstate(over="ignore"):  # a huge log-size gives inf, refused by check_boxes
        w = np.exp(c[:, 2]) * s
        h = np.exp(c[:, 3]) * s
    return Candidates(_xywh_to_xyxy(cx, cy, w, h), score, cls, None)


#: The decoder of each layout (read-only; all take the raw output and :class:`DecodeOptions`).
DECODERS: Mapping[str, Callable[[NDArray[np.float32], DecodeOptions], Candidates]] = MappingProxyType({
    "ultralytics": decode_ultralytics, "end2end": decode_end2end, "yolov5": decode_yolov5, "yolox": decode_yolox,
})


def check_boxes(cand: Candidates) -> Candidates:
    """``cand`` if every box is finite with ``x1 <= x2`` and ``y1 <= y2``, else :class:`FrameError`."""
    b = cand.xyxy
    if b.size and not np.all(np.isfinite(b)):
        raise FrameError(f"{int((~np.isfinite(b)).any(axis=1).sum())} candidate boxes have non-finite coordinates")
    if b.size and (np.any(b[:, 2] < b[:, 0]) or np.any(b[:, 3] < b[:, 1])):
        raise FrameError("candidate boxes have a negative width or height")
    return cand


def decode(
    layout: Layout,
    out: NDArray[np.float32],
    nc: int,
    conf: float,
    classes: NDArray[np.int32] | None,
    input_hw: tuple[int, int],
    scores: ScoreKind = "probability",
) -> Candidates:
    """Dispatch to the decoder of ``layout`` (:data:`DECODERS`) with these :class:`DecodeOptions`; the
    candidates' boxes are checked (:func:`check_boxes`). :class:`FrameError` for bad scores or boxes (see
    the module docstring)."""
    if layout not in LAYOUTS:
        raise InputError(f"unknown layout {layout!r}; use one of {', '.join(LAYOUTS)}")
    return check_boxes(DECODERS[layout](out, DecodeOptions(nc, conf, classes, scores, input_hw)))
