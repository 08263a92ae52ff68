"""One way to build a pipeline: a typed config (source, stages, sinks) -> :class:`Pipeline` -> run.

The CLI's pipeline commands (``markers detect``, ``detect``, ``track run``) fill a :class:`PipelineConfig`
from their flags, ``robosight run pipeline.yaml`` fills it from YAML, and Python users fill it directly;
all three then call :func:`build_pipeline` and :func:`run_config`, so each job has one implementation and
``--print-config`` can always show the YAML that reproduces a command.

A config in YAML::

    source: {input: run.mp4, camera: cam.yaml}        # or camera:0 with width/height/fps, a folder, an image
    stages:
      - {type: markers, dictionary: 6x6_250, marker_length_m: 0.05}
    sinks:
      - {type: records, path: out/poses.jsonl}
      - {type: video, path: out/run_markers.mp4}

Stages: ``markers`` (ids, corners and, with ``marker_length_m`` and a camera, poses; ``bodies``),
``detect`` (any model :func:`robosight.detect.factory.make_detector` takes), ``locate`` (3-D positions from
``depth`` images or a known ``object_width_m``; needs a camera), ``track`` (persistent ids). Sinks:
``records`` (JSONL: ``robosight.poses`` after markers, ``robosight.detections`` after detect/track),
``video`` (annotated MP4), ``images`` (annotated images, one per input, in a folder).
Every value is validated when the config is made; errors name the YAML path (``stages[1].conf``).
"""

from robosight.apps.compose import config
from robosight.apps.compose.build import (
    NewFolders,
    Pipeline,
    RunSummary,
    Tally,
    TrailAnnotator,
    build_pipeline,
    frames_within,
    open_config_source,
    removing_new_empty_folders,
    run_config,
    stage_problem,
)
from robosight.apps.compose.camera import first_image, load_camera_for
from robosight.apps.compose.config import *  # noqa: F403
from robosight.apps.compose.dry_run import check_runnable, dry_run_report
from robosight.apps.compose.loading import config_from_data, load_config

# The config models are listed once, in config.py.
__all__ = [
    "NewFolders", "Pipeline", "RunSummary", "Tally", "TrailAnnotator", "build_pipeline", "check_runnable",
    "config_from_data", "dry_run_report", "first_image", "frames_within", "load_camera_for", "load_config",
    "open_config_source", "removing_new_empty_folders", "run_config", "stage_problem",
]
__all__ += config.__all__
