"""What the config path (:mod:`robosight.apps.compose`) costs per frame over the direct API.

Both paths run the same marker pipeline (detection and pose on a rendered 640x480 video, records and
annotated video written) on the same frames, alternately, in one run: the direct one builds
``MarkerPoseStage``, ``JsonlSink`` and ``VideoSink`` by hand and calls
:func:`robosight.pipeline.run_pipeline`; the config one builds a :class:`~robosight.apps.compose.PipelineConfig`
and calls :func:`~robosight.apps.compose.run_config`. Reported: wall time per frame of each whole run
(building included), its median over the repeats, and the ratio.
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from robosight.environment import environment, environment_line


@dataclass
class ComposeBenchReport:
    frames: int
    repeats: int
    direct_ms: list[float] = field(default_factory=list)  # per frame, one entry per repeat
    config_ms: list[float] = field(default_factory=list)
    stage_ms: float = 0.0  # the config runs' stage time per frame (median over repeats)
    added_us: float = 0.0  # per frame, the work only the config path adds (its counting sink), median
    environment: dict[str, str] = field(default_factory=dict)


def run_compose_bench(n_frames: int = 60, repeats: int = 5, seed: int = 0) -> ComposeBenchReport:
    """Time the direct API against the config path on ``n_frames`` rendered frames, ``repeats`` times
    each, alternating which goes first."""
    from robosight.apps.compose import (
        MarkersStageConfig,
        PipelineConfig,
        RecordsSinkConfig,
        SourceConfig,
        VideoSinkConfig,
        run_config,
    )
    from robosight.camera import save_camera
    from robosight.errors import InputError
    from robosight.io import JsonlSink, SyntheticSource, VideoSink, VideoSource
    from robosight.markers import MarkerDetector
    from robosight.markers.stage import MarkerPoseStage
    from robosight.pipeline import Sink, run_pipeline
    from robosight.synth import demo_scene
    from robosight.viz import annotate_markers

    if n_frames < 5 or repeats < 1:
        raise InputError("n_frames must be >= 5 and repeats >= 1")
    rep = ComposeBenchReport(n_frames, repeats, environment=environment())
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        scene = demo_scene(duration_s=n_frames / 30.0, fps=30.0, seed=seed)
        save_camera(scene.camera, d / "cam.yaml")
        writer = cv2.VideoWriter(str(d / "in.mp4"), cv2.VideoWriter.fourcc(*"mp4v"), 30.0, scene.camera.size)
        for frame in SyntheticSource(scene, n_frames):
            assert frame.image is not None  # synthetic frames carry their image
            writer.write(frame.image)
        writer.release()

        def direct(out: Path) -> None:
            src = VideoSource(d / "in.mp4", scene.camera)
            stage = MarkerPoseStage(MarkerDetector("6x6_250"), 0.05, scene.camera, video=True)
            header = {"dictionary": "6x6_250", "poses": True, "marker_length_m": 0.05, "camera_file": str(d / "cam.yaml")}
            sinks: list[Sink] = [
                JsonlSink(out / "poses.jsonl", header=header),
                VideoSink(out / "in_markers.mp4", src.fps or 30.0, lambda f, r: annotate_markers(f, r, 0.05)),
            ]
            run_pipeline(src, [stage], sinks)

        stage_ms: list[float] = []
        added_us: list[float] = []

        def config(out: Path) -> None:
            cfg = PipelineConfig(source=SourceConfig(input=str(d / "in.mp4"), camera=d / "cam.yaml"),
                                 stages=[MarkersStageConfig(marker_length_m=0.05)],
                                 sinks=[RecordsSinkConfig(path=out / "poses.jsonl"),
                                        VideoSinkConfig(path=out / "in_markers.mp4")])
            summary = run_config(cfg)
            stage_ms.append(1000 * summary.stats.processing_time_s / max(summary.stats.frames_processed, 1))
            added_us.append(_tally_cost_us(summary))

        direct(d / "warm")  # first-call costs (compiled kernels, codec) belong to neither path
        for k in range(repeats):
            order = [("direct", direct), ("config", config)]
            for name, fn in order if k % 2 == 0 else order[::-1]:
                t0 = time.perf_counter()
                fn(d / f"{name}{k}")
                ms = 1000 * (time.perf_counter() - t0) / n_frames
                (rep.direct_ms if name == "direct" else rep.config_ms).append(ms)
    rep.stage_ms = float(np.median(stage_ms))
    rep.added_us = float(np.median(added_us))
    return rep


def _tally_cost_us(summary) -> float:
    """Microseconds per frame of the one per-frame step the config path adds (its :class:`Tally` sink),
    timed on a frame result like the run's (the last frame's markers), many times."""
    from robosight.apps.compose import Tally
    from robosight.frames import Frame, Result
    from robosight.markers import MarkerDetections

    rows = MarkerDetections(np.array([7, 9], np.int32), np.zeros((2, 4, 2)), 0)
    frame, result = Frame(None, 0.0, 0), Result(markers=rows)
    tally = Tally()
    n = 2000
    t0 = time.perf_counter()
    for _ in range(n):
        tally.write(frame, result)
    return 1e6 * (time.perf_counter() - t0) / n


def format_compose_report(rep: ComposeBenchReport) -> str:
    """The bench as a Markdown table with the issue's goal (config path < 2 % over the direct API)."""
    d, c = float(np.median(rep.direct_ms)), float(np.median(rep.config_ms))
    lines = [
        f"# Config path overhead: marker pipeline on {rep.frames} rendered 640x480 frames (detection, pose, records, "
        f"annotated video), {rep.repeats} runs of each, alternating",
        "",
        "Goal (issue 14): `robosight run` (the config path) adds < 2 % per frame over the direct API.",
        "",
        "| path | median ms/frame | all runs ms/frame | ratio |",
        "|---|---|---|---|",
        f"| direct API (`run_pipeline` with hand-built stage and sinks) | {d:.2f} | "
        f"{', '.join(f'{x:.2f}' for x in rep.direct_ms)} | 1.000 |",
        f"| config (`run_config(PipelineConfig)`) | {c:.2f} | {', '.join(f'{x:.2f}' for x in rep.config_ms)} | "
        f"{c / d:.3f} |",
        "",
        f"Per frame, the only step the config path adds is its counting sink (`Tally.write`): {rep.added_us:.1f} µs, "
        f"{100 * rep.added_us / 1000 / rep.stage_ms:.3f} % of the frame's stage time ({rep.stage_ms:.2f} ms); "
        "that figure is robust to machine load, the whole-run ratio above is not.",
        "",
        "Whole-run times are per frame of a run, building and closing included (the config path also opens the camera file and "
        "checks it against the video's first frame).",
        "",
        environment_line(rep.environment),
        "",
    ]
    return "\n".join(lines)
