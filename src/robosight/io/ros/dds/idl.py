"""ROS 2 messages as Cyclone DDS ``IdlStruct`` s, with ROS 2's field layout and DDS type names.

Each class has exactly the fields, order and IDL types of the ROS 2 (Humble) message, and the type
name ``pkg::msg::dds_::Name_`` that rmw_cyclonedds registers, so a ROS 2 node and these classes read
each other's CDR (``tests/io/ros/test_dds_idl.py`` checks the bytes against rosbags' ``serialize_cdr``).
Python names follow the ROS names, except vision_msgs' ``Pose2D`` (:class:`VisionPose2D`), which would
clash with geometry_msgs' :class:`Pose2D`. :func:`ros_type_name` gives ``pkg/msg/Name`` for a class.

Byte payloads (:class:`Image` and :class:`CompressedImage` ``data``, declared ``sequence[uint8]`` so the
XTypes type information is the ROS one) take a fast path: cyclonedds' generic machinery packs a
``uint8`` sequence one Python int at a time (tens of ms for a 640x480 frame) and reads it back as a
list. Both classes override the public ``serialize`` / ``deserialize`` (which ``DataWriter.write`` and
``DataReader.take`` call): the generic machinery encodes every field but ``data`` (left empty, so the
message ends with a zero length word, since ``data`` is the last field), and the length and raw bytes
are spliced in; reading, the prefix is decoded by the generic machinery and ``data`` comes back as
``bytes``. ``data`` accepts ``bytes``, ``bytearray``, ``memoryview``, a ``uint8`` numpy array or a
list of ints. No private cyclonedds name is used; ``test_dds_fastpath.py`` fails if cyclonedds stops
routing writes and reads through these methods or its layout of the other fields changes.

This module does not use ``from __future__ import annotations``: cyclonedds 11 resolves string
annotations only as plain names of this module (``"str"`` and ``"sequence[uint8]"`` fail with "cannot
be resolved"), so the annotations must be real types when each class is created.

Importing this module needs the optional ``cyclonedds`` package (:class:`MissingDependencyError`).
"""

import dataclasses
import struct
from dataclasses import dataclass, field
from typing import Any

from robosight.errors import InputError, MissingDependencyError

try:
    from cyclonedds.idl import IdlStruct
    from cyclonedds.idl.types import array, float64, int32, sequence, uint8, uint32
except ImportError:  # pragma: no cover - exercised only without the extra
    raise MissingDependencyError("cyclonedds", "dds", "ROS 2 topics over DDS") from None

__all__ = [
    "BoundingBox2D", "CameraInfo", "CompressedImage", "Detection2D", "Detection2DArray", "Header", "Image",
    "ObjectHypothesis", "ObjectHypothesisWithPose", "Point", "Point2D", "Pose", "Pose2D", "PoseStamped",
    "PoseWithCovariance", "Quaternion", "RegionOfInterest", "Time", "VisionPose2D", "MESSAGE_TYPES",
    "ros_type_name",
]


def _dds(ros_name: str) -> str:
    """``pkg/msg/Name`` -> ``pkg::msg::dds_::Name_`` (rmw_cyclonedds' naming)."""
    pkg, kind, name = ros_name.split("/")
    return f"{pkg}::{kind}::dds_::{name}_"


# --- builtin_interfaces, std_msgs ------------------------------------------------------------------


@dataclass
class Time(IdlStruct, typename=_dds("builtin_interfaces/msg/Time")):
    """builtin_interfaces/Time: ``sec`` (int32) and ``nanosec`` (uint32, < 1e9)."""

    sec: int32 = 0
    nanosec: uint32 = 0


@dataclass
class Header(IdlStruct, typename=_dds("std_msgs/msg/Header")):
    """std_msgs/Header (ROS 2: no ``seq``)."""

    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


# --- geometry_msgs ---------------------------------------------------------------------------------


@dataclass
class Point(IdlStruct, typename=_dds("geometry_msgs/msg/Point")):
    """geometry_msgs/Point (metres)."""

    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class Quaternion(IdlStruct, typename=_dds("geometry_msgs/msg/Quaternion")):
    """geometry_msgs/Quaternion (x, y, z, w); ROS 2's default is the identity (w = 1)."""

    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0
    w: float64 = 1.0


@dataclass
class Pose(IdlStruct, typename=_dds("geometry_msgs/msg/Pose")):
    """geometry_msgs/Pose."""

    position: Point = field(default_factory=Point)
    orientation: Quaternion = field(default_factory=Quaternion)


@dataclass
class PoseStamped(IdlStruct, typename=_dds("geometry_msgs/msg/PoseStamped")):
    """geometry_msgs/PoseStamped."""

    header: Header = field(default_factory=Header)
    pose: Pose = field(default_factory=Pose)


@dataclass
class PoseWithCovariance(IdlStruct, typename=_dds("geometry_msgs/msg/PoseWithCovariance")):
    """geometry_msgs/PoseWithCovariance: 6x6 row-major covariance of (x, y, z, rot x, rot y, rot z)."""

    pose: Pose = field(default_factory=Pose)
    covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
class Pose2D(IdlStruct, typename=_dds("geometry_msgs/msg/Pose2D")):
    """geometry_msgs/Pose2D (deprecated in ROS 2 but still shipped)."""

    x: float64 = 0.0
    y: float64 = 0.0
    theta: float64 = 0.0


# --- sensor_msgs -----------------------------------------------------------------------------------


def _as_buffer(data: Any) -> bytes | bytearray | memoryview:
    """``data`` as a flat byte buffer without copying where possible (a list of ints is packed)."""
    if isinstance(data, (bytes, bytearray)):
        return data
    try:
        view = memoryview(data)
    except TypeError:
        return bytes(data)
    return view.cast("B") if view.c_contiguous else view.tobytes()


def _splice_bytes(generic: bytes, data: Any) -> bytes:
    """``generic`` (a message serialized with an empty trailing ``data``) with ``data`` put back."""
    if generic[-4:] != b"\0\0\0\0":  # cyclonedds changed how it ends a message: refuse to guess
        raise RuntimeError("cyclonedds did not end the message with the empty trailing sequence expected")
    buf = _as_buffer(data)
    order = "<" if generic[1] & 1 else ">"  # the encapsulation header's endianness bit
    return b"".join((generic[:-4], struct.pack(order + "I", len(buf)), buf))


class _Cursor:
    """Just enough of a CDR reader to find where a message's trailing byte sequence starts."""

    def __init__(self, raw: memoryview) -> None:
        if len(raw) < 4:
            raise InputError("CDR message shorter than its 4-byte header")
        self.raw = raw
        self.order = "<" if raw[1] & 1 else ">"
        self.pos = 4

    def u32(self) -> int:
        self.pos = 4 + ((self.pos - 4 + 3) & ~3)  # alignment counts from after the header
        if self.pos + 4 > len(self.raw):
            raise InputError("CDR message truncated")
        (value,) = struct.unpack_from(self.order + "I", self.raw, self.pos)
        self.pos += 4
        return value

    def skip(self, n: int) -> None:
        self.pos += n

    def skip_string(self) -> None:
        self.skip(self.u32())

    def skip_header(self) -> None:
        self.skip(8)  # stamp: int32 sec, uint32 nanosec
        self.skip_string()


def _split_bytes(raw: memoryview, cursor: _Cursor) -> tuple[bytes, bytes]:
    """(the message with an empty ``data``, the ``data`` bytes), ``cursor`` standing at ``data``."""
    start = cursor.pos = 4 + ((cursor.pos - 4 + 3) & ~3)
    n = cursor.u32()
    if cursor.pos + n > len(raw):
        raise InputError(f"CDR byte sequence of {n} bytes runs past the message ({len(raw)} bytes)")
    return bytes(raw[:start]) + b"\0\0\0\0", bytes(raw[cursor.pos:cursor.pos + n])


# The fast byte path of a message whose last field is ``data: sequence[uint8]`` (see the module): the
# class takes these two as its ``serialize`` and ``deserialize`` and says in ``_skip_to_data`` how to
# step over the fields between the header and ``data``. (Not a mixin base: cyclonedds' type builder
# reads a struct's first base as its IDL base type.)


def _serialize_payload(self: Any, buffer: Any = None, endianness: Any = None,
                       use_version_2: bool | None = None) -> bytes:
    """The CDR bytes (with the 4-byte encapsulation header), as ROS 2 writes them."""
    generic = IdlStruct.serialize(dataclasses.replace(self, data=b""), buffer, endianness, use_version_2)
    return _splice_bytes(generic, self.data)


def _deserialize_payload(cls: Any, data: Any, has_header: bool = True, use_version_2: bool | None = None) -> Any:
    """Decode CDR bytes with a header; ``data`` comes back as ``bytes``. :class:`InputError` if truncated."""
    generic = super(cls, cls).deserialize  # IdlStruct's, bound to the message class
    if not has_header:
        return generic(data, has_header, use_version_2)
    raw = memoryview(data).cast("B")
    cur = _Cursor(raw)
    cur.skip_header()
    cls._skip_to_data(cur)
    prefix, payload = _split_bytes(raw, cur)
    msg = generic(prefix)
    msg.data = payload
    return msg


@dataclass
class Image(IdlStruct, typename=_dds("sensor_msgs/msg/Image")):
    """sensor_msgs/Image: ``height`` rows of ``step`` bytes in ``data`` (fast byte path, see the module)."""

    header: Header = field(default_factory=Header)
    height: uint32 = 0
    width: uint32 = 0
    encoding: str = ""
    is_bigendian: uint8 = 0
    step: uint32 = 0
    data: sequence[uint8] = field(default_factory=bytes)

    serialize = _serialize_payload
    deserialize = classmethod(_deserialize_payload)

    @staticmethod
    def _skip_to_data(cur: _Cursor) -> None:
        cur.skip(8)  # height, width
        cur.skip_string()  # encoding
        cur.skip(1)  # is_bigendian
        cur.u32()  # step


@dataclass
class CompressedImage(IdlStruct, typename=_dds("sensor_msgs/msg/CompressedImage")):
    """sensor_msgs/CompressedImage: ``format`` (``jpeg``, ``png``, ``bgr8; jpeg compressed bgr8``) and the
    encoded file in ``data`` (fast byte path, see the module)."""

    header: Header = field(default_factory=Header)
    format: str = ""
    data: sequence[uint8] = field(default_factory=bytes)

    serialize = _serialize_payload
    deserialize = classmethod(_deserialize_payload)

    @staticmethod
    def _skip_to_data(cur: _Cursor) -> None:
        cur.skip_string()  # format


@dataclass
class RegionOfInterest(IdlStruct, typename=_dds("sensor_msgs/msg/RegionOfInterest")):
    """sensor_msgs/RegionOfInterest (pixels)."""

    x_offset: uint32 = 0
    y_offset: uint32 = 0
    height: uint32 = 0
    width: uint32 = 0
    do_rectify: bool = False


@dataclass
class CameraInfo(IdlStruct, typename=_dds("sensor_msgs/msg/CameraInfo")):
    """sensor_msgs/CameraInfo: ``d`` distortion, ``k`` 3x3, ``r`` 3x3, ``p`` 3x4, all row-major."""

    header: Header = field(default_factory=Header)
    height: uint32 = 0
    width: uint32 = 0
    distortion_model: str = ""
    d: sequence[float64] = field(default_factory=list)
    k: array[float64, 9] = field(default_factory=lambda: [0.0] * 9)
    r: array[float64, 9] = field(default_factory=lambda: [0.0] * 9)
    p: array[float64, 12] = field(default_factory=lambda: [0.0] * 12)
    binning_x: uint32 = 0
    binning_y: uint32 = 0
    roi: RegionOfInterest = field(default_factory=RegionOfInterest)


# --- vision_msgs (Humble: vision_msgs 4.x) ---------------------------------------------------------


@dataclass
class Point2D(IdlStruct, typename=_dds("vision_msgs/msg/Point2D")):
    """vision_msgs/Point2D (pixels)."""

    x: float64 = 0.0
    y: float64 = 0.0


@dataclass
class VisionPose2D(IdlStruct, typename=_dds("vision_msgs/msg/Pose2D")):
    """vision_msgs/Pose2D (not geometry_msgs'): ``position`` (pixels) and ``theta`` (radians)."""

    position: Point2D = field(default_factory=Point2D)
    theta: float64 = 0.0


@dataclass
class BoundingBox2D(IdlStruct, typename=_dds("vision_msgs/msg/BoundingBox2D")):
    """vision_msgs/BoundingBox2D: centre pose and full size (pixels)."""

    center: VisionPose2D = field(default_factory=VisionPose2D)
    size_x: float64 = 0.0
    size_y: float64 = 0.0


@dataclass
class ObjectHypothesis(IdlStruct, typename=_dds("vision_msgs/msg/ObjectHypothesis")):
    """vision_msgs/ObjectHypothesis: a class name (string in vision_msgs 4) and its score."""

    class_id: str = ""
    score: float64 = 0.0


@dataclass
class ObjectHypothesisWithPose(IdlStruct, typename=_dds("vision_msgs/msg/ObjectHypothesisWithPose")):
    """vision_msgs/ObjectHypothesisWithPose."""

    hypothesis: ObjectHypothesis = field(default_factory=ObjectHypothesis)
    pose: PoseWithCovariance = field(default_factory=PoseWithCovariance)


@dataclass
class Detection2D(IdlStruct, typename=_dds("vision_msgs/msg/Detection2D")):
    """vision_msgs/Detection2D: hypotheses, a box and a tracking ``id`` (string)."""

    header: Header = field(default_factory=Header)
    results: sequence[ObjectHypothesisWithPose] = field(default_factory=list)
    bbox: BoundingBox2D = field(default_factory=BoundingBox2D)
    id: str = ""


@dataclass
class Detection2DArray(IdlStruct, typename=_dds("vision_msgs/msg/Detection2DArray")):
    """vision_msgs/Detection2DArray."""

    header: Header = field(default_factory=Header)
    detections: sequence[Detection2D] = field(default_factory=list)


#: Every message class defined here.
MESSAGE_TYPES: tuple[type, ...] = (
    Time, Header, Point, Quaternion, Pose, PoseStamped, PoseWithCovariance, Pose2D, Image, CompressedImage,
    RegionOfInterest, CameraInfo, Point2D, VisionPose2D, BoundingBox2D, ObjectHypothesis,
    ObjectHypothesisWithPose, Detection2D, Detection2DArray,
)


def ros_type_name(msg_type: type) -> str:
    """``pkg/msg/Name`` (the ROS 2 interface name) of a class of this module, from its DDS type name."""
    typename = getattr(msg_type, "__idl_typename__", "")
    parts = typename.split("::")
    if len(parts) != 4 or parts[2] != "dds_" or not parts[3].endswith("_"):
        raise InputError(f"{msg_type!r} is not a ROS 2 message type (DDS type name {typename!r})")
    return f"{parts[0]}/{parts[1]}/{parts[3][:-1]}"
