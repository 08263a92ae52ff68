"""The accuracy bench: corner and pose errors, detection rate and speed of every method (robosight,
OpenCV's refinements, AprilTag 3 in a child process) on the same fixed-seed renders, and its tables."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.bench.markers.common import (
    BLUR_BINS,
    DISTANCE_BINS,
    GOAL_BLUR_RMSE_PX,
    GOAL_T_MEDIAN_MM,
    GOAL_T_P90_MM,
    MARKER_LENGTH_M,
    MATCH_MAX_PX,
    TILT_BINS,
    Detect,
    match_truth,
    nan_mean,
    opencv_method,
    robosight_method,
)
from robosight.bench.scenes import bench_camera, marker_views
from robosight.camera import CameraModel
from robosight.checks import as_gray
from robosight.environment import environment, environment_line
from robosight.errors import InputError
from robosight.markers import solve_marker_pose
from robosight.tables import finite_percentile, format_cell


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
        "robosight (edges)": robosight_method(dictionary, camera),
        "OpenCV default": opencv_method(dictionary, cv2.aruco.CORNER_REFINE_NONE),
        "OpenCV SUBPIX": opencv_method(dictionary, cv2.aruco.CORNER_REFINE_SUBPIX),
        "OpenCV APRILTAG": opencv_method(dictionary, cv2.aruco.CORNER_REFINE_APRILTAG),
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
        gray = as_gray(view.image)
        truth = [t for t in view.truth if t.marker_id is not None]
        blur = view.motion_blur_px
        if child:
            grays.append(gray)
            truths.append((truth, blur))
        names = list(local)
        shift = k % len(names) if names else 0  # rotate the order each view: no method always runs first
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


def score_detections(rec: MethodRecord, ids, corners, truth: Sequence, camera: CameraModel,
                     motion_blur_px: float = 0.0) -> None:
    """Append one row per true marker of ``truth`` (:class:`TargetTruth` list) to ``rec``: detected or
    not, and for a detection its corner errors and pose errors; count unmatched detections as false
    positives."""
    corners = np.asarray(corners, float).reshape(-1, 4, 2)
    truth = list(truth)
    got, unmatched = match_truth(ids, corners, truth)
    rec.false_positives += unmatched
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


def _bin_mask(values: NDArray, lo: float, hi: float, last: bool) -> NDArray[np.bool_]:
    """``lo <= values < hi`` (``<= hi`` for the last bin of a table)."""
    return (values >= lo) & (values < hi + (1e-9 if last else 0))


def _goal(value: float, limit: float) -> str:
    """``value`` against an upper ``limit``: the figure and whether it meets the goal."""
    if not np.isfinite(value):
        return "–"
    return f"{value:.2f} {'✓' if value <= limit else '✗'}"


def _bin_cell(a: dict[str, NDArray], m: NDArray[np.bool_], bias: bool = False) -> str:
    """One cell of a "By ..." table over the rows ``m`` of ``a`` (:meth:`MethodRecord.arrays`): detection
    rate · t median / p90 mm · (with ``bias``: corner bias px ·) corner RMSE px; "–" when ``m`` is empty."""
    if not m.any():
        return "–"
    t = a["t_err_mm"][m]
    text = (f"{100 * a['detected'][m].mean():.1f} % · {format_cell(finite_percentile(t, 50), 2)} / "
            f"{format_cell(finite_percentile(t, 90))} · ")
    if bias:
        text += f"{format_cell(nan_mean(a['radial_px'][m]), 3, signed=True)} · "
    return text + format_cell(np.sqrt(nan_mean(a["corner_sq_px"][m])), 3)


def format_report(rep: MarkerBenchReport) -> str:
    """The benchmark as Markdown tables (summary, goals, by distance, by tilt, by motion blur), with
    ratios to the first method (robosight)."""
    ours = rep.records[next(iter(rep.records))]
    ours_ms = float(np.median(ours.frame_ms))
    ours_t = finite_percentile(ours.arrays()["t_err_mm"], 50)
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
        tmed = finite_percentile(a["t_err_mm"], 50)
        lines.append(
            f"| {name} | {100 * a['detected'].mean():.1f} % | {rec.false_positives} | {format_cell(tmed, 2)} | "
            f"{format_cell(finite_percentile(a['t_err_mm'], 90))} | {nan_mean(a['radial_px']):+.3f} | "
            f"{np.sqrt(nan_mean(a['corner_sq_px'])):.3f} | {int(np.nansum(a['r_err_deg'] > 10))} | {ms:.1f} | "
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
        lines.append(f"| {name} | {rate} | {_goal(finite_percentile(a['t_err_mm'][m], 50), GOAL_T_MEDIAN_MM)} | "
                     f"{_goal(finite_percentile(a['t_err_mm'][m], 90), GOAL_T_P90_MM)} | {brate} | "
                     f"{_goal(np.sqrt(nan_mean(a['corner_sq_px'][b])), GOAL_BLUR_RMSE_PX)} |")
    for title, key, bins, unit in (("distance", "distance_m", DISTANCE_BINS, "m"), ("tilt", "tilt_deg", TILT_BINS, "°")):
        head = " | ".join(f"{lo:g}–{hi:g} {unit}" for lo, hi in bins)
        lines += ["", f"By {title}: detection rate · t median / p90 mm · corner RMSE px", "",
                  f"| method | {head} |", "|---|" + "---|" * len(bins)]
        for name, rec in rep.records.items():
            a = rec.arrays()
            cells = [_bin_cell(a, _bin_mask(a[key], lo, hi, hi == bins[-1][1])) for lo, hi in bins]
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
    head = " | ".join(["sharp"] + [f"{lo:g}–{hi:g} px" for lo, hi in BLUR_BINS])
    lines += ["", "By motion blur (streak length): detection rate · t median / p90 mm · corner bias px · "
              "corner RMSE px", "", f"| method | {head} |", "|---|" + "---|" * (len(BLUR_BINS) + 1)]
    for name, rec in rep.records.items():
        a = rec.arrays()
        masks = [a["motion_blur_px"] == 0] + [
            _bin_mask(a["motion_blur_px"], lo, hi, hi == BLUR_BINS[-1][1]) for lo, hi in BLUR_BINS]
        cells = [_bin_cell(a, m, bias=True) for m in masks]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += ["", "Ratios are method / robosight (below 1: the method is faster or more accurate). "
              "Pose for every method: robosight's IPPE on that method's corners. Detections match true "
              f"markers by id and location (every corner within {MATCH_MAX_PX:g} px).",
              "", environment_line(rep.environment), ""]
    return "\n".join(lines)
