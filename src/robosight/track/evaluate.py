"""Scoring trackers on MOTChallenge data with TrackEval (HOTA, CLEAR MOT, Identity), the metrics the MOT
benchmarks publish.

Needs the optional package ``trackeval`` (``pip install 'robosight[eval]'``; version 1.3 or later, which
runs on NumPy 2 as it is; older releases use the removed ``np.float``/``np.int`` aliases and are not
supported). The setup is TrackEval's ``MotChallenge2DBox`` with the sequence folders as ground truth:
for ``BENCHMARK="MOT15"`` no class filtering and no distractor removal is done (MOT15 ground truth has no
classes); ground-truth rows with ``conf == 0`` are ignored. Other benchmarks (MOT16/17/20) use TrackEval's
preprocessing. "Combined" figures are TrackEval's combination over all frames of all sequences, not an
average of the per-sequence ones.
"""

from __future__ import annotations

import contextlib
import io
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from robosight.detect.detections import Detections
from robosight.errors import MissingDependencyError
from robosight.track.mot import MOTSequence, list_sequences, write_mot_file

METRICS = ("HOTA", "DetA", "AssA", "MOTA", "MOTP", "IDF1", "IDSW", "FP", "FN", "Frag")
"""The columns of :class:`MOTScores` (percentages except the counts IDSW, FP, FN, Frag)."""


class Tracker(Protocol):
    def update(self, detections: Detections, frame: Any = None) -> Detections: ...


@dataclass(frozen=True)
class MOTScores:
    """TrackEval figures per sequence and combined (``"COMBINED"``), each a dict over :data:`METRICS`;
    ``tracker_seconds`` is the time spent in ``update`` alone (no file reading or scoring) over
    ``frames`` frames."""

    per_sequence: dict[str, dict[str, float]]
    combined: dict[str, float]
    frames: int = 0
    tracker_seconds: float = 0.0
    name: str = "tracker"
    benchmark: str = "MOT15"
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def fps(self) -> float:
        """Tracker-only frames per second."""
        return self.frames / self.tracker_seconds if self.tracker_seconds > 0 else float("nan")

    def table(self, columns: Sequence[str] = ("HOTA", "MOTA", "IDF1", "IDSW", "DetA", "AssA")) -> str:
        """A plain-text table, one row per sequence and the combined row last."""
        width = max([len(s) for s in self.per_sequence] + [8])
        head = f"{'sequence':<{width}} " + " ".join(f"{c:>7}" for c in columns)
        lines = [head, "-" * len(head)]
        for name, row in [*self.per_sequence.items(), ("COMBINED", self.combined)]:
            cells = [
                f"{row[c]:7.0f}" if c in ("IDSW", "FP", "FN", "Frag") else f"{row[c]:7.2f}" for c in columns
            ]
            lines.append(f"{name:<{width}} " + " ".join(cells))
        return "\n".join(lines)


def _trackeval() -> Any:
    try:
        import trackeval
    except ImportError:
        raise MissingDependencyError(
            "trackeval", extra="eval", purpose="Scoring trackers with HOTA / MOTA / IDF1"
        ) from None
    return trackeval


def run_tracker(tracker: Tracker, frames: Sequence[Detections]) -> tuple[list[Detections], float]:
    """``tracker.update`` over ``frames`` (one Detections per frame, in order); returns the outputs and
    the seconds spent inside ``update``."""
    out: list[Detections] = []
    clock = time.perf_counter
    total = 0.0
    for det in frames:
        t0 = clock()
        res = tracker.update(det)
        total += clock() - t0
        out.append(res)
    return out, total


def evaluate_mot(
    data_dir: str | Path,
    tracker_factory: Callable[[], Tracker],
    sequences: Sequence[str] | None = None,
    *,
    benchmark: str = "MOT15",
    min_confidence: float | None = None,
    name: str = "tracker",
) -> MOTScores:
    """Run a fresh ``tracker_factory()`` over each sequence's ``det/det.txt`` (all of ``data_dir``'s
    sequences, or those named) and score the output against ``gt/gt.txt`` with TrackEval.
    ``min_confidence`` drops detections before tracking. Raises :class:`MissingDependencyError` without
    trackeval, :class:`InputError` for a missing folder or sequence."""
    seqs = list_sequences(data_dir, sequences)
    results: dict[str, list[Detections]] = {}
    seconds = 0.0
    frames = 0
    for seq in seqs:
        dets = seq.detections(min_confidence=min_confidence)
        out, dt = run_tracker(tracker_factory(), dets)
        results[seq.name] = out
        seconds += dt
        frames += len(dets)
    scores = score_mot(seqs, results, benchmark=benchmark, name=name)
    return MOTScores(
        per_sequence=scores.per_sequence,
        combined=scores.combined,
        frames=frames,
        tracker_seconds=seconds,
        name=name,
        benchmark=benchmark,
    )


def score_mot(
    sequences: Sequence[MOTSequence],
    tracks: Mapping[str, Sequence[Detections]],
    *,
    benchmark: str = "MOT15",
    name: str = "tracker",
) -> MOTScores:
    """TrackEval scores of tracker output ``tracks[sequence name]`` (one Detections with ``tracker_id``
    per frame) against the sequences' ground truth. All sequences must share one parent folder."""
    trackeval = _trackeval()
    parents = {s.path.parent.resolve() for s in sequences}
    if len(parents) != 1:
        from robosight.errors import InputError

        raise InputError("score_mot needs sequences from one data folder")
    gt_root = str(parents.pop())
    with tempfile.TemporaryDirectory(prefix="robosight-mot-") as tmp:
        for s in sequences:
            write_mot_file(Path(tmp) / name / "data" / f"{s.name}.txt", tracks[s.name])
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
            "GT_FOLDER": gt_root,
            "TRACKERS_FOLDER": tmp,
            "OUTPUT_FOLDER": tmp,
            "TRACKERS_TO_EVAL": [name],
            "BENCHMARK": benchmark,
            "SPLIT_TO_EVAL": "train",
            "SKIP_SPLIT_FOL": True,
            "SEQ_INFO": {s.name: s.length for s in sequences},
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
    per_seq = {s.name: _row(res[s.name]["pedestrian"]) for s in sequences}
    return MOTScores(per_sequence=per_seq, combined=_row(res["COMBINED_SEQ"]["pedestrian"]), name=name)


def _row(r: dict[str, Any]) -> dict[str, float]:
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
