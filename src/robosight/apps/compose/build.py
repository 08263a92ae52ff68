"""Building and running a pipeline from its config: the source, the stages, the sinks."""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from robosight.apps.compose.camera import load_camera_for
from robosight.apps.compose.config import (
    ArmStageConfig,
    BagSinkConfig,
    DdsSinkConfig,
    DetectStageConfig,
    FoxgloveSinkConfig,
    ImagesSinkConfig,
    JointStreamSinkConfig,
    LiveSinkConfig,
    LocateStageConfig,
    MarkersStageConfig,
    McapSinkConfig,
    PipelineConfig,
    RecordsSinkConfig,
    SourceConfig,
    TrackStageConfig,
    UndistortStageConfig,
    VideoSinkConfig,
    ViewerSinkConfig,
    sink_target,
)
from robosight.errors import InputError
from robosight.frames import Frame, Result


@dataclass
class Tally:
    """A sink counting what a run found: marker ids (every row), bodies, detection class names, track
    ids, and square candidates that did not decode (the wrong-dictionary hint)."""

    markers: Counter = field(default_factory=Counter)
    bodies: Counter = field(default_factory=Counter)
    objects: Counter = field(default_factory=Counter)
    track_ids: set = field(default_factory=set)
    undecoded: int = 0

    def write(self, frame: Frame, result: Result) -> None:
        if result.markers is not None:
            self.markers.update(result.markers.ids.tolist())
            self.undecoded += result.markers.undecoded
        self.bodies.update(b.body_name for b in result.body_poses)
        det = result.detections
        if det is not None:
            self.objects.update(det.names)
            if det.tracker_id is not None:
                self.track_ids.update(det.tracker_id.tolist())

    def close(self) -> None:
        pass


@dataclass
class Pipeline:
    """What :func:`build_pipeline` made: ready for :func:`robosight.pipeline.run_pipeline`."""

    config: PipelineConfig
    source: Any
    stages: list[Any]
    sinks: list[Any]
    tally: Tally
    camera: Any = None
    is_video: bool = False
    extras: dict[str, Any] = field(default_factory=dict)  # e.g. the depth lookup (its miss count)

    def close(self) -> None:
        """Release what was opened without running (sinks write nothing; the source is closed)."""
        for s in self.sinks:
            getattr(s, "discard", getattr(s, "close", lambda: None))()
        self.source.close()


def open_config_source(cfg: SourceConfig) -> tuple[Any, Any, bool]:
    """(source, camera model or None, is_video) for a source config."""
    from robosight.camera import load_camera
    from robosight.io import CameraSource, VideoSource, open_source

    kind = cfg.kind
    if kind in ("bag", "dds", "stream"):
        return open_network_source(cfg)
    if kind == "camera":
        device_text = cfg.input.split(":", 1)[1]
        device: int | str = int(device_text) if device_text.isdigit() else device_text
        cam = load_camera(cfg.camera) if cfg.camera is not None else None
        width = cfg.width or (cam.width if cam is not None else None)
        height = cfg.height or (cam.height if cam is not None else None)
        return CameraSource(device, cam, width=width, height=height, fps=cfg.fps), cam, True
    path = Path(cfg.input)
    check_file_input(path)
    cam = load_camera_for(cfg.camera, path) if cfg.camera is not None else None
    src = open_source(path, cam)
    return src, cam, isinstance(src, VideoSource)


#: Suffixes of ROS bag files (read only as ``bag:PATH`` inputs).
BAG_SUFFIXES = (".bag", ".mcap", ".db3")


def check_file_input(path: Path) -> None:
    """A file or folder input exists and is not a ROS bag given without ``bag:`` (which the image and
    video readers would only call unreadable); :class:`InputError` otherwise."""
    if not path.exists():
        raise InputError(f"input not found: {path}")
    if path.suffix.lower() in BAG_SUFFIXES or (path.is_dir() and (path / "metadata.yaml").is_file()):
        raise InputError(f"{path} looks like a ROS bag: give it as bag:{path}")


def open_network_source(cfg: SourceConfig) -> tuple[Any, Any, bool]:
    """(source, camera model or None, True) for a ``bag:``, ``dds:`` or stream URL input."""
    from robosight.camera import load_camera

    cam = load_camera(cfg.camera) if cfg.camera is not None else None
    kind, rest = cfg.kind, cfg.input.split(":", 1)[1]
    if kind == "bag":  # SourceConfig refused an empty path or topic
        from robosight.io.ros.bag_source import BagSource

        src: Any = BagSource(rest, topic=cfg.topic, depth_topic=cfg.depth_topic, camera=cam)
    elif kind == "dds":
        from robosight.io.ros.dds import DdsImageSource

        src = DdsImageSource(rest, compressed=rest.rstrip("/").endswith("/compressed"), camera=cam)
    else:
        from robosight.io.streams.urls import open_stream_source

        src = open_stream_source(cfg.input, camera=cam)
    return src, getattr(src, "camera", None) or cam, True


class NewFolders:
    """The folders that the outputs of ``targets`` (files or folders) would create: each target and its
    parents that do not exist yet, noted before anything is built. :meth:`remove_empty` removes those
    that are folders and empty, deepest first; a folder that existed before, or holds anything, is
    never touched (``os.rmdir`` only removes an empty folder)."""

    def __init__(self, targets: Iterable[Path | None]) -> None:
        absent = {p for t in targets if t is not None for p in _absent_chain(Path(t))}
        self.folders = sorted(absent, key=lambda p: len(p.parts), reverse=True)

    def remove_empty(self) -> None:
        """Remove each noted folder that is there, not a link, and empty (errors ignored: kept)."""
        for folder in self.folders:
            try:
                if folder.is_dir() and not folder.is_symlink():
                    folder.rmdir()
            except OSError:
                pass  # not empty (something was written, or someone else's file), or not ours to remove


def _absent_chain(target: Path) -> list[Path]:
    """``target`` (absolute) and its parents up to the first one that exists (not included)."""
    chain = []
    p = target.absolute()  # as the sinks use it: no ~ expansion
    while not os.path.lexists(p) and p != p.parent:
        chain.append(p)
        p = p.parent
    return chain


@contextmanager
def removing_new_empty_folders(config: PipelineConfig) -> Iterator[None]:
    """Run the block; on every exit (done, failed, interrupted) remove the folders that ``config``'s
    sinks created and left empty (:class:`NewFolders`): a run that wrote nothing leaves no new folder."""
    new = NewFolders(sink_target(s) for s in config.sinks)
    try:
        yield
    finally:
        new.remove_empty()


def build_pipeline(config: PipelineConfig) -> Pipeline:
    """Open the source and make the stages and sinks of ``config``; every output is checked (and an
    existing one refused unless ``config.overwrite``) before anything runs. If that fails, the folders
    the sinks made for their outputs are removed again (see :class:`NewFolders`)."""
    from robosight.detect.factory import make_detector

    new = NewFolders(sink_target(s) for s in config.sinks)
    # Models first: a bad model is named before the input is opened (and before any camera check).
    detectors = {k: make_detector(s.model, imgsz=s.imgsz, conf=s.conf, iou=s.iou, classes=s.classes,
                                  threads=s.threads, names=s.names)
                 for k, s in enumerate(config.stages) if isinstance(s, DetectStageConfig)}
    src, cam, is_video = open_config_source(config.source)
    try:
        stages, record, header, annotate, extras = _stages(config, cam, is_video, detectors, src)
        sinks = _sinks(config, src, record, header, annotate, cam, extras)
    except BaseException:
        src.close()
        new.remove_empty()
        raise
    tally = Tally()
    return Pipeline(config, src, stages, sinks, tally, cam, is_video, extras)


def _stages(config: PipelineConfig, cam: Any, is_video: bool, detectors: dict[int, Any], src: Any = None):  # noqa: C901
    from robosight.io.sinks import detection_record, pose_record

    stages: list[Any] = []
    record: Callable = pose_record
    header: dict[str, Any] = {}
    annotate: Callable | None = None
    extras: dict[str, Any] = {}
    camera_file = str(config.source.camera) if config.source.camera is not None else None
    # A camera the source brought (a bag's CameraInfo) has no file to name: the header carries the model.
    own_camera = ({} if camera_file is not None or cam is None else
                  {"camera": {"K": cam.K.tolist(), "dist": cam.dist.tolist(), "size": list(cam.size)}})
    for k, s in enumerate(config.stages):
        problem = stage_problem(config, k, cam is not None)
        if problem is not None:
            raise InputError(problem)
        if isinstance(s, MarkersStageConfig):
            from robosight.markers import MarkerDetector, load_body
            from robosight.markers.stage import (
                BodyPoseStage,
                MarkerDetectStage,
                MarkerPoseStage,
            )
            from robosight.viz import annotate_markers

            detector = MarkerDetector(s.dictionary, s.corner_refinement)
            bodies = [load_body(b) for b in s.bodies]
            video = is_video and s.video_mode
            stages.append(MarkerPoseStage(detector, s.marker_length_m, cam, video=video, smooth=is_video and s.smooth)
                          if s.marker_length_m is not None else MarkerDetectStage(detector, cam, video=video))
            if bodies:
                stages.append(BodyPoseStage(bodies, cam))
            length = s.marker_length_m
            annotate = lambda f, r, length=length: annotate_markers(f, r, length)  # noqa: E731
            header = {"dictionary": s.dictionary, "poses": length is not None, "marker_length_m": length,
                      "camera_file": camera_file, **own_camera}
        elif isinstance(s, DetectStageConfig):
            from robosight.detect.stage import DetectStage
            from robosight.viz import annotate_detections

            detector = detectors[k]
            stages.append(DetectStage(detector))
            record, annotate = detection_record, annotate_detections
            header = {"format": "robosight.detections", "units": {"t": "s", "xyxy_px": "px", "position_cam_m": "m"},
                      "model": str(s.model), "class_names": list(detector.class_names), "camera_file": camera_file}
        elif isinstance(s, LocateStageConfig):
            from robosight.detect.stage import DepthLocateStage, WidthLocateStage

            T_base_cam = None
            if s.handeye is not None:
                from robosight.calib.handeye import load_hand_eye

                he = load_hand_eye(s.handeye)
                if he.setup != "eye_to_hand":
                    raise InputError(f"{s.handeye}: handeye needs an eye_to_hand result (T_base_cam), got {he.setup}")
                T_base_cam = he.transform
            if s.depth == "source":
                depth_for = getattr(src, "depth_for", None)
                if depth_for is None:
                    raise InputError(f"stages[{k}].depth: source needs a bag input with source.depth_topic")
                stages.append(DepthLocateStage(cam, depth_for, T_base_cam=T_base_cam))
            elif s.depth is not None:
                from robosight.io.depth import DepthLookup

                lookup = DepthLookup(s.depth, s.depth_scale_m)
                extras["depth_lookup"] = lookup
                stages.append(DepthLocateStage(cam, lookup, T_base_cam=T_base_cam))
            else:
                stages.append(WidthLocateStage(cam, s.object_width_m, T_base_cam=T_base_cam))  # type: ignore[arg-type]
        elif isinstance(s, UndistortStageConfig):
            camera_model = cam
            annotate = lambda f, r, c=camera_model: c.undistort_image(f.image)  # noqa: E731
        elif isinstance(s, ArmStageConfig):
            from robosight.apps.arm import ArmTrackStage, arm_record
            from robosight.robot import load_arm
            from robosight.viz.draw import annotate_arm

            arm = load_arm(s.arm)
            stage = ArmTrackStage(arm, cam, method=s.method, video=is_video)
            stages.append(stage)
            extras["arm"] = arm
            extras["arm_stage"] = stage
            record, annotate = arm_record, annotate_arm
            header = {"format": "robosight.arm_track", "arm": arm.name, "arm_file": str(s.arm),
                      "camera_file": camera_file, **own_camera, "method": s.method, "joint_names": list(stage.joint_names),
                      "units": {"t": "s", "q_rad": "rad", "q_deg": "deg", "xyz_m": "m"}}
        elif isinstance(s, TrackStageConfig):
            from robosight.track.factory import make_tracker, resolve_cmc
            from robosight.track.stage import TrackStage

            cmc = resolve_cmc(s.tracker, s.cmc)
            stages.append(TrackStage(make_tracker(s.tracker, cmc=cmc)))
            annotate = TrailAnnotator(s.trail)
            header = {"format": "robosight.detections", "units": {"t": "s", "xyxy_px": "px"},
                      "model": header.get("model"), "class_names": header.get("class_names"),
                      "tracker": s.tracker, "cmc": cmc}
            if s.offline:
                header.update(offline=True, max_gap=s.max_gap, smooth=s.smooth, link=s.link)
    return stages, record, header, annotate, extras


def stage_problem(config: PipelineConfig, k: int, has_camera: bool) -> str | None:
    """Why ``config.stages[k]`` cannot run (``has_camera``: whether the source has a camera model: the
    config's ``source.camera``, or a bag's own CameraInfo), or None. The build refuses it before making
    the stage; ``robosight run --dry-run`` asks the same, with ``has_camera`` unknown (True) for inputs it
    does not open."""
    s = config.stages[k]
    if isinstance(s, MarkersStageConfig):
        if s.marker_length_m is not None and not has_camera:
            return f"stages[{k}].marker_length_m needs source.camera (a camera model) to solve poses"
        if s.bodies and (not has_camera or s.marker_length_m is None):
            return f"stages[{k}].bodies needs source.camera and marker_length_m"
    elif isinstance(s, LocateStageConfig):
        if not has_camera:
            return f"stages[{k}] (locate) needs source.camera: 3-D positions need a camera model"
        if s.depth == "source" and (config.source.kind != "bag" or not config.source.depth_topic):
            return f"stages[{k}].depth: source needs a bag input with source.depth_topic"
    elif isinstance(s, UndistortStageConfig) and not has_camera:
        return f"stages[{k}] (undistort) needs source.camera: the lens to remove"
    elif isinstance(s, ArmStageConfig) and not has_camera:
        return f"stages[{k}] (arm) needs source.camera: joint angles need a camera model"
    return None


class TrailAnnotator:
    """Draws tracked boxes with a trail of each track's last ``trail`` centres (stateful: one per video)."""

    def __init__(self, trail: int) -> None:
        from collections import deque

        self.trail = int(trail)
        self._trails: dict[int, deque] = {}
        self._last_seen: dict[int, int] = {}
        self._step = 0
        self._deque = deque

    def __call__(self, frame: Frame, result: Result):
        from robosight.viz.draw import draw_tracks

        det = result.detections
        assert det is not None  # drawn after the track stage
        self._step += 1
        if det.tracker_id is not None and self.trail > 0:
            centres = (det.xyxy[:, :2] + det.xyxy[:, 2:]) / 2
            for tid, (x, y) in zip(det.tracker_id.tolist(), centres.tolist()):
                self._trails.setdefault(tid, self._deque(maxlen=self.trail)).append((x, y))
                self._last_seen[tid] = self._step
            for tid in [t for t, s in self._last_seen.items() if self._step - s >= self.trail]:
                del self._trails[tid], self._last_seen[tid]
        assert frame.image is not None
        return draw_tracks(frame.image.copy(), det, {k: list(v) for k, v in self._trails.items()})


def _sinks(config: PipelineConfig, src: Any, record: Callable, header: dict, annotate: Callable | None,
           cam: Any, extras: dict[str, Any]) -> list[Any]:
    from robosight.io import JsonlSink, VideoSink
    from robosight.io.sinks import ImageFolderSink

    sinks: list[Any] = []
    try:
        for s in config.sinks:
            if isinstance(s, RecordsSinkConfig):  # PipelineConfig refused records of an undistort pipeline
                sinks.append(JsonlSink(s.path, record, header=header, overwrite=config.overwrite))
            elif isinstance(s, VideoSinkConfig):
                fps = s.fps or getattr(src, "fps", 0) or 30.0
                sinks.append(VideoSink(s.path, fps, annotate, overwrite=config.overwrite, codec=s.codec))
            elif isinstance(s, ImagesSinkConfig):
                sinks.append(ImageFolderSink(s.folder, annotate, s.suffix, getattr(src, "paths", None), config.overwrite))
            elif isinstance(s, ViewerSinkConfig):
                from robosight.apps.arm import ArmViewerSink
                from robosight.viz.viewer import ArmViewer

                v = ArmViewer(extras["arm"].link_names, recording_path=s.rrd, serve_web=s.serve,
                              web_port=0 if s.serve else 9090, grpc_port=0 if s.serve else None,
                              camera_matrix=cam.K, keep_serving=s.serve, overwrite=config.overwrite)
                extras.setdefault("viewers", []).append(v)
                if v.web_url:
                    extras.setdefault("servers", []).append(("viewer", v.web_url))
                sinks.append(ArmViewerSink(v, image_every=s.image_every))
            elif isinstance(s, JointStreamSinkConfig):
                from robosight.apps.arm import JointStreamSink
                from robosight.io.joint_stream import JointStreamServer
                from robosight.io.live.access import url_host

                server = JointStreamServer(s.host, s.port, token=s.token)
                extras["joint_stream"] = server
                sinks.append(JointStreamSink(server))
                # The port bound (a free one for port 0), as the live view and Foxglove list theirs.
                extras.setdefault("servers", []).append(
                    ("joint stream", f"tcp://{url_host(server.host)}:{server.port} (NDJSON"
                     + (", token required)" if server.requires_token else ")")))
            else:
                sinks.append(_outside_sink(s, config, record, annotate, cam, extras))
    except BaseException:
        for sink in sinks:
            getattr(sink, "discard", sink.close)()  # nothing ran: nothing may replace a file
        for v in extras.get("viewers", []):
            v.shutdown()
        raise
    return sinks


def _outside_sink(s: Any, config: PipelineConfig, record: Callable, annotate: Callable | None, cam: Any,
                  extras: dict[str, Any]) -> Any:
    """The sinks that talk to the outside: ROS bags, DDS topics, MCAP, Foxglove, the live view."""
    if isinstance(s, BagSinkConfig):
        from robosight.io.ros.bag_sink import RECORD_KINDS, RosBagSink

        return RosBagSink(s.path, s.record or RECORD_KINDS, prefix=s.prefix, annotate=annotate,
                          overwrite=config.overwrite)
    if isinstance(s, DdsSinkConfig):
        from robosight.io.ros.dds import DdsSink

        return DdsSink(s.image_topic, s.detections_topic, domain_id=s.domain_id, loopback=s.loopback,
                       compressed=s.compressed)
    if isinstance(s, LiveSinkConfig):
        from robosight.io.live import LiveSink

        # The live sink draws in its own thread, only the frames it sends: a stateful annotator (trails)
        # must be its own instance, not the video sink's.
        live_annotate = TrailAnnotator(annotate.trail) if isinstance(annotate, TrailAnnotator) else annotate
        sink = LiveSink({"host": s.host, "port": s.port, "token": s.token}, record, live_annotate, s.quality,
                        s.max_width, keep_serving=s.keep_serving)
        extras.setdefault("servers", []).append(("live view", sink.url))
        return sink
    if isinstance(s, (McapSinkConfig, FoxgloveSinkConfig)):
        from robosight.io.ros.foxglove_scene import SceneOptions
        from robosight.io.ros.foxglove_sinks import FoxgloveLiveSink, FoxgloveMcapSink

        lengths = [st.marker_length_m for st in config.stages if isinstance(st, MarkersStageConfig)]
        options = SceneOptions(marker_length_m=lengths[0] if lengths else None)
        if isinstance(s, McapSinkConfig):
            return FoxgloveMcapSink(s.path, annotate, overwrite=config.overwrite, options=options)
        fox = FoxgloveLiveSink(s.host, s.port, options=options)  # the config allows only loopback, no token
        extras.setdefault("servers", []).append(("foxglove", fox.url))
        return fox
    raise InputError(f"sink type {s.type!r} is not available in this build")


def frames_within(source: Iterable[Frame], duration_s: float | None) -> Iterator[Frame]:
    """The frames of ``source`` until ``duration_s`` seconds of source time have passed (all if None)."""
    t0 = None
    for frame in source:
        if duration_s is not None:
            t0 = frame.t if t0 is None else t0
            if frame.t - t0 >= duration_s:
                return
        yield frame


@dataclass
class RunSummary:
    """What :func:`run_config` did: the runner's stats, the pipeline (its sinks know what they wrote)
    and the tally of what was found."""

    stats: Any
    pipeline: Pipeline

    @property
    def tally(self) -> Tally:
        return self.pipeline.tally


def run_config(config: PipelineConfig, progress: bool = False, description: str = "frames",
               on_ready: Callable[[Pipeline], None] | None = None) -> RunSummary:
    """Build and run ``config``; the source and every sink are closed on every exit path, and a folder
    the run created for its outputs but left empty is removed (:func:`removing_new_empty_folders`).
    ``on_ready`` is called with the built pipeline before the first frame (e.g. to print the servers'
    addresses: every serving sink, live view, Foxglove, joint stream and the arm's web viewer, is listed
    in ``pipeline.extras["servers"]`` as ``(name, url)``, with the port it bound)."""
    with removing_new_empty_folders(config):
        return _run_config(config, progress, description, on_ready)


def _run_config(config: PipelineConfig, progress: bool, description: str,
                on_ready: Callable[[Pipeline], None] | None) -> RunSummary:
    from robosight.apps.compose.offline import offline_track_stage, run_offline
    from robosight.pipeline import run_pipeline

    track = offline_track_stage(config)
    if track is not None:
        return run_offline(config, track, progress, description, on_ready)  # type: ignore[no-any-return]
    pipe = build_pipeline(config)
    if on_ready is not None:
        try:
            on_ready(pipe)
        except BaseException:
            pipe.close()
            raise
    stats = run_pipeline(limited(pipe.source, config.source.duration_s), pipe.stages, [*pipe.sinks, pipe.tally],
                         max_frames=config.source.max_frames, progress=progress, description=description)
    return RunSummary(stats, pipe)


def limited(source: Any, duration_s: float | None) -> Any:
    """``source``, or a view of it that stops after ``duration_s`` seconds of its own time."""
    return source if duration_s is None else _Limited(source, duration_s)


class _Limited:
    """A source stopped after a duration of its own time (``len`` and ``close`` pass through)."""

    def __init__(self, source: Any, duration_s: float) -> None:
        self.source = source
        self.duration_s = duration_s
        self.camera = getattr(source, "camera", None)
        self.fps = getattr(source, "fps", 0.0)

    def __iter__(self) -> Iterator[Frame]:
        return frames_within(self.source, self.duration_s)

    def __len__(self) -> int:
        return len(self.source)

    def interrupt(self) -> None:
        interrupt = getattr(self.source, "interrupt", None)
        if interrupt is not None:
            interrupt()

    def close(self) -> None:
        self.source.close()

