"""``robosight demo``: the marker pipeline on a synthetic scene, scored against its ground truth."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from robosight.apps.synthetic_run import SyntheticRunFigures, run_figures, speed_lines
from robosight.camera import save_camera
from robosight.files import atomic_write, check_all_writable
from robosight.frames import Frame, Result
from robosight.io import JsonlSink, SyntheticSource, VideoSink
from robosight.markers import MarkerDetector
from robosight.markers.detect import CornerRefinement
from robosight.markers.stage import MarkerPoseStage
from robosight.pipeline import RunStats, run_pipeline
from robosight.synth import MarkerScene, demo_scene
from robosight.tables import format_cell

#: Distance bins of the report, metres (lower edge inclusive).
DISTANCE_BINS_M = (0.3, 0.5, 0.7, 1.0, 1.3, 1.7, 2.01)
#: A marker counts for the detection rate when fully visible, inside the image and this big.
MIN_SIDE_PX = 20.0
#: A detection whose corners are further than this from the truth is a false positive.
MAX_CORNER_ERROR_PX = 5.0


@dataclass
class Observation:
    index: int
    marker_id: int
    distance_m: float
    tilt_deg: float
    side_px: float
    eligible: bool
    detected: bool
    translation_error_mm: float = float("nan")
    rotation_error_deg: float = float("nan")
    corner_error_px: float = float("nan")


class GroundTruthScorer:
    """A sink that compares each frame's marker poses with the synthetic truth in ``frame.truth``."""

    def __init__(self) -> None:
        self.observations: list[Observation] = []
        self.false_positives = 0
        self.frames = 0

    def write(self, frame: Frame, result: Result) -> None:
        self.frames += 1
        truth = {t.marker_id: t for t in (frame.truth or ()) if t.marker_id is not None}
        poses = {p.marker_id: p for p in result.marker_poses}
        corners = {}
        if result.markers is not None:
            corners = {int(i): c for i, c in zip(result.markers.ids, result.markers.corners)}
        for mid, tr in truth.items():
            eligible = tr.in_view and tr.visible_fraction >= 0.999 and tr.min_side_px >= MIN_SIDE_PX
            ob = Observation(frame.index, mid, tr.distance_m, float(np.degrees(tr.tilt_rad)), tr.min_side_px,
                             eligible, mid in poses)
            if mid in poses:
                cerr = float(np.linalg.norm(corners[mid] - tr.keypoints_px, axis=1).max())
                if cerr > MAX_CORNER_ERROR_PX and tr.visible_fraction >= 0.999:
                    self.false_positives += 1  # right ID, wrong place
                dt, da = tr.T_cam_target.distance_to(poses[mid].T_cam_marker)
                ob.translation_error_mm = dt * 1000.0
                ob.rotation_error_deg = float(np.degrees(da))
                ob.corner_error_px = cerr
            self.observations.append(ob)
        self.false_positives += sum(1 for mid in poses if mid not in truth)

    def close(self) -> None:
        pass


@dataclass
class BinRow:
    label: str
    eligible: int
    detected_eligible: int
    poses: int
    t_median_mm: float
    t_p95_mm: float
    r_median_deg: float
    r_p95_deg: float
    flips: int  # poses with rotation error > 10 deg

    @property
    def detection_rate(self) -> float:
        return self.detected_eligible / self.eligible if self.eligible else float("nan")


@dataclass
class DemoSummary(SyntheticRunFigures):
    frames: int
    rows: list[BinRow]
    overall: BinRow
    within_1m: BinRow
    false_positives: int


def _row(label: str, obs: list[Observation]) -> BinRow:
    el = [o for o in obs if o.eligible]
    det = [o for o in obs if o.detected]
    t = np.array([o.translation_error_mm for o in det])
    r = np.array([o.rotation_error_deg for o in det])

    def q(a: NDArray, p: float) -> float:
        return float(np.percentile(a, p)) if len(a) else float("nan")

    return BinRow(label, len(el), sum(o.detected for o in el), len(det), q(t, 50), q(t, 95), q(r, 50), q(r, 95),
                  int((r > 10).sum()))


def summarize(scorer: GroundTruthScorer, stats: RunStats, render_time_s: float) -> DemoSummary:
    obs = scorer.observations
    rows = []
    for lo, hi in zip(DISTANCE_BINS_M[:-1], DISTANCE_BINS_M[1:]):
        label = f"{lo:.1f}–{min(hi, 2.0):.1f} m"
        rows.append(_row(label, [o for o in obs if lo <= o.distance_m < hi]))
    return DemoSummary(
        frames=stats.frames_processed,
        rows=rows,
        overall=_row("all", obs),
        within_1m=_row("< 1 m", [o for o in obs if o.distance_m < 1.0]),
        false_positives=scorer.false_positives,
        **run_figures(stats, render_time_s),
    )


TABLE_COLUMNS = ("distance", "markers", "found", "rate", "poses", "t med mm", "t p95 mm", "r med °", "r p95 °",
                 ">10°")


def table_rows(summary: DemoSummary) -> list[tuple[str, ...]]:
    """Rows of the summary table (strings), bins first, then '< 1 m' and 'all'."""
    out: list[tuple[str, ...]] = []
    for r in [*summary.rows, summary.within_1m, summary.overall]:
        rate = "–" if not r.eligible else f"{100 * r.detection_rate:.1f} %"
        out.append((r.label, str(r.eligible), str(r.detected_eligible), rate, str(r.poses), format_cell(r.t_median_mm, 2),
                    format_cell(r.t_p95_mm), format_cell(r.r_median_deg, 2), format_cell(r.r_p95_deg), str(r.flips)))
    return out


def summary_markdown(summary: DemoSummary, scene_text: str) -> str:
    lines = ["# robosight demo — marker poses against ground truth", "", scene_text, ""]
    lines += ["| " + " | ".join(TABLE_COLUMNS) + " |", "|" + "---|" * len(TABLE_COLUMNS)]
    lines += ["| " + " | ".join(r) + " |" for r in table_rows(summary)]
    lines += [
        "",
        "- t: translation error |t_est - t_true|; r: rotation error angle(R_est^T R_true); '>10°': poses more"
        " than 10° off in rotation (mostly the mirror-image IPPE solution of small, frontal markers)",
        f"- frames: {summary.frames} (skipped {summary.frames_skipped}){' — interrupted' if summary.interrupted else ''}",
        f"- 'markers' counts fully visible, in-image markers with sides >= {MIN_SIDE_PX:.0f} px and 'found' those"
        " detected; 'poses' counts every detection with the right ID (smaller or partly hidden markers too),"
        " which the error columns are over",
        f"- false positives: {summary.false_positives}",
        *speed_lines(summary, "pipeline (detect + refine + pose)"),
        "",
    ]
    return "\n".join(lines)


def describe_scene(scene: MarkerScene) -> str:
    cam = scene.camera
    return (
        f"Scene: {len(scene.markers)} markers ({scene.dictionary}, {scene.marker_length_m * 1000:.0f} mm) moving "
        f"through 0.3–2 m and 0–65° tilt, {scene.n_frames} frames at {scene.fps:g} fps; camera {cam.width}x{cam.height}, "
        f"fx {cam.fx:g} px, distortion {np.round(cam.dist, 4).tolist()}; sensor noise, 0.4–1.0 px blur, "
        "lighting gain 0.55–1.15, one marker crossed by a card at 4.0–5.5 s. Seed "
        f"{scene.seed}."
    )


def run_demo(
    out_dir: str | Path = "robosight-demo",
    duration_s: float = 10.0,
    fps: float = 30.0,
    seed: int = 0,
    annotate: Callable[[Frame, Result], NDArray[np.uint8]] | None = None,
    write_video: bool = True,
    progress: bool = True,
    corner_refinement: CornerRefinement = "edges",
    video_mode: bool = True,
    overwrite: bool = False,
) -> tuple[DemoSummary, Path]:
    """Render the demo scene, run detection -> refinement -> IPPE pose on every frame, write
    ``poses.jsonl``, ``demo.mp4`` (annotated by ``annotate`` when given), ``summary.md`` and the scene's
    camera, ``camera.yaml`` (for tracking ``demo.mp4`` again), in ``out_dir``, and return the summary and the output folder. ``corner_refinement`` selects the corner
    method of :class:`MarkerDetector` (to compare robosight's with OpenCV's on the same frames);
    ``video_mode`` searches predicted regions first and resolves pose ambiguity over time. Existing
    outputs are refused before anything runs unless ``overwrite``; every file is written atomically."""
    out = Path(out_dir)
    check_all_writable([out / "poses.jsonl", out / "summary.md", out / "camera.yaml"]
                       + ([out / "demo.mp4"] if write_video else []), overwrite, make_parents=True)
    scene = demo_scene(duration_s=duration_s, fps=fps, seed=seed)
    source = SyntheticSource(scene)
    stage = MarkerPoseStage(MarkerDetector(scene.dictionary, corner_refinement), marker_length_m=scene.marker_length_m,
                            video=video_mode)
    scorer = GroundTruthScorer()
    sinks: list = [
        JsonlSink(out / "poses.jsonl", header={"dictionary": scene.dictionary,
                                               "marker_length_m": scene.marker_length_m,
                                               "camera": {"K": scene.camera.K.tolist(),
                                                          "dist": scene.camera.dist.tolist(),
                                                          "size": list(scene.camera.size)}},
                  overwrite=overwrite),
        scorer,
    ]
    if write_video:
        sinks.append(VideoSink(out / "demo.mp4", fps, annotate, overwrite=overwrite))
    stats = run_pipeline(source, [stage], sinks, progress=progress, description="demo")
    summary = summarize(scorer, stats, source.render_time_s)
    summary.environment["corners"] = corner_refinement
    summary.environment["video mode"] = "on" if video_mode else "off"
    if stats.frames_processed:
        atomic_write(out / "summary.md", summary_markdown(summary, describe_scene(scene)), overwrite)
        save_camera(scene.camera, out / "camera.yaml", overwrite=overwrite)  # the video's exact camera
    return summary, out
