"""A real rclpy node running a pipeline's stages on a ROS 2 image topic (``robosight ros2 node``).

Parameters: ``image_topic`` (``sensor_msgs/Image``, or ``CompressedImage`` when it ends in ``/compressed``),
``camera_info_topic`` (default the image topic's sibling ``camera_info``, as image_transport names it; empty:
none; a ``source.camera`` file wins), ``detections_topic`` (``vision_msgs/Detection2DArray``),
``topic_prefix`` (``{prefix}/markers/marker_<id>/pose`` and ``.../bodies/<name>/pose``,
``geometry_msgs/PoseStamped``, as the bag sink names them), ``frame_id`` (default the image's), ``publish_tf``
(camera -> ``marker_<id>``/bodies via tf2_ros' TransformBroadcaster, else a TFMessage on ``/tf``), all read
at start; and per colour of a ``color:`` detect stage ``hsv.<name>.lower``/``.upper``, integer arrays of
three values (OpenCV HSV: H 0..179, S, V 0..255) per range (``red`` has two), which ``ros2 param set``
changes: the detector is rebuilt, a bad value refused with its reason. Outgoing headers carry the image's
exact stamp. Stages: markers, detect, online track, locate by ``object_width_m``; the config's sinks are not run.

Messages go through the code the bag and DDS paths use (:mod:`robosight.io.ros.messages`, ``result_messages``):
its readers take fields by name, so rclpy's incoming messages pass as they are; outgoing ones are built as
rosbags typestore messages and copied field by field into rclpy's classes (:func:`to_rclpy`). Exercised only
against a stand-in rclpy (tests/io/ros/fake_rclpy); no real rclpy, executor, QoS or tf2_ros.
"""

from __future__ import annotations

import array
import importlib
import numbers
import posixpath
from collections import Counter
from collections.abc import Callable, Sequence
from functools import lru_cache, partial
from types import SimpleNamespace
from typing import Any

import numpy as np

from robosight.camera import load_camera
from robosight.detect.color import ColorBlobDetector, ColorSpec, HsvRange, color_spec
from robosight.detect.factory import make_detector
from robosight.detect.stage import DetectStage, WidthLocateStage
from robosight.errors import FrameError, InputError, MissingDependencyError
from robosight.frames import Frame, Result
from robosight.io.ros.bag_sink import topic_name_part
from robosight.io.ros.messages import camera_info_to_model, compressed_to_array, image_to_bgr, stamp_to_seconds
from robosight.io.ros.result_messages import detection2d_array, pose_stamped, transform_stamped
from robosight.markers import MarkerDetector, load_body
from robosight.markers.stage import BodyPoseStage, MarkerDetectStage, MarkerPoseStage
from robosight.track.factory import make_tracker
from robosight.track.stage import TrackStage

__all__ = ["RclpyMissingError", "RobosightNode", "import_rclpy", "message_class", "run_node", "to_rclpy"]

# rosidl's numeric field types -> (array.array typecode, numpy dtype), as rosidl_generator_py stores them.
_NUMERIC = {"float": ("f", "f4"), "double": ("d", "f8"), "int8": ("b", "i1"), "uint8": ("B", "u1"),
            "int16": ("h", "i2"), "uint16": ("H", "u2"), "int32": ("i", "i4"), "uint32": ("I", "u4"),
            "int64": ("q", "i8"), "uint64": ("Q", "u8")}
_PYTHON = {"float": float, "double": float, "boolean": bool, "octet": lambda v: bytes([int(v)])}
_AT_START = ("image_topic", "camera_info_topic", "detections_topic", "topic_prefix", "frame_id", "publish_tf")


class RclpyMissingError(MissingDependencyError):
    """rclpy is not importable: it comes with ROS 2, not from PyPI."""

    def __init__(self) -> None:
        super(MissingDependencyError, self).__init__(
            "robosight ros2 node needs rclpy, which comes with ROS 2 and is not on PyPI: install ROS 2 "
            "(e.g. Humble) and source its setup.bash (for ROS 2 topics without ROS, use a dds: source)")


def import_rclpy() -> Any:
    """The ``rclpy`` module; :class:`RclpyMissingError` without it."""
    try:
        import rclpy.node
    except ImportError:
        raise RclpyMissingError() from None
    return rclpy


@lru_cache(maxsize=None)
def message_class(kind: str) -> Any:
    """rclpy's class of ``pkg/Name`` or ``pkg/msg/Name``; :class:`InputError` naming the ROS package."""
    pkg, name = kind.split("/")[0], kind.split("/")[-1]
    try:
        return getattr(importlib.import_module(f"{pkg}.msg"), name)
    except (ImportError, AttributeError):
        raise InputError(f"the ROS 2 message {pkg}/msg/{name} is not importable: install ros-<distro>-"
                         f"{pkg.replace('_', '-')} and source ROS 2's setup.bash") from None


def to_rclpy(msg: Any, cls: Any, stamp: Any = None) -> Any:
    """``msg`` (e.g. a rosbags typestore message) copied into rclpy's class ``cls`` by its
    ``get_fields_and_field_types()``: nested messages recursively, numeric sequences as ``array.array``, fixed
    numeric arrays as numpy arrays (rosidl's dtypes), scalars as Python ``int``/``float``/``bool``/``str``;
    ``stamp`` (a ``builtin_interfaces/Time``), when given, replaces every ``stamp`` field (header stamps)."""
    out = cls()
    for name, kind in cls.get_fields_and_field_types().items():
        value = stamp if stamp is not None and name == "stamp" and kind.endswith("/Time") else getattr(msg, name)
        sequence = kind.startswith("sequence<")  # sequence<T> / sequence<T, N>, T[N] or T
        elem = kind[9:-1].split(",")[0] if sequence else kind.split("[")[0]
        if not sequence and elem == kind:
            setattr(out, name, _scalar(value, elem, stamp))
        elif elem in _NUMERIC:
            code, dtype = _NUMERIC[elem]
            a = np.ascontiguousarray(np.asarray(value, dtype=dtype).reshape(-1))
            setattr(out, name, array.array(code, a.tobytes()) if sequence else a)
        else:
            setattr(out, name, [_scalar(v, elem, stamp) for v in value])
    return out


def _scalar(value: Any, elem: str, stamp: Any) -> Any:
    if "/" in elem:
        return to_rclpy(value, message_class(elem), stamp)
    return _PYTHON.get(elem, int if elem in _NUMERIC else str)(value)


def _colour_specs(model: str) -> list[Any] | None:
    """The ColorSpecs of a ``color:`` model (split as ``make_detector`` splits it); None for others."""
    if not model.lower().startswith(("color:", "colour:")):
        return None
    spec = model.split(":", 1)[1]
    return [color_spec(c.strip()) for c in spec.split(";" if ":" in spec or ";" in spec else ",") if c.strip()]


def hsv_ranges(name: str, lower: Sequence[Any], upper: Sequence[Any]) -> tuple[Any, ...]:
    """HsvRanges from parameter values (three integers h, s, v per range); else InputError naming ``name``."""
    lo, hi = list(lower), list(upper)
    if not all(isinstance(v, numbers.Integral) and not isinstance(v, bool) for v in lo + hi):
        raise InputError(f"{name}: HSV values must be integers, got lower {lo} upper {hi}")
    if len(lo) != len(hi) or not lo or len(lo) % 3:
        raise InputError(f"{name}: lower and upper need three values (h, s, v) per range, got {len(lo)} and {len(hi)}")
    try:
        return tuple(HsvRange(tuple(lo[i:i + 3]), tuple(hi[i:i + 3]))  # type: ignore[arg-type]
                     for i in range(0, len(lo), 3))
    except InputError as exc:
        raise InputError(f"{name}: {exc}") from None


def _filtered(blobs: ColorBlobDetector, conf: float | None, classes: list[str] | None, image: Any) -> Any:
    """Blobs with the stage's ``conf`` and ``classes`` filter, as make_detector's colour detector."""
    return blobs(image).filter(min_confidence=conf, classes=classes)


def _locate_by_width(object_width_m: float, frame: Frame, result: Result) -> None:
    """WidthLocateStage with the frame's camera (which may come after the node starts)."""
    WidthLocateStage(frame.camera, object_width_m)(frame, result)  # type: ignore[arg-type]


def node_stages(config: Any, detectors: dict[int, Any]) -> list[Any]:
    """The stages of ``config`` for a live topic (markers, detect with ``detectors[k]``, online track,
    locate with ``object_width_m``), taking each frame's camera; :class:`InputError` for the others."""
    stages: list[Any] = []
    for k, s in enumerate(config.stages):
        if s.type == "markers":
            det = MarkerDetector(s.dictionary)
            stages.append(MarkerDetectStage(det, None, video=s.video_mode) if s.marker_length_m is None else
                          MarkerPoseStage(det, s.marker_length_m, None, video=s.video_mode, smooth=s.smooth))
            if s.bodies:
                if s.marker_length_m is None:
                    raise InputError(f"stages[{k}].bodies needs marker_length_m")
                stages.append(BodyPoseStage([load_body(b) for b in s.bodies]))
        elif s.type == "detect":
            stages.append(DetectStage(detectors[k]))
        elif s.type == "track" and not s.offline:
            stages.append(TrackStage(make_tracker(s.tracker, cmc=s.cmc)))
        elif s.type == "locate" and s.object_width_m is not None and s.handeye is None:
            stages.append(partial(_locate_by_width, s.object_width_m))
        else:
            raise InputError(f"stages[{k}] ({s.type}) is not run by the ros2 node: it runs markers, detect, "
                             "online track, and locate with object_width_m")
    return stages


class RobosightNode:
    """The node (an ``rclpy.node.Node`` in :attr:`node`) running the stages of ``config`` (a
    :class:`robosight.apps.compose.PipelineConfig`, read by attribute: ``io`` comes before ``apps``); see
    the module docstring. Needs ``rclpy.init()`` first; :class:`InputError` for a bad config or parameter."""

    def __init__(self, config: Any, *, name: str = "robosight",
                 parameter_overrides: list[Any] | None = None) -> None:
        import_rclpy()
        from rclpy.node import Node
        from rclpy.qos import qos_profile_sensor_data

        self.config = config
        self.node = Node(name, parameter_overrides=parameter_overrides or [])
        self.log = self.node.get_logger()
        param = self.node.declare_parameter
        self.image_topic = str(param("image_topic", "/camera/image_raw").value)
        self.compressed = self.image_topic.rstrip("/").endswith("/compressed")
        base = posixpath.dirname(self.image_topic.rstrip("/"))
        sibling = posixpath.join(posixpath.dirname(base) if self.compressed else base, "camera_info")
        self.camera_info_topic = str(param("camera_info_topic", sibling).value)
        self.detections_topic = str(param("detections_topic", "/robosight/detections").value)
        self.topic_prefix = "/" + str(param("topic_prefix", "/robosight").value).strip("/")
        self.frame_id = str(param("frame_id", "").value)
        self.publish_tf = bool(param("publish_tf", False).value)
        self._hsv: dict[str, Any] = {}  # parameter name -> value
        self._colours: dict[int, tuple[list[str], list[Any]]] = {}  # stage index -> (parameter stems, specs)
        detectors = self._make_detectors(param)
        self.stages = node_stages(config, detectors)
        self._detect_stages = {k: st for k, d in detectors.items() for st in self.stages
                               if getattr(st, "detector", None) is d}
        self.needs_camera = any(getattr(s, "marker_length_m", None) is not None or s.type == "locate"
                                for s in config.stages)
        self.camera = load_camera(config.source.camera) if config.source.camera is not None else None
        if config.sinks:
            self.log.warning(f"the config's sinks ({', '.join(s.type for s in config.sinks)}) are not run: "
                             "the node publishes topics")
        self.received, self.processed, self.skipped = 0, 0, Counter[str]()
        self._publishers: dict[str, Any] = {}
        self._tf: Any = None
        image_cls = message_class("sensor_msgs/CompressedImage" if self.compressed else "sensor_msgs/Image")
        self.node.create_subscription(image_cls, self.image_topic, self._on_image, qos_profile_sensor_data)
        if self.camera is None and self.camera_info_topic:
            self.node.create_subscription(message_class("sensor_msgs/CameraInfo"), self.camera_info_topic,
                                          self._on_camera_info, qos_profile_sensor_data)
        if detectors:
            message_class("vision_msgs/Detection2DArray")  # a missing vision_msgs is named at start
        self.node.add_on_set_parameters_callback(self._on_set_parameters)

    def _make_detectors(self, param: Callable[..., Any]) -> dict[int, Any]:
        detectors: dict[int, Any] = {}
        stages = [(k, s, _colour_specs(s.model)) for k, s in enumerate(self.config.stages) if s.type == "detect"]
        for k, s, specs in stages:
            if specs is None:
                detectors[k] = make_detector(s.model, imgsz=s.imgsz, conf=s.conf, iou=s.iou, classes=s.classes,
                                             threads=s.threads, names=s.names)
                continue
            prefix = "hsv." if sum(c is not None for _, _, c in stages) == 1 else f"stages{k}.hsv."
            stems = [prefix + topic_name_part(spec.name) for spec in specs]
            for stem, spec in zip(stems, specs):
                for end, i in ((".lower", 0), (".upper", 1)):
                    default = [int(v) for r in spec.ranges for v in (r.lower, r.upper)[i]]
                    self._hsv[stem + end] = param(stem + end, default).value
            self._colours[k] = (stems, specs)
        return {**detectors, **self._colour_detectors(self._hsv)}

    def _colour_detectors(self, values: dict[str, Any]) -> dict[int, Any]:
        out = {}
        for k, (stems, specs) in self._colours.items():
            new = [ColorSpec(spec.name, hsv_ranges(stem, values[stem + ".lower"], values[stem + ".upper"]))
                   for stem, spec in zip(stems, specs)]
            s = self.config.stages[k]
            out[k] = partial(_filtered, ColorBlobDetector(colors=new), s.conf, s.classes)
        return out

    def _on_set_parameters(self, params: list[Any]) -> Any:
        from rcl_interfaces.msg import SetParametersResult

        values = dict(self._hsv)
        for p in params:
            if p.name in values:
                values[p.name] = p.value
            elif p.name in _AT_START:
                return SetParametersResult(successful=False, reason=f"{p.name} is read at start: restart the node")
        try:
            detectors = self._colour_detectors(values)
        except InputError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        for k, det in detectors.items():
            self._detect_stages[k].detector = det
        self._hsv = values
        return SetParametersResult(successful=True, reason="")

    def _on_camera_info(self, msg: Any) -> None:
        try:
            self.camera = camera_info_to_model(msg) or self.camera  # None: an uncalibrated camera
        except InputError as exc:
            self.log.warning(f"{self.camera_info_topic}: {exc}", throttle_duration_sec=5.0)

    def _skip(self, why: str) -> None:
        self.skipped[why] += 1
        self.log.warning(f"{self.image_topic}: frame skipped: {why}", throttle_duration_sec=5.0)

    def _on_image(self, msg: Any) -> None:
        self.received += 1
        if self.needs_camera and self.camera is None:
            return self._skip(f"no camera model yet (CameraInfo on {self.camera_info_topic or 'no topic'})")
        try:
            image = compressed_to_array(msg) if self.compressed else image_to_bgr(msg)
            frame = Frame(image, stamp_to_seconds(msg.header.stamp), self.received - 1, camera=self.camera,
                          source=self.image_topic)
            result = Result()
            for stage in self.stages:
                stage(frame, result)
        except (FrameError, InputError) as exc:
            return self._skip(str(exc))
        self.publish(result, msg.header, frame.t)
        self.processed += 1

    def publish(self, result: Result, header: Any, t: float) -> None:
        """Publish one frame's results with ``header``'s stamp and frame id (see the module docstring)."""
        stamp, cam, t = header.stamp, self.frame_id or header.frame_id or "camera", max(t, 0.0)
        if result.detections is not None:
            self._put(self.detections_topic, "vision_msgs/Detection2DArray",
                      detection2d_array(result.detections, t, cam), stamp)
        poses = [(f"markers/marker_{int(p.marker_id)}", f"marker_{int(p.marker_id)}", p.T_cam_marker)
                 for p in result.marker_poses]
        poses += [(f"bodies/{topic_name_part(b.body_name)}", topic_name_part(b.body_name), b.T_cam_body)
                  for b in result.body_poses]
        for path, _, T in poses:
            self._put(f"{self.topic_prefix}/{path}/pose", "geometry_msgs/PoseStamped", pose_stamped(T, t, cam), stamp)
        if self.publish_tf and poses:
            first: dict[str, Any] = {}
            for _, child, T in poses:
                first.setdefault(child, T)  # a marker id seen twice: its first copy
            cls = message_class("geometry_msgs/TransformStamped")
            self._send_tf([to_rclpy(transform_stamped(T, t, cam, child), cls, stamp) for child, T in first.items()])

    def _put(self, topic: str, kind: str, msg: Any, stamp: Any) -> None:
        cls = message_class(kind)
        if topic not in self._publishers:
            self._publishers[topic] = self.node.create_publisher(cls, topic, 10)
        self._publishers[topic].publish(to_rclpy(msg, cls, stamp))

    def _send_tf(self, transforms: list[Any]) -> None:
        if self._tf is None:
            try:
                from tf2_ros import TransformBroadcaster
                self._tf = TransformBroadcaster(self.node)
            except ImportError:  # then a TFMessage on /tf, as the broadcaster publishes it (depth 100)
                tf_cls = message_class("tf2_msgs/TFMessage")
                pub = self.node.create_publisher(tf_cls, "/tf", 100)
                self._tf = SimpleNamespace(sendTransform=lambda tfs: pub.publish(tf_cls(transforms=tfs)))
        self._tf.sendTransform(transforms)

    def spin(self, max_frames: int | None = None) -> None:
        """Handle messages until rclpy shuts down (Ctrl-C) or ``max_frames`` images were received."""
        rclpy = import_rclpy()
        while rclpy.ok() and (max_frames is None or self.received < max_frames):
            rclpy.spin_once(self.node, timeout_sec=0.1)


def run_node(config: Any, *, ros_args: Sequence[str] = (), name: str = "robosight",
             on_ready: Callable[[RobosightNode], None] | None = None) -> RobosightNode:
    """``rclpy.init`` (with ``ros_args``, e.g. ``--ros-args -p publish_tf:=true``), make the node, call
    ``on_ready(node)``, spin until Ctrl-C or ``config.source.max_frames`` images, then shut down."""
    rclpy = import_rclpy()
    rclpy.init(args=["robosight", *ros_args])
    node = None
    try:
        node = RobosightNode(config, name=name)
        if on_ready is not None:
            on_ready(node)
        node.spin(config.source.max_frames)
        return node
    finally:
        if node is not None:
            node.node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
