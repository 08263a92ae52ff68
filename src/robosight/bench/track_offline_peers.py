"""robosight's offline post-processing beside boxmot's own (issue 13: "compare it with the peers' own offline
post-processing where they have one, never with their online results"), on MOT15-train.

Each tracker runs online over every sequence's public detections once: robosight's default BoT-SORT (as
:mod:`robosight.bench.track_runners` runs it), boxmot's ByteTrack (its defaults) and boxmot's BoT-SORT
without camera-motion compensation and without ReID (``use_cmc=False, use_embeddings=False``, otherwise its
defaults; MOT15's images are not in the data set, so each frame is a black image of the sequence's size).
The *same* online tracks of each tracker are then post-processed two ways:

- robosight: :func:`robosight.track.offline.interpolate_tracks` with ``max_gap=20`` and the ``"gsi"`` mode of
  :data:`robosight.bench.track_cv.OFFLINE_MODES` (linear gap filling, then StrongSORT's Gaussian smoothing,
  tau 10), exactly the "offline gsi" rows of ``docs/bench/track.md``: like for like with boxmot's GSI;
  and robosight's whole offline mode, :func:`robosight.track.offline.offline_postprocess` (tracklet
  linking first, then the same), what ``--offline`` runs;
- boxmot: its GSI (``boxmot.postprocessing.gsi``, StrongSORT's linear interpolation + Gaussian-process
  smoothing) with the defaults of its ``GSIPostprocessor`` (``interval`` 20, ``tau`` 10), on a MOT results
  file written as boxmot writes its own (``frame,id,x,y,w,h,conf,cls,det_index``, floats ``%.8g``): the
  worker that ``boxmot.postprocessing.gsi.gsi(folder)`` runs on each file, called in this process (the
  public function only adds a process pool). The file it writes back rounds the boxes to whole pixels
  (its ``%d`` format); the same algorithm without that rounding (its ``linear_interpolation`` and
  ``gaussian_smooth`` on the array) is scored too.

Every output is scored with TrackEval through :func:`robosight.track.evaluate.score_mot`, as
:mod:`robosight.bench.track_cv` scores (HOTA, IDF1, MOTA, IDSW, ...: TrackEval's combination over all
sequences). These are in-sample figures on the only real tracking data here, with every setting at its
default (nothing is tuned in this bench). Post-processing cost is CPU time (``time.process_time``, all
threads of the process) per 1,000 online rows, the best of ``repeats`` passes over all sequences.

boxmot is not a robosight dependency and CI does not install it. It needs its own environment (it
depends on torch and declares ``opencv-python``); ``docs/bench/track.md`` gives the exact install. Run:
``python -m robosight.bench.track_offline_peers --out FILE [--overwrite]``.
"""

from __future__ import annotations

import logging
import tempfile
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from robosight.detect.detections import Detections
from robosight.errors import InputError, RobosightError

TRACKERS = ("robosight-botsort", "boxmot-bytetrack", "boxmot-botsort")
"""Tracker keys, in table order."""

LABELS = {
    "robosight-botsort": "robosight BoT-SORT (default)",
    "boxmot-bytetrack": "boxmot ByteTrack",
    "boxmot-botsort": "boxmot BoT-SORT (no CMC, no ReID)",
}

POSTS = ("online", "robosight", "robosight-link", "boxmot-gsi", "boxmot-gsi-float")
"""Post-processing keys: none, robosight's gap filling + GSI, robosight's whole offline mode (linking first),
boxmot's GSI as its file worker writes it (boxes rounded to whole pixels), and boxmot's GSI functions on
the array (no rounding)."""

POST_LABELS = {
    "online": "online",
    "robosight": "+ robosight gaps + GSI (interpolate_tracks max_gap 20 + GSI tau 10, `--offline --no-link`)",
    "robosight-link": "+ robosight offline (offline_postprocess: link_tracklets, then the same; `--offline`)",
    "boxmot-gsi": "+ boxmot GSI (defaults, its file worker)",
    "boxmot-gsi-float": "+ boxmot GSI functions, no whole-pixel rounding",
}

MAX_GAP = 20
"""``interpolate_tracks``' ``max_gap`` here, the value of the offline rows in ``docs/bench/track.md``."""

METRICS = ("HOTA", "IDF1", "MOTA", "AssA", "DetA", "IDSW")


class BoxmotMissingError(RobosightError, ImportError):
    """boxmot is not installed (it is no robosight dependency; this bench alone uses it)."""


def import_boxmot() -> Any:
    """The ``boxmot`` package; :class:`BoxmotMissingError` naming it when it cannot be imported."""
    try:
        import boxmot
        from boxmot.postprocessing import gsi as _gsi  # noqa: F401  (its GSI must import too)
    except ImportError as exc:
        raise BoxmotMissingError(
            "comparing robosight's offline post-processing with boxmot's needs the package 'boxmot' "
            f"(not a robosight dependency; {exc}): install it in a separate environment with "
            "`pip install --no-deps boxmot==25.0.0` plus torch and the packages it imports, "
            "see docs/bench/track.md"
        ) from None
    return boxmot


@contextmanager
def _quiet_boxmot() -> Iterator[None]:
    """boxmot logs every tracker's settings at INFO; keep warnings only while it runs."""
    log = logging.getLogger("boxmot")
    before = log.level
    log.setLevel(logging.WARNING)
    try:
        yield
    finally:
        log.setLevel(before)


# --- conversions (pure) ---------------------------------------------------------------------------------


def tracks_to_boxmot_rows(frames: Sequence[Detections]) -> NDArray[np.float64]:
    """A tracker's per-frame output as boxmot's MOT result rows ``frame (from 1), id, x, y, w, h, conf,
    class, detection index`` (N, 9), in frame order (detection index -1: not needed here)."""
    rows: list[NDArray[np.float64]] = []
    for i, d in enumerate(frames):
        if len(d) == 0:
            continue
        if d.tracker_id is None:
            raise InputError(f"frame {i}: detections without tracker_id (give a tracker's output)")
        b = d.xyxy.astype(np.float64)
        rows.append(np.column_stack([
            np.full(len(d), i + 1.0), np.asarray(d.tracker_id, np.float64), b[:, 0], b[:, 1],
            b[:, 2] - b[:, 0], b[:, 3] - b[:, 1], d.confidence.astype(np.float64),
            d.class_id.astype(np.float64), np.full(len(d), -1.0),
        ]))
    return np.concatenate(rows) if rows else np.zeros((0, 9))


def boxmot_rows_to_tracks(rows: NDArray[np.float64], length: int) -> list[Detections]:
    """MOT result rows (``frame, id, x, y, w, h, conf, ...``, frames from 1) as ``length`` per-frame
    :class:`Detections` with ``tracker_id``. :class:`InputError` for a frame outside 1..``length``."""
    rows = np.asarray(rows, np.float64)
    if rows.ndim != 2 or rows.shape[1] < 7:
        rows = rows.reshape(-1, 9) if rows.size else np.zeros((0, 9))
    frame = rows[:, 0].astype(np.int64)
    if rows.size and (frame.min() < 1 or frame.max() > length):
        raise InputError(f"MOT rows name frames {frame.min()}..{frame.max()}, outside 1..{length}")
    order = np.lexsort((rows[:, 1], frame))
    rows, frame = rows[order], frame[order]
    bounds = np.searchsorted(frame, np.arange(1, length + 2))
    out: list[Detections] = []
    for i in range(length):
        r = rows[bounds[i]:bounds[i + 1]]
        xyxy = np.column_stack([r[:, 2], r[:, 3], r[:, 2] + r[:, 4], r[:, 3] + r[:, 5]]).astype(np.float32)
        out.append(Detections(xyxy=xyxy.reshape(-1, 4), confidence=r[:, 6].astype(np.float32),
                              class_id=np.zeros(len(r), np.int32), tracker_id=r[:, 1].astype(np.int64)))
    return out


def write_boxmot_file(path: Path, rows: NDArray[np.float64]) -> None:
    """``rows`` as boxmot writes its MOT results (``boxmot.engine.eval.replay``: whole numbers as
    integers, other values ``%.8g``)."""
    lines = []
    for r in rows.tolist():
        cells = [str(int(v)) for v in r[:2]] + [f"{v:.8g}" for v in r[2:7]] + [str(int(v)) for v in r[7:]]
        lines.append(",".join(cells))
    path.write_text("".join(f"{line}\n" for line in lines))


# --- the trackers ----------------------------------------------------------------------------------------


def _run_robosight(dets: Sequence[Detections]) -> list[Detections]:
    from robosight.bench.track_runners import OursRunner

    runner = OursRunner("botsort")
    tracker = runner.make()
    return [runner.to_detections(runner.step(tracker, f)) for f in runner.prepare(dets, with_truth=False)]


def _boxmot_factories(boxmot: Any) -> dict[str, Callable[[], Any]]:
    return {
        "boxmot-bytetrack": lambda: boxmot.ByteTrack(),
        "boxmot-botsort": lambda: boxmot.BotSort(use_cmc=False, use_embeddings=False),
    }


def _run_boxmot(make: Callable[[], Any], dets: Sequence[Detections], seq: Any) -> list[Detections]:
    """boxmot's NumPy interface: rows ``x1, y1, x2, y2, conf, class`` in, ``x1, y1, x2, y2, id, conf,
    class, detection index`` out; a black BGR image of the sequence's size as the frame."""
    w, h = seq.image_size
    image = np.zeros((h, w, 3), np.uint8)
    tracker = make()
    out: list[Detections] = []
    for d in dets:
        rows = np.column_stack([d.xyxy, d.confidence, np.zeros(len(d))]).astype(np.float32).reshape(-1, 6)
        r = np.asarray(tracker.update(rows, image), np.float64).reshape(-1, 8)
        out.append(Detections(xyxy=r[:, :4].astype(np.float32), confidence=r[:, 5].astype(np.float32),
                              class_id=np.zeros(len(r), np.int32), tracker_id=r[:, 4].astype(np.int64)))
    return out


# --- post-processing ------------------------------------------------------------------------------------


def robosight_offline(tracks: Sequence[Detections], link: bool = False) -> list[Detections]:
    """robosight's post-processing of the bench: ``interpolate_tracks(max_gap=20)`` + GSI (track_cv's
    "gsi"), after :func:`~robosight.track.offline.link_tracklets` if ``link`` (the offline mode's
    :func:`~robosight.track.offline.offline_postprocess`)."""
    from robosight.bench.track_cv import OFFLINE_MODES
    from robosight.track.offline import offline_postprocess

    return offline_postprocess(tracks, max_gap=MAX_GAP, smooth=OFFLINE_MODES["gsi"]["smooth"], link=link)


def boxmot_gsi_defaults(boxmot: Any) -> dict[str, Any]:
    """boxmot's GSI settings: those of a default ``GSIPostprocessor`` (what ``gsi(folder)`` uses)."""
    from boxmot.postprocessing.gsi import GSIPostprocessor

    p = GSIPostprocessor()
    return {"interval": p.interval, "tau": p.tau}


def boxmot_gsi_file(rows: NDArray[np.float64], folder: Path) -> tuple[NDArray[np.float64], float]:
    """boxmot's GSI as its CLI applies it: the rows written as boxmot's result file, its worker run on
    the file (in place, default settings), the file read back. Returns the rows and the worker's CPU
    seconds (reading and writing the file included: that is how boxmot's GSI works)."""
    from boxmot.postprocessing.gsi import GSIPostprocessor

    path = folder / "seq.txt"
    write_boxmot_file(path, rows)
    post = GSIPostprocessor()
    worker, args = post.worker(), post.worker_args()
    t0 = time.process_time()
    with _quiet_boxmot():
        worker(path, *args)
    cpu = time.process_time() - t0
    if rows.shape[0] == 0:
        return rows, cpu
    back = np.loadtxt(path, delimiter=",", ndmin=2)
    return back, cpu


def boxmot_gsi_array(rows: NDArray[np.float64]) -> tuple[NDArray[np.float64], float]:
    """boxmot's GSI functions (``linear_interpolation`` then ``gaussian_smooth``, default settings) on the
    rows in memory, without the whole-pixel rounding of its file; returns the rows and the CPU seconds."""
    from boxmot.postprocessing.gsi import GSIPostprocessor, gaussian_smooth, linear_interpolation

    post = GSIPostprocessor()
    if rows.shape[0] == 0:
        return rows, 0.0
    t0 = time.process_time()
    out = gaussian_smooth(linear_interpolation(rows, post.interval), post.tau)
    return out, time.process_time() - t0


# --- the run --------------------------------------------------------------------------------------------


@dataclass
class OfflinePeerRow:
    """One tracker: ``scores[post]`` (combined TrackEval figures, see :data:`METRICS`) for each key of
    :data:`POSTS`, its online ``rows`` and ``cpu_ms_per_1000[post]`` for each post-processing."""

    key: str
    label: str
    scores: dict[str, dict[str, float]]
    rows: int
    cpu_ms_per_1000: dict[str, float]


@dataclass
class OfflinePeersResult:
    """What :func:`run_offline_peers` measured."""

    data_dir: str
    sequences: list[str]
    rows: list[OfflinePeerRow]
    boxmot_gsi: dict[str, Any]
    max_gap: int = MAX_GAP
    repeats: int = 1
    seconds: float = 0.0
    environment: dict[str, str] = field(default_factory=dict)


def _combined(seqs: Sequence[Any], tracks: Mapping[str, Sequence[Detections]]) -> dict[str, float]:
    from robosight.track.evaluate import score_mot

    c = score_mot(seqs, tracks).combined
    return {k: float(c[k]) for k in METRICS}


def run_offline_peers(
    data_dir: str | Path | None = None,
    *,
    trackers: Sequence[str] = TRACKERS,
    repeats: int = 3,
    progress: Callable[[str], None] | None = None,
) -> OfflinePeersResult:
    """Run the comparison (see the module docstring) on the MOT sequences of ``data_dir`` (default
    MOT15-train beside the repository). ``trackers``: keys of :data:`TRACKERS`; ``repeats``: timed
    passes of each post-processing (the best is reported; outputs are the same each pass).

    Raises :class:`BoxmotMissingError` without boxmot, :class:`InputError` for an unknown tracker or
    ``repeats`` < 1, and the errors of :func:`robosight.track.evaluate.score_mot`."""
    from robosight.bench.track import MOT15_DIR
    from robosight.bench.track_cv import mot_sequences
    from robosight.environment import environment

    bad = [k for k in trackers if k not in TRACKERS]
    if bad or not trackers:
        raise InputError(f"unknown or no tracker(s) {', '.join(bad)}; choose from: {', '.join(TRACKERS)}")
    if isinstance(repeats, bool) or not isinstance(repeats, int) or repeats < 1:
        raise InputError(f"repeats must be an integer >= 1, got {repeats!r}")
    boxmot = import_boxmot()
    say = progress or (lambda _msg: None)
    t_start = time.perf_counter()
    data = str(Path(data_dir) if data_dir is not None else MOT15_DIR)
    seqs, dets = mot_sequences(data)
    factories = _boxmot_factories(boxmot)
    results: list[OfflinePeerRow] = []
    with tempfile.TemporaryDirectory(prefix="robosight-boxmot-gsi-") as tmp:
        folder = Path(tmp)
        for key in [k for k in TRACKERS if k in trackers]:
            t0 = time.perf_counter()
            online: dict[str, list[Detections]] = {}
            with _quiet_boxmot():
                for s in seqs:
                    online[s.name] = (_run_robosight(dets[s.name]) if key == "robosight-botsort"
                                      else _run_boxmot(factories[key], dets[s.name], s))
            n_rows = sum(len(d) for t in online.values() for d in t)
            say(f"{LABELS[key]}: online tracks in {time.perf_counter() - t0:.1f} s ({n_rows} rows)")
            post: dict[str, dict[str, list[Detections]]] = {p: {} for p in POSTS[1:]}
            cpu = {p: float("inf") for p in POSTS[1:]}
            for _ in range(repeats):
                spent = dict.fromkeys(POSTS[1:], 0.0)
                for s in seqs:
                    t = time.process_time()
                    post["robosight"][s.name] = robosight_offline(online[s.name])
                    spent["robosight"] += time.process_time() - t
                    t = time.process_time()
                    post["robosight-link"][s.name] = robosight_offline(online[s.name], link=True)
                    spent["robosight-link"] += time.process_time() - t
                    rows = tracks_to_boxmot_rows(online[s.name])
                    back, c = boxmot_gsi_file(rows, folder)
                    spent["boxmot-gsi"] += c
                    post["boxmot-gsi"][s.name] = boxmot_rows_to_tracks(back, s.length)
                    arr, c = boxmot_gsi_array(rows)
                    spent["boxmot-gsi-float"] += c
                    post["boxmot-gsi-float"][s.name] = boxmot_rows_to_tracks(arr, s.length)
                cpu = {p: min(cpu[p], spent[p]) for p in cpu}
            scores = {"online": _combined(seqs, online)}
            for p in POSTS[1:]:
                scores[p] = _combined(seqs, post[p])
            per_k = {p: 1e6 * cpu[p] / max(n_rows, 1) for p in cpu}
            say(f"{LABELS[key]}: HOTA " + ", ".join(f"{p} {scores[p]['HOTA']:.2f}" for p in POSTS))
            results.append(OfflinePeerRow(key, LABELS[key], scores, n_rows, per_k))
    env = environment(("trackeval", "boxmot", "torch", "scikit-learn"))
    return OfflinePeersResult(data_dir=data, sequences=[s.name for s in seqs], rows=results,
                              boxmot_gsi=boxmot_gsi_defaults(boxmot), repeats=repeats,
                              seconds=time.perf_counter() - t_start, environment=env)


# --- report ---------------------------------------------------------------------------------------------


def _cells(s: Mapping[str, float]) -> str:
    return f"{s['HOTA']:.2f} | {s['IDF1']:.2f} | {s['IDSW']:.0f}"


def _gain(s: Mapping[str, float], base: Mapping[str, float]) -> str:
    return f"{s['HOTA'] - base['HOTA']:+.2f} / {s['IDF1'] - base['IDF1']:+.2f} / {s['IDSW'] - base['IDSW']:+.0f}"


def format_offline_peers_report(res: OfflinePeersResult) -> str:
    """Markdown: the summary table (online and both post-processings of each tracker's tracks, HOTA /
    IDF1 / IDSW, and the CPU cost), the gains over each tracker's own online tracks, every figure per
    setting, and the environment."""
    g = res.boxmot_gsi
    lines = [
        (f"{Path(res.data_dir).name}, {len(res.sequences)} sequences, public detections; TrackEval combined "
         "(in-sample: every setting at its default, nothing tuned here). Each tracker's online tracks are "
         f"post-processed by robosight's gap filling and GSI (`interpolate_tracks(max_gap={res.max_gap})` + GSI, "
         "tau 10), by robosight's whole offline mode (tracklet linking first) and by boxmot's GSI (its defaults: "
         f"interval {g.get('interval')}, tau {g.get('tau')})."),
        "",
        ("| tracker | online HOTA | IDF1 | IDSW | + robosight gaps + GSI HOTA | IDF1 | IDSW | + robosight offline "
         "(linking) HOTA | IDF1 | IDSW | + boxmot GSI HOTA | IDF1 | IDSW | post-processing CPU ms / 1,000 rows: "
         "robosight gaps + GSI | robosight offline | boxmot GSI |"),
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in res.rows:
        s, ms = r.scores, r.cpu_ms_per_1000
        lines.append(f"| {r.label} | {_cells(s['online'])} | {_cells(s['robosight'])} | {_cells(s['robosight-link'])} "
                     f"| {_cells(s['boxmot-gsi'])} | {ms['robosight']:.1f} | {ms['robosight-link']:.1f} "
                     f"| {ms['boxmot-gsi']:.1f} |")
    lines += ["", "Gain over the same tracker's online tracks (HOTA / IDF1 / IDSW):", "",
              ("| tracker | + robosight gaps + GSI | + robosight offline (linking) | + boxmot GSI "
               "| + boxmot GSI functions, no rounding |"),
              "|---|---|---|---|---|"]
    for r in res.rows:
        s = r.scores
        lines.append(f"| {r.label} | {_gain(s['robosight'], s['online'])} | {_gain(s['robosight-link'], s['online'])} "
                     f"| {_gain(s['boxmot-gsi'], s['online'])} | {_gain(s['boxmot-gsi-float'], s['online'])} |")
    lines += ["", "| tracker | post-processing | HOTA | IDF1 | MOTA | AssA | DetA | IDSW | CPU ms / 1,000 rows |",
              "|---|---|---|---|---|---|---|---|---|"]
    for r in res.rows:
        for p in POSTS:
            m = r.scores[p]
            cost = f"{r.cpu_ms_per_1000[p]:.1f}" if p in r.cpu_ms_per_1000 else ""
            lines.append(f"| {r.label} | {POST_LABELS[p]} | {m['HOTA']:.2f} | {m['IDF1']:.2f} | {m['MOTA']:.2f} | "
                         f"{m['AssA']:.2f} | {m['DetA']:.2f} | {m['IDSW']:.0f} | {cost} |")
    rows = ", ".join(f"{r.label} {r.rows:,}" for r in res.rows)
    lines += ["", (f"Online rows: {rows}. CPU time is `time.process_time` (all threads), the best of "
                   f"{res.repeats} pass(es) over all sequences; boxmot GSI's includes reading and writing its "
                   "result file, which is how it works; the no-rounding column times its two functions on the "
                   "array.")]
    if res.environment:
        env = ", ".join(f"{k} {v}" for k, v in res.environment.items())
        lines += ["", f"{res.seconds:.0f} s in all; {env}"]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> None:
    """``python -m robosight.bench.track_offline_peers --out FILE``: run :func:`run_offline_peers` and
    write :func:`format_offline_peers_report` to FILE atomically (an existing FILE only with
    ``--overwrite``; checked before anything runs); without ``--out`` print it."""
    import argparse
    import sys

    from robosight.files import atomic_write, check_writable

    ap = argparse.ArgumentParser(prog="python -m robosight.bench.track_offline_peers",
                                 description=main.__doc__)
    ap.add_argument("--mot-dir", default=None, help="MOT sequences (default: MOT15-train beside the repository)")
    ap.add_argument("--out", default=None, help="the markdown report's path (default: print it)")
    ap.add_argument("--overwrite", action="store_true", help="replace an existing --out file")
    ap.add_argument("--tracker", action="append", choices=TRACKERS, default=None,
                    help="only this tracker (repeatable; default all)")
    ap.add_argument("--repeats", type=int, default=3, help="timed passes of each post-processing (default 3)")
    args = ap.parse_args(argv)
    try:
        if args.out is not None:
            check_writable(args.out, overwrite=args.overwrite)
        res = run_offline_peers(args.mot_dir, trackers=args.tracker or TRACKERS, repeats=args.repeats,
                                progress=lambda m: print(m, file=sys.stderr, flush=True))
        text = format_offline_peers_report(res) + "\n"
        if args.out is None:
            print(text, end="")
        else:
            atomic_write(args.out, text, overwrite=args.overwrite)
            print(f"wrote {args.out}", file=sys.stderr)
    except RobosightError as exc:
        raise SystemExit(f"error: {exc}") from None


if __name__ == "__main__":
    main()
