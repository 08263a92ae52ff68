"""``robosight bench markers``: corner and pose accuracy, detection rate and speed of marker detectors
on the same fixed-seed renders, robosight against OpenCV (and AprilTag 3 when installed).

Every method's corners go through the same pose solver (:func:`solve_marker_pose`, IPPE), so the table
compares detectors, not solvers. Times are per 640x480 frame, detection (and refinement) only.

Detections are matched to the truth by location (:func:`match_by_location`), so scenes may hold several
markers with one id. Further tables, each measured in its own run against OpenCV's default detector: a
crowd of small markers with repeated ids (:func:`run_crowd_bench`), video-mode speed on one core
(:func:`run_video_speed_bench`) and the ids found in real photographs (:func:`run_real_photo_bench`).
"""

from __future__ import annotations

import os
import tempfile
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.bench.scenes import bench_camera, marker_views
from robosight.camera import CameraModel
from robosight.environment import environment
from robosight.errors import InputError
from robosight.markers import MarkerDetector, get_dictionary, solve_marker_pose

Detect = Callable[[NDArray[Any]], tuple[NDArray, NDArray]]  # grey -> (ids (N,), corners (N,4,2))

DISTANCE_BINS = ((0.3, 0.7), (0.7, 1.3), (1.3, 2.0))
TILT_BINS = ((0.0, 30.0), (30.0, 50.0), (50.0, 70.0))
#: Motion-blur streak lengths (px) of the "By motion blur" table; 0 = sharp views.
BLUR_BINS = ((3.0, 5.0), (5.0, 7.0), (7.0, 9.0))
MARKER_LENGTH_M = 0.05
#: A detection matches a true marker of its id when every corner is within this many pixels.
MATCH_MAX_PX = 10.0
#: Issue 11's goals for robosight at 0.7-1.3 m, all frames including motion blur.
GOAL_T_MEDIAN_MM = 0.8
GOAL_T_P90_MM = 5.0
GOAL_BLUR_RMSE_PX = 0.25


@dataclass
class MethodRecord:
    name: str
    distance_m: list[float] = field(default_factory=list)
    tilt_deg: list[float] = field(default_factory=list)
    detected: list[bool] = field(default_factory=list)
    radial_px: list[float] = field(default_factory=list)  # mean signed radial corner offset per detection
    corner_sq_px: list[float] = field(default_factory=list)  # mean squared corner error per detection
    t_err_mm: list[float] = field(default_factory=list)
    r_err_deg: list[float] = field(default_factory=list)
    motion_blur_px: list[float] = field(default_factory=list)  # streak length of the view (0 = sharp)
    frame_ms: list[float] = field(default_factory=list)
    false_positives: int = 0

    def arrays(self) -> dict[str, NDArray]:
        """Per true marker (one row each, detected or not): the lists above as float arrays."""
        return {k: np.asarray(getattr(self, k), float) for k in
                ("distance_m", "tilt_deg", "detected", "radial_px", "corner_sq_px", "t_err_mm", "r_err_deg",
                 "motion_blur_px")}


def _opencv(dictionary: str, refinement: int) -> Detect:
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = refinement
    det = cv2.aruco.ArucoDetector(get_dictionary(dictionary), params)

    def run(gray):
        corners, ids, _ = det.detectMarkers(gray)
        if ids is None or len(ids) == 0:
            return np.zeros(0, int), np.zeros((0, 4, 2))
        return ids.ravel(), np.stack([c.reshape(4, 2) for c in corners]).astype(float)

    return run


def _robosight(dictionary: str, camera: CameraModel) -> Detect:
    det = MarkerDetector(dictionary)

    def run(gray):
        d = det(gray, camera)
        return d.ids, d.corners

    return run


@dataclass(frozen=True)
class ChildProcessMethod:
    """A baseline run in its own process over all views at once (AprilTag 3 here): pupil-apriltags
    1.0.4 corrupted the heap now and then on these renders (seen as segfaults at interpreter exit), so it
    must not share the benchmark's process. ``shift_px`` is added to its corners afterwards."""

    family: str
    shift_px: float = 0.0


def _apriltag_child(grays: list[NDArray[np.uint8]], family: str) -> list[tuple[list[int], list[NDArray], float]]:
    """Runs in a child process: AprilTag 3 (decimate 1, 1 thread) on every view; corners reordered from
    its counter-clockwise-from-bottom-left order to OpenCV's TL, TR, BR, BL."""
    import pupil_apriltags

    det = pupil_apriltags.Detector(families=family, quad_decimate=1.0, nthreads=1, refine_edges=True)
    out = []
    for gray in grays:
        t0 = time.perf_counter()
        found = det.detect(gray)
        ms = 1000 * (time.perf_counter() - t0)
        out.append(([int(f.tag_id) for f in found], [np.asarray(f.corners)[[1, 0, 3, 2]] for f in found], ms))
    return out


def _apriltag3(dictionary: str, shift_px: float = 0.0) -> ChildProcessMethod | None:
    """AprilTag 3 (pupil-apriltags) for an ``apriltag_*`` dictionary when installed, else None. Its
    corners carry (0, 0) at the top-left pixel's corner; ``shift_px=-0.5`` moves them to the pixel-centre
    convention."""
    if not dictionary.startswith("apriltag_"):
        return None
    import importlib.util

    if importlib.util.find_spec("pupil_apriltags") is None:  # not imported here: see ChildProcessMethod
        return None
    return ChildProcessMethod("tag" + dictionary.split("_", 1)[1], shift_px)


def default_methods(dictionary: str, camera: CameraModel) -> dict[str, Detect | ChildProcessMethod]:
    methods: dict[str, Detect | ChildProcessMethod] = {
        "robosight (edges)": _robosight(dictionary, camera),
        "OpenCV default": _opencv(dictionary, cv2.aruco.CORNER_REFINE_NONE),
        "OpenCV SUBPIX": _opencv(dictionary, cv2.aruco.CORNER_REFINE_SUBPIX),
        "OpenCV APRILTAG": _opencv(dictionary, cv2.aruco.CORNER_REFINE_APRILTAG),
    }
    at = _apriltag3(dictionary)
    if at is not None:
        methods["AprilTag 3"] = at
        methods["AprilTag 3, -0.5 px"] = ChildProcessMethod(at.family, -0.5)
    return methods


@dataclass
class MarkerBenchReport:
    records: dict[str, MethodRecord]
    n_views: int
    markers_per_view: int
    dictionary: str
    camera: CameraModel
    seed: int
    environment: dict[str, str]
    motion_blur_share: float = 0.0


def run_marker_bench(
    n_views: int = 120,
    seed: int = 0,
    dictionary: str = "apriltag_36h11",
    methods: dict[str, Detect | ChildProcessMethod] | None = None,
    progress: Callable[[int, int], None] | None = None,
    only: list[str] | None = None,
    motion_blur_share: float = 1 / 3,
) -> MarkerBenchReport:
    """Run the benchmark. ``only``: method names to keep (prefix match, case-insensitive, e.g.
    ``["robosight", "opencv default"]``); the first method is the reference of the ratios.
    ``motion_blur_share``: share of the views rendered with a 3-9 px motion-blur streak (see
    :func:`~robosight.bench.scenes.marker_views`)."""
    camera = bench_camera()
    methods = methods or default_methods(dictionary, camera)
    if only:
        keys = [o.strip().lower() for o in only]
        methods = {k: v for k, v in methods.items() if any(k.lower().startswith(o) for o in keys)}
        if not methods:
            raise InputError(f"no benchmark method matches {only}")
    records = {name: MethodRecord(name) for name in methods}
    local = {k: v for k, v in methods.items() if not isinstance(v, ChildProcessMethod)}
    child = {k: v for k, v in methods.items() if isinstance(v, ChildProcessMethod)}
    grays, truths = [], []
    views = marker_views(camera, dictionary, n_views, seed, motion_blur_share=motion_blur_share)
    for k, view in enumerate(views):
        gray = cv2.cvtColor(view.image, cv2.COLOR_BGR2GRAY)
        truth = [t for t in view.truth if t.marker_id is not None]
        blur = view.motion_blur_px
        if child:
            grays.append(gray)
            truths.append((truth, blur))
        names = list(local)
        shift = k % len(names)  # rotate the order each view: no method always runs first (cold caches)
        for name in names[shift:] + names[:shift]:
            detect = local[name]
            t0 = time.perf_counter()
            ids, corners = detect(gray)
            records[name].frame_ms.append(1000 * (time.perf_counter() - t0))
            score_detections(records[name], ids, corners, truth, camera, blur)
        if progress:
            progress(k + 1, n_views)
    notes = _run_child_methods(child, grays, truths, records, camera)
    env = environment(("pupil-apriltags",))
    env.setdefault("pupil-apriltags", "not installed (pip install 'robosight[apriltag]')")
    if notes:
        env["note"] = "; ".join(notes)
    return MarkerBenchReport(records, n_views, 3, dictionary, camera, seed, env, motion_blur_share)


def _run_child_methods(child: dict[str, ChildProcessMethod], grays, truths, records, camera) -> list[str]:
    """Run each family once in a spawned process and score every method of it; a crash drops them."""
    import concurrent.futures
    import multiprocessing

    notes: list[str] = []
    for family in sorted({m.family for m in child.values()}):
        names = [n for n, m in child.items() if m.family == family]
        try:
            with concurrent.futures.ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as ex:
                results = ex.submit(_apriltag_child, grays, family).result()
        except Exception as exc:  # BrokenProcessPool when the library crashes its process
            notes.append(f"AprilTag 3 ({family}) failed in its process: {type(exc).__name__}")
            for n in names:
                records.pop(n, None)
            continue
        for n in names:
            shift = child[n].shift_px
            for (ids, corners, ms), (truth, blur) in zip(results, truths):
                records[n].frame_ms.append(ms)
                quads = np.stack(corners) + shift if corners else np.zeros((0, 4, 2))
                score_detections(records[n], np.asarray(ids, int), quads, truth, camera, blur)
    return notes


def match_by_location(
    ids: NDArray, corners: NDArray, truth_ids: NDArray, truth_corners: NDArray, max_px: float = MATCH_MAX_PX
) -> NDArray[np.intp]:
    """Pairs ``(truth_index, detection_index)`` of detections matched to true markers, (M, 2).

    A detection (``ids`` (N,), ``corners`` (N, 4, 2) pixels) can match a true marker (``truth_ids`` (T,),
    ``truth_corners`` (T, 4, 2)) of the same id whose corners are all within ``max_px`` of its own (same
    corner order); pairs are taken greedily from the closest (smallest largest-corner distance), each truth
    and each detection at most once. Detections left over are false positives (a wrong id, or the right id
    in the wrong place), truths left over are misses.
    """
    ids = np.asarray(ids, np.int64).reshape(-1)
    truth_ids = np.asarray(truth_ids, np.int64).reshape(-1)
    if not len(ids) or not len(truth_ids):
        return np.zeros((0, 2), np.intp)
    c = np.asarray(corners, float).reshape(-1, 4, 2)
    k = np.asarray(truth_corners, float).reshape(-1, 4, 2)
    cost = np.linalg.norm(k[:, None] - c[None], axis=3).max(axis=2)  # (T, N) px
    cost[(truth_ids[:, None] != ids[None]) | ~(cost <= max_px)] = np.inf
    ti, di = np.nonzero(np.isfinite(cost))
    order = np.argsort(cost[ti, di], kind="stable")
    used_t, used_d, pairs = set(), set(), []
    for t, d in zip(ti[order].tolist(), di[order].tolist()):  # candidate pairs, not pixels: few
        if t not in used_t and d not in used_d:
            used_t.add(t)
            used_d.add(d)
            pairs.append((t, d))
    return np.array(pairs, np.intp).reshape(-1, 2)


def score_detections(rec: MethodRecord, ids, corners, truth: Sequence, camera: CameraModel,
                     motion_blur_px: float = 0.0) -> None:
    """Append one row per true marker of ``truth`` (:class:`TargetTruth` list) to ``rec``: detected or
    not, and for a detection its corner errors and pose errors; count unmatched detections as false
    positives."""
    ids = np.asarray(ids).reshape(-1)
    corners = np.asarray(corners, float).reshape(-1, 4, 2)
    truth = list(truth)
    pairs = match_by_location(ids, corners, np.array([t.marker_id for t in truth], np.int64),
                              np.array([t.keypoints_px for t in truth]).reshape(-1, 4, 2))
    rec.false_positives += len(ids) - len(pairs)
    got = dict(pairs.tolist())
    for j, t in enumerate(truth):
        rec.distance_m.append(t.distance_m)
        rec.tilt_deg.append(float(np.degrees(t.tilt_rad)))
        rec.motion_blur_px.append(float(motion_blur_px))
        c = corners[got[j]] if j in got else None
        rec.detected.append(c is not None)
        if c is None:
            for lst in (rec.radial_px, rec.corner_sq_px, rec.t_err_mm, rec.r_err_deg):
                lst.append(np.nan)
            continue
        k = t.keypoints_px
        out = k - k.mean(axis=0)
        out /= np.linalg.norm(out, axis=1, keepdims=True)
        rec.radial_px.append(float(((c - k) * out).sum(axis=1).mean()))
        rec.corner_sq_px.append(float((np.linalg.norm(c - k, axis=1) ** 2).mean()))
        pose = solve_marker_pose(c, MARKER_LENGTH_M, camera)
        dt, da = t.T_cam_target.distance_to(pose.T_cam_marker)
        rec.t_err_mm.append(1000 * dt)
        rec.r_err_deg.append(float(np.degrees(da)))


def _f(x: float, d: int = 1, signed: bool = False) -> str:
    return "–" if not np.isfinite(x) else f"{x:{'+' if signed else ''}.{d}f}"


def _nanmean(a: NDArray) -> float:
    a = np.asarray(a, float)
    a = a[np.isfinite(a)]
    return float(a.mean()) if len(a) else float("nan")


def _pct(a: NDArray, q: float) -> float:
    a = a[np.isfinite(a)]
    return float(np.percentile(a, q)) if len(a) else float("nan")


def _bin_mask(values: NDArray, lo: float, hi: float, last: bool) -> NDArray[np.bool_]:
    """``lo <= values < hi`` (``<= hi`` for the last bin of a table)."""
    return (values >= lo) & (values < hi + (1e-9 if last else 0))


def _goal(value: float, limit: float) -> str:
    """``value`` against an upper ``limit``: the figure and whether it meets the goal."""
    if not np.isfinite(value):
        return "–"
    return f"{value:.2f} {'✓' if value <= limit else '✗'}"


def format_report(rep: MarkerBenchReport) -> str:
    """The benchmark as Markdown tables (summary, goals, by distance, by tilt, by motion blur), with
    ratios to the first method (robosight)."""
    ours = rep.records[next(iter(rep.records))]
    ours_ms = float(np.median(ours.frame_ms))
    ours_t = _pct(ours.arrays()["t_err_mm"], 50)
    share = rep.motion_blur_share
    blur_text = (f", motion blur {BLUR_BINS[0][0]:g}–{BLUR_BINS[-1][1]:g} px on {100 * share:.0f} % of the views"
                 if share > 0 else "")
    lines = [
        f"# Marker benchmark: {rep.n_views} renders x {rep.markers_per_view} markers ({rep.dictionary}, 50 mm), "
        f"{rep.camera.width}x{rep.camera.height}, f {rep.camera.fx:g} px, lens distortion, 0.3–2 m, tilt 0–70°, "
        f"noise 2–3 DN, blur 0.4–1.0 px{blur_text}, seed {rep.seed}",
        "",
        "All views, sharp and motion-blurred. Corner bias: mean signed radial corner offset (+ = outward).",
        "",
        "| method | detected | false pos. | t median mm | t p90 mm | corner bias px | corner RMSE px | >10° | ms/frame | ms ratio | t-median ratio |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, rec in rep.records.items():
        a = rec.arrays()
        ms = float(np.median(rec.frame_ms))
        tmed = _pct(a["t_err_mm"], 50)
        lines.append(
            f"| {name} | {100 * a['detected'].mean():.1f} % | {rec.false_positives} | {_f(tmed, 2)} | "
            f"{_f(_pct(a['t_err_mm'], 90))} | {_nanmean(a['radial_px']):+.3f} | "
            f"{np.sqrt(_nanmean(a['corner_sq_px'])):.3f} | {int(np.nansum(a['r_err_deg'] > 10))} | {ms:.1f} | "
            f"{ms / ours_ms:.2f} | {tmed / ours_t:.2f} |"
        )
    lo, hi = DISTANCE_BINS[1]
    lines += ["", f"Goals (issue 11, for robosight): at {lo:g}–{hi:g} m over all views including motion blur, "
              f"t median ≤ {GOAL_T_MEDIAN_MM:g} mm and t p90 ≤ {GOAL_T_P90_MM:g} mm; corner RMSE over the "
              f"motion-blurred views ≤ {GOAL_BLUR_RMSE_PX:g} px. Medians are over detected markers.", "",
              f"| method | detected {lo:g}–{hi:g} m | t median mm {lo:g}–{hi:g} m | t p90 mm {lo:g}–{hi:g} m | "
              "detected, blurred | corner RMSE px, blurred |", "|---|---|---|---|---|---|"]
    for name, rec in rep.records.items():
        a = rec.arrays()
        m = _bin_mask(a["distance_m"], lo, hi, False)
        b = a["motion_blur_px"] > 0
        rate = f"{100 * a['detected'][m].mean():.1f} %" if m.any() else "–"
        brate = f"{100 * a['detected'][b].mean():.1f} %" if b.any() else "–"
        lines.append(f"| {name} | {rate} | {_goal(_pct(a['t_err_mm'][m], 50), GOAL_T_MEDIAN_MM)} | "
                     f"{_goal(_pct(a['t_err_mm'][m], 90), GOAL_T_P90_MM)} | {brate} | "
                     f"{_goal(np.sqrt(_nanmean(a['corner_sq_px'][b])), GOAL_BLUR_RMSE_PX)} |")
    for title, key, bins, unit in (("distance", "distance_m", DISTANCE_BINS, "m"), ("tilt", "tilt_deg", TILT_BINS, "°")):
        head = " | ".join(f"{lo:g}–{hi:g} {unit}" for lo, hi in bins)
        lines += ["", f"By {title}: detection rate · t median / p90 mm · corner RMSE px", "",
                  f"| method | {head} |", "|---|" + "---|" * len(bins)]
        for name, rec in rep.records.items():
            a = rec.arrays()
            cells = []
            for lo, hi in bins:
                m = _bin_mask(a[key], lo, hi, hi == bins[-1][1])
                if not m.any():
                    cells.append("–")
                    continue
                cells.append(
                    f"{100 * a['detected'][m].mean():.1f} % · {_f(_pct(a['t_err_mm'][m], 50), 2)} / "
                    f"{_f(_pct(a['t_err_mm'][m], 90))} · {_f(np.sqrt(_nanmean(a['corner_sq_px'][m])), 3)}"
                )
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
    head = " | ".join(["sharp"] + [f"{lo:g}–{hi:g} px" for lo, hi in BLUR_BINS])
    lines += ["", "By motion blur (streak length): detection rate · t median / p90 mm · corner bias px · "
              "corner RMSE px", "", f"| method | {head} |", "|---|" + "---|" * (len(BLUR_BINS) + 1)]
    for name, rec in rep.records.items():
        a = rec.arrays()
        masks = [a["motion_blur_px"] == 0] + [
            _bin_mask(a["motion_blur_px"], lo, hi, hi == BLUR_BINS[-1][1]) for lo, hi in BLUR_BINS]
        cells = []
        for m in masks:
            if not m.any():
                cells.append("–")
                continue
            cells.append(
                f"{100 * a['detected'][m].mean():.1f} % · {_f(_pct(a['t_err_mm'][m], 50), 2)} / "
                f"{_f(_pct(a['t_err_mm'][m], 90))} · {_f(_nanmean(a['radial_px'][m]), 3, signed=True)} · "
                f"{_f(np.sqrt(_nanmean(a['corner_sq_px'][m])), 3)}"
            )
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += ["", "Ratios are method / robosight (below 1: the method is faster or more accurate). "
              "Pose for every method: robosight's IPPE on that method's corners. Detections match true "
              f"markers by id and location (every corner within {MATCH_MAX_PX:g} px).",
              "", "- " + ", ".join(f"{k} {v}" for k, v in rep.environment.items()), ""]
    return "\n".join(lines)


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
        gray = cv2.cvtColor(scene.frame(i)[1].image, cv2.COLOR_BGR2GRAY)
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
        "- " + ", ".join(f"{k} {v}" for k, v in rep.environment.items()),
        "",
    ])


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


# ---- crowd of small markers with repeated ids ---------------------------------------------------------

#: The baseline of the crowd, video-speed and real-photo tables: OpenCV's ArucoDetector, default parameters.
OPENCV_DEFAULT = "OpenCV default"


@dataclass
class CrowdRecord:
    """One method over the crowd views: per view, which true markers it found (matched by location)."""

    name: str
    found: list[NDArray[np.bool_]] = field(default_factory=list)  # per view, (T,) one per true marker
    false_positives: int = 0
    frame_ms: list[float] = field(default_factory=list)


@dataclass
class CrowdBenchReport:
    records: dict[str, CrowdRecord]  # robosight first, then OpenCV default
    n_views: int
    n_markers: int  # true markers over all views
    distinct_ids: int
    side_range_px: tuple[float, float]
    max_tilt_deg: float
    dictionary: str
    camera: CameraModel
    seed: int
    environment: dict[str, str]


def _timed_matches(detect: Detect, gray: NDArray, truth: Sequence) -> tuple[float, NDArray[np.bool_], int]:
    """Run ``detect`` on ``gray``: (ms, which true markers it found, false positives)."""
    t0 = time.perf_counter()
    ids, corners = detect(gray)
    ms = 1000 * (time.perf_counter() - t0)
    pairs = match_by_location(ids, corners, np.array([t.marker_id for t in truth], np.int64),
                              np.array([t.keypoints_px for t in truth]).reshape(-1, 4, 2))
    found = np.zeros(len(truth), bool)
    found[pairs[:, 0]] = True
    return ms, found, len(np.asarray(ids).reshape(-1)) - len(pairs)


def run_crowd_bench(
    n_views: int = 20,
    seed: int = 0,
    dictionary: str = "apriltag_36h11",
    n_markers: int = 36,
    distinct_ids: int = 12,
    progress: Callable[[int, int], None] | None = None,
) -> CrowdBenchReport:
    """robosight's :class:`MarkerDetector` vs OpenCV's default ``ArucoDetector`` (adaptive windows 3-23
    step 10, no corner refinement) on :func:`~robosight.bench.scenes.crowd_views`: 1280x720 renders of
    ~``n_markers`` small markers (sides 15-40 px) with ids repeated, tilted, under uneven light.

    The views are rendered first; each view is then given to both detectors, in alternating order.
    """
    from robosight.bench.scenes import crowd_camera, crowd_views

    camera = crowd_camera()
    methods: dict[str, Detect] = {"robosight": _robosight(dictionary, camera),
                                  OPENCV_DEFAULT: _opencv(dictionary, cv2.aruco.CORNER_REFINE_NONE)}
    side_range, max_tilt = (15.0, 40.0), 60.0
    views = []
    for view in crowd_views(n_views, seed, dictionary, camera, n_markers=n_markers, distinct_ids=distinct_ids,
                            side_range_px=side_range, max_tilt_deg=max_tilt):
        views.append((cv2.cvtColor(view.image, cv2.COLOR_BGR2GRAY), [t for t in view.truth if t.marker_id is not None]))
    records = {name: CrowdRecord(name) for name in methods}
    names = list(methods)
    for k, (gray, truth) in enumerate(views):
        for name in names[k % 2:] + names[: k % 2]:
            ms, found, fp = _timed_matches(methods[name], gray, truth)
            rec = records[name]
            rec.frame_ms.append(ms)
            rec.found.append(found)
            rec.false_positives += fp
        if progress:
            progress(k + 1, n_views)
    total = sum(len(t) for _, t in views)
    return CrowdBenchReport(records, n_views, total, distinct_ids, side_range, max_tilt, dictionary, camera, seed,
                            environment())


def format_crowd_report(rep: CrowdBenchReport) -> str:
    """The crowd bench as a Markdown table: recall, false positives, misses vs OpenCV, speed."""
    base = rep.records[OPENCV_DEFAULT]
    base_found = np.concatenate(base.found) if base.found else np.zeros(0, bool)
    base_ms = float(np.median(base.frame_ms)) if base.frame_ms else float("nan")
    lo, hi = rep.side_range_px
    lines = [
        f"# Crowd: {rep.n_views} renders {rep.camera.width}x{rep.camera.height} (f {rep.camera.fx:g} px), "
        f"{rep.n_markers} markers in all (~{rep.n_markers / max(rep.n_views, 1):.0f} a view, {rep.dictionary}, "
        f"sides {lo:g}–{hi:g} px, tilt 0–{rep.max_tilt_deg:g}°, ids drawn from {rep.distinct_ids} so repeated "
        f"within a view), strong light ramp and vignette, noise 2–4 DN, blur 0.5–0.9 px, seed {rep.seed}",
        "",
        "| method | recall | found / markers | false pos. | missed vs OpenCV | found, OpenCV missed | "
        "ms/frame | ms ratio |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, rec in rep.records.items():
        found = np.concatenate(rec.found) if rec.found else np.zeros(0, bool)
        ms = float(np.median(rec.frame_ms)) if rec.frame_ms else float("nan")
        recall = 100 * found.mean() if len(found) else float("nan")
        vs = ("–", "–") if name == OPENCV_DEFAULT else (str(int((base_found & ~found).sum())),
                                                      str(int((found & ~base_found).sum())))
        lines.append(f"| {name} | {_f(recall)} % | {int(found.sum())} / {len(found)} | {rec.false_positives} | "
                     f"{vs[0]} | {vs[1]} | {_f(ms)} | {_f(ms / base_ms, 2)} |")
    lines += ["", "A detection counts when its id is right and every corner is within "
              f"{MATCH_MAX_PX:g} px of a true marker's (each true marker matched once). ms: median per frame; "
              "ratio: method / OpenCV default, both timed on the same views in alternating order.",
              "", "- " + ", ".join(f"{k} {v}" for k, v in rep.environment.items()), ""]
    return "\n".join(lines)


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
    frames = []  # (sequence, grey image, true markers)
    for s, scene in enumerate(scenes):
        for i in range(scene.n_frames):
            res = scene.frame(i)[1]
            frames.append((s, cv2.cvtColor(res.image, cv2.COLOR_BGR2GRAY),
                           [t for t in res.truth if t.marker_id is not None]))
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        env = environment()
        trackers = [MarkerTracker(MarkerDetector(dictionary)) for _ in scenes]
        full = MarkerDetector(dictionary)
        opencv = _opencv(dictionary, cv2.aruco.CORNER_REFINE_NONE)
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
    pairs = match_by_location(ids, corners, np.array([t.marker_id for t in truth], np.int64),
                              np.array([t.keypoints_px for t in truth]).reshape(-1, 4, 2))
    rec.false_positives += len(corners) - len(pairs)
    got = dict(pairs.tolist())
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
            f"{rec.false_positives} | {_f(_pct(t[near], 50), 2)} / {_f(_pct(t[near], 90), 2)} | "
            f"{_f(_pct(t, 50), 2)} / {_f(_pct(t, 90), 2)} |"
        )
    lines += ["", f"frames/s = 1000 / mean ms; ms ratio: median ms / OpenCV default's. Detection only (frames "
              f"rendered beforehand). Video mode searched the full frame {rep.full_frames} times and only "
              f"predicted boxes {rep.roi_frames} times.",
              "", "- " + ", ".join(f"{k} {v}" for k, v in rep.environment.items()), ""]
    return "\n".join(lines)


# ---- real photographs ------------------------------------------------------------------------------------

#: OpenCV's ArUco tutorial photographs (all DICT_6X6_250). gboriginal.png is left out: its markers are a
#: custom dictionary (see tests/markers/test_real_images.py).
REAL_PHOTOS = ("singlemarkersoriginal.jpg", "choriginal.jpg", "chocclusion_original.jpg",
               "img_00.jpg", "img_01.jpg", "img_02.jpg", "img_03.jpg")


@dataclass(frozen=True)
class RealPhotoRow:
    name: str
    size: tuple[int, int]  # (width, height) px
    ids: tuple[int, ...]  # robosight, sorted, with multiplicity
    opencv_ids: tuple[int, ...]
    ms: float  # median over the repeats
    opencv_ms: float


@dataclass
class RealPhotoReport:
    folder: Path
    dictionary: str
    rows: list[RealPhotoRow]
    skipped: list[str]  # "name (why)"
    environment: dict[str, str]


def run_real_photo_bench(folder: str | Path, dictionary: str = "6x6_250", names: Sequence[str] = REAL_PHOTOS,
                         repeats: int = 3) -> RealPhotoReport:
    """The ids robosight's :class:`MarkerDetector` and OpenCV's default ``ArucoDetector`` find in the
    photographs ``names`` of ``folder`` (no ground truth: the table compares the two), and each one's
    median time over ``repeats`` runs (alternating order). Images that are absent or unreadable are listed
    as skipped. Raises :class:`InputError` when ``folder`` is not a folder."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"real-photo folder {folder} does not exist or is not a folder")
    ours = MarkerDetector(dictionary)
    opencv = _opencv(dictionary, cv2.aruco.CORNER_REFINE_NONE)
    rows, skipped = [], []
    for name in names:
        path = folder / name
        gray = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE) if path.is_file() else None
        if gray is None:
            skipped.append(f"{name} ({'absent' if not path.is_file() else 'unreadable'})")
            continue
        times: dict[str, list[float]] = {"ours": [], "opencv": []}
        found: dict[str, NDArray] = {}
        for r in range(max(1, repeats)):
            for key in (("ours", "opencv") if r % 2 == 0 else ("opencv", "ours")):
                t0 = time.perf_counter()
                ids = ours(gray).ids if key == "ours" else opencv(gray)[0]
                times[key].append(1000 * (time.perf_counter() - t0))
                found[key] = np.asarray(ids).reshape(-1)
        rows.append(RealPhotoRow(name, (gray.shape[1], gray.shape[0]), tuple(sorted(int(i) for i in found["ours"])),
                                 tuple(sorted(int(i) for i in found["opencv"])), float(np.median(times["ours"])),
                                 float(np.median(times["opencv"]))))
    return RealPhotoReport(folder, dictionary, rows, skipped, environment())


def _ids_text(ids: Sequence[int] | Counter) -> str:
    if isinstance(ids, Counter):
        ids = sorted(ids.elements())
    return ", ".join(str(i) for i in ids) if len(ids) else "–"


def format_real_photo_report(rep: RealPhotoReport) -> str:
    """The real-photo bench as a Markdown table: ids per detector, the differences, time per image."""
    lines = [
        f"# Real photos: OpenCV's ArUco tutorial images in {rep.folder} ({rep.dictionary}); ids with multiplicity",
        "",
        "| image | size | robosight ids | OpenCV default ids | missed vs OpenCV | extra vs OpenCV | "
        "robosight ms | OpenCV ms | ms ratio |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    missed_all = extra_all = 0
    for r in rep.rows:
        ours, base = Counter(r.ids), Counter(r.opencv_ids)
        missed, extra = base - ours, ours - base
        missed_all += sum(missed.values())
        extra_all += sum(extra.values())
        lines.append(f"| {r.name} | {r.size[0]}x{r.size[1]} | {_ids_text(r.ids)} | {_ids_text(r.opencv_ids)} | "
                     f"{_ids_text(missed)} | {_ids_text(extra)} | {r.ms:.1f} | {r.opencv_ms:.1f} | "
                     f"{r.ms / r.opencv_ms:.2f} |")
    if rep.rows:
        ms = sum(r.ms for r in rep.rows)
        base_ms = sum(r.opencv_ms for r in rep.rows)
        lines.append(f"| all {len(rep.rows)} | | {sum(len(r.ids) for r in rep.rows)} | "
                     f"{sum(len(r.opencv_ids) for r in rep.rows)} | {missed_all} | {extra_all} | {ms:.1f} | "
                     f"{base_ms:.1f} | {ms / base_ms:.2f} |")
    lines += ["", "No ground truth: \"missed\" are ids OpenCV's default detector found and robosight did not, "
              "\"extra\" the reverse (a real marker OpenCV missed, or a false positive). ms: median of repeated "
              "runs; ratio robosight / OpenCV."]
    if rep.skipped:
        lines += ["", "Skipped: " + ", ".join(rep.skipped) + "."]
    lines += ["", "- " + ", ".join(f"{k} {v}" for k, v in rep.environment.items()), ""]
    return "\n".join(lines)


# ---- writing the report ------------------------------------------------------------------------------------


def write_report(path: str | Path, text: str, overwrite: bool = False) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically: a temporary file in the same folder, flushed to disk,
    then moved into place, so a reader never sees half a report. An existing ``path`` is never replaced
    unless ``overwrite``; :class:`InputError` then (and when the folder is missing)."""
    path = Path(path)
    if not path.parent.is_dir():
        raise InputError(f"cannot write {path}: folder {path.parent} does not exist")
    if path.is_dir():
        raise InputError(f"cannot write {path}: it is a folder")
    if path.exists() and not overwrite:
        raise InputError(f"{path} exists; refusing to overwrite it")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)
        if overwrite:
            os.replace(tmp, path)
        else:
            try:
                os.link(tmp, path)  # fails if path appeared meanwhile: it is never replaced silently
            except FileExistsError:
                raise InputError(f"{path} exists; refusing to overwrite it") from None
            except OSError:  # a filesystem without hard links
                if path.exists():
                    raise InputError(f"{path} exists; refusing to overwrite it") from None
                os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path
