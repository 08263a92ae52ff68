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

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from robosight.checks import check_number
from robosight.errors import FileFormatError, InputError, RobosightError
from robosight.frames import Frame, Result

# ---- the config ---------------------------------------------------------------------------------------


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


def _number(name: str, value: Any, check: str | None = None) -> Any:
    if value is None:
        return None
    try:
        return check_number(check or name, value)
    except RobosightError as exc:
        raise ValueError(getattr(exc, "problem", str(exc))) from None


class SourceConfig(_Model):
    """Where frames come from. ``input``: an image, a folder of images, a video file, or a live camera
    ``camera:N`` / ``camera:/dev/videoN`` (then ``width``, ``height``, ``fps`` ask the device for a mode).
    ``camera``: a camera model file (checked against the input's image size). ``max_frames`` and
    ``duration_s`` stop a run (live ones included) after that many frames or seconds of source time."""

    input: str
    camera: Path | None = None
    width: int | None = None
    height: int | None = None
    fps: float | None = None
    max_frames: int | None = None
    duration_s: float | None = None

    @field_validator("width", "height", "max_frames", "fps", "duration_s")
    @classmethod
    def _numbers(cls, v: Any, info: Any) -> Any:
        return _number(info.field_name, v)

    @property
    def is_live(self) -> bool:
        return self.input.startswith("camera:")


class MarkersStageConfig(_Model):
    """Fiducial markers; poses when ``marker_length_m`` is given (needs ``source.camera``)."""

    type: Literal["markers"] = "markers"
    dictionary: str = "6x6_250"
    marker_length_m: float | None = None
    video_mode: bool = True
    smooth: bool = False
    bodies: list[Path] = Field(default_factory=list)

    @field_validator("marker_length_m")
    @classmethod
    def _length(cls, v: Any) -> Any:
        return _number("marker_length_m", v)


class DetectStageConfig(_Model):
    """An object detector (``model``: .onnx, .pt, ``hog``, ``color:red,green``)."""

    type: Literal["detect"] = "detect"
    model: str
    imgsz: int | None = None
    conf: float | None = None
    iou: float | None = None
    classes: list[str] | None = None
    names: Path | None = None
    threads: int = 1

    @field_validator("imgsz")
    @classmethod
    def _imgsz(cls, v: Any) -> Any:
        return _number("imgsz", v)

    @field_validator("conf")
    @classmethod
    def _conf(cls, v: Any) -> Any:
        return _number("confidence", v)

    @field_validator("iou")
    @classmethod
    def _iou(cls, v: Any) -> Any:
        return _number("iou_threshold", v)

    @field_validator("threads")
    @classmethod
    def _threads(cls, v: Any) -> Any:
        return _number("threads", v)


class LocateStageConfig(_Model):
    """3-D positions of the detections: from registered ``depth`` images (a file or folder) or, without
    depth, from a known ``object_width_m``; ``handeye`` (an eye-to-hand result) adds the robot base frame."""

    type: Literal["locate"] = "locate"
    depth: Path | None = None
    depth_scale_m: float | None = None
    object_width_m: float | None = None
    handeye: Path | None = None

    @field_validator("depth_scale_m", "object_width_m")
    @classmethod
    def _numbers(cls, v: Any, info: Any) -> Any:
        return _number(info.field_name, v)

    @model_validator(mode="after")
    def _one_way(self) -> LocateStageConfig:
        if (self.depth is None) == (self.object_width_m is None):
            raise ValueError("give either depth or object_width_m")
        return self


class TrackStageConfig(_Model):
    """Persistent ids for the detections (``botsort``, ``bytetrack``, ``sort``, ``ocsort``); ``cmc``:
    camera-motion compensation; ``trail``: frames of trail drawn in annotated outputs."""

    type: Literal["track"] = "track"
    tracker: Literal["botsort", "bytetrack", "sort", "ocsort"] = "botsort"
    cmc: bool = False
    trail: int = 30

    @field_validator("trail")
    @classmethod
    def _trail(cls, v: int) -> int:
        if v < 0:
            raise ValueError("must be >= 0 frames")
        return v


class UndistortStageConfig(_Model):
    """Resample each frame into the ideal pinhole camera of ``source.camera`` (same K, no distortion):
    what the ``video`` and ``images`` sinks then write. No records."""

    type: Literal["undistort"] = "undistort"


class ArmStageConfig(_Model):
    """A robot arm's joint angles from the markers on its links (``arm``: the arm YAML; needs
    ``source.camera``); ``method``: ``fit`` (whole-arm fit), ``relative`` (per-link poses) or ``both``."""

    type: Literal["arm"] = "arm"
    arm: Path
    method: Literal["fit", "relative", "both"] = "fit"


StageConfig = Annotated[
    Union[MarkersStageConfig, DetectStageConfig, LocateStageConfig, TrackStageConfig, ArmStageConfig,
          UndistortStageConfig],
    Field(discriminator="type"),
]


class RecordsSinkConfig(_Model):
    type: Literal["records"] = "records"
    path: Path


class VideoSinkConfig(_Model):
    type: Literal["video"] = "video"
    path: Path
    fps: float | None = None  # default: the source's, else 30

    @field_validator("fps")
    @classmethod
    def _fps(cls, v: Any) -> Any:
        return _number("fps", v)


class ImagesSinkConfig(_Model):
    type: Literal["images"] = "images"
    folder: Path
    suffix: str = ".png"


class ViewerSinkConfig(_Model):
    """The live 3-D viewer of an arm (rerun): ``serve`` its web viewer on 127.0.0.1 and/or record to
    ``rrd``; the camera image every ``image_every``-th frame."""

    type: Literal["viewer"] = "viewer"
    serve: bool = False
    rrd: Path | None = None
    image_every: int = 10


class JointStreamSinkConfig(_Model):
    """Joint angles as NDJSON over TCP (:mod:`robosight.io.joint_stream`); ``port`` 0 picks a free one;
    any ``host`` but loopback needs ``token``."""

    type: Literal["joint_stream"] = "joint_stream"
    port: int = 0
    host: str = "127.0.0.1"
    token: str | None = None

    @field_validator("port")
    @classmethod
    def _port(cls, v: int) -> int:
        if not 0 <= v <= 65535:
            raise ValueError("must be a port number 0..65535")
        return v


SinkConfig = Annotated[
    Union[RecordsSinkConfig, VideoSinkConfig, ImagesSinkConfig, ViewerSinkConfig, JointStreamSinkConfig],
    Field(discriminator="type"),
]


class PipelineConfig(_Model):
    """A whole job: one source, stages in order, sinks. ``overwrite``: replace existing outputs."""

    source: SourceConfig
    stages: list[StageConfig]
    sinks: list[SinkConfig] = Field(default_factory=list)
    overwrite: bool = False

    @model_validator(mode="after")
    def _order(self) -> PipelineConfig:
        kinds = [s.type for s in self.stages]
        if not kinds:
            raise ValueError("a pipeline needs at least one stage")
        for alone in ("markers", "arm", "undistort"):
            if alone in kinds and len(kinds) > 1:
                raise ValueError(f"{alone} runs alone (each pipeline writes one record format)")
        arm_sinks = {s.type for s in self.sinks} & {"viewer", "joint_stream"}
        if arm_sinks and "arm" not in kinds:
            raise ValueError(f"{', '.join(sorted(arm_sinks))} sinks need an arm stage")
        for k, kind in enumerate(kinds):
            if kind in ("locate", "track") and "detect" not in kinds[:k]:
                raise ValueError(f"stages[{k}] ({kind}) needs a detect stage before it")
        return self

    def to_yaml(self) -> str:
        """The YAML that reproduces this config (defaults left out)."""
        import yaml

        data = self.model_dump(mode="json", exclude_defaults=True)
        data["stages"] = [{"type": s.type, **s.model_dump(mode="json", exclude_defaults=True)} for s in self.stages]
        data["sinks"] = [{"type": s.type, **s.model_dump(mode="json", exclude_defaults=True)} for s in self.sinks]
        return yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=110)


def config_from_data(data: Any, where: str = "config") -> PipelineConfig:
    """Validate a parsed YAML/JSON mapping; :class:`FileFormatError` naming the path of the bad value
    (``stages[2].model``) on the first error."""
    if not isinstance(data, dict):
        raise FileFormatError(where, None, f"a pipeline config is a mapping with source, stages and sinks, got {type(data).__name__}")
    try:
        return PipelineConfig.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in err["loc"] if p not in _UNION_TAGS).lstrip(".")
        msg = err["msg"].removeprefix("Value error, ")
        value = err.get("input")
        shown = (f" (got {value!r})" if value is not None and not isinstance(value, (dict, list)) and "got " not in msg
                 else "")
        raise FileFormatError(where, loc or None, f"{msg}{shown}") from None


_UNION_TAGS = {"markers", "detect", "locate", "track", "arm", "undistort", "records", "video", "images", "viewer", "joint_stream"}


def load_config(path: str | Path, overrides: Iterable[str] = ()) -> PipelineConfig:
    """A pipeline config from a YAML file, with ``key=value`` overrides (``stages[0].conf=0.4``,
    ``source.input=other.mp4``; values are YAML)."""
    from robosight.files import regular_file
    from robosight.yamlio import read_text_file

    p = regular_file(path, "pipeline config")
    import yaml

    try:
        data = yaml.safe_load(read_text_file(p, "pipeline config")[1])
    except yaml.YAMLError as exc:
        raise FileFormatError(p, None, f"not valid YAML: {str(exc).splitlines()[0]}") from None
    for item in overrides:
        _apply_override(data, item)
    return config_from_data(data, str(p))


def _apply_override(data: Any, item: str) -> None:
    import re

    import yaml

    if "=" not in item:
        raise InputError(f"an override looks like key=value (e.g. stages[0].conf=0.4), got {item!r}")
    key, text = item.split("=", 1)
    parts = [int(p) if p.isdigit() else p for p in re.split(r"\.|\[|\]", key) if p]
    if not parts or not isinstance(data, dict):
        raise InputError(f"cannot set {key!r}")
    node = data
    for part, nxt in zip(parts[:-1], parts[1:]):
        try:
            node = node[part]
        except (KeyError, IndexError, TypeError):
            if isinstance(part, str) and isinstance(node, dict):
                node[part] = [] if isinstance(nxt, int) else {}
                node = node[part]
            else:
                raise InputError(f"cannot set {key!r}: {part!r} does not exist") from None
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        value = text
    last = parts[-1]
    try:
        node[last] = value
    except (IndexError, TypeError):
        raise InputError(f"cannot set {key!r}: {last!r} does not exist") from None


def describe_graph(config: PipelineConfig) -> str:
    """The pipeline as text, one line per node: source, stages, sinks (``robosight run --dry-run``)."""
    src = config.source
    lines = [f"source  {src.input}" + (f"  camera {src.camera}" if src.camera else "")
             + (f"  max {src.max_frames} frames" if src.max_frames else "")
             + (f"  max {src.duration_s:g} s" if src.duration_s else "")]
    for k, s in enumerate(config.stages):
        params = ", ".join(f"{a}={v}" for a, v in s.model_dump(mode="json", exclude_defaults=True).items() if a != "type")
        lines.append(f"  -> stages[{k}] {s.type}" + (f" ({params})" if params else ""))
    for k, s in enumerate(config.sinks):
        target = getattr(s, "path", None) or getattr(s, "folder", None)
        lines.append(f"  => sinks[{k}] {s.type} {target}")
    lines.append("existing outputs: " + ("replaced (overwrite)" if config.overwrite else "refused"))
    return "\n".join(lines)


# ---- building -----------------------------------------------------------------------------------------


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

    if cfg.is_live:
        device_text = cfg.input.split(":", 1)[1]
        device: int | str = int(device_text) if device_text.isdigit() else device_text
        cam = load_camera(cfg.camera) if cfg.camera is not None else None
        width = cfg.width or (cam.width if cam is not None else None)
        height = cfg.height or (cam.height if cam is not None else None)
        return CameraSource(device, cam, width=width, height=height, fps=cfg.fps), cam, True
    path = Path(cfg.input)
    if not path.exists():
        raise InputError(f"input not found: {path}")
    cam = load_camera_for(cfg.camera, path) if cfg.camera is not None else None
    src = open_source(path, cam)
    return src, cam, isinstance(src, VideoSource)


def build_pipeline(config: PipelineConfig) -> Pipeline:
    """Open the source and make the stages and sinks of ``config``; every output is checked (and an
    existing one refused unless ``config.overwrite``) before anything runs."""
    from robosight.detect.factory import make_detector

    # Models first: a bad model is named before the input is opened (and before any camera check).
    detectors = {k: make_detector(s.model, imgsz=s.imgsz, conf=s.conf, iou=s.iou, classes=s.classes,
                                  threads=s.threads, names=s.names)
                 for k, s in enumerate(config.stages) if isinstance(s, DetectStageConfig)}
    src, cam, is_video = open_config_source(config.source)
    try:
        stages, record, header, annotate, extras = _stages(config, cam, is_video, detectors)
        sinks = _sinks(config, src, record, header, annotate, cam, extras)
    except BaseException:
        src.close()
        raise
    tally = Tally()
    return Pipeline(config, src, stages, sinks, tally, cam, is_video, extras)


def _stages(config: PipelineConfig, cam: Any, is_video: bool, detectors: dict[int, Any]):
    from robosight.io.sinks import detection_record, pose_record

    stages: list[Any] = []
    record: Callable = pose_record
    header: dict[str, Any] = {}
    annotate: Callable | None = None
    extras: dict[str, Any] = {}
    camera_file = str(config.source.camera) if config.source.camera is not None else None
    for k, s in enumerate(config.stages):
        if isinstance(s, MarkersStageConfig):
            from robosight.markers import MarkerDetector, load_body
            from robosight.markers.stage import BodyPoseStage, MarkerDetectStage, MarkerPoseStage
            from robosight.viz import annotate_markers

            if s.marker_length_m is not None and cam is None:
                raise InputError(f"stages[{k}].marker_length_m needs source.camera (a camera model) to solve poses")
            if s.bodies and (cam is None or s.marker_length_m is None):
                raise InputError(f"stages[{k}].bodies needs source.camera and marker_length_m")
            detector = MarkerDetector(s.dictionary)
            bodies = [load_body(b) for b in s.bodies]
            video = is_video and s.video_mode
            stages.append(MarkerPoseStage(detector, s.marker_length_m, cam, video=video, smooth=is_video and s.smooth)
                          if s.marker_length_m is not None else MarkerDetectStage(detector, cam, video=video))
            if bodies:
                stages.append(BodyPoseStage(bodies, cam))
            length = s.marker_length_m
            annotate = lambda f, r, length=length: annotate_markers(f, r, length)  # noqa: E731
            header = {"dictionary": s.dictionary, "poses": length is not None, "marker_length_m": length,
                      "camera_file": camera_file}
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

            if cam is None:
                raise InputError(f"stages[{k}] (locate) needs source.camera: 3-D positions need a camera model")
            T_base_cam = None
            if s.handeye is not None:
                from robosight.calib.handeye import load_hand_eye

                he = load_hand_eye(s.handeye)
                if he.setup != "eye_to_hand":
                    raise InputError(f"{s.handeye}: handeye needs an eye_to_hand result (T_base_cam), got {he.setup}")
                T_base_cam = he.transform
            if s.depth is not None:
                from robosight.io.depth import DepthLookup

                lookup = DepthLookup(s.depth, s.depth_scale_m)
                extras["depth_lookup"] = lookup
                stages.append(DepthLocateStage(cam, lookup, T_base_cam=T_base_cam))
            else:
                stages.append(WidthLocateStage(cam, s.object_width_m, T_base_cam=T_base_cam))  # type: ignore[arg-type]
        elif isinstance(s, UndistortStageConfig):
            if cam is None:
                raise InputError(f"stages[{k}] (undistort) needs source.camera: the lens to remove")
            camera_model = cam
            annotate = lambda f, r, c=camera_model: c.undistort_image(f.image)  # noqa: E731
        elif isinstance(s, ArmStageConfig):
            from robosight.apps.arm import ArmTrackStage, arm_record
            from robosight.robot import load_arm
            from robosight.viz.draw import annotate_arm

            if cam is None:
                raise InputError(f"stages[{k}] (arm) needs source.camera: joint angles need a camera model")
            arm = load_arm(s.arm)
            stage = ArmTrackStage(arm, cam, method=s.method, video=is_video)
            stages.append(stage)
            extras["arm"] = arm
            extras["arm_stage"] = stage
            record, annotate = arm_record, annotate_arm
            header = {"format": "robosight.arm_track", "arm": arm.name, "arm_file": str(s.arm),
                      "camera_file": camera_file, "method": s.method, "joint_names": list(stage.joint_names),
                      "units": {"t": "s", "q_rad": "rad", "q_deg": "deg", "xyz_m": "m"}}
        elif isinstance(s, TrackStageConfig):
            from robosight.track.stage import TrackStage
            from robosight.track.factory import make_tracker

            stages.append(TrackStage(make_tracker(s.tracker, cmc=s.cmc)))
            annotate = TrailAnnotator(s.trail)
            header = {"format": "robosight.detections", "units": {"t": "s", "xyxy_px": "px"},
                      "model": header.get("model"), "class_names": header.get("class_names"),
                      "tracker": s.tracker, "cmc": s.cmc}
    return stages, record, header, annotate, extras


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
        self._step += 1
        if det.tracker_id is not None and self.trail > 0:
            centres = (det.xyxy[:, :2] + det.xyxy[:, 2:]) / 2
            for tid, (x, y) in zip(det.tracker_id.tolist(), centres.tolist()):
                self._trails.setdefault(tid, self._deque(maxlen=self.trail)).append((x, y))
                self._last_seen[tid] = self._step
            for tid in [t for t, s in self._last_seen.items() if self._step - s >= self.trail]:
                del self._trails[tid], self._last_seen[tid]
        return draw_tracks(frame.image.copy(), det, {k: list(v) for k, v in self._trails.items()})


def _sinks(config: PipelineConfig, src: Any, record: Callable, header: dict, annotate: Callable | None,
           cam: Any, extras: dict[str, Any]) -> list[Any]:
    from robosight.io import JsonlSink, VideoSink
    from robosight.io.sinks import ImageFolderSink

    sinks: list[Any] = []
    try:
        for s in config.sinks:
            if isinstance(s, RecordsSinkConfig):
                if any(isinstance(st, UndistortStageConfig) for st in config.stages):
                    raise InputError("an undistort pipeline writes images or video, no records")
                sinks.append(JsonlSink(s.path, record, header=header, overwrite=config.overwrite))
            elif isinstance(s, VideoSinkConfig):
                fps = s.fps or getattr(src, "fps", 0) or 30.0
                sinks.append(VideoSink(s.path, fps, annotate, overwrite=config.overwrite))
            elif isinstance(s, ImagesSinkConfig):
                sinks.append(ImageFolderSink(s.folder, annotate, s.suffix, getattr(src, "paths", None), config.overwrite))
            elif isinstance(s, ViewerSinkConfig):
                from robosight.apps.arm import ArmViewerSink
                from robosight.viz.viewer import ArmViewer

                v = ArmViewer(extras["arm"].link_names, recording_path=s.rrd, serve_web=s.serve,
                              web_port=0 if s.serve else 9090, grpc_port=0 if s.serve else None,
                              camera_matrix=cam.K, keep_serving=s.serve)
                extras.setdefault("viewers", []).append(v)
                sinks.append(ArmViewerSink(v, image_every=s.image_every))
            else:
                from robosight.apps.arm import JointStreamSink
                from robosight.io.joint_stream import JointStreamServer

                server = JointStreamServer(s.host, s.port, token=s.token)
                extras["joint_stream"] = server
                sinks.append(JointStreamSink(server))
    except BaseException:
        for sink in sinks:
            getattr(sink, "discard", sink.close)()  # nothing ran: nothing may replace a file
        for v in extras.get("viewers", []):
            v.shutdown()
        raise
    return sinks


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


def run_config(config: PipelineConfig, progress: bool = False, description: str = "frames") -> RunSummary:
    """Build and run ``config``; the source and every sink are closed on every exit path."""
    from robosight.pipeline import run_pipeline

    pipe = build_pipeline(config)
    source: Any = pipe.source
    if config.source.duration_s is not None:
        source = _Limited(pipe.source, config.source.duration_s)
    stats = run_pipeline(source, pipe.stages, [*pipe.sinks, pipe.tally], max_frames=config.source.max_frames,
                         progress=progress, description=description)
    return RunSummary(stats, pipe)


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

    def close(self) -> None:
        self.source.close()


# ---- the camera of an input ---------------------------------------------------------------------------


def first_image(source: Path):
    """(path, image) of the input's first frame: the image, the first readable image of a folder, or
    the first frame of a video; image None if none can be read."""
    import cv2

    from robosight.errors import FrameError
    from robosight.files import is_regular_file
    from robosight.imagefile import IMAGE_SUFFIXES, VIDEO_SUFFIXES, read_image

    files = sorted(p for p in source.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES) if source.is_dir() else [source]
    for first in files:
        if not is_regular_file(first):
            continue
        if first.suffix.lower() in VIDEO_SUFFIXES:
            cap = cv2.VideoCapture(str(first))
            ok, frame = cap.read()
            cap.release()
            return first, frame if ok else None
        try:
            return first, read_image(first)
        except (FrameError, InputError):
            continue
    return (files[0] if files else source), None


def load_camera_for(camera: Path, source: Path):
    """Load the camera file; if it records no image size (OpenCV's sample files don't), take the size
    of the input's first frame. A camera made for another image size than the input's first frame is an
    :class:`InputError` naming both sizes (rather than every frame being skipped)."""
    from robosight.camera import load_camera
    from robosight.errors import CameraFileError

    try:
        cam = load_camera(camera)
    except CameraFileError as exc:
        if exc.field not in ("image_width", "image_height"):
            raise
        cam = None
    first, img = first_image(source)
    if img is None:
        return cam if cam is not None else load_camera(camera)  # no size to check / the original error
    size = (img.shape[1], img.shape[0])
    if cam is None:
        return load_camera(camera, image_size=size)
    if cam.size != size:
        raise InputError(f"{camera} is for {cam.width}x{cam.height} images but {first} is {size[0]}x{size[1]}: "
                         "use the camera file calibrated at this resolution")
    return cam
