"""``robosight bench track``: tracker-only speed of robosight's trackers against supervision's ByteTrack and
Roboflow ``trackers`` (SORT, ByteTrack, BoT-SORT, OC-SORT) on the same pre-loaded detections, in the same
run; MOT15-train accuracy (HOTA / MOTA / IDF1 / IDSW, TrackEval) for all of them; ID switches against the
ground truth on synthetic scenes; and camera-motion compensation on a panning camera (ID switches with and
without it, and its cost per frame as a ratio to the tracker's update without CMC, measured in the same run).

Timing: every scene's detections are read or generated first and converted to each library's input type
(``sv.Detections`` for the peers) outside the timed loop; only ``update`` is timed, frame by frame, with
``time.perf_counter``. Each tracker first runs untimed over a warm-up prefix; then the trackers take turns,
``repeats`` passes each, round-robin, so machine load falls on all of them alike. Reported: the median over
passes of frames / total update time ("fps"), and the 50th / 99th percentile frame time over all passes.
ID switches and MOT scores come from one more (untimed) pass whose inputs carry the ground-truth ids (the
trackers are deterministic, so the tracks are those of the timed passes).

The peers are optional (``pip install supervision trackers``): those not installed are skipped with a note.
supervision 0.31 removed its own ``sv.ByteTrack`` (moved to ``trackers``); with such a version only
``trackers`` is compared.
"""

from __future__ import annotations

import gc
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robosight.bench.track_runners import (  # noqa: F401
    BYTETRACK_PEERS,
    LABELS,
    OURS,
    PEERS,
    TRACKER_KEYS,
    Runner,
    make_runners,
)
from robosight.detect.detections import Detections
from robosight.environment import environment
from robosight.errors import InputError

if TYPE_CHECKING:
    from robosight.synth.boxes import BoxScene

MOT15_DIR = Path(__file__).resolve().parents[3].parent / "shared" / "data" / "mot" / "MOT15-train"
"""``../shared/data/mot/MOT15-train`` beside the repository (the default MOT15 data)."""

SCENES = ("mot15", "10", "50", "200", "panning")
"""Scene names for ``scenes=``: MOT15-train, synthetic scenes with that many objects per frame, and the
panning-camera CMC scene."""


# --- results ----------------------------------------------------------------------------------------------


@dataclass
class TrackerTiming:
    """One tracker on one scene: per-pass fps and all frame times (ms)."""

    key: str
    pass_fps: list[float] = field(default_factory=list)
    frame_ms: list[float] = field(default_factory=list)
    idsw: int | None = None
    scores: dict[str, float] | None = None

    @property
    def label(self) -> str:
        return LABELS[self.key]

    @property
    def fps(self) -> float:
        return float(np.median(self.pass_fps)) if self.pass_fps else float("nan")

    def percentile_ms(self, q: float) -> float:
        return float(np.percentile(self.frame_ms, q)) if self.frame_ms else float("nan")

    def best_of_passes_ms(self, q: float) -> float:
        """Percentile ``q`` of each frame's fastest time over the passes: random preemption by other
        processes falls out, systematically slow frames (births, large assignments) stay in."""
        n = len(self.pass_fps)
        if not self.frame_ms or n == 0 or len(self.frame_ms) % n:
            return float("nan")
        per = np.asarray(self.frame_ms).reshape(n, -1).min(axis=0)
        return float(np.percentile(per, q))


@dataclass
class SceneResult:
    name: str
    description: str
    frames: int
    detections_per_frame: float
    timings: list[TrackerTiming]
    repeats: int

    def fastest_peer_bytetrack(self) -> TrackerTiming | None:
        peers = [t for t in self.timings if t.key in BYTETRACK_PEERS and t.pass_fps]
        return max(peers, key=lambda t: t.fps) if peers else None


@dataclass
class PanningResult:
    """BoT-SORT with and without CMC on a rendered panning-camera scene, and the CMC estimator alone.

    Times in ms per frame: ``tracker_ms_*`` the mean ``update`` time (median over passes);
    ``cmc_ms_median`` / ``cmc_ms_p99`` over every frame of every pass (the first frame of a pass, which has
    nothing to compare with, left out); ``*_best_ms`` the median over frames of each frame's fastest
    pass (what the work costs without other processes' preemption)."""

    description: str
    frames: int
    detections_per_frame: float
    idsw_without: int
    idsw_with: int
    cmc_ms_median: float
    cmc_ms_p99: float
    tracker_ms_without: float
    tracker_ms_with: float
    repeats: int = 1
    cmc_best_ms: float = float("nan")
    tracker_best_ms_without: float = float("nan")
    tracker_best_ms_with: float = float("nan")
    #: :func:`cmc_camera_cases` rows: (camera, seed, ID switches without CMC, with CMC).
    cases: list[tuple[str, int, int, int]] = field(default_factory=list)

    @property
    def cmc_ratio(self) -> float:
        """CMC alone over the tracker update without CMC (the baseline of the same run), both best of
        passes per frame; NaN where the baseline is not positive."""
        base = self.tracker_best_ms_without
        return self.cmc_best_ms / base if base > 0 else float("nan")

    @property
    def with_cmc_ratio(self) -> float:
        """Tracker update with CMC over without, both best of passes per frame."""
        base = self.tracker_best_ms_without
        return self.tracker_best_ms_with / base if base > 0 else float("nan")


@dataclass
class TrackBenchResult:
    scenes: list[SceneResult]
    panning: PanningResult | None
    environment: dict[str, str]
    notes: list[str]


# --- scenes -----------------------------------------------------------------------------------------------


_SYNTH_LAYOUT = {10: (640, 480), 50: (1280, 720), 200: (1920, 1080)}


def synthetic_frames(n_objects: int, n_frames: int = 300, seed: int = 0) -> tuple[list[Detections], str]:
    """A seeded :class:`~robosight.synth.boxes.BoxScene` with ``n_objects`` in view throughout
    (``boundary="bounce"``), as a noisy detector's output per frame (5 % misses, one false positive a frame
    on average, 1.5 px box noise; ``data["truth_id"]``), and a description."""
    from robosight.synth.boxes import BoxScene

    size = _SYNTH_LAYOUT.get(n_objects)
    if size is None:
        area = 1920 * 1080 * n_objects / 200
        size = (int(np.sqrt(area * 16 / 9)), int(np.sqrt(area * 9 / 16)))
    scene = BoxScene(n_objects, n_frames, image_size=size, seed=seed, boundary="bounce",
                     width_px=(20.0, 50.0), height_px=(40.0, 110.0), speed_px=(1.0, 4.0), turn_prob=0.01)
    rng = np.random.default_rng([seed, n_objects])
    frames = [scene.detections(i, rng, miss_rate=0.05, fp_rate=1.0, box_noise_px=1.5) for i in range(n_frames)]
    return frames, f"synthetic, {n_objects} objects in view, {size[0]}x{size[1]}, {n_frames} frames (seed {seed})"


#: Camera motions of the CMC check (:func:`panning_scene`): (pan px/frame, shake px, roll deg/frame).
CAMERA_MOTIONS: dict[str, tuple[tuple[float, float], float, float]] = {
    "pan": ((20.0, 5.0), 5.0, 0.2),
    "still": ((0.0, 0.0), 0.0, 0.0),
    "shake": ((0.0, 0.0), 3.0, 0.0),
}


def panning_box_scene(n_frames: int = 150, seed: int = 0, camera: str = "pan") -> BoxScene:
    """The :class:`~robosight.synth.boxes.BoxScene` behind :func:`panning_scene` (its truth and renders)."""
    from robosight.synth.boxes import BoxScene

    if camera not in CAMERA_MOTIONS:
        raise InputError(f"camera must be one of {', '.join(CAMERA_MOTIONS)}, got {camera!r}")
    velocity, shake, roll = CAMERA_MOTIONS[camera]
    return BoxScene(60, n_frames, seed=seed, camera_velocity_px=velocity, camera_shake_px=shake,
                    camera_rotation_deg=roll, width_px=(12.0, 24.0), height_px=(16.0, 36.0),
                    speed_px=(1.0, 4.0), initial_fraction=0.6)


def panning_scene(n_frames: int = 150, seed: int = 0, camera: str = "pan"
                  ) -> tuple[list[NDArray[np.uint8]], list[Detections], str]:
    """The scene of the CMC proof: 640x480 rendered frames, 60 small (12-24 x 16-36 px) objects entering
    and leaving; detections from the truth (10 % misses, 0.1 false positives a frame, 1 px box noise).
    ``camera`` (:data:`CAMERA_MOTIONS`): ``"pan"`` (20, 5) px/frame, rolling 0.2 deg/frame and shaking
    5 px; ``"still"``, a fixed camera; ``"shake"``, a fixed camera shaking 3 px (a hand-held or
    vibrating mount)."""
    scene = panning_box_scene(n_frames, seed, camera)
    images = [scene.render_frame(i).image for i in range(n_frames)]
    rng = np.random.default_rng(seed)
    dets = [scene.detections(i, rng, miss_rate=0.1, fp_rate=0.1, box_noise_px=1.0) for i in range(n_frames)]
    motion = {"pan": "camera pan (20, 5) px/frame + 0.2 deg/frame roll + 5 px shake", "still": "still camera",
              "shake": "still camera shaking 3 px"}[camera]
    desc = f"rendered 640x480, 60 small objects, {motion}, {n_frames} frames (seed {seed})"
    return images, dets, desc


def cmc_camera_cases(n_frames: int = 150, seeds: Sequence[int] = (0, 1, 2)) -> list[tuple[str, int, int, int]]:
    """ID switches of the default tracker without and with CMC on :func:`panning_scene` for every camera
    motion and seed: ``(camera, seed, without, with)`` rows (deterministic; no timing)."""
    rows = []
    for camera in CAMERA_MOTIONS:
        for seed in seeds:
            images, dets, _ = panning_scene(n_frames, seed, camera)
            rows.append((camera, int(seed), _panning_tracker_pass(None, images, dets)[0],
                         _panning_tracker_pass("sparse_flow", images, dets)[0]))
    return rows


def id_switches(pairs: Sequence[tuple[ArrayLike, ArrayLike | None]]) -> int:
    """ID switches against ground truth: over frames in order, each (truth ids, tracker ids) pair of
    arrays; a switch is counted when a true object is tracked under a different id than the last time it
    was tracked (CLEAR-MOT's rule on matched pairs; false positives, truth id < 0, are ignored)."""
    last: dict[int, int] = {}
    switches = 0
    for truth, tid in pairs:
        if tid is None:
            continue
        for t, k in zip(np.asarray(truth).tolist(), np.asarray(tid).tolist()):
            if t < 0:
                continue
            prev = last.get(t)
            if prev is not None and prev != k:
                switches += 1
            last[t] = k
    return switches


# --- running ----------------------------------------------------------------------------------------------


def _timed_pass(runner: Runner, sequences: Sequence[Sequence[Any]], record: list[float]) -> float:
    """One pass over all sequences (a fresh tracker each); appends frame times (ms); returns fps."""
    clock = time.perf_counter
    total = 0.0
    frames = 0
    gc.collect()
    for seq in sequences:
        tracker = runner.make()
        step = runner.step
        for f in seq:
            t0 = clock()
            step(tracker, f)
            dt = clock() - t0
            total += dt
            record.append(dt * 1e3)
        frames += len(seq)
    return frames / total if total > 0 else float("nan")


def _run_scene(
    runners: Sequence[Runner],
    sequences: Sequence[Sequence[Detections]],
    repeats: int,
    warmup: int,
) -> list[TrackerTiming]:
    inputs = {r.key: [r.prepare(s, with_truth=False) for s in sequences] for r in runners}
    timings = {r.key: TrackerTiming(r.key) for r in runners}
    for r in runners:
        tracker = r.make()
        for f in inputs[r.key][0][:warmup]:
            r.step(tracker, f)
    for _ in range(repeats):
        for r in runners:
            t = timings[r.key]
            t.pass_fps.append(_timed_pass(r, inputs[r.key], t.frame_ms))
    return [timings[r.key] for r in runners]


def _truth_pass(runner: Runner, sequences: Sequence[Sequence[Detections]]) -> list[list[Any]]:
    outs = []
    for seq in sequences:
        tracker = runner.make()
        outs.append([runner.step(tracker, f) for f in runner.prepare(seq, with_truth=True)])
    return outs


def bench_synthetic(runners: Sequence[Runner], n_objects: int, n_frames: int, repeats: int,
                    warmup: int = 30, seed: int = 0) -> SceneResult:
    frames, desc = synthetic_frames(n_objects, n_frames, seed)
    timings = _run_scene(runners, [frames], repeats, warmup)
    for r, t in zip(runners, timings):
        outs = _truth_pass(r, [frames])[0]
        t.idsw = id_switches([r.pairs(o) for o in outs])
    dpf = float(np.mean([len(d) for d in frames]))
    return SceneResult(str(n_objects), desc, len(frames), dpf, timings, repeats)


def bench_mot15(runners: Sequence[Runner], data_dir: Path, repeats: int, warmup: int = 100,
                accuracy: bool = True, notes: list[str] | None = None) -> SceneResult:
    from robosight.track.mot import list_sequences

    seqs = list_sequences(data_dir)
    frames = [s.detections() for s in seqs]
    timings = _run_scene(runners, frames, repeats, warmup)
    if accuracy:
        try:
            from robosight.track.evaluate import score_mot

            for r, t in zip(runners, timings):
                outs = {s.name: [r.to_detections(o) for o in seq_out]
                        for s, seq_out in zip(seqs, _truth_pass(r, frames))}
                t.scores = score_mot(seqs, outs, name=r.key).combined
        except ImportError as exc:  # MissingDependencyError is an ImportError too
            if notes is not None:
                notes.append(f"MOT15 accuracy not scored: {exc}")
    n = sum(len(f) for f in frames)
    dpf = float(np.mean([len(d) for f in frames for d in f]))
    return SceneResult("mot15", f"MOT15-train, {len(seqs)} sequences, public detections", n, dpf, timings, repeats)


def _best_of_passes_median(passes: Sequence[Sequence[float]], skip: int = 0) -> float:
    """Median over frames (from ``skip``) of each frame's fastest time over ``passes`` (equal lengths)."""
    per = np.min(np.asarray(passes, np.float64), axis=0)[skip:]
    return float(np.median(per)) if per.size else float("nan")


def _panning_tracker_pass(cmc: str | None, images: Sequence[NDArray[np.uint8]], dets: Sequence[Detections]
                          ) -> tuple[int, list[float]]:
    """A fresh default tracker over the scene: (ID switches, ms per frame of ``update``)."""
    from robosight.track import BoTSORT, BoTSORTConfig

    tracker = BoTSORT(BoTSORTConfig(cmc=cmc))
    pairs = []
    ms = []
    clock = time.perf_counter
    for d, img in zip(dets, images):
        t0 = clock()
        out = tracker.update(d, frame=img)
        ms.append((clock() - t0) * 1e3)
        pairs.append((out.data["truth_id"], out.tracker_id))
    return id_switches(pairs), ms


def _cmc_pass(images: Sequence[NDArray[np.uint8]], dets: Sequence[Detections]) -> list[float]:
    """A fresh sparse-flow estimator over the scene (each frame's detections masked out): ms per frame."""
    from robosight.track.cmc import CameraMotionEstimator

    est = CameraMotionEstimator("sparse_flow")
    ms = []
    clock = time.perf_counter
    for d, img in zip(dets, images):
        t0 = clock()
        est(img, exclude_xyxy=d.xyxy)
        ms.append((clock() - t0) * 1e3)
    return ms


def bench_panning(n_frames: int = 150, seed: int = 0, repeats: int = 1) -> PanningResult:
    """Default tracker with ``cmc=None`` and ``cmc="sparse_flow"`` on :func:`panning_scene`, and
    :class:`~robosight.track.cmc.CameraMotionEstimator` alone (this frame's detections masked out), each
    ``repeats`` passes, round-robin. The tracker without CMC is the baseline of the CMC cost
    (:attr:`PanningResult.cmc_ratio`). :class:`InputError` for ``n_frames`` < 2 or ``repeats`` < 1."""
    if n_frames < 2 or repeats < 1:
        raise InputError("n_frames must be >= 2 and repeats >= 1")
    images, dets, desc = panning_scene(n_frames, seed)
    idsw: dict[str | None, int] = {}
    tracker_ms: dict[str | None, list[list[float]]] = {None: [], "sparse_flow": []}
    cmc_ms: list[list[float]] = []
    gc.collect()
    for _ in range(repeats):
        for cmc in (None, "sparse_flow"):
            idsw[cmc], ms = _panning_tracker_pass(cmc, images, dets)  # deterministic: same each pass
            tracker_ms[cmc].append(ms)
        cmc_ms.append(_cmc_pass(images, dets))
    pooled = np.concatenate([np.asarray(p[1:]) for p in cmc_ms])
    return PanningResult(
        desc, n_frames, float(np.mean([len(d) for d in dets])),
        idsw[None], idsw["sparse_flow"],
        float(np.median(pooled)), float(np.percentile(pooled, 99)),
        float(np.median([np.mean(p) for p in tracker_ms[None]])),
        float(np.median([np.mean(p) for p in tracker_ms["sparse_flow"]])),
        repeats=repeats,
        cmc_best_ms=_best_of_passes_median(cmc_ms, skip=1),
        tracker_best_ms_without=_best_of_passes_median(tracker_ms[None]),
        tracker_best_ms_with=_best_of_passes_median(tracker_ms["sparse_flow"]),
        cases=cmc_camera_cases(n_frames),
    )


def _load_average() -> str:
    import os

    try:
        return f"{os.getloadavg()[0]:.2f}"
    except (OSError, AttributeError):
        return "?"


def run_track_bench(
    scenes: Sequence[str] = SCENES,
    *,
    frames: int = 300,
    repeats: int = 3,
    only: Sequence[str] | None = None,
    mot_dir: str | Path | None = None,
    accuracy: bool = True,
    seed: int = 0,
) -> TrackBenchResult:
    """Run the named ``scenes`` (see :data:`SCENES`) for the trackers in ``only`` (see
    :data:`TRACKER_KEYS`; default all). ``frames`` is the length of each synthetic scene (MOT15 is always
    complete); ``repeats`` timed passes per tracker. :class:`InputError` for unknown names or bad counts."""
    bad = [s for s in scenes if s not in SCENES]
    if bad:
        raise InputError(f"unknown scene(s) {', '.join(bad)}; choose from: {', '.join(SCENES)}")
    if frames < 2 or repeats < 1:
        raise InputError("frames must be >= 2 and repeats >= 1")
    notes: list[str] = []
    load_start = _load_average()
    runners = make_runners(only, notes)
    results: list[SceneResult] = []
    panning = None
    for name in scenes:
        if name == "mot15":
            folder = Path(mot_dir) if mot_dir is not None else MOT15_DIR
            if not folder.is_dir():
                if mot_dir is not None:  # asked for by name: a typo, not a machine without the data
                    raise InputError(f"MOT15 folder {folder} does not exist (--mot-dir, mot_dir)")
                notes.append(f"MOT15 skipped: {folder} does not exist")
                continue
            if runners:
                results.append(bench_mot15(runners, folder, repeats, accuracy=accuracy, notes=notes))
        elif name == "panning":
            panning = bench_panning(min(frames, 150), seed, repeats)
        elif runners:
            results.append(bench_synthetic(runners, int(name), frames, repeats, seed=seed))
    env = environment(("supervision", "trackers", "trackeval"))
    env.pop("load average (1 min)", None)
    env["load average (1 min), start → end"] = f"{load_start} → {_load_average()}"
    return TrackBenchResult(results, panning, env, notes)


# --- report -----------------------------------------------------------------------------------------------


def _fmt(v: float, digits: int = 0) -> str:
    return "-" if v is None or not np.isfinite(v) else f"{v:,.{digits}f}"


def format_track_report(res: TrackBenchResult) -> str:
    """Markdown: one speed table per scene (with accuracy or ID switches), the CMC table, the goals,
    the environment and notes."""
    lines: list[str] = ["# Tracking benchmark (tracker-only: detections pre-loaded, `update()` timed)", ""]
    goal_lines: list[str] = []
    for s in res.scenes:
        ref = s.fastest_peer_bytetrack()
        lines += [f"## {s.description}", "",
                  f"{s.frames} frames, {s.detections_per_frame:.1f} detections/frame, {s.repeats} timed "
                  "pass(es) per tracker, round-robin.", ""]
        acc = s.name == "mot15" and any(t.scores for t in s.timings)
        head = "| tracker | fps | p50 ms | p99 ms | p99 ms, best of passes | × fastest peer ByteTrack |"
        rule = "|---|---|---|---|---|---|"
        if acc:
            head += " HOTA | MOTA | IDF1 | IDSW |"
            rule += "---|---|---|---|"
        elif s.name != "mot15":
            head += " ID switches |"
            rule += "---|"
        lines += [head, rule]
        for t in s.timings:
            ratio = t.fps / ref.fps if ref is not None else float("nan")
            row = (f"| {t.label} | {_fmt(t.fps)} | {_fmt(t.percentile_ms(50), 3)} | {_fmt(t.percentile_ms(99), 3)} "
                   f"| {_fmt(t.best_of_passes_ms(99), 3)} | {_fmt(ratio, 2)} |")
            if acc:
                sc = t.scores or {}
                row += (f" {_fmt(sc.get('HOTA', float('nan')), 2)} | {_fmt(sc.get('MOTA', float('nan')), 2)} "
                        f"| {_fmt(sc.get('IDF1', float('nan')), 2)} | {_fmt(sc.get('IDSW', float('nan')))} |")
            elif s.name != "mot15":
                row += f" {t.idsw if t.idsw is not None else '-'} |"
            lines.append(row)
        lines.append("")
        if ref is not None:
            lines.append(f"Ratios are fps over {ref.label}'s fps ({_fmt(ref.fps)}), the fastest peer ByteTrack "
                         "in this run. \"p99 ms\" pools every frame of every pass; \"best of passes\" takes each "
                         "frame's fastest pass first (what the work costs without other processes' preemption).")
            lines.append("")
        goal_lines += _scene_goals(s, ref)
    if res.panning is not None:
        cmc_lines, cmc_goal = _cmc_section(res.panning)
        lines += cmc_lines
        goal_lines.append(cmc_goal)
    if goal_lines:
        lines += ["## Goals", "", *goal_lines, ""]
    lines += ["## Environment", "", "| | |", "|---|---|"]
    lines += [f"| {k} | {v} |" for k, v in res.environment.items()]
    lines.append("")
    lines += [f"Note: {n}" for n in res.notes]
    lines.append("Note: timings are wall-clock on a possibly shared machine; compare ratios within one run.")
    return "\n".join(lines) + "\n"


def _scene_goals(s: SceneResult, ref: TrackerTiming | None) -> list[str]:
    """The goal lines of one scene: speed against the fastest peer ByteTrack and the fastest peer, and the
    200-object floor."""
    goals: list[str] = []
    ours = [t for t in s.timings if t.key in OURS]
    if ref is not None:
        floor = " and ≥ 4,000 fps" if s.name == "mot15" else ""
        for t in ours:
            if t.key not in ("bytetrack", "botsort"):
                continue
            ratio = t.fps / ref.fps
            ok = ratio >= 2 and (s.name != "mot15" or t.fps >= 4000)
            goals.append(f"- {s.name}: ≥ 2× the fastest peer ByteTrack{floor}: {t.label} {_fmt(t.fps)} "
                              f"fps = {ratio:.2f}× {ref.label} → {'met' if ok else 'NOT met'}")
    peers = [t for t in s.timings if t.key not in OURS]
    if s.name == "mot15" and peers:
        fastest = max(peers, key=lambda t: t.fps)
        for t in ours:
            if t.key in ("botsort", "botsort-ideas"):
                ratio = t.fps / fastest.fps
                goals.append(f"- mot15: ≥ 3× the fastest peer's throughput: {t.label} {_fmt(t.fps)} fps = "
                                  f"{ratio:.2f}× {fastest.label} → {'met' if ratio >= 3 else 'NOT met'}")
    if s.name == "200":
        for t in ours:
            ok = t.fps >= 1000 and t.percentile_ms(99) <= 5
            goals.append(f"- 200 objects: ≥ 1,000 fps and p99 ≤ 5 ms: {t.label} {_fmt(t.fps)} fps, p99 "
                              f"{t.percentile_ms(99):.2f} ms (best of passes {t.best_of_passes_ms(99):.2f} ms) "
                              f"→ {'met' if ok else 'NOT met'}")
    return goals


def _cmc_section(p: PanningResult) -> tuple[list[str], str]:
    """The CMC table (and the camera-motion cases) and its goal line."""
    lines = [
        f"## Camera-motion compensation: {p.description}", "",
        (f"{p.frames} frames, {p.detections_per_frame:.1f} detections/frame; robosight BoT-SORT (default "
         f"config) on the same frames and detections, {p.repeats} pass(es) each, round-robin; ID switches "
         "against ground truth."), "",
        "| | ID switches | ms/frame (mean) | ms/frame, median of best of passes | × tracker without CMC |",
        "|---|---|---|---|---|",
        (f"| tracker without CMC (cmc=None): the baseline | {p.idsw_without} | {p.tracker_ms_without:.3f} "
         f"| {_fmt(p.tracker_best_ms_without, 3)} | 1.00 |"),
        (f"| tracker with CMC (cmc=\"sparse_flow\") | {p.idsw_with} | {p.tracker_ms_with:.3f} "
         f"| {_fmt(p.tracker_best_ms_with, 3)} | {_fmt(p.with_cmc_ratio, 2)} |"),
        (f"| CMC alone (CameraMotionEstimator, sparse_flow, 640x480) | - | - "
         f"| {_fmt(p.cmc_best_ms, 3)} | {_fmt(p.cmc_ratio, 2)} |"), "",
        (f"CMC alone over every frame of every pass: median {p.cmc_ms_median:.2f} ms, p99 {p.cmc_ms_p99:.2f} ms "
         "per frame. Ratios are against the tracker's update without CMC in this run."), "",
    ]
    if p.cases:
        lines += [
            (f"The same scene ({p.frames} frames) with other camera motions and seeds (`cmc_camera_cases`): "
             "CMC is on by default wherever frames exist (`track run`, the `track` stage; `--no-cmc` "
             "turns it off), so it must not cost ID switches on a still camera."), "",
            "| camera | seed | ID switches without CMC | with CMC |", "|---|---|---|---|",
            *[f"| {cam} | {seed} | {a} | {b} |" for cam, seed, a, b in p.cases], "",
        ]
    cut = p.idsw_with <= 0.5 * p.idsw_without and p.idsw_without > 0
    cost = p.cmc_best_ms if np.isfinite(p.cmc_best_ms) else p.cmc_ms_median
    goal = (f"- CMC ≤ 3 ms per 640x480 frame: median {cost:.2f} ms (best of passes; "
                      f"{_fmt(p.cmc_ratio, 2)}× the tracker without CMC) → "
                      f"{'met' if cost <= 3 else 'NOT met'}; ID switches at least halved: "
                      f"{p.idsw_without} → {p.idsw_with} → {'met' if cut else 'NOT met'}")
    return lines, goal
