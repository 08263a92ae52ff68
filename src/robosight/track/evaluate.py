"""Scoring trackers on MOTChallenge data with TrackEval (HOTA, CLEAR MOT, Identity), the metrics the MOT
benchmarks publish.

Needs the optional package ``trackeval`` (``pip install 'robosight[eval]'``; version 1.3 or later, which
runs on NumPy 2 as it is; older releases use the removed ``np.float``/``np.int`` aliases and are not
supported). The setup is TrackEval's ``MotChallenge2DBox``.

Everything is validated before TrackEval sees it: the ground truth (every row, see
:func:`~robosight.track.mot.read_mot_rows`), the tracker output, the sequence list and every parameter.
TrackEval is then handed *copies* written by robosight (validated rows, ids renumbered 1..K per sequence,
which changes no score), never the user's files (that side is :mod:`robosight.track.trackeval_run`).

The protocol follows the ground truth's layout (:func:`choose_protocol`): MOT15 ground truth (7 or 10
columns, no classes) is scored with the MOT15 protocol, where every box with ``conf == 1`` counts and
nothing is filtered; MOT16/17/20 ground truth (9 columns: class, visibility) with the MOT17 protocol
(the same as MOT16's): pedestrians (class 1) with ``conf == 1`` are scored, and tracker boxes matched to a
distractor (person on vehicle, static person, distractor, reflection) are removed first; MOT20's
protocol also treats non-motorized vehicles as distractors. ``benchmark`` may name a protocol that fits
the layout; one that does not is refused. "Combined" figures are TrackEval's combination over all frames
of all sequences, not an average of the per-sequence ones.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from robosight.checks import NUMBERS, check_number
from robosight.detect.detections import Detections
from robosight.errors import FileFormatError, InputError
from robosight.track.core import check_tracked
from robosight.track.mot import (
    GT_FORMATS,
    MOTRows,
    MOTSequence,
    gt_format,
    image_fields_problem,
    list_sequences,
    read_mot_rows,
)
from robosight.track.trackeval_run import (
    run_trackeval,
    trackeval_module,
)

METRICS = ("HOTA", "DetA", "AssA", "MOTA", "MOTP", "IDF1", "IDSW", "FP", "FN", "Frag")
"""The columns of :class:`MOTScores` (percentages except the counts IDSW, FP, FN, Frag)."""

BENCHMARKS = ("MOT15", "MOT16", "MOT17", "MOT20")
"""Accepted ``benchmark`` values (any case); ``None`` chooses from the ground truth's columns."""

_FITS = {"MOT15": ("MOT15",), "MOT16": ("MOT17", "MOT16", "MOT20")}  # gt layout -> protocols, default first

MIN_GT_COVERAGE = 0.5
"""Ground truth with scored boxes in fewer than this fraction of a sequence's frames gives a warning."""


class Tracker(Protocol):
    def update(self, detections: Detections, frame: Any = None) -> Detections: ...


@dataclass(frozen=True)
class MOTScores:
    """TrackEval figures per sequence and combined (``"COMBINED"``), each a dict over :data:`METRICS`;
    ``tracker_seconds`` is the CPU time spent in ``update`` alone (no file or image reading, no scoring)
    over ``frames`` frames, ``cmc_seconds`` the part of it spent estimating camera motion (0 without).
    ``benchmark`` is the protocol used and ``protocol`` says why; ``warnings`` lists what may make the
    figures misleading (sparse ground truth, sequences without tracks)."""

    per_sequence: dict[str, dict[str, float]]
    combined: dict[str, float]
    frames: int = 0
    tracker_seconds: float = 0.0
    cmc_seconds: float = 0.0
    name: str = "tracker"
    benchmark: str = "MOT15"
    extra: dict[str, Any] = field(default_factory=dict)
    protocol: str = ""
    warnings: tuple[str, ...] = ()

    @property
    def fps(self) -> float:
        """Tracker-only frames per CPU second."""
        return self.frames / self.tracker_seconds if self.tracker_seconds > 0 else float("nan")

    def table(
        self, columns: Sequence[str] = ("HOTA", "MOTA", "IDF1", "IDSW", "DetA", "AssA"), notes: bool = True
    ) -> str:
        """A plain-text table, one row per sequence and the combined row last; with ``notes``, then the
        protocol line and one ``warning:`` line per warning."""
        width = max([len(s) for s in self.per_sequence] + [8])
        head = f"{'sequence':<{width}} " + " ".join(f"{c:>7}" for c in columns)
        lines = [head, "-" * len(head)]
        for name, row in [*self.per_sequence.items(), ("COMBINED", self.combined)]:
            cells = [
                f"{row[c]:7.0f}" if c in ("IDSW", "FP", "FN", "Frag") else f"{row[c]:7.2f}" for c in columns
            ]
            lines.append(f"{name:<{width}} " + " ".join(cells))
        if notes:
            if self.protocol:
                lines.append(f"protocol: {self.protocol}")
            lines += [f"warning: {w}" for w in self.warnings]
        return "\n".join(lines)


# --- checks (pure) --------------------------------------------------------------------------------------


def check_benchmark(benchmark: str | None) -> str | None:
    """``benchmark`` as one of :data:`BENCHMARKS` (``"mot15"`` → ``"MOT15"``), or None (also for
    ``"auto"``/``""``) to choose from the ground truth; :class:`InputError` listing the accepted values
    otherwise."""
    if benchmark is None:
        return None
    key = benchmark.strip().upper() if isinstance(benchmark, str) else None
    if key in ("", "AUTO"):
        return None
    if key not in BENCHMARKS:
        raise InputError(
            f"benchmark must be one of {', '.join(BENCHMARKS)} (any case) or None to choose from the "
            f"ground truth's columns, got {benchmark!r}"
        )
    return key


def check_tracker_name(name: str) -> str:
    """``name`` if it can name a results folder (non-empty, no path separators, not ``.``/``..``);
    :class:`InputError` otherwise."""
    if not _plain_name(name):
        raise InputError(f"name must be a plain name for the tracker (no '/' or '\\'), got {name!r}")
    return name


def _plain_name(name: object) -> bool:
    return (isinstance(name, str) and bool(name.strip()) and name == name.strip() and name not in (".", "..")
            and not any(c in name for c in "/\\\0"))


def check_sequences(sequences: Sequence[MOTSequence]) -> list[MOTSequence]:
    """``sequences`` as a list: at least one, each a :class:`MOTSequence` with a plain, unique name and a
    valid ``length``; :class:`InputError` otherwise. Sequences may come from different folders."""
    seqs = list(sequences)
    if not seqs:
        raise InputError("no sequences to score: sequences is empty")
    seen: dict[str, Path] = {}
    for s in seqs:
        if not isinstance(s, MOTSequence):
            raise InputError(f"sequences must be MOTSequence objects (see read_sequence), got {type(s).__name__}")
        if not _plain_name(s.name):
            raise InputError(f"sequence name {s.name!r} cannot name a file: use the sequence folder's name")
        if s.name in seen:
            raise InputError(f"two sequences are named {s.name!r} ({seen[s.name]} and {s.path}): "
                             "score them separately or rename one")
        seen[s.name] = s.path
        check_number("length", s.length, NUMBERS["seq_length"])
    return seqs


def choose_protocol(benchmark: str | None, formats: Mapping[str, str]) -> tuple[str, str]:
    """The TrackEval benchmark to use and a sentence saying why, from ``benchmark`` (a value of
    :func:`check_benchmark`) and each sequence's ground-truth layout (``formats[name]``, see
    :func:`~robosight.track.mot.gt_format`). None chooses MOT15 for MOT15 ground truth and MOT17 for
    MOT16+ ground truth (MOT20 when every sequence is named ``MOT20-…``). :class:`InputError` for
    sequences of different layouts, or a ``benchmark`` that does not fit the layout (never silently
    scored with another protocol)."""
    layouts = sorted(set(formats.values()))
    if not layouts:
        raise InputError("no sequences to score")
    if len(layouts) > 1:
        by = "; ".join(f"{', '.join(n for n, f in formats.items() if f == lay)}: {GT_FORMATS[lay]}" for lay in layouts)
        raise InputError(f"the sequences' ground truth mixes layouts ({by}): score them separately")
    layout = layouts[0]
    fits = _FITS[layout]
    if benchmark is None:
        chosen = fits[0]
        if layout == "MOT16" and all(n.upper().startswith("MOT20") for n in formats):
            chosen = "MOT20"
        why = f"chosen from the ground truth's columns ({GT_FORMATS[layout]})"
    elif benchmark in fits:
        chosen, why = benchmark, f"benchmark={benchmark!r}, which fits the ground truth ({GT_FORMATS[layout]})"
    else:
        what = ("would ignore its class and visibility columns and score every class as people"
                if layout == "MOT16" else "would read column 8 (a world coordinate or -1) as a class")
        raise InputError(
            f"benchmark={benchmark!r} does not fit this ground truth ({GT_FORMATS[layout]}): it {what}; "
            f"use benchmark={' or '.join(repr(f) for f in fits)}, or None to choose from the columns"
        )
    return chosen, f"{chosen}, {why}; {_PROTOCOLS[chosen]}"


_PROTOCOLS = {
    "MOT15": "every ground-truth box with conf 1 is scored; no classes, no distractor removal",
    "MOT16": "pedestrians (class 1) with conf 1 are scored; tracks on distractors are removed first",
    "MOT17": "pedestrians (class 1) with conf 1 are scored; tracks on distractors are removed first",
    "MOT20": "pedestrians (class 1) with conf 1 are scored; tracks on distractors and non-motorized "
             "vehicles are removed first",
}


def check_ground_truth(seq: MOTSequence, rows: MOTRows, benchmark: str) -> list[str]:
    """Refuse ground truth that cannot give a meaningful score, warn of one that may mislead.

    :class:`FileFormatError` for an empty ``gt.txt`` (every track would be a false positive: an empty
    file once scored MOTA -27900) and for one with no box the ``benchmark`` protocol scores (all
    ``conf`` 0; for MOT16+ protocols no pedestrian with ``conf`` 1). Returns warnings (not an error,
    since frames without people are legitimate) when scored boxes cover fewer than
    :data:`MIN_GT_COVERAGE` of the sequence's frames: tracks in the other frames count as false
    positives. A scored box of zero width or height overlaps no track (each is a miss): a warning for
    some, :class:`FileFormatError` when every scored box is one."""
    _refuse_empty(seq, rows)
    v = rows.values
    scored = v[:, 6] == 1
    per_class = benchmark != "MOT15" and v.shape[1] == 9
    if per_class:
        scored &= v[:, 7] == 1
    if not scored.any():
        what = ("no pedestrian box (class 1 with conf 1), and the protocol scores pedestrians only"
                if per_class else "every box is marked to be ignored (conf 0)")
        raise FileFormatError(seq.gt_path, "conf", f"nothing to score: {what}")
    flat = scored & ((v[:, 4] == 0) | (v[:, 5] == 0))  # no area: no track can overlap it
    warnings = []
    if flat.any():
        first = int(rows.line[np.flatnonzero(flat)[0]])
        if flat.sum() == scored.sum():
            raise FileFormatError(seq.gt_path, "width", f"nothing to score: every scored box has zero width or "
                                  f"height (line {first} is the first), so no track can match one")
        warnings.append(f"{seq.name}: {int(flat.sum())} scored ground-truth box(es) have zero width or height "
                        f"(first on line {first} of gt.txt); no track can match them, so each counts as a miss")
    frames = np.unique(v[scored, 0])
    if frames.size < MIN_GT_COVERAGE * seq.length:
        warnings.append(f"{seq.name}: ground truth has scored boxes in {frames.size} of {seq.length} frames "
                        f"(seqLength), frames {int(frames[0])} to {int(frames[-1])}; tracks in the other frames "
                        "count as false positives")
    return warnings


def _refuse_empty(seq: MOTSequence, rows: MOTRows) -> None:
    if len(rows) == 0:
        raise FileFormatError(seq.gt_path, None, "empty: no ground-truth boxes to score against "
                              "(every track would count as a false positive)")


def _ground_truth(seqs: Sequence[MOTSequence]) -> dict[str, MOTRows]:
    """Every sequence's validated ground-truth rows; missing and empty files refused first (before
    layouts are compared)."""
    for s in seqs:
        if not s.gt_path.exists() and not s.gt_path.is_symlink():  # a folder or a broken link: read_mot_rows says
            raise InputError(f"sequence {s.name} has no ground truth ({s.gt_path} does not exist): only sequences "
                             "with gt/gt.txt can be scored (a MOTChallenge test split has none)")
    gts = {s.name: s.ground_truth_rows() for s in seqs}
    for s in seqs:
        _refuse_empty(s, gts[s.name])
    return gts


def check_tracks(seq: MOTSequence, frames: Sequence[Detections]) -> list[Detections]:
    """``frames`` (tracker output for ``seq``) as a list, if it has one :class:`Detections` per frame of
    the sequence, each non-empty one with ``tracker_id`` >= 0 and no id twice in a frame;
    :class:`InputError` naming the sequence and frame (from 1) otherwise."""
    if isinstance(frames, Detections) or not isinstance(frames, Sequence):
        raise InputError(f"tracks[{seq.name!r}] must be a list of Detections, one per frame, "
                         f"got {type(frames).__name__}")
    out = list(frames)
    if len(out) != seq.length:
        raise InputError(f"tracks[{seq.name!r}] has {len(out)} frames, but sequence {seq.name} has "
                         f"{seq.length} (seqLength): give one Detections per frame")
    for f, det in enumerate(out, start=1):
        check_tracked(det, f"tracks[{seq.name!r}] frame {f}")
    return out


def _check_track_keys(seqs: Sequence[MOTSequence], tracks: Mapping[str, Any]) -> None:
    if not isinstance(tracks, Mapping):
        raise InputError(f"tracks must map sequence names to lists of Detections, got {type(tracks).__name__}")
    names = [s.name for s in seqs]
    missing = [n for n in names if n not in tracks]
    if missing:
        raise InputError(f"tracks has no entry for sequence(s) {', '.join(missing)}")
    extra = sorted(str(k) for k in tracks if k not in names)
    if extra:
        raise InputError(f"tracks has sequence(s) {', '.join(extra)} that are not among the sequences scored "
                         f"({', '.join(names)})")


# --- running --------------------------------------------------------------------------------------------


def run_tracker(
    tracker: Tracker, frames: Sequence[Detections], images: Iterable[NDArray[np.uint8]] | None = None
) -> tuple[list[Detections], float]:
    """``tracker.update`` over ``frames`` (one Detections per frame, in order), with the frame's image
    from ``images`` (same order; for camera-motion compensation) when given; returns the outputs and the
    CPU seconds (this process, all threads) spent inside ``update``. Reading the images is not counted."""
    out: list[Detections] = []
    clock = time.process_time
    total = 0.0
    pictures = iter(images) if images is not None else None
    for det in frames:
        image = next(pictures) if pictures is not None else None
        t0 = clock()
        res = tracker.update(det) if image is None else tracker.update(det, image)
        total += clock() - t0
        out.append(res)
    return out, total


def check_images(seqs: Sequence[MOTSequence]) -> str | None:
    """Why the sequences cannot be tracked with their images (a bad ``imDir``/``imExt``, or the first
    missing file), or None when every frame of every sequence has one."""
    for s in seqs:
        problem = image_fields_problem(s.image_dir, s.image_ext)
        if problem is not None:
            return f"sequence {s.name}'s seqinfo.ini: {problem[0]} {problem[1]}"
        missing = s.missing_image()
        if missing is not None:
            return f"sequence {s.name} has no image {missing} (seqinfo.ini's imDir/imExt)"
    return None


def _score_warnings(seq: MOTSequence, dets: Sequence[Detections]) -> list[str]:
    """A warning when the detections' scores leave [0, 1], the range the trackers' score thresholds assume."""
    conf = np.concatenate([d.confidence for d in dets])
    if conf.size == 0 or (conf.min() >= 0 and conf.max() <= 1):
        return []
    lo, hi = float(conf.min()), float(conf.max())
    return [f"{seq.name}: det.txt scores (column 7) run from {lo:g} to {hi:g}, outside 0 to 1, the range the "
            "trackers' score thresholds assume"]


def _refuse_no_tracks(dets: Mapping[str, Sequence[Detections]], results: Mapping[str, Sequence[Detections]]) -> None:
    """:class:`InputError` when the tracker output no track on any sequence: every figure would be 0, a
    measure of how det.txt's scores are scaled, not of the tracker (e.g. scores all -1 or 0)."""
    if any(len(d) for out in results.values() for d in out):
        return
    conf = np.concatenate([d.confidence for out in dets.values() for d in out])
    raise InputError(f"the tracker output no tracks on any sequence from {conf.size} detections scoring "
                     f"{float(conf.min()):g} to {float(conf.max()):g}: trackers keep and start tracks by score, "
                     "in 0 to 1; give det.txt the detector's scores (column 7), or use a tracker that ignores them "
                     "(sort)")


def _detections(seq: MOTSequence, min_confidence: float | None) -> list[Detections]:
    """The sequence's detections; refuses a det.txt with none (at or above ``min_confidence``), which
    would be scored as a tracker that found nobody."""
    dets = seq.detections(min_confidence=min_confidence)
    if any(len(d) for d in dets):
        return dets
    rows = read_mot_rows(seq.det_path, seq.length)
    if len(rows) == 0:
        raise FileFormatError(seq.det_path, None, "empty: no detections to track")
    lo, hi = float(rows.values[:, 6].min()), float(rows.values[:, 6].max())
    raise InputError(f"min_confidence={min_confidence:g} drops every detection of sequence {seq.name} "
                     f"(its scores are {lo:g} to {hi:g})")


def evaluate_mot(
    data_dir: str | Path,
    tracker_factory: Callable[[], Tracker],
    sequences: Sequence[str] | None = None,
    *,
    benchmark: str | None = None,
    min_confidence: float | None = None,
    name: str = "tracker",
    postprocess: Callable[[list[Detections]], list[Detections]] | None = None,
    images: bool = False,
) -> MOTScores:
    """Run a fresh ``tracker_factory()`` over each sequence's ``det/det.txt`` (all of ``data_dir``'s
    sequences, or those named; sequences one folder down, as in ``MOT17/train``, are found) and score the
    output against ``gt/gt.txt`` with TrackEval. ``benchmark``: see :func:`choose_protocol` (None:
    chosen from the ground truth's columns). ``min_confidence`` (any finite score) drops detections
    before tracking. ``postprocess``, if given, maps each sequence's tracker output (one Detections per
    frame) to the tracks scored, e.g. offline gap interpolation
    (``functools.partial(robosight.track.offline.interpolate_tracks, smooth=10.0)``); its time is not
    in ``tracker_seconds``. ``images``: hand each frame's image (``img1/000001.jpg`` ..., read as grey)
    to ``update`` as well, for trackers with camera-motion compensation; every image must exist
    (:func:`check_images`; :class:`InputError` naming the first missing one).

    Everything is validated before any tracker runs. Raises :class:`MissingDependencyError` without
    trackeval; :class:`InputError` for a missing folder or sequence, a bad parameter, a ``benchmark``
    that does not fit the ground truth, a ``min_confidence`` that drops every detection of a
    sequence, a sequence without ``gt/gt.txt``, or (after tracking) a tracker that output no track on any
    sequence; :class:`FileFormatError` (file, line, column) for a bad ``seqinfo.ini``, ``det.txt`` or
    ``gt.txt``, and for empty ones. Sparse ground truth and detection scores outside 0 to 1 are scored
    with a warning in :attr:`MOTScores.warnings` (see :func:`check_ground_truth`)."""
    bench = check_benchmark(benchmark)
    if min_confidence is not None:
        min_confidence = float(check_number("min_confidence", min_confidence, NUMBERS["mot_min_confidence"]))
    name = check_tracker_name(name)
    if not callable(tracker_factory):
        raise InputError(f"tracker_factory must be a callable that returns a new tracker, got {tracker_factory!r}")
    if postprocess is not None and not callable(postprocess):
        raise InputError(f"postprocess must be None or a callable on a list of Detections, got {postprocess!r}")
    trackeval = trackeval_module()
    seqs = list_sequences(data_dir, sequences)
    gts = _ground_truth(seqs)
    protocol, why = choose_protocol(bench, {n: gt_format(r.values.shape[1]) for n, r in gts.items()})
    warnings = [w for s in seqs for w in check_ground_truth(s, gts[s.name], protocol)]
    dets = {s.name: _detections(s, min_confidence) for s in seqs}
    warnings += [w for s in seqs for w in _score_warnings(s, dets[s.name])]
    if images and (missing := check_images(seqs)) is not None:
        raise InputError(f"cannot track with images: {missing}")
    results: dict[str, list[Detections]] = {}
    seconds = 0.0
    frames = 0
    cmc_seconds = 0.0
    for seq in seqs:
        tracker = tracker_factory()
        out, dt = run_tracker(tracker, dets[seq.name], seq.images() if images else None)
        estimator = getattr(tracker, "camera_motion", None)
        cmc_seconds += float(getattr(estimator, "cpu_seconds", 0.0))
        results[seq.name] = out
        seconds += dt
        frames += len(out)
    _refuse_no_tracks(dets, results)
    # Post-processing after all the tracking: its BLAS threads (GSI's eigendecompositions) spin on for a
    # while after each call, and the CPU-time clock of a tracker run right after would count them (the
    # tracker-only figure read half its value with them).
    for seq in seqs:
        out = results[seq.name]
        results[seq.name] = check_tracks(seq, list(postprocess(out)) if postprocess is not None else out)
    per_seq, combined, counts = run_trackeval(trackeval, seqs, gts, results, protocol, name)
    return MOTScores(
        per_sequence=per_seq,
        combined=combined,
        extra={"trackeval": counts},
        frames=frames,
        tracker_seconds=seconds,
        cmc_seconds=cmc_seconds,
        name=name,
        benchmark=protocol,
        protocol=why,
        warnings=tuple(warnings + _empty_track_warnings(seqs, results)),
    )


def score_mot(
    sequences: Sequence[MOTSequence],
    tracks: Mapping[str, Sequence[Detections]],
    *,
    benchmark: str | None = None,
    name: str = "tracker",
) -> MOTScores:
    """TrackEval scores of tracker output ``tracks[sequence name]`` (one Detections with ``tracker_id``
    per frame) against the sequences' ground truth; the sequences may come from different folders but
    need distinct names. ``benchmark``: see :func:`choose_protocol`.

    Raises :class:`MissingDependencyError` without trackeval; :class:`InputError` for a bad parameter,
    no sequences or two of one name, ``tracks`` that lack a sequence, name one not scored, or have the
    wrong number of frames or bad ids (:func:`check_tracks`); :class:`FileFormatError` for bad or empty
    ground truth. Warnings as :func:`evaluate_mot`."""
    bench = check_benchmark(benchmark)
    name = check_tracker_name(name)
    trackeval = trackeval_module()
    seqs = check_sequences(sequences)
    _check_track_keys(seqs, tracks)
    checked = {s.name: check_tracks(s, tracks[s.name]) for s in seqs}
    gts = _ground_truth(seqs)
    protocol, why = choose_protocol(bench, {n: gt_format(r.values.shape[1]) for n, r in gts.items()})
    warnings = [w for s in seqs for w in check_ground_truth(s, gts[s.name], protocol)]
    per_seq, combined, counts = run_trackeval(trackeval, seqs, gts, checked, protocol, name)
    return MOTScores(per_sequence=per_seq, combined=combined, name=name, benchmark=protocol,
                     protocol=why, warnings=tuple(warnings + _empty_track_warnings(seqs, checked)),
                     extra={"trackeval": counts})


def _empty_track_warnings(seqs: Sequence[MOTSequence], tracks: Mapping[str, Sequence[Detections]]) -> list[str]:
    return [f"{s.name}: the tracker output no tracks" for s in seqs if not any(len(d) for d in tracks[s.name])]
