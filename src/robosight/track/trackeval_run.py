"""TrackEval's side of :mod:`robosight.track.evaluate`: the copies of validated ground truth and tracks
written for it (ids renumbered 1..K, which changes no score), one ``MotChallenge2DBox`` run over them, and
the combination of per-sequence results (:func:`combine_scores`). Needs the ``eval`` extra."""

from __future__ import annotations

import contextlib
import io
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from robosight.detect.detections import Detections
from robosight.errors import InputError, MissingDependencyError
from robosight.track.mot import MOTRows, MOTSequence

__all__ = ["RAW_METRICS", "combine_scores", "gt_copy_rows", "renumber_ids", "run_trackeval", "score_row",
           "track_copy_rows", "trackeval_module"]


def trackeval_module() -> Any:
    """The ``trackeval`` module; :class:`MissingDependencyError` naming the ``eval`` extra without it."""
    try:
        import trackeval
    except ImportError:
        raise MissingDependencyError(
            "trackeval", extra="eval", purpose="Scoring trackers with HOTA / MOTA / IDF1"
        ) from None
    return trackeval


def renumber_ids(ids: NDArray[Any]) -> NDArray[np.int64]:
    """Ids as 1..K in order of value (TrackEval sizes an array by the largest id)."""
    if ids.size == 0:
        return np.zeros(0, np.int64)
    return np.unique(ids, return_inverse=True)[1].astype(np.int64).reshape(-1) + 1


def gt_copy_rows(rows: MOTRows, benchmark: str) -> NDArray[np.float64]:
    """The ground-truth rows as written for TrackEval: ids renumbered 1..K; MOT15 ground truth as
    ``frame, id, box, conf, -1, -1, -1`` (its world coordinates are not used, and TrackEval needs 8+
    columns), MOT16+ ground truth with its 9 columns."""
    v = rows.values.copy()
    v[:, 1] = renumber_ids(v[:, 1])
    if benchmark == "MOT15":
        return np.hstack([v[:, :7], np.full((v.shape[0], 3), -1.0)])
    return v


def track_copy_rows(frames: Sequence[Detections]) -> NDArray[np.float64]:
    """Tracker output as MOT rows ``frame, id, left, top, width, height, conf, -1, -1, -1`` with ids
    renumbered 1..K (frames from 1)."""
    kept = [(f, d) for f, d in enumerate(frames, start=1) if len(d)]
    if not kept:
        return np.zeros((0, 10))
    frame = np.concatenate([np.full(len(d), f, np.float64) for f, d in kept])
    ids = renumber_ids(np.concatenate([np.asarray(d.tracker_id) for _, d in kept]))
    b = np.concatenate([d.xyxy for _, d in kept]).astype(np.float64)
    conf = np.concatenate([d.confidence for _, d in kept]).astype(np.float64)
    minus = np.full((frame.size, 3), -1.0)
    return np.column_stack([frame, ids, b[:, :2], b[:, 2:] - b[:, :2], conf, minus])


def run_trackeval(
    trackeval: Any,
    sequences: Sequence[MOTSequence],
    gts: Mapping[str, MOTRows],
    tracks: Mapping[str, Sequence[Detections]],
    benchmark: str,
    name: str,
) -> tuple[dict[str, dict[str, float]], dict[str, float], dict[str, dict[str, Any]]]:
    """TrackEval (``trackeval``, the module) on validated inputs, via copies in a temporary folder. The copies are named ``seq1``,
    ``seq2``, ... (a sequence's own name may be one TrackEval uses itself, such as ``COMBINED_SEQ``). Returns the per-sequence figures (:data:`~robosight.track.evaluate.METRICS`), the combined ones and
    the per-sequence TrackEval counts (for :func:`combine_scores`), each keyed by the sequence's name."""
    key = {s.name: f"seq{i}" for i, s in enumerate(sequences, start=1)}
    with tempfile.TemporaryDirectory(prefix="robosight-mot-") as tmp:
        root = Path(tmp)
        for s in sequences:
            gt_file = root / "gt" / key[s.name] / "gt" / "gt.txt"
            gt_file.parent.mkdir(parents=True)
            np.savetxt(gt_file, gt_copy_rows(gts[s.name], benchmark), fmt="%.10g", delimiter=",")
            tr_file = root / "trackers" / name / "data" / f"{key[s.name]}.txt"
            tr_file.parent.mkdir(parents=True, exist_ok=True)
            np.savetxt(tr_file, track_copy_rows(tracks[s.name]), delimiter=",",
                       fmt=["%d", "%d", "%.3f", "%.3f", "%.3f", "%.3f", "%.6g", "%d", "%d", "%d"])
        eval_cfg = {
            "USE_PARALLEL": False,
            "BREAK_ON_ERROR": True,
            "LOG_ON_ERROR": None,
            "PRINT_RESULTS": False,
            "PRINT_CONFIG": False,
            "TIME_PROGRESS": False,
            "DISPLAY_LESS_PROGRESS": True,
            "OUTPUT_SUMMARY": False,
            "OUTPUT_DETAILED": False,
            "PLOT_CURVES": False,
        }
        ds_cfg = {
            "GT_FOLDER": str(root / "gt"),
            "TRACKERS_FOLDER": str(root / "trackers"),
            "OUTPUT_FOLDER": str(root / "out"),
            "TRACKERS_TO_EVAL": [name],
            "BENCHMARK": benchmark,
            "SPLIT_TO_EVAL": "train",
            "SKIP_SPLIT_FOL": True,
            "SEQ_INFO": {key[s.name]: s.length for s in sequences},
            "PRINT_CONFIG": False,
            "DO_PREPROC": True,
        }
        metric_cfg = {"THRESHOLD": 0.5, "PRINT_CONFIG": False}
        with contextlib.redirect_stdout(io.StringIO()):
            evaluator = trackeval.Evaluator(eval_cfg)
            dataset = trackeval.datasets.MotChallenge2DBox(ds_cfg)
            metrics = [
                trackeval.metrics.HOTA(dict(metric_cfg)),
                trackeval.metrics.CLEAR(dict(metric_cfg)),
                trackeval.metrics.Identity(dict(metric_cfg)),
            ]
            raw, _ = evaluator.evaluate([dataset], metrics)
    res = raw["MotChallenge2DBox"][name]
    per_seq = {s.name: score_row(res[key[s.name]]["pedestrian"]) for s in sequences}
    counts = {s.name: {m: res[key[s.name]]["pedestrian"][m] for m in RAW_METRICS} for s in sequences}
    return per_seq, score_row(res["COMBINED_SEQ"]["pedestrian"]), counts


#: The TrackEval metric families whose per-sequence counts are kept.
RAW_METRICS = ("HOTA", "CLEAR", "Identity")


def combine_scores(counts: Mapping[str, Mapping[str, Any]]) -> dict[str, float]:
    """The combined :data:`~robosight.track.evaluate.METRICS` of several scored sequences from their TrackEval per-sequence results
    (``MOTScores.extra["trackeval"][sequence]``, as :func:`score_mot` returns them; they may come from
    different scoring runs, e.g. each sequence scored with another tracker setting). The same figures as
    scoring those sequences' tracks together: TrackEval combines sequences by summing their counts.
    Raises :class:`InputError` for no sequences, :class:`MissingDependencyError` without trackeval."""
    if not counts:
        raise InputError("combine_scores needs at least one sequence's results")
    trackeval = trackeval_module()
    metrics = {"HOTA": trackeval.metrics.HOTA, "CLEAR": trackeval.metrics.CLEAR,
               "Identity": trackeval.metrics.Identity}
    with contextlib.redirect_stdout(io.StringIO()):
        combined = {m: cls({"THRESHOLD": 0.5, "PRINT_CONFIG": False}).combine_sequences(
            {k: dict(v[m]) for k, v in counts.items()}) for m, cls in metrics.items()}
    return score_row(combined)


def score_row(r: dict[str, Any]) -> dict[str, float]:
    """robosight's :data:`~robosight.track.evaluate.METRICS` (percent, counts) from one TrackEval result (``HOTA``, ``CLEAR``, ``Identity``)."""
    hota, clear, ident = r["HOTA"], r["CLEAR"], r["Identity"]
    return {
        "HOTA": 100 * float(hota["HOTA"].mean()),
        "DetA": 100 * float(hota["DetA"].mean()),
        "AssA": 100 * float(hota["AssA"].mean()),
        "MOTA": 100 * float(clear["MOTA"]),
        "MOTP": 100 * float(clear["MOTP"]),
        "IDF1": 100 * float(ident["IDF1"]),
        "IDSW": float(clear["IDSW"]),
        "FP": float(clear["CLR_FP"]),
        "FN": float(clear["CLR_FN"]),
        "Frag": float(clear["Frag"]),
    }
