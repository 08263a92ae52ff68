"""``robosight bench arm``: joint angles of the synthetic 4-DoF arm, method (b) (joint fit, robosight's)
against method (a) (per-marker IPPE poses -> relative link poses, the usual approach) on the same frames.

Both run on every rendered frame, each with its own detector (video mode) so the timings are of the whole
per-frame work (marker detection + estimate), with OpenCV on one thread. Rendering is not timed.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from robosight.apps.arm import ArmScorer, ArmTrackStage, JointRow, joint_rows
from robosight.environment import environment, environment_line
from robosight.frames import Frame, Result
from robosight.tables import finite_percentile, format_cell


@dataclass
class MethodResult:
    method: str
    rows: list[JointRow]
    ee_base_median_mm: float
    ee_base_p95_mm: float
    ee_cam_median_mm: float
    ms_per_frame: float
    occlusion_jumps_deg: dict[str, list[float]]

    @property
    def fps(self) -> float:
        return 1000.0 / self.ms_per_frame if self.ms_per_frame > 0 else float("nan")


@dataclass
class ArmBenchReport:
    n_frames: int
    scene: str
    results: list[MethodResult]
    detect_ms_per_frame: float
    environment: dict[str, str] = field(default_factory=dict)


def run_arm_bench(duration_s: float = 8.0, fps: float = 30.0, seed: int = 0,
                  occlusions: Sequence[tuple[str, float, float]] | None = None,
                  camera_distance_m: float = 1.0, threads: int = 1) -> ArmBenchReport:
    """Render the default arm sequence once, frame by frame, and run method (b) ``fit`` and method (a)
    ``relative`` on each frame (plus detection alone, for reference), timing each with ``threads`` OpenCV
    threads. ``occlusions`` default: the forearm hidden for 1 s from 40 % of the duration."""
    from robosight.markers.detect import MarkerDetector
    from robosight.markers.tracking import MarkerTracker
    from robosight.synth.arm import demo_arm_scene

    arm, scene = demo_arm_scene(duration_s, fps, seed, occlusions, camera_distance_m)
    cam = scene.camera
    assert cam is not None
    previous = cv2.getNumThreads()
    cv2.setNumThreads(int(threads))
    try:
        stages = {m: ArmTrackStage(arm, cam, method=m, video=True) for m in ("fit", "relative")}
        scorers = {m: ArmScorer(arm) for m in stages}
        times = {m: 0.0 for m in stages}
        tracker = MarkerTracker(MarkerDetector(arm.dictionary, "edges"))
        t_detect = 0.0
        for i in range(scene.n_frames):
            t, rendered = scene.frame(i)
            frame = Frame(rendered.image, t, i, cam, truth=rendered.truth, source="synthetic")
            for m, stage in stages.items():
                result = Result()
                a = time.perf_counter()
                stage(frame, result)
                times[m] += time.perf_counter() - a
                scorers[m].write(frame, result)
            a = time.perf_counter()
            tracker(frame.image, cam)  # type: ignore[arg-type]
            t_detect += time.perf_counter() - a
        env = environment()
    finally:
        cv2.setNumThreads(previous)
    n = scene.n_frames
    results = []
    for m, sc in scorers.items():
        ee_b, ee_c = np.array(sc.ee_base_err_mm), np.array(sc.ee_cam_err_mm)
        jumps = {k: [float(x) for x in v] for k, v in sc.occlusion_jumps_deg().items()}
        results.append(MethodResult(m, joint_rows(sc, relative=False), finite_percentile(ee_b, 50), finite_percentile(ee_b, 95), finite_percentile(ee_c, 50),
                                    1000.0 * times[m] / n, jumps))
    return ArmBenchReport(n, scene.describe(), results, 1000.0 * t_detect / n, env)


_LABEL = {"fit": "(b) joint fit — robosight", "relative": "(a) per-link IPPE poses — baseline"}


def format_arm_report(rep: ArmBenchReport) -> str:
    """Markdown tables: per joint and method, median / p95 / max error (degrees); end effector; speed."""
    by = {r.method: r for r in rep.results}
    lines = [f"# Arm joint angles vs ground truth: {rep.n_frames} frames, desktop 4-DoF arm", "", rep.scene, "",
             "| joint | method | frames | estimated | median ° | p95 ° | max ° |", "|---|---|---|---|---|---|---|"]
    joints = len(rep.results[0].rows)
    for j in range(joints):
        for m in ("fit", "relative"):
            r = by[m].rows[j]
            lines.append(f"| {r.joint} | {_LABEL[m]} | {r.frames} | {r.estimated} | {format_cell(r.median_deg, 2)} | "
                         f"{format_cell(r.p95_deg, 2)} | {format_cell(r.max_deg, 2)} |")
    fit, rel = by["fit"], by["relative"]

    def ratio(a: float, b: float) -> str:
        return format_cell(b / a, 2) + "x" if np.isfinite(a) and np.isfinite(b) and a > 0 else "–"

    lines += [
        "",
        "| figure | (b) joint fit | (a) baseline | (a) / (b) |",
        "|---|---|---|---|",
        f"| worst joint median error, ° | {format_cell(max(r.median_deg for r in fit.rows), 2)} | "
        f"{format_cell(max(r.median_deg for r in rel.rows), 2)} | "
        f"{ratio(max(r.median_deg for r in fit.rows), max(r.median_deg for r in rel.rows))} |",
        f"| worst joint p95 error, ° | {format_cell(max(r.p95_deg for r in fit.rows), 2)} | "
        f"{format_cell(max(r.p95_deg for r in rel.rows), 2)} | "
        f"{ratio(max(r.p95_deg for r in fit.rows), max(r.p95_deg for r in rel.rows))} |",
        f"| end effector (from q) median, mm | {format_cell(fit.ee_base_median_mm, 2)} | {format_cell(rel.ee_base_median_mm, 2)} | "
        f"{ratio(fit.ee_base_median_mm, rel.ee_base_median_mm)} |",
        f"| end effector (from q) p95, mm | {format_cell(fit.ee_base_p95_mm, 2)} | {format_cell(rel.ee_base_p95_mm, 2)} | "
        f"{ratio(fit.ee_base_p95_mm, rel.ee_base_p95_mm)} |",
        f"| end effector (camera frame) median, mm | {format_cell(fit.ee_cam_median_mm, 2)} | {format_cell(rel.ee_cam_median_mm, 2)} | "
        f"{ratio(fit.ee_cam_median_mm, rel.ee_cam_median_mm)} |",
        f"| ms/frame (detection + estimate) | {fit.ms_per_frame:.1f} | {rel.ms_per_frame:.1f} | "
        f"{ratio(fit.ms_per_frame, rel.ms_per_frame)} |",
        f"| frames/s | {fit.fps:.0f} | {rel.fps:.0f} | |",
        "",
        f"- marker detection alone (video mode): {rep.detect_ms_per_frame:.1f} ms/frame",
        "- a joint is scored in frames where a fully visible marker lies on a link it moves and another on a"
        " link it does not; (a) leaves a joint unestimated unless both its neighbouring links are seen",
    ]
    for m in ("fit", "relative"):
        for link, jumps in by[m].occlusion_jumps_deg.items():
            lines.append(f"- {_LABEL[m]}, {link} occluded 1 s: largest jump beyond the truth's: "
                         + ", ".join(f"q{j + 1} {format_cell(x, 2)}°" for j, x in enumerate(jumps)))
    lines += [environment_line(rep.environment), ""]
    return "\n".join(lines)


__all__ = ["ArmBenchReport", "MethodResult", "format_arm_report", "run_arm_bench"]
