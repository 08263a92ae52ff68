"""The IDL classes have ROS 2's exact layout: their CDR equals rosbags' (ROS2_HUMBLE typestore) for the
same message, they decode rosbags' bytes (both byte orders), and their DDS type names are ROS 2's."""

from __future__ import annotations

import numpy as np
import pytest

idl = pytest.importorskip("robosight.io.ros.dds.idl")
typesys = pytest.importorskip("rosbags.typesys")
from rosbags.interfaces import Nodetype  # noqa: E402

# vision_msgs 4.x as shipped with Humble (ros-humble-vision-msgs), the .msg files without comments.
VISION_MSGS_HUMBLE = {
    "vision_msgs/msg/Point2D": "float64 x\nfloat64 y\n",
    "vision_msgs/msg/Pose2D": "vision_msgs/Point2D position\nfloat64 theta\n",
    "vision_msgs/msg/BoundingBox2D": "vision_msgs/Pose2D center\nfloat64 size_x\nfloat64 size_y\n",
    "vision_msgs/msg/ObjectHypothesis": "string class_id\nfloat64 score\n",
    "vision_msgs/msg/ObjectHypothesisWithPose":
        "vision_msgs/ObjectHypothesis hypothesis\ngeometry_msgs/PoseWithCovariance pose\n",
    "vision_msgs/msg/Detection2D":
        "std_msgs/Header header\nvision_msgs/ObjectHypothesisWithPose[] results\n"
        "vision_msgs/BoundingBox2D bbox\nstring id\n",
    "vision_msgs/msg/Detection2DArray": "std_msgs/Header header\nvision_msgs/Detection2D[] detections\n",
}

# Ground truth: the ROS 2 interface each class stands for.
ROS_NAMES = {
    idl.Time: "builtin_interfaces/msg/Time", idl.Header: "std_msgs/msg/Header",
    idl.Point: "geometry_msgs/msg/Point", idl.Quaternion: "geometry_msgs/msg/Quaternion",
    idl.Pose: "geometry_msgs/msg/Pose", idl.PoseStamped: "geometry_msgs/msg/PoseStamped",
    idl.PoseWithCovariance: "geometry_msgs/msg/PoseWithCovariance", idl.Pose2D: "geometry_msgs/msg/Pose2D",
    idl.Image: "sensor_msgs/msg/Image", idl.CompressedImage: "sensor_msgs/msg/CompressedImage",
    idl.RegionOfInterest: "sensor_msgs/msg/RegionOfInterest", idl.CameraInfo: "sensor_msgs/msg/CameraInfo",
    idl.Point2D: "vision_msgs/msg/Point2D", idl.VisionPose2D: "vision_msgs/msg/Pose2D",
    idl.BoundingBox2D: "vision_msgs/msg/BoundingBox2D", idl.ObjectHypothesis: "vision_msgs/msg/ObjectHypothesis",
    idl.ObjectHypothesisWithPose: "vision_msgs/msg/ObjectHypothesisWithPose",
    idl.Detection2D: "vision_msgs/msg/Detection2D", idl.Detection2DArray: "vision_msgs/msg/Detection2DArray",
}


@pytest.fixture(scope="module")
def store():
    s = typesys.get_typestore(typesys.Stores.ROS2_HUMBLE)
    types = {}
    for name, text in VISION_MSGS_HUMBLE.items():
        types.update(typesys.get_types_from_msg(text, name))
    s.register(types)
    return s


def _value(store, node, value):
    kind, arg = node
    if kind == Nodetype.NAME:
        return to_rosbags(store, value)
    if kind == Nodetype.BASE:
        return value
    (sub_kind, sub_arg), _ = arg
    if sub_kind == Nodetype.BASE and sub_arg[0] != "string":
        if isinstance(value, (bytes, bytearray, memoryview)):
            return np.frombuffer(bytes(value), np.uint8)
        return np.array(value, dtype=np.bool_ if sub_arg[0] == "bool" else sub_arg[0])
    return [_value(store, (sub_kind, sub_arg), v) for v in value]


def to_rosbags(store, msg):
    """The same message as a rosbags object, field by field from rosbags' own field definitions."""
    name = ROS_NAMES[type(msg)]
    _, fields = store.fielddefs[name]
    return store.types[name](**{f: _value(store, node, getattr(msg, f)) for f, node in fields})


def _hypotheses(n: int):
    return [idl.ObjectHypothesisWithPose(
        idl.ObjectHypothesis(f"class_{k}_é", 0.9 - 0.2 * k),
        idl.PoseWithCovariance(idl.Pose(idl.Point(k, -k, 0.5), idl.Quaternion(0.0, 0.0, 0.6, 0.8)),
                               [float(i) / 7 for i in range(36)])) for k in range(n)]


def _detection(n_hyp: int, track: str):
    box = idl.BoundingBox2D(idl.VisionPose2D(idl.Point2D(320.25, 17.5), 0.125), 40.5, 3.0)
    return idl.Detection2D(idl.Header(idl.Time(3, 4), "cam_ü"), _hypotheses(n_hyp), box, track)


CASES = {
    "time_negative": idl.Time(-5, 999_999_999),
    "header_unicode": idl.Header(idl.Time(1_700_000_000, 123), "kamera/ü/📷"),
    "header_empty_id": idl.Header(),
    "point": idl.Point(1.5, -2.25, 1e-300),
    "quaternion": idl.Quaternion(0.1, 0.2, 0.3, 0.9),
    "pose": idl.Pose(idl.Point(1, 2, 3), idl.Quaternion(0, 0, 0, 1)),
    "pose_stamped": idl.PoseStamped(idl.Header(idl.Time(7, 8), "base_link"),
                                    idl.Pose(idl.Point(0.1, 0.2, 0.3), idl.Quaternion(0.5, 0.5, 0.5, 0.5))),
    "pose_with_covariance": idl.PoseWithCovariance(idl.Pose(), [float(i) for i in range(36)]),
    "pose2d": idl.Pose2D(1.0, 2.0, -3.0),
    "image_odd_step": idl.Image(idl.Header(idl.Time(10, 20), "cam"), 3, 5, "mono8", 0, 7, bytes(range(21))),
    "image_rgb8_one_row": idl.Image(idl.Header(idl.Time(0, 1), "ü"), 1, 5, "rgb8", 0, 15, bytes(range(100, 115))),
    "image_empty": idl.Image(),
    "image_mono16_bigendian": idl.Image(idl.Header(), 2, 1, "mono16", 1, 2, b"\x01\x02\x03\x04"),
    "compressed_odd": idl.CompressedImage(idl.Header(idl.Time(5, 6), "c"), "jpeg", b"\xff\xd8\xff" + bytes(10)),
    "compressed_empty": idl.CompressedImage(),
    "roi": idl.RegionOfInterest(1, 2, 3, 4, True),
    "camera_info": idl.CameraInfo(idl.Header(idl.Time(1, 2), "cam_optical"), 480, 640, "plumb_bob",
                                  [0.1, -0.2, 0.001, 0.002, 0.05], [500.0, 0, 320, 0, 500, 240, 0, 0, 1],
                                  [1.0, 0, 0, 0, 1, 0, 0, 0, 1], [500.0, 0, 320, 0, 0, 500, 240, 0, 0, 0, 1, 0],
                                  2, 1, idl.RegionOfInterest(10, 20, 30, 40, True)),
    "camera_info_no_distortion": idl.CameraInfo(d=[]),
    "point2d": idl.Point2D(0.5, 0.25),
    "vision_pose2d": idl.VisionPose2D(idl.Point2D(1, 2), 0.5),
    "bbox": idl.BoundingBox2D(idl.VisionPose2D(idl.Point2D(3, 4), 0.0), 10.0, 20.0),
    "hypothesis": idl.ObjectHypothesis("person", 0.75),
    "hypothesis_with_pose": _hypotheses(1)[0],
    "detection_three_hypotheses": _detection(3, "42"),
    "detection_no_hypothesis": _detection(0, ""),
    "detection_array": idl.Detection2DArray(idl.Header(idl.Time(9, 10), "cam"),
                                            [_detection(2, "1"), _detection(0, ""), _detection(3, "ü")]),
    "detection_array_empty": idl.Detection2DArray(idl.Header(idl.Time(9, 10), "cam"), []),
}


def test_every_message_type_has_a_case_and_a_ros_name():
    assert {type(m) for m in CASES.values()} == set(idl.MESSAGE_TYPES) == set(ROS_NAMES)


@pytest.mark.parametrize("msg_type", idl.MESSAGE_TYPES, ids=lambda t: t.__name__)
def test_dds_type_name_is_the_rmw_cyclonedds_one(msg_type, store):
    pkg, kind, name = ROS_NAMES[msg_type].split("/")
    assert ROS_NAMES[msg_type] in store.types  # a real Humble interface
    assert msg_type.__idl_typename__ == f"{pkg}::{kind}::dds_::{name}_"
    assert idl.ros_type_name(msg_type) == ROS_NAMES[msg_type]


@pytest.mark.parametrize("case", CASES, ids=str)
def test_cdr_equals_rosbags_humble(case, store):
    msg = CASES[case]
    expected = bytes(store.serialize_cdr(to_rosbags(store, msg), ROS_NAMES[type(msg)]))
    assert msg.serialize() == expected


@pytest.mark.parametrize("little_endian", [True, False], ids=["little", "big"])
@pytest.mark.parametrize("case", CASES, ids=str)
def test_decodes_rosbags_cdr(case, little_endian, store):
    msg = CASES[case]
    raw = bytes(store.serialize_cdr(to_rosbags(store, msg), ROS_NAMES[type(msg)], little_endian=little_endian))
    back = type(msg).deserialize(raw)
    assert back == msg
    if isinstance(msg, (idl.Image, idl.CompressedImage)):
        assert type(back.data) is bytes


def test_humble_and_jazzy_agree_on_image_layout():
    jazzy = typesys.get_typestore(typesys.Stores.ROS2_JAZZY)
    msg = CASES["image_odd_step"]
    expected = bytes(jazzy.serialize_cdr(to_rosbags(jazzy, msg), "sensor_msgs/msg/Image"))
    assert msg.serialize() == expected


def test_truncated_image_cdr_is_an_input_error():
    from robosight.errors import InputError

    raw = CASES["image_odd_step"].serialize()
    with pytest.raises(InputError):
        idl.Image.deserialize(raw[:-3])
    with pytest.raises(InputError):
        idl.Image.deserialize(raw[:2])


def test_our_vision_msgs_text_matches_the_bag_modules_definitions():
    bag_defs = pytest.importorskip("robosight.io.ros.vision_msgs").VISION_MSGS_DEFINITIONS
    assert set(VISION_MSGS_HUMBLE) <= set(bag_defs)
    for name, text in VISION_MSGS_HUMBLE.items():
        assert typesys.get_types_from_msg(bag_defs[name], name) == typesys.get_types_from_msg(text, name)
