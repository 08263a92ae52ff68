"""Model scores -> confidences in [0, 1], or an error: never a confidence of 10.0 passed on silently.

A model head emits its scores either as *probabilities* (a sigmoid in the graph: every YOLO-family
reference exporter, ultralytics' ``Results.boxes.conf``) or as *logits* (raw, unbounded). Which one is a
property of the export, not of a frame, so the caller says which (``ScoreKind``); nothing here guesses
from the values:

- ``"probability"``: every value must lie in [0, 1]. Values within :data:`SCORE_TOLERANCE` outside it
  (rounding of float16 or dequantized heads) are clipped onto it; anything further out, or NaN, is a
  :class:`~robosight.errors.FrameError` that says so and, for finite values, suggests ``scores='logits'``.
- ``"logits"``: the sigmoid is applied (``+-inf`` map to 1 and 0); NaN is a :class:`FrameError`.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import NDArray

from robosight.errors import FrameError, InputError

ScoreKind = Literal["probability", "logits"]
SCORE_KINDS: tuple[str, ...] = ("probability", "logits")

#: How far outside [0, 1] a "probability" may stray before it is an error (then it is clipped).
SCORE_TOLERANCE = 1e-3


def check_score_kind(kind: object) -> ScoreKind:
    """``kind`` if it is ``"probability"`` or ``"logits"``, else :class:`InputError`."""
    if kind not in SCORE_KINDS:
        raise InputError(f"scores must be one of {', '.join(SCORE_KINDS)}, got {kind!r}")
    return kind  # type: ignore[return-value]


def require_probabilities(values: NDArray[np.floating], what: str) -> None:
    """:class:`FrameError` naming ``what`` unless every value lies in [-tol, 1 + tol] (NaN fails; an
    empty array passes). Costs one min and one max over ``values``."""
    if values.size == 0:
        return
    lo, hi = float(np.min(values)), float(np.max(values))
    if lo >= -SCORE_TOLERANCE and hi <= 1.0 + SCORE_TOLERANCE:
        return
    if np.isnan(lo) or np.isnan(hi):
        raise FrameError(f"{what} contain NaN")
    raise FrameError(
        f"{what} must be probabilities in [0, 1], got values from {lo:.6g} to {hi:.6g} "
        "(if this head outputs logits, without a sigmoid in the graph, pass scores='logits')"
    )


def require_no_nan(values: NDArray[np.floating], what: str) -> None:
    """:class:`FrameError` naming ``what`` if ``values`` holds a NaN."""
    if values.size and np.isnan(np.min(values)):
        raise FrameError(f"{what} contain NaN")


def sigmoid(x: NDArray[np.floating]) -> NDArray[np.float32]:
    """``1 / (1 + exp(-x))`` in float32, elementwise; ``+-inf`` -> 1 / 0, no overflow warnings."""
    x32 = np.asarray(x, dtype=np.float32)
    with np.errstate(over="ignore"):
        return (1.0 / (1.0 + np.exp(-x32))).astype(np.float32, copy=False)


def as_confidence(values: NDArray[np.floating], kind: ScoreKind, what: str) -> NDArray[np.float32]:
    """Scores of ``kind`` as float32 confidences in [0, 1] (see the module docstring), or
    :class:`FrameError` naming ``what``."""
    if kind == "logits":
        require_no_nan(values, what)
        return sigmoid(values)
    require_probabilities(values, what)
    return np.clip(np.asarray(values, dtype=np.float32), 0.0, 1.0)
