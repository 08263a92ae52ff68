"""The video benches: tracking mode (:class:`MarkerTracker`) against full-frame detection, the
frontal-view pose ambiguity (:class:`AmbiguityResolver`), and video-mode speed and accuracy on one core
against OpenCV's default detector, with their tables."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.bench.markers.common import (
    MARKER_LENGTH_M,
    OPENCV_DEFAULT,
    Detect,
    match_truth,
    opencv_method,
)
from robosight.camera import CameraModel
from robosight.checks import as_gray
from robosight.environment import environment, environment_line
from robosight.errors import InputError
from robosight.markers import MarkerDetector, solve_marker_pose
from robosight.tables import finite_percentile, format_cell

# ---- tracking mode --------------------------------------------------------------------------------------


@dataclass
class TrackingBenchReport:
    n_frames: int
    full_ms: list[float]
    tracking_ms: list[float]
    full_detections: int
    tracking_detections: int
    missed: int
    full_frames: int
    roi_frames: int
    environment: dict[str, str]


def run_tracking_bench(n_frames: int = 150, seed: int = 0, full_frame_every: int = 10,
                       progress: Callable[[int, int], None] | None = None) -> TrackingBenchReport:
    """Full-frame detection vs :class:`MarkerTracker` on the same 1280x720 video of 10 moving markers."""
    from robosight.bench.scenes import tracking_scene
    from robosight.markers import MarkerTracker

    scene = tracking_scene(n_frames, seed=seed)
    full = MarkerDetector(scene.dictionary)
    tracker = MarkerTracker(MarkerDetector(scene.dictionary), full_frame_every=full_frame_every)
    full_ms, trk_ms = [], []
    nf = nt = missed = 0
    for i in range(n_frames):
        gray = as_gray(scene.frame(i)[1].image)
        t0 = time.perf_counter()
        a = full(gray, scene.camera)
        t1 = time.perf_counter()
        b = tracker(gray, scene.camera)
        t2 = time.perf_counter()
        full_ms.append(1000 * (t1 - t0))
        trk_ms.append(1000 * (t2 - t1))
        nf += len(a)
        nt += len(b)
        missed += len(set(a.ids.tolist()) - set(b.ids.tolist()))
        if progress:
            progress(i + 1, n_frames)
    env = environment()
    return TrackingBenchReport(n_frames, full_ms, trk_ms, nf, nt, missed, tracker.full_frames, tracker.roi_frames, env)


def format_tracking_report(rep: TrackingBenchReport) -> str:
    f, t = float(np.mean(rep.full_ms)), float(np.mean(rep.tracking_ms))
    fm, tm = float(np.median(rep.full_ms)), float(np.median(rep.tracking_ms))
    return "\n".join([
        f"# Tracking mode: {rep.n_frames} frames 1280x720, 10 markers (6x6_250, 50 mm) at 0.4–1.2 m",
        "",
        "| mode | mean ms/frame | median ms/frame | detections | missed vs full | full-frame searches |",
        "|---|---|---|---|---|---|",
        f"| full frame every frame (baseline) | {f:.1f} | {fm:.1f} | {rep.full_detections} | – | {rep.n_frames} |",
        f"| MarkerTracker | {t:.1f} | {tm:.1f} | {rep.tracking_detections} | {rep.missed} | {rep.full_frames} |",
        "",
        f"Speed-up (mean): {f / t:.2f}x; (median): {fm / tm:.2f}x. ROI-only frames: {rep.roi_frames}.",
        "",
        environment_line(rep.environment),
        "",
    ])


# ---- pose ambiguity of nearly frontal views -------------------------------------------------------------


def run_ambiguity_bench(distances_m: tuple[float, ...] = (0.7, 1.0, 1.5), n_frames: int = 120,
                        seeds: tuple[int, ...] = (0, 1)) -> list[tuple[float, int, int, float, float]]:
    """Share of frames whose rotation is > 10 deg off, single-frame IPPE choice vs
    :class:`AmbiguityResolver`, on nearly frontal sequences. Rows: (distance, seed, frames, single, resolved)."""
    from robosight.bench.scenes import frontal_sequence
    from robosight.markers import AmbiguityResolver

    rows = []
    for dist in distances_m:
        for seed in seeds:
            resolver = AmbiguityResolver()
            single, resolved = [], []
            for i, T, pose in frontal_sequence(dist, n_frames, seed):
                single.append(T.distance_to(pose.T_cam_marker)[1])
                resolved.append(T.distance_to(resolver.update([pose], i)[0].T_cam_marker)[1])
            lim = np.radians(10.0)
            rows.append((dist, seed, len(single), float(np.mean(np.array(single) > lim)),
                         float(np.mean(np.array(resolved) > lim))))
    return rows


def format_ambiguity_report(rows: list[tuple[float, int, int, float, float]]) -> str:
    lines = ["# Pose ambiguity: nearly frontal 5 cm marker (tilt 0–10°), share of frames > 10° off in rotation",
             "", "| distance | seed | frames | single frame (IPPE error ratio) | AmbiguityResolver |", "|---|---|---|---|---|"]
    lines += [f"| {d:.1f} m | {s} | {n} | {100 * a:.1f} % | {100 * b:.1f} % |" for d, s, n, a, b in rows]
    return "\n".join(lines + [""])


# ---- video mode speed on one core -----------------------------------------------------------------------


@dataclass
class VideoSpeedRecord:
    """One method over the video-speed frames: times per frame; per true marker per frame whether it
    was found and its pose's translation error."""

    name: str
    frame_ms: list[float] = field(default_factory=list)
    detected: list[bool] = field(default_factory=list)
    distance_m: list[float] = field(default_factory=list)
    t_err_mm: list[float] = field(default_factory=list)  # NaN where missed
    false_positives: int = 0


@dataclass
class VideoSpeedReport:
    records: dict[str, VideoSpeedRecord]  # video mode first, then OpenCV default, then full frame
    n_frames: int
    counts: tuple[int, ...]
    dictionary: str
    camera: CameraModel
    seed: int
    full_frames: int  # full-frame searches of the trackers
    roi_frames: int
    environment: dict[str, str]


VIDEO_MODE = "robosight video mode (MarkerTracker)"
FULL_FRAME = "robosight full frame"


def run_video_speed_bench(
    n_frames: int = 200,
    seed: int = 0,
    dictionary: str = "apriltag_36h11",
    counts: tuple[int, ...] = (1, 2, 3, 4, 5),
    progress: Callable[[int, int], None] | None = None,
) -> VideoSpeedReport:
    """Per-frame time and accuracy of video mode (``MarkerTracker(MarkerDetector(dictionary))`` called as
    ``tracker(gray, camera)``), OpenCV's default ``ArucoDetector`` on the full frame and robosight's
    full-frame :class:`MarkerDetector`, on :func:`~robosight.bench.scenes.video_speed_scenes` (640x480,
    one sequence per entry of ``counts`` markers, ``n_frames`` in all).

    Every frame is rendered before timing starts. OpenCV runs on one thread (``cv2.setNumThreads(1)``,
    restored afterwards); the methods' order rotates from frame to frame. Translation errors: pose from
    :func:`solve_marker_pose` on each method's corners against the true ``T_cam_target``.
    """
    from robosight.bench.scenes import video_speed_scenes
    from robosight.markers import MarkerTracker

    scenes = video_speed_scenes(n_frames, seed, dictionary, counts)
    camera = scenes[0].camera
    frames: list[tuple[int, NDArray[np.uint8], list[Any]]] = []  # (sequence, grey image, true markers)
    for s, scene in enumerate(scenes):
        for i in range(scene.n_frames):
            res = scene.frame(i)[1]
            frames.append((s, as_gray(res.image),
                           [t for t in res.truth if t.marker_id is not None]))
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        env = environment()
        trackers = [MarkerTracker(MarkerDetector(dictionary)) for _ in scenes]
        full = MarkerDetector(dictionary)
        opencv = opencv_method(dictionary, cv2.aruco.CORNER_REFINE_NONE)
        # Warm-up, untimed: the camera's undistortion tables (built once per camera, ~0.1 s) and
        # OpenCV's first-call allocations belong to start-up, not to the per-frame cost.
        MarkerDetector(dictionary)(frames[0][1], camera)
        opencv(frames[0][1])
        state = {"seq": 0}

        def video(gray):
            d = trackers[state["seq"]](gray, camera)
            return d.ids, d.corners

        def full_frame(gray):
            d = full(gray, camera)
            return d.ids, d.corners

        methods: dict[str, Detect] = {VIDEO_MODE: video, OPENCV_DEFAULT: opencv, FULL_FRAME: full_frame}
        records = {name: VideoSpeedRecord(name) for name in methods}
        names = list(methods)
        for k, (s, gray, truth) in enumerate(frames):
            state["seq"] = s
            shift = k % len(names)
            for name in names[shift:] + names[:shift]:
                t0 = time.perf_counter()
                ids, corners = methods[name](gray)
                records[name].frame_ms.append(1000 * (time.perf_counter() - t0))
                _score_video(records[name], ids, corners, truth, camera)
            if progress:
                progress(k + 1, len(frames))
    finally:
        cv2.setNumThreads(threads)
    return VideoSpeedReport(records, len(frames), tuple(counts), dictionary, camera, seed,
                            sum(t.full_frames for t in trackers), sum(t.roi_frames for t in trackers), env)


def _score_video(rec: VideoSpeedRecord, ids, corners, truth: Sequence, camera: CameraModel) -> None:
    corners = np.asarray(corners, float).reshape(-1, 4, 2)
    got, unmatched = match_truth(ids, corners, truth)
    rec.false_positives += unmatched
    for j, t in enumerate(truth):
        rec.distance_m.append(t.distance_m)
        rec.detected.append(j in got)
        err = float("nan")
        if j in got:
            try:
                pose = solve_marker_pose(corners[got[j]], MARKER_LENGTH_M, camera)
                err = 1000 * t.T_cam_target.distance_to(pose.T_cam_marker)[0]
            except InputError:  # a degenerate quad has no pose: found, but no error to report
                pass
        rec.t_err_mm.append(err)


def format_video_speed_report(rep: VideoSpeedReport) -> str:
    """The video-speed bench as a Markdown table, with the issue's goal stated above it."""
    base_ms = float(np.median(rep.records[OPENCV_DEFAULT].frame_ms))
    counts = ", ".join(str(c) for c in rep.counts)
    lines = [
        f"# Video mode speed: {rep.n_frames} frames {rep.camera.width}x{rep.camera.height} (f {rep.camera.fx:g} px), "
        f"sequences of {counts} moving markers ({rep.dictionary}, 50 mm) at 0.7–1.3 m, tilt 0–45°, "
        f"noise 2.5 DN, blur 0.4–1.0 px, OpenCV on 1 thread, seed {rep.seed}",
        "",
        "Goal (issue 11): video mode ≥ 500 frames/s (≤ 2 ms/frame) on one core with ≤ 1 mm median error at 1 m.",
        "",
        "| method | median ms/frame | mean ms/frame | frames/s | ms ratio | detected | false pos. | "
        "t median / p90 mm, 0.9–1.1 m | t median / p90 mm, all |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, rec in rep.records.items():
        ms = np.asarray(rec.frame_ms, float)
        t = np.asarray(rec.t_err_mm, float)
        dist = np.asarray(rec.distance_m, float)
        near = (dist >= 0.9) & (dist <= 1.1)
        med, mean = float(np.median(ms)), float(ms.mean())
        det = f"{100 * np.mean(rec.detected):.1f} %" if rec.detected else "–"
        lines.append(
            f"| {name} | {med:.2f} | {mean:.2f} | {1000 / mean:.0f} | {med / base_ms:.2f} | {det} | "
            f"{rec.false_positives} | {format_cell(finite_percentile(t[near], 50), 2)} / "
            f"{format_cell(finite_percentile(t[near], 90), 2)} | "
            f"{format_cell(finite_percentile(t, 50), 2)} / {format_cell(finite_percentile(t, 90), 2)} |"
        )
    lines += ["", f"frames/s = 1000 / mean ms; ms ratio: median ms / OpenCV default's. Detection only (frames "
              f"rendered beforehand). Video mode searched the full frame {rep.full_frames} times and only "
              f"predicted boxes {rep.roi_frames} times.",
              "", environment_line(rep.environment), ""]
    return "\n".join(lines)
