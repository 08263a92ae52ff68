"""``robosight bench markers``: corner and pose accuracy, detection rate and speed of marker detectors
on the same fixed-seed renders, robosight against OpenCV (and AprilTag 3 when installed).

Every method's corners go through the same pose solver (:func:`solve_marker_pose`, IPPE), so the table
compares detectors, not solvers. Times are per 640x480 frame, detection (and refinement) only.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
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
MARKER_LENGTH_M = 0.05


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
    frame_ms: list[float] = field(default_factory=list)
    false_positives: int = 0

    def arrays(self) -> dict[str, NDArray]:
        return {k: np.asarray(getattr(self, k), float) for k in
                ("distance_m", "tilt_deg", "detected", "radial_px", "corner_sq_px", "t_err_mm", "r_err_deg")}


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


def run_marker_bench(
    n_views: int = 120,
    seed: int = 0,
    dictionary: str = "apriltag_36h11",
    methods: dict[str, Detect | ChildProcessMethod] | None = None,
    progress: Callable[[int, int], None] | None = None,
    only: list[str] | None = None,
) -> MarkerBenchReport:
    """Run the benchmark. ``only``: method names to keep (prefix match, case-insensitive, e.g.
    ``["robosight", "opencv default"]``); the first method is the reference of the ratios."""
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
    views = marker_views(camera, dictionary, n_views, seed)
    for k, view in enumerate(views):
        gray = cv2.cvtColor(view.image, cv2.COLOR_BGR2GRAY)
        truth = {t.marker_id: t for t in view.truth}
        if child:
            grays.append(gray)
            truths.append(truth)
        names = list(local)
        shift = k % len(names)  # rotate the order each view: no method always runs first (cold caches)
        for name in names[shift:] + names[:shift]:
            detect = local[name]
            t0 = time.perf_counter()
            ids, corners = detect(gray)
            records[name].frame_ms.append(1000 * (time.perf_counter() - t0))
            _score(records[name], ids, corners, truth, camera)
        if progress:
            progress(k + 1, n_views)
    notes = _run_child_methods(child, grays, truths, records, camera)
    env = environment(("pupil-apriltags",))
    env.setdefault("pupil-apriltags", "not installed (pip install 'robosight[apriltag]')")
    if notes:
        env["note"] = "; ".join(notes)
    return MarkerBenchReport(records, n_views, 3, dictionary, camera, seed, env)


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
            for (ids, corners, ms), truth in zip(results, truths):
                records[n].frame_ms.append(ms)
                quads = np.stack(corners) + shift if corners else np.zeros((0, 4, 2))
                _score(records[n], np.asarray(ids, int), quads, truth, camera)
    return notes


def _score(rec: MethodRecord, ids, corners, truth, camera: CameraModel) -> None:
    got = {}
    for i, c in zip(np.asarray(ids).ravel(), corners):
        if int(i) in truth:
            got[int(i)] = np.asarray(c, float)
        else:
            rec.false_positives += 1
    for mid, t in truth.items():
        rec.distance_m.append(t.distance_m)
        rec.tilt_deg.append(float(np.degrees(t.tilt_rad)))
        c = got.get(mid)
        if c is not None and np.abs(c - t.keypoints_px).max() > 10:
            rec.false_positives += 1  # right id, wrong place
            c = None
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


def _f(x: float, d: int = 1) -> str:
    return "–" if not np.isfinite(x) else f"{x:.{d}f}"


def _nanmean(a: NDArray) -> float:
    a = np.asarray(a, float)
    a = a[np.isfinite(a)]
    return float(a.mean()) if len(a) else float("nan")


def _pct(a: NDArray, q: float) -> float:
    a = a[np.isfinite(a)]
    return float(np.percentile(a, q)) if len(a) else float("nan")


def format_report(rep: MarkerBenchReport) -> str:
    """The benchmark as Markdown tables (summary, by distance, by tilt), with ratios to robosight."""
    ours = rep.records[next(iter(rep.records))]
    ours_ms = float(np.median(ours.frame_ms))
    ours_t = _pct(ours.arrays()["t_err_mm"], 50)
    lines = [
        f"# Marker benchmark: {rep.n_views} renders x {rep.markers_per_view} markers ({rep.dictionary}, 50 mm), "
        f"{rep.camera.width}x{rep.camera.height}, f {rep.camera.fx:g} px, lens distortion, 0.3–2 m, tilt 0–70°, "
        f"noise 2–3 DN, blur 0.4–1.0 px, seed {rep.seed}",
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
    for title, key, bins, unit in (("distance", "distance_m", DISTANCE_BINS, "m"), ("tilt", "tilt_deg", TILT_BINS, "°")):
        head = " | ".join(f"{lo:g}–{hi:g} {unit}" for lo, hi in bins)
        lines += ["", f"By {title}: detection rate · t median / p90 mm · corner RMSE px", "",
                  f"| method | {head} |", "|---|" + "---|" * len(bins)]
        for name, rec in rep.records.items():
            a = rec.arrays()
            cells = []
            for lo, hi in bins:
                m = (a[key] >= lo) & (a[key] < hi + (1e-9 if hi == bins[-1][1] else 0))
                if not m.any():
                    cells.append("–")
                    continue
                cells.append(
                    f"{100 * a['detected'][m].mean():.1f} % · {_f(_pct(a['t_err_mm'][m], 50), 2)} / "
                    f"{_f(_pct(a['t_err_mm'][m], 90))} · {_f(np.sqrt(_nanmean(a['corner_sq_px'][m])), 3)}"
                )
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += ["", "Ratios are method / robosight (below 1: the method is faster or more accurate). "
              "Pose for every method: robosight's IPPE on that method's corners.",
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
