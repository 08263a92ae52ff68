"""Every YOLO-family decoder gives confidences in [0, 1] or a FrameError: probabilities outside [0, 1]
and NaN are errors (the reference exports all apply the sigmoid), logits are sigmoided when declared."""

from __future__ import annotations

import numpy as np
import pytest

from robosight.detect.adapters.scores import SCORE_TOLERANCE, as_confidence, sigmoid
from robosight.detect.adapters.yolo import decode, grid_cells
from robosight.errors import FrameError

INPUT_HW = (32, 32)  # 16 + 4 + 1 = 21 grid cells at strides 8, 16, 32
CELLS = grid_cells(INPUT_HW)
NC = 2


def logit(p: float) -> float:
    return float(np.log(p / (1 - p)))


def head(layout: str, score: float, background: float, *, logits: bool = False) -> np.ndarray:
    """One box of class 1 at anchor 3 whose confidence is ``score``, every other score ``background``;
    with ``logits`` the score channels hold logits of those probabilities (objectness x class for the
    two-factor layouts: both factors sqrt(score))."""
    f = logit if logits else float
    if layout == "ultralytics":
        out = np.zeros((1, 4 + NC, CELLS), np.float32)
        out[0, 4:] = f(background)
        out[0, :4, 3] = [16, 16, 8, 8]
        out[0, 5, 3] = f(score)
    elif layout in ("yolov5", "yolox"):
        a = CELLS * (3 if layout == "yolov5" else 1)
        out = np.zeros((1, a, 5 + NC), np.float32)
        out[0, :, 4:] = f(background)
        out[0, 3, :4] = [16, 16, 8, 8] if layout == "yolov5" else [0.5, 0.5, 0.0, 0.0]
        out[0, 3, 4] = out[0, 3, 6] = f(float(np.sqrt(score)))
    else:  # end2end
        out = np.zeros((1, 10, 6), np.float32)
        out[0, :, 4] = f(background)
        out[0, 3] = [12, 12, 20, 20, f(score), 1]
    return out


LAYOUTS = ["ultralytics", "end2end", "yolov5", "yolox"]


@pytest.mark.parametrize("layout", LAYOUTS)
def test_probabilities_decode_to_themselves(layout: str) -> None:
    cand = decode(layout, head(layout, 0.81, 0.01), NC, 0.25, None, INPUT_HW)  # type: ignore[arg-type]
    assert cand.class_id.tolist() == [1]
    assert cand.score[0] == pytest.approx(0.81, abs=1e-6)


@pytest.mark.parametrize("layout", LAYOUTS)
def test_logits_declared_as_logits_are_sigmoided(layout: str) -> None:
    cand = decode(layout, head(layout, 0.81, 0.01, logits=True), NC, 0.25, None, INPUT_HW, "logits")  # type: ignore[arg-type]
    assert cand.class_id.tolist() == [1]
    assert cand.score[0] == pytest.approx(0.81, abs=1e-5)


@pytest.mark.parametrize("layout", LAYOUTS)
@pytest.mark.parametrize(("score", "words"), [(10.0, "to 10"), (-0.5, "from -0.5")])
def test_probabilities_outside_zero_one_are_frame_errors(layout: str, score: float, words: str) -> None:
    out = head(layout, 0.81, 0.01)
    # Put the bad value on a row/anchor other than the box: it must be caught even below the threshold.
    if layout == "ultralytics":
        out[0, 4, 7] = score
    elif layout == "end2end":
        out[0, 7, 4] = score
    else:
        out[0, 7, 5] = score
    with pytest.raises(FrameError, match=f"probabilities in \\[0, 1\\].*{words}.*scores='logits'"):
        decode(layout, out, NC, 0.25, None, INPUT_HW)  # type: ignore[arg-type]


@pytest.mark.parametrize("layout", LAYOUTS)
@pytest.mark.parametrize("scores", ["probability", "logits"])
def test_nan_scores_are_frame_errors_either_way(layout: str, scores: str) -> None:
    out = head(layout, 0.81, 0.01)
    if layout == "ultralytics":
        out[0, 5, 9] = np.nan
    elif layout == "end2end":
        out[0, 9, 4] = np.nan
    else:
        out[0, 9, 6] = np.nan
    with pytest.raises(FrameError, match="NaN"):
        decode(layout, out, NC, 0.25, None, INPUT_HW, scores)  # type: ignore[arg-type]


@pytest.mark.parametrize("value", [7.5, 2.0, -1.0, np.nan])
def test_end2end_class_values_must_be_whole_known_ids(value: float) -> None:
    out = head("end2end", 0.81, 0.01)
    out[0, 3, 5] = value
    with pytest.raises(FrameError, match=r"class values must be whole numbers in 0\.\.1"):
        decode("end2end", out, NC, 0.25, None, INPUT_HW)


def test_end2end_padding_rows_below_the_threshold_are_not_checked() -> None:
    out = head("end2end", 0.81, 0.0)
    out[0, 8, 5] = -1.0  # a padding row (score 0) with a sentinel class
    assert decode("end2end", out, NC, 0.25, None, INPUT_HW).class_id.tolist() == [1]


def test_yolox_box_size_overflow_is_a_frame_error_not_an_inf_box() -> None:
    out = head("yolox", 0.81, 0.01)
    out[0, 3, 2] = 200.0  # exp(200) overflows float32
    with pytest.raises(FrameError, match="non-finite"):
        decode("yolox", out, NC, 0.25, None, INPUT_HW)


def test_as_confidence_clips_rounding_and_maps_infinite_logits() -> None:
    np.testing.assert_array_equal(as_confidence(np.array([1 + SCORE_TOLERANCE / 2, -SCORE_TOLERANCE / 2]),
                                                "probability", "s"), [1.0, 0.0])
    with pytest.raises(FrameError):
        as_confidence(np.array([1 + 2 * SCORE_TOLERANCE]), "probability", "s")
    np.testing.assert_array_equal(sigmoid(np.array([np.inf, -np.inf, 0.0])), [1.0, 0.0, 0.5])
