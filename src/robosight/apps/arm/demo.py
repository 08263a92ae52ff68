"""The synthetic arm demo: :func:`run_arm_demo` renders, tracks and scores the sequence; :class:`ArmSummary`,
:func:`summary_markdown` and :func:`table_rows` report it."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from robosight.apps.arm.score import ArmScorer, JointRow, joint_rows
from robosight.apps.arm.sinks import ArmViewerSink, arm_record
from robosight.apps.arm.stage import ArmTrackStage
from robosight.apps.synthetic_run import SyntheticRunFigures, run_figures, speed_lines
from robosight.frames import Frame, Result
from robosight.pipeline import RunStats, run_pipeline
from robosight.tables import finite_percentile, format_cell


@dataclass
class ArmSummary(SyntheticRunFigures):
    """Accuracy and speed of one run: per joint (frames scored, median / p95 / max error in degrees),
    end-effector errors (mm, base frame from ``q`` and camera frame); the run's speed (fps of the stage alone)
    and state from :class:`SyntheticRunFigures`."""

    method: str
    frames: int
    rows: list[JointRow]
    relative_rows: list[JointRow] | None
    ee_base_median_mm: float
    ee_base_p95_mm: float
    ee_cam_median_mm: float
    ee_cam_p95_mm: float
    frames_without_markers: int
    frames_without_estimate: int
    occlusion_jumps_deg: dict[str, list[float]]


def summarize_arm(scorer: ArmScorer, stats: RunStats, stage: ArmTrackStage, render_time_s: float) -> ArmSummary:
    ee_b = np.array(scorer.ee_base_err_mm)
    ee_c = np.array(scorer.ee_cam_err_mm)
    jumps = {k: [round(float(x), 4) for x in v] for k, v in scorer.occlusion_jumps_deg().items()}
    return ArmSummary(
        method=stage.method,
        frames=stats.frames_processed,
        rows=joint_rows(scorer, relative=stage.method == "relative"),
        relative_rows=joint_rows(scorer, relative=True) if stage.method == "both" else None,
        ee_base_median_mm=finite_percentile(ee_b, 50), ee_base_p95_mm=finite_percentile(ee_b, 95),
        ee_cam_median_mm=finite_percentile(ee_c, 50), ee_cam_p95_mm=finite_percentile(ee_c, 95),
        frames_without_markers=stage.frames_without_markers,
        frames_without_estimate=scorer.frames_without_estimate,
        occlusion_jumps_deg=jumps,
        **run_figures(stats, render_time_s),
    )


TABLE_COLUMNS = ("joint", "frames", "estimated", "median °", "p95 °", "max °")


def table_rows(rows: list[JointRow]) -> list[tuple[str, ...]]:
    return [(r.joint, str(r.frames), str(r.estimated), format_cell(r.median_deg, 2), format_cell(r.p95_deg, 2), format_cell(r.max_deg, 2))
            for r in rows]


def summary_markdown(summary: ArmSummary, scene_text: str) -> str:
    lines = ["# robosight arm demo — joint angles against ground truth", "", scene_text, ""]
    blocks = [(f"method {summary.method}" + (" (b: joint fit)" if summary.method != "relative" else " (a)"),
               summary.rows)]
    if summary.relative_rows is not None:
        blocks.append(("method relative (a: per-link poses)", summary.relative_rows))
    for title, rows in blocks:
        lines += [f"## {title}", "", "| " + " | ".join(TABLE_COLUMNS) + " |", "|" + "---|" * len(TABLE_COLUMNS)]
        lines += ["| " + " | ".join(r) + " |" for r in table_rows(rows)]
        lines.append("")
    lines += [
        f"- end effector (from q, base frame): median {format_cell(summary.ee_base_median_mm, 2)} mm, p95 "
        f"{format_cell(summary.ee_base_p95_mm, 2)} mm; in the camera frame (with T_cam_base): median "
        f"{format_cell(summary.ee_cam_median_mm, 2)} mm, p95 {format_cell(summary.ee_cam_p95_mm, 2)} mm",
        "- a joint is scored in frames where a fully visible marker lies on a link it moves and another on a"
        " link it does not; 'estimated' counts the frames with a finite estimate",
        f"- frames: {summary.frames} (skipped {summary.frames_skipped}), without arm markers "
        f"{summary.frames_without_markers}, without an estimate {summary.frames_without_estimate}"
        + (" — interrupted" if summary.interrupted else ""),
    ]
    for link, jumps in summary.occlusion_jumps_deg.items():
        lines.append(f"- occlusion of {link}: largest frame-to-frame jump beyond the truth's, per joint: "
                     + ", ".join(f"q{j + 1} {format_cell(x, 2)}°" for j, x in enumerate(jumps)))
    lines += [*speed_lines(summary, "arm stage (detection + estimate)"), ""]
    return "\n".join(lines)


def run_arm_demo(
    out_dir: str | Path | None = "robosight-arm-demo",
    duration_s: float = 10.0,
    fps: float = 30.0,
    seed: int = 0,
    viewer_factory: Callable[[tuple[str, ...], NDArray[np.float64]], Any] | None = None,
    image_every: int = 10,
    method: str = "fit",
    occlusions: Sequence[tuple[str, float, float]] | None = None,
    annotate: Callable[[Frame, Result], NDArray[np.uint8]] | None = None,
    write_video: bool = True,
    progress: bool = False,
    camera_distance_m: float = 1.0,
    extra_sinks: Sequence[Any] = (),
    overwrite: bool = False,
) -> tuple[ArmSummary, Path | None]:
    """Render the synthetic arm sequence (:class:`~robosight.synth.arm.ArmScene`, desktop 4-DoF arm, camera
    ``camera_distance_m`` away), track it with :class:`ArmTrackStage` and score it against the truth.

    ``occlusions``: default hides the forearm's markers for 1 s from t = 40 % of the duration (pass ``[]``
    for none). Writes ``arm.jsonl``, ``summary.md``, the scene's camera ``camera.yaml`` and (``write_video``) ``arm.mp4`` in ``out_dir``
    (``None``: write nothing). ``viewer_factory(link_names, K)``: makes a 3-D viewer (e.g.
    :class:`robosight.viz.viewer.ArmViewer`; apps do not import viz) logged through :class:`ArmViewerSink`
    with the camera image on every ``image_every``-th frame. Returns the summary and the output folder.
    Existing outputs are refused before anything runs unless ``overwrite``; files are written atomically.
    """
    from robosight.files import atomic_write, check_all_writable
    from robosight.io import JsonlSink, SyntheticSource, VideoSink

    if out_dir is not None:
        check_all_writable([Path(out_dir) / n for n in ["arm.jsonl", "summary.md", "camera.yaml"]
                            + (["arm.mp4"] if write_video else [])], overwrite, make_parents=True)
    from robosight.synth.arm import demo_arm_scene

    arm, scene = demo_arm_scene(duration_s, fps, seed, occlusions, camera_distance_m)
    assert scene.camera is not None
    source = SyntheticSource(scene)
    stage = ArmTrackStage(arm, scene.camera, method=method, video=True)
    scorer = ArmScorer(arm)
    sinks: list[Any] = [scorer, *extra_sinks]
    out = None if out_dir is None else Path(out_dir)
    if out is not None:
        cam = scene.camera
        sinks.append(JsonlSink(out / "arm.jsonl", arm_record, header={
            "format": "robosight.arm_track", "arm": arm.name, "method": method,
            "joint_names": list(stage.joint_names), "units": {"q_rad": "rad", "q_deg": "deg", "xyz_m": "m"},
            "camera": {"K": cam.K.tolist(), "dist": cam.dist.tolist(), "size": list(cam.size)}}, overwrite=overwrite))
        if write_video:
            sinks.append(VideoSink(out / "arm.mp4", fps, annotate, overwrite=overwrite))
    if viewer_factory is not None:
        try:
            v = viewer_factory(tuple(arm.link_names), scene.camera.K)
        except BaseException:
            for sink in sinks:  # nothing was processed: the files made above write nothing
                getattr(sink, "discard", getattr(sink, "close", lambda: None))()
            raise
        sinks.append(ArmViewerSink(v, image_every=image_every))
    stats = run_pipeline(source, [stage], sinks, progress=progress, description="arm demo")
    summary = summarize_arm(scorer, stats, stage, source.render_time_s)
    if out is not None and stats.frames_processed:
        from robosight.camera import save_camera

        atomic_write(out / "summary.md", summary_markdown(summary, scene.describe()), overwrite)
        save_camera(scene.camera, out / "camera.yaml", overwrite=overwrite)  # the video's exact camera
    return summary, out
