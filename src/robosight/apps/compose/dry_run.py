"""What ``robosight run --dry-run`` checks: what the run would refuse before its first frame, found
without opening, loading or writing anything.

:func:`check_runnable` goes through a config in the order :func:`~robosight.apps.compose.build_pipeline`
does (models, the input, the camera file, the files the stages name, then every output), so its first
error is the run's, with the run's message:

* what the build refuses of a stage (:func:`~robosight.apps.compose.build.stage_problem`: poses, 3-D
  positions, undistortion and arms need a camera model);
* the input, when it is a file or a folder (a folder must hold images); a live camera, a stream URL, a
  bag or a DDS topic is only opened by the run, and :func:`dry_run_report` says it was not checked;
* the model files (``.onnx``, ``.pt``; not loaded), the camera file, body files, arm files, hand-eye
  files and depth images named in the config exist;
* every output can be written, by the rule the sinks apply when they are made (``check_writable``, a
  bag's folder rule): an existing one is refused unless ``overwrite``. A missing folder is not made (the
  run makes it): the nearest folder that exists must be writable instead.

Contents are not checked (a camera file that does not parse, a model that does not load, a video that
does not decode fail only in the run). Relative paths are relative to the current folder, as in the run.
"""

from __future__ import annotations

import os
from pathlib import Path

from robosight.apps.compose.build import check_file_input, stage_problem
from robosight.apps.compose.config import (
    ArmStageConfig,
    BagSinkConfig,
    DetectStageConfig,
    ImagesSinkConfig,
    LocateStageConfig,
    MarkersStageConfig,
    PipelineConfig,
    ViewerSinkConfig,
    describe_graph,
    sink_target,
)
from robosight.errors import InputError

__all__ = ["check_runnable", "dry_run_report"]


def dry_run_report(config: PipelineConfig) -> str:
    """:func:`check_runnable`, then the graph (:func:`describe_graph`) whose last line names the outputs
    that exist (replaced: ``overwrite``) or says there are none. Raises the run's error otherwise."""
    return describe_graph(config, existing=check_runnable(config))


def check_runnable(config: PipelineConfig) -> list[Path]:
    """Check what the run of ``config`` would refuse before its first frame (see the module docstring),
    without opening, loading or writing anything; :class:`InputError` (the run's message) on the first
    problem. Returns the outputs that exist and that the run will replace (only with ``overwrite``)."""
    for stage in config.stages:
        if isinstance(stage, DetectStageConfig):
            _check_model(stage)
    if config.source.kind == "file":
        check_file_input(Path(config.source.input))
    if config.source.camera is not None:
        _check_camera_file(Path(config.source.camera))
    inputs = _input_images(config)
    # Only a bag, stream or topic can bring its own camera model (a bag's CameraInfo): not known here.
    has_camera = config.source.camera is not None or config.source.kind in ("bag", "dds", "stream")
    for k, stage in enumerate(config.stages):
        problem = stage_problem(config, k, has_camera)
        if problem is not None:
            raise InputError(problem)
        if isinstance(stage, MarkersStageConfig):
            for body in stage.bodies:
                _check_text_file(body, "body file")
        elif isinstance(stage, ArmStageConfig):
            _check_text_file(stage.arm, "arm file")
        elif isinstance(stage, LocateStageConfig):
            if stage.handeye is not None:
                _check_text_file(stage.handeye, "hand-eye file")
            if stage.depth is not None and stage.depth != "source":
                from robosight.io.depth import DepthLookup

                DepthLookup(stage.depth)  # lists a folder, reads no image
    existing: list[Path] = []
    for sink in config.sinks:
        existing += _check_output(sink, config.overwrite, inputs)
    return existing


def _check_model(stage: DetectStageConfig) -> None:
    """A model file exists (the detector backends' messages; nothing is imported or loaded)."""
    from robosight.detect.factory import MODEL_HELP
    from robosight.files import regular_file

    text = str(stage.model)
    low = text.lower()
    if low == "hog" or low.startswith(("color:", "colour:")):
        return
    path = Path(text)
    suffix = path.suffix.lower()
    if suffix == ".onnx":
        if not path.exists():
            raise InputError(f"model file not found: {path} (pass the path of an existing .onnx file)")
        regular_file(path, "model file")
        if stage.names is not None:
            _check_text_file(stage.names, "class names file")
    elif suffix == ".pt":
        if "://" in text:
            raise InputError(f"model_path must be a local .pt or .onnx file, not a URL: {text}")
        if not path.expanduser().is_file():
            raise InputError(f"model file not found: {path.expanduser()} (pass the path of an existing .pt or .onnx "
                             "file; robosight never downloads weights)")
    else:
        raise InputError(f"--model '{text}' is not {MODEL_HELP}")


def _input_images(config: PipelineConfig) -> list[Path] | None:
    """The input images of a file or folder input (what an images sink names its outputs after; a
    folder must hold some, as the run requires), None for a video or an input that is not a file."""
    from robosight.imagefile import VIDEO_SUFFIXES
    from robosight.io.sources import ImageFolderSource

    if config.source.kind != "file":
        return None
    path = Path(config.source.input)
    if path.is_dir():
        return list(ImageFolderSource(path).paths)  # lists the folder, reads no image
    if path.suffix.lower() in VIDEO_SUFFIXES:
        return None
    return list(ImageFolderSource.from_files([path]).paths)


def _check_camera_file(path: Path) -> None:
    if not path.exists():
        raise InputError(f"camera file not found: {path}")
    if not path.is_file():
        raise InputError(f"camera file path is not a file: {path}")


def _check_text_file(path: str | Path, what: str) -> None:
    """What :func:`robosight.fileformat.read_text_file` refuses before it reads."""
    p = Path(path)
    if p.is_dir():
        raise InputError(f"{what} {p} is a folder, not a file")
    if not p.is_file():
        raise InputError(f"{what} not found: {p}")


def _check_output(sink: object, overwrite: bool, inputs: list[Path] | None) -> list[Path]:
    """The rule the sink applies when the run makes it, without making its folders; the outputs of it
    that exist (then ``overwrite``)."""
    target = sink_target(sink)
    if target is None:
        return []
    if isinstance(sink, ImagesSinkConfig):
        from robosight.io.sinks import output_names

        if target.exists() and not target.is_dir():
            raise InputError(f"{target} exists and is not a folder")
        names = output_names(inputs, sink.suffix) if inputs else {}
        return [p for p in (target / n for n in names.values()) if _writable(p, overwrite)]
    if isinstance(sink, BagSinkConfig):
        from robosight.io.ros.bag_sink import check_bag_writable

        if _parent_made_by_run(target):
            return []
        there = target.exists() or target.is_symlink()
        check_bag_writable(target, overwrite)  # its folder exists: makes nothing
        return [target] if there else []
    if isinstance(sink, ViewerSinkConfig) and target.is_dir():
        raise InputError(f"recording_path must name a file, not a folder: {target}")
    return [target] if _writable(target, overwrite) else []


def _writable(path: Path, overwrite: bool) -> bool:
    """:func:`robosight.files.check_writable` as the sinks call it (``make_parents``), but with a missing
    folder checked instead of made; whether ``path`` exists (it is then replaced: ``overwrite``)."""
    from robosight.files import check_writable

    if _parent_made_by_run(path):
        return False
    there = path.exists() or path.is_symlink()
    check_writable(path, overwrite)  # its folder exists: makes nothing
    return there


def _parent_made_by_run(path: Path) -> bool:
    """True if the folder of ``path`` is missing and the run can make it (the nearest folder above that
    exists is writable; :class:`InputError` as the run's ``mkdir`` would give otherwise); False if the
    folder exists (or is in the way: :func:`robosight.files.check_writable` then says so)."""
    parent = path.parent
    if os.path.lexists(parent):
        return False
    above = parent.absolute().parent
    while not os.path.lexists(above) and above != above.parent:
        above = above.parent
    if not above.is_dir():
        raise InputError(f"cannot create folder {parent}: Not a directory")
    if not os.access(above, os.W_OK | os.X_OK):
        raise InputError(f"cannot create folder {parent}: Permission denied")
    return True
