"""The pipeline config: pydantic models of a source, stages and sinks, validated when made, and YAML out
(reading files and ``--set`` overrides: :mod:`robosight.apps.compose.loading`)."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal, Union

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StrictBool,
    StrictFloat,
    StrictInt,
    ValidationInfo,
    field_validator,
    model_validator,
)

from robosight.checks import check_number
from robosight.errors import InputError, RobosightError

__all__ = [
    "ArmStageConfig", "BagSinkConfig", "DdsSinkConfig", "DetectStageConfig", "FoxgloveSinkConfig", "ImagesSinkConfig",
    "JointStreamSinkConfig", "LiveSinkConfig", "LocateStageConfig", "MarkersStageConfig", "McapSinkConfig",
    "PipelineConfig", "RecordsSinkConfig", "SinkConfig", "SourceConfig", "StageConfig", "TrackStageConfig",
    "UndistortStageConfig", "VideoSinkConfig", "ViewerSinkConfig", "describe_graph", "sink_target", "source_kind",
]


def _number(name: str, value: Any, check: str | None = None) -> Any:
    if value is None:
        return None
    try:
        return check_number(check or name, value)
    except RobosightError as exc:
        raise ValueError(getattr(exc, "problem", str(exc))) from None


#: The :func:`~robosight.checks.check_number` check of a config field that has another name.
_CHECK_OF_FIELD = {"conf": "confidence", "iou": "iou_threshold"}


class _Model(BaseModel):
    """Every config model: unknown fields refused, frozen. Whole numbers are ``StrictInt`` (``true`` or
    ``2.5`` is no count), numbers ``StrictFloat`` (an int is fine, ``true`` or text is not) and switches
    ``StrictBool`` (``true``/``false`` only, never ``1`` or ``"yes"``): a value of the wrong type is an
    error, never coerced."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    #: The fields a model's :func:`~robosight.checks.check_number` checks (``None`` passes).
    _numbers: ClassVar[tuple[str, ...]] = ()
    #: Whole-number fields with their range, ``(lowest, highest or None)``, and the problem outside it.
    _ranges: ClassVar[dict[str, tuple[int, int | None, str]]] = {}

    @field_validator("*")
    @classmethod
    def _check_numbers(cls, v: Any, info: ValidationInfo) -> Any:
        name = info.field_name
        if name in cls._numbers:
            return _number(name, v, _CHECK_OF_FIELD.get(name))
        if name in cls._ranges:
            lowest, highest, problem = cls._ranges[name]
            if v < lowest or (highest is not None and v > highest):
                raise ValueError(problem)
        return v


MAX_STAGES, MAX_SINKS = 32, 32
"""Most stages and sinks one pipeline takes (each sink holds files and sockets open; more is a mistake)."""

MAX_TRACK_FRAMES = 100_000
"""Longest trail drawn or gap filled by a ``track`` stage, frames (an hour at 30 frames/s; more is a typo)."""

#: URL schemes of network stream sources (:mod:`robosight.io.streams`).
STREAM_SCHEMES = ("ws://", "wss://", "http://", "https://", "rtsp://", "rtsps://")


def source_kind(text: str) -> str:
    """What an ``input`` names: ``camera`` (``camera:N``), ``stream`` (a ws/http/rtsp URL), ``bag``
    (``bag:PATH``), ``dds`` (``dds:/ros/topic``) or ``file`` (an image, a folder or a video)."""
    if text.startswith("camera:"):
        return "camera"
    if text.startswith("bag:"):
        return "bag"
    if text.startswith("dds:"):
        return "dds"
    if text.lower().startswith(STREAM_SCHEMES):
        return "stream"
    return "file"


class SourceConfig(_Model):
    """Where frames come from. ``input``: an image, a folder of images, a video file, a live camera
    ``camera:N`` / ``camera:/dev/videoN`` (then ``width``, ``height``, ``fps`` ask the device for a mode),
    a network stream (``ws://host:port/path`` WebSocket JPEG as ``robosight stream serve`` sends it,
    ``http://`` MJPEG, ``rtsp://``), a ROS bag ``bag:PATH`` (``topic``: its image topic, needed when
    it has several; ``depth_topic``: depth paired by time), or a ROS 2 image topic over DDS
    ``dds:/camera/image_raw`` (a topic ending in ``/compressed`` is a CompressedImage).
    ``camera``: a camera model file (checked against the input's image size; a bag's own CameraInfo is
    used without one). ``max_frames`` and ``duration_s`` stop a run (live ones included) after that many
    frames or seconds of source time."""

    input: str
    camera: Path | None = None
    width: StrictInt | None = None
    height: StrictInt | None = None
    fps: StrictFloat | None = None
    max_frames: StrictInt | None = None
    duration_s: StrictFloat | None = None
    topic: str | None = None
    depth_topic: str | None = None
    _numbers = ("width", "height", "max_frames", "fps", "duration_s")

    @model_validator(mode="after")
    def _kind_fields(self) -> SourceConfig:
        if not self.input.strip():
            raise ValueError("input must name an image, folder, video, camera:N, stream URL, bag: or dds: topic")
        if (self.topic or self.depth_topic) and self.kind != "bag":
            raise ValueError("topic and depth_topic are for bag: inputs")
        rest = self.input.split(":", 1)[-1]
        if self.kind == "bag" and not rest:
            raise ValueError("a bag input names its path: bag:PATH")
        if self.kind == "dds" and not rest.strip("/"):
            raise ValueError("a dds input names a ROS 2 image topic: dds:/camera/image_raw")
        return self

    @property
    def kind(self) -> str:
        """See :func:`source_kind`."""
        return source_kind(self.input)

    @property
    def is_live(self) -> bool:
        """A camera, stream or topic: frames arrive in real time and cannot be read twice."""
        return self.kind in ("camera", "stream", "dds")


class MarkersStageConfig(_Model):
    """Fiducial markers; poses when ``marker_length_m`` is given (needs ``source.camera``);
    ``corner_refinement``: the corner method (robosight's ``edges``, or OpenCV's ``none``, ``subpix``,
    ``contour``, ``apriltag``), as ``--corner-refinement``."""

    type: Literal["markers"] = "markers"
    dictionary: str = "6x6_250"
    marker_length_m: StrictFloat | None = None
    video_mode: StrictBool = True
    smooth: StrictBool = False
    bodies: list[Path] = Field(default_factory=list)
    corner_refinement: Literal["edges", "none", "subpix", "contour", "apriltag"] = "edges"
    _numbers = ("marker_length_m",)


class DetectStageConfig(_Model):
    """An object detector (``model``: .onnx, .pt, ``hog``, ``color:red,green``)."""

    type: Literal["detect"] = "detect"
    model: str
    imgsz: StrictInt | None = None
    conf: StrictFloat | None = None
    iou: StrictFloat | None = None
    classes: list[str] | None = None
    names: Path | None = None
    threads: StrictInt = 1
    _numbers = ("imgsz", "conf", "iou", "threads")


class LocateStageConfig(_Model):
    """3-D positions of the detections: from registered ``depth`` images (a file or folder, or ``source``:
    the depth images the source pairs with each frame, a bag's ``source.depth_topic``) or, without depth,
    from a known ``object_width_m``; ``handeye`` (an eye-to-hand result) adds the robot base frame."""

    type: Literal["locate"] = "locate"
    depth: Literal["source"] | Path | None = None
    depth_scale_m: StrictFloat | None = None
    object_width_m: StrictFloat | None = None
    handeye: Path | None = None
    _numbers = ("depth_scale_m", "object_width_m")

    @model_validator(mode="after")
    def _one_way(self) -> LocateStageConfig:
        if (self.depth is None) == (self.object_width_m is None):
            raise ValueError("give either depth or object_width_m")
        return self


class TrackStageConfig(_Model):
    """Persistent ids for the detections (``botsort``, ``bytetrack``, ``sort``, ``ocsort``); ``cmc``:
    camera-motion compensation from the frames, about 1-2 ms a frame (unset: on for every tracker that has
    it, all but ``ocsort``; on a still camera the tracks stay the same, on a moving or shaking one most ID
    switches go; ``false`` saves the time);
    ``trail``: frames of trail drawn in annotated outputs. ``offline``
    (recorded data only): track the whole recording first, then fill each track's gaps of at most
    ``max_gap`` frames and, with ``smooth: gsi``, smooth its boxes (StrongSORT's GSI; ``linear``: gap
    filling only) before anything is written (:mod:`robosight.apps.compose.offline`); first, with
    ``link`` (the default), tracks broken by a long occlusion are joined by motion
    (:func:`robosight.track.offline.link_tracklets`)."""

    type: Literal["track"] = "track"
    tracker: Literal["botsort", "bytetrack", "sort", "ocsort"] = "botsort"
    cmc: StrictBool | None = None
    trail: StrictInt = 30
    offline: StrictBool = False
    max_gap: StrictInt = 20
    smooth: Literal["gsi", "linear"] = "gsi"
    link: StrictBool = True
    _ranges = {"trail": (0, MAX_TRACK_FRAMES, f"must be 0 to {MAX_TRACK_FRAMES} frames"),
               "max_gap": (1, MAX_TRACK_FRAMES, f"must be 1 to {MAX_TRACK_FRAMES} frames")}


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
    """An annotated video. ``codec``: ``auto`` (H.264 that browsers play when the ``video`` extra is
    installed, else mp4v), ``h264`` or ``mp4v``; ``fps``: default the source's, else 30."""

    type: Literal["video"] = "video"
    path: Path
    fps: StrictFloat | None = None
    codec: Literal["auto", "h264", "mp4v"] = "auto"
    _numbers = ("fps",)


class ImagesSinkConfig(_Model):
    """Annotated frames as image files in ``folder``, each ``<name><suffix>``: ``suffix`` is a file ending
    (``.png``, ``_tracks.jpg``), never a path (it may not leave the folder)."""

    type: Literal["images"] = "images"
    folder: Path
    suffix: str = ".png"

    @field_validator("folder", mode="before")
    @classmethod
    def _named_folder(cls, v: object) -> object:
        if isinstance(v, str) and not v.strip():
            raise ValueError("must name a folder (an empty one would mean the current folder)")
        return v

    @field_validator("suffix")
    @classmethod
    def _plain_suffix(cls, v: str) -> str:
        if not v or "/" in v or "\\" in v or ".." in v or "\0" in v or "." not in v:
            raise ValueError(f"must be a file ending such as .png or _tracks.jpg, not a path: {v!r}")
        return v


class ViewerSinkConfig(_Model):
    """The live 3-D viewer of an arm (rerun): ``serve`` its web viewer on 127.0.0.1 and/or record to
    ``rrd``; the camera image every ``image_every``-th frame."""

    type: Literal["viewer"] = "viewer"
    serve: StrictBool = False
    rrd: Path | None = None
    image_every: StrictInt = 10


def _is_loopback(host: str) -> bool:
    from robosight.io.joint_stream.protocol import is_loopback_host

    return is_loopback_host(host)


class _ServerSinkConfig(_Model):
    """A sink that serves clients: ``host`` (default loopback; any other address needs ``token``, a
    shared secret of 16 to 256 printable characters), ``port`` (0 picks a free one, printed when the run
    starts). Checked when the config is made, so ``robosight run --dry-run`` refuses what a run would."""

    host: str = "127.0.0.1"
    port: StrictInt = 0
    token: str | None = Field(default=None, validate_default=True)
    _ranges = {"port": (0, 65535, "must be a port number 0..65535")}

    @field_validator("token")
    @classmethod
    def _token_off_loopback(cls, v: str | None, info: ValidationInfo) -> str | None:
        host = info.data.get("host")
        return v if host is None else cls._checked_token(host, v)  # a bad host is its own error

    @classmethod
    def _checked_token(cls, host: str, token: str | None) -> str | None:
        """``token`` if usable (:func:`~robosight.io.joint_stream.protocol.check_token`); None allowed
        only on a loopback ``host``; else ValueError."""
        from robosight.io.joint_stream.protocol import check_token

        if token is not None:
            try:
                return check_token(token)
            except InputError as exc:
                raise ValueError(str(exc)) from None
        if not _is_loopback(host):
            raise ValueError(f"host {host!r} is not a loopback address, so this server needs a token (a shared "
                             "secret of 16 to 256 printable characters, e.g. secrets.token_urlsafe()); binding "
                             "127.0.0.1, ::1 or localhost needs none")
        return None


class JointStreamSinkConfig(_ServerSinkConfig):
    """Joint angles as NDJSON over TCP (:mod:`robosight.io.joint_stream`); ``port`` 0 picks a free one;
    any ``host`` but loopback needs ``token``."""

    type: Literal["joint_stream"] = "joint_stream"


class LiveSinkConfig(_ServerSinkConfig):
    """The live view (:mod:`robosight.io.live`): a page on ``http://host:port/`` with the annotated video,
    the latest records and the counters; ``quality``: JPEG quality of the frames sent; ``max_width``:
    frames wider than this are downscaled for the page; ``keep_serving``: keep the page up after the run
    until Ctrl-C."""

    type: Literal["live"] = "live"
    quality: StrictInt = 80
    max_width: StrictInt | None = None
    keep_serving: StrictBool = False
    _ranges = {**_ServerSinkConfig._ranges, "quality": (1, 100, "must be a JPEG quality 1..100")}


_SSH_TUNNEL = "reach it from another machine through an SSH tunnel (ssh -L 8765:127.0.0.1:8765 robot)"


class FoxgloveSinkConfig(_ServerSinkConfig):
    """Foxglove's live WebSocket server (foxglove-sdk): images, annotations, transforms and a 3-D scene
    for the Foxglove app to connect to (``ws://host:port``). Its protocol has no token, so ``host`` must
    be a loopback address and ``token`` is refused: reach it through an SSH tunnel."""

    type: Literal["foxglove"] = "foxglove"
    port: StrictInt = 8765

    @field_validator("host")
    @classmethod
    def _loopback_only(cls, v: str) -> str:
        if not _is_loopback(v):
            raise ValueError(f"Foxglove's protocol has no token, so the foxglove sink binds only 127.0.0.1, ::1 "
                             f"or localhost, not {v!r}: {_SSH_TUNNEL}")
        return v

    @classmethod
    def _checked_token(cls, host: str, token: str | None) -> str | None:
        if token is not None:
            raise ValueError(f"the foxglove sink takes no token: Foxglove's server cannot check one. Keep it on "
                             f"127.0.0.1 and {_SSH_TUNNEL}")
        return None


class BagSinkConfig(_Model):
    """A ROS 2 bag (a folder, mcap storage) of the results: detections (vision_msgs), marker and body
    poses, TF, the arm's JointState, the annotated image and the CameraInfo; ``record``: a subset of those
    kinds (default all); ``prefix``: the topics' namespace."""

    type: Literal["bag"] = "bag"
    path: Path
    record: list[str] | None = None
    prefix: str = "/robosight"


class McapSinkConfig(_Model):
    """An MCAP file with Foxglove's schemas (images, annotations, transforms, a 3-D scene, the camera
    calibration) that the Foxglove app opens."""

    type: Literal["mcap"] = "mcap"
    path: Path


class DdsSinkConfig(_Model):
    """ROS 2 topics over DDS without ROS installed (Cyclone DDS): the annotated image (``compressed``: jpeg
    or png as a CompressedImage, else a raw Image) and the detections as vision_msgs/Detection2DArray, on
    ROS 2 domain ``domain_id``.

    Discovery and data stay on the loopback interface (this machine only) by default. ``loopback: false``
    publishes to every machine on the network, and DDS has no token (robosight does not set up DDS
    Security), so it also needs ``allow_remote: true``: anyone who can reach this machine may subscribe
    (the same opt-in as :class:`~robosight.io.ros.foxglove_sinks.FoxgloveLiveSink`'s ``allow_remote``).
    ``allow_remote`` without ``loopback: false`` is refused (it would mean nothing)."""

    type: Literal["dds"] = "dds"
    image_topic: str = "/robosight/image"
    detections_topic: str = "/robosight/detections"
    compressed: Literal["jpeg", "png"] | None = None
    domain_id: StrictInt = 0
    loopback: StrictBool = True
    allow_remote: StrictBool | None = Field(default=None, validate_default=True)  # None: not given
    _ranges = {"domain_id": (0, 232, "must be a DDS domain id 0..232")}

    @field_validator("allow_remote")
    @classmethod
    def _explicit_remote(cls, v: bool | None, info: ValidationInfo) -> bool | None:
        loopback = info.data.get("loopback")
        if loopback is False and not v:
            raise ValueError("loopback: false publishes beyond this machine and DDS has no token: add "
                             "allow_remote: true to let anyone on the network subscribe, or keep loopback")
        if loopback is True and v:
            raise ValueError("allow_remote: true goes with loopback: false (this sink stays on loopback)")
        return v


def sink_target(sink: Any) -> Path | None:
    """The file or folder a sink config writes (``path``, ``folder`` or ``rrd``); None for one that writes
    no file (a server, DDS topics, a viewer without ``rrd``)."""
    target = getattr(sink, "path", None) or getattr(sink, "folder", None) or getattr(sink, "rrd", None)
    return Path(target) if target is not None else None


SinkConfig = Annotated[
    Union[RecordsSinkConfig, VideoSinkConfig, ImagesSinkConfig, ViewerSinkConfig, JointStreamSinkConfig,
          LiveSinkConfig, FoxgloveSinkConfig, BagSinkConfig, McapSinkConfig, DdsSinkConfig],
    Field(discriminator="type"),
]


class PipelineConfig(_Model):
    """A whole job: one source, stages in order, sinks. ``overwrite``: replace existing outputs."""

    source: SourceConfig
    stages: list[StageConfig] = Field(max_length=MAX_STAGES)
    sinks: list[SinkConfig] = Field(default_factory=list, max_length=MAX_SINKS)
    overwrite: StrictBool = False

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
        self._runnable()
        self._distinct_outputs()
        return self

    def _runnable(self) -> None:
        """What a run would refuse from the config alone (``--dry-run`` refuses it too): records of an
        undistort pipeline, offline tracking of a live source."""
        kinds = {s.type for s in self.stages}
        if "undistort" in kinds and any(s.type == "records" for s in self.sinks):
            raise ValueError("an undistort pipeline writes images or video, no records")
        if any(isinstance(s, TrackStageConfig) and s.offline for s in self.stages) and self.source.is_live:
            raise ValueError("offline tracking needs recorded data (a video or an image folder), not a live "
                             "camera, stream or topic: it reads the recording twice")

    def _distinct_outputs(self) -> None:
        """Each sink writes its own file or folder, and none of them is the input (which ``overwrite``
        would otherwise replace with the run's output)."""
        source = Path(self.source.input).expanduser().resolve() if self.source.kind == "file" else None
        seen: dict[Path, int] = {}
        for k, sink in enumerate(self.sinks):
            target = sink_target(sink)
            if target is None:
                continue
            where = Path(target).expanduser().resolve()
            if where in seen:
                raise ValueError(f"sinks[{k}] writes {target}, as sinks[{seen[where]}] does: give each its own")
            if source is not None and where == source:
                raise ValueError(f"sinks[{k}] writes {target}, the source's input: it would be overwritten")
            seen[where] = k

    def to_yaml(self) -> str:
        """The YAML that reproduces this config (defaults left out)."""
        import yaml

        data = self.model_dump(mode="json", exclude_defaults=True)
        data["stages"] = [{"type": s.type, **s.model_dump(mode="json", exclude_defaults=True)} for s in self.stages]
        data["sinks"] = [{"type": s.type, **s.model_dump(mode="json", exclude_defaults=True)} for s in self.sinks]
        return yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=110)


#: What the source line of :func:`describe_graph` says of an input that a dry run does not open.
_NOT_CHECKED = {"camera": "a camera", "stream": "a stream", "bag": "a bag", "dds": "a DDS topic"}

#: Most existing outputs :func:`describe_graph` names one by one.
_NAMED_OUTPUTS = 5


def describe_graph(config: PipelineConfig, existing: Iterable[Path] | None = None) -> str:
    """The pipeline as text, one line per node: source, stages, sinks (``robosight run --dry-run``).

    The last line is what the outputs check found (see :func:`robosight.apps.compose.check_runnable`):
    ``existing`` lists the outputs that exist (replaced, as ``overwrite`` allows); None: not checked.
    The source line says when the input is one a dry run does not open (a camera, stream, bag or topic)."""
    src = config.source
    unchecked = _NOT_CHECKED.get(src.kind)
    lines = [f"source  {src.input}" + (f"  camera {src.camera}" if src.camera else "")
             + (f"  max {src.max_frames} frames" if src.max_frames else "")
             + (f"  max {src.duration_s:g} s" if src.duration_s else "")
             + (f"  (input not checked: {unchecked} is opened only by the run)" if unchecked else "")]
    for k, s in enumerate(config.stages):
        params = ", ".join(f"{a}={v}" for a, v in s.model_dump(mode="json", exclude_defaults=True).items() if a != "type")
        lines.append(f"  -> stages[{k}] {s.type}" + (f" ({params})" if params else ""))
    for k, sink in enumerate(config.sinks):
        target = getattr(sink, "path", None) or getattr(sink, "folder", None)
        if target is None and hasattr(sink, "port"):
            target = f"{sink.host}:{sink.port or 'free port'}"  # type: ignore[union-attr]
        elif isinstance(sink, DdsSinkConfig):
            target = (f"{sink.image_topic}, {sink.detections_topic} (domain {sink.domain_id}, "
                      + ("loopback)" if sink.loopback else "beyond loopback: allow_remote)"))
        lines.append(f"  => sinks[{k}] {sink.type} {target if target is not None else ''}".rstrip())
    if existing is None:
        lines.append("existing outputs: not checked (" + ("replaced: overwrite)" if config.overwrite else "refused)"))
    else:
        found = [str(p) for p in existing]
        more = len(found) - _NAMED_OUTPUTS
        named = ", ".join(found[:_NAMED_OUTPUTS]) + (f" and {more} more" if more > 0 else "")
        lines.append("existing outputs: " + (f"replaced (overwrite): {named}" if found else "none"))
    return "\n".join(lines)
