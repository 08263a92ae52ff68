"""The crowd bench: robosight against OpenCV's default detector on renders of many small markers with
repeated ids, and its table."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.bench.markers.common import (
    MATCH_MAX_PX,
    OPENCV_DEFAULT,
    Detect,
    match_truth,
    opencv_method,
    robosight_method,
)
from robosight.camera import CameraModel
from robosight.checks import as_gray
from robosight.environment import environment, environment_line
from robosight.tables import format_cell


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
    got, false_positives = match_truth(ids, corners, truth)
    found = np.zeros(len(truth), bool)
    found[list(got)] = True
    return ms, found, false_positives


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
    methods: dict[str, Detect] = {"robosight": robosight_method(dictionary, camera),
                                  OPENCV_DEFAULT: opencv_method(dictionary, cv2.aruco.CORNER_REFINE_NONE)}
    side_range, max_tilt = (15.0, 40.0), 60.0
    views = []
    for view in crowd_views(n_views, seed, dictionary, camera, n_markers=n_markers, distinct_ids=distinct_ids,
                            side_range_px=side_range, max_tilt_deg=max_tilt):
        views.append((as_gray(view.image), [t for t in view.truth if t.marker_id is not None]))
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
        lines.append(f"| {name} | {format_cell(recall)} % | {int(found.sum())} / {len(found)} | {rec.false_positives} | "
                     f"{vs[0]} | {vs[1]} | {format_cell(ms)} | {format_cell(ms / base_ms, 2)} |")
    lines += ["", "A detection counts when its id is right and every corner is within "
              f"{MATCH_MAX_PX:g} px of a true marker's (each true marker matched once). ms: median per frame; "
              "ratio: method / OpenCV default, both timed on the same views in alternating order.",
              "", environment_line(rep.environment), ""]
    return "\n".join(lines)
