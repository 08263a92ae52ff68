"""`robosight ros2 node`: the node's logic against a stand-in rclpy (fake_rclpy/, message classes built from
the ROS 2 Humble definitions, with rosidl's field types and setter checks), fed rendered images; and the
one-line exit 2 without rclpy (this machine has no ROS 2)."""

from __future__ import annotations

import array
import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags", reason="the ros extra (rosbags) is not installed")

from robosight.apps.compose import config_from_data  # noqa: E402
from robosight.cli import main  # noqa: E402
from robosight.io.ros import messages as m  # noqa: E402
from robosight.synth import demo_scene  # noqa: E402

FAKE = Path(__file__).parent / "fake_rclpy"
FAKE_PACKAGES = {p.name for p in FAKE.iterdir() if p.is_dir() and not p.name.startswith("_")} | {"fake_rosidl"}
REAL_RCLPY = importlib.util.find_spec("rclpy") is not None


def _drop_fake_modules() -> None:
    for name in [n for n in sys.modules if n.split(".")[0] in FAKE_PACKAGES]:
        del sys.modules[name]


@pytest.fixture
def ros(monkeypatch):
    """The stand-in rclpy on sys.path and initialised; its modules are dropped afterwards."""
    if REAL_RCLPY:
        pytest.skip("a real rclpy is importable: the stand-in would shadow it")
    from robosight.io.ros import node

    _drop_fake_modules()
    node.message_class.cache_clear()
    monkeypatch.syspath_prepend(str(FAKE))
    import rclpy

    rclpy.init()
    yield rclpy
    if rclpy.ok():
        rclpy.shutdown()
    node.message_class.cache_clear()
    _drop_fake_modules()


def make_node(stages, **parameters):
    from rclpy.parameter import Parameter

    from robosight.io.ros.node import RobosightNode

    cfg = config_from_data({"source": {"input": "ros2"}, "stages": stages})
    return RobosightNode(cfg, parameter_overrides=[Parameter(k, value=v) for k, v in parameters.items()])


def publish(rclpy, node, topic, rosbags_msg, kind):
    """Publish a rosbags message (copied into the stand-in's class) and let the node handle it."""
    from robosight.io.ros.node import message_class, to_rclpy

    rclpy.BUS.publish(topic, to_rclpy(rosbags_msg, message_class(kind)))
    rclpy.spin_once(node.node)


def blob_image(box=(100, 50, 160, 90), bgr=(0, 0, 255)):
    img = np.full((240, 320, 3), 128, np.uint8)
    x1, y1, x2, y2 = box
    img[y1:y2, x1:x2] = bgr
    return img


# ----- the copier ------------------------------------------------------------------------------------
def test_copier_fills_rclpy_classes_with_rosidl_field_types_and_exact_stamps(ros):
    from builtin_interfaces.msg import Time
    from sensor_msgs.msg import CameraInfo, Image
    from vision_msgs.msg import Detection2DArray

    from robosight.detect.detections import Detections
    from robosight.io.ros.node import to_rclpy
    from robosight.io.ros.result_messages import detection2d_array

    cam = demo_scene().camera
    info = to_rclpy(m.model_to_camera_info(cam, 3.25, "cam"), CameraInfo)
    assert isinstance(info.k, np.ndarray) and info.k.dtype == np.float64 and info.k.shape == (9,)
    assert isinstance(info.d, array.array) and info.d.typecode == "d" and list(info.d) == pytest.approx(cam.dist)
    assert type(info.roi).__name__ == "RegionOfInterest" and info.roi.do_rectify is False
    assert (info.header.stamp.sec, info.header.stamp.nanosec, info.header.frame_id) == (3, 250_000_000, "cam")
    back = m.camera_info_to_model(info)  # the shared reader takes the rclpy message as it is
    assert np.allclose(back.K, cam.K) and np.allclose(back.dist, cam.dist) and back.size == cam.size

    bgr = np.random.default_rng(1).integers(0, 256, (5, 7, 3), dtype=np.uint8)
    img = to_rclpy(m.array_to_image(bgr, "bgr8", 0.0, "cam"), Image)
    assert isinstance(img.data, array.array) and img.data.typecode == "B" and img.step == 21
    assert np.array_equal(m.image_to_bgr(img), bgr)

    det = Detections(xyxy=np.array([[1, 2, 5, 8], [0, 0, 3, 3]], np.float32), confidence=np.array([0.9, 0.5], np.float32),
                     class_id=np.array([0, 1], np.int32), class_names=("a", "b"))
    stamp = Time(sec=1_700_000_000, nanosec=123_456_789)  # not representable exactly as float seconds
    out = to_rclpy(detection2d_array(det, 1_700_000_000.123456789, "cam"), Detection2DArray, stamp)
    assert [d.header.stamp.nanosec for d in out.detections] == [123_456_789] * 2
    assert out.header.stamp == stamp and out.header.stamp is not stamp
    d0 = out.detections[0]
    assert (d0.bbox.center.position.x, d0.bbox.size_y, d0.results[0].hypothesis.class_id) == (3.0, 6.0, "0")
    cov = d0.results[0].pose.covariance
    assert isinstance(cov, np.ndarray) and cov.shape == (36,)


def test_the_stand_in_refuses_what_rosidl_refuses(ros):
    from geometry_msgs.msg import Point
    from sensor_msgs.msg import CameraInfo, Image

    with pytest.raises(AssertionError):
        Point(x=1)  # an int for a double
    with pytest.raises(AssertionError):
        Image(height=np.uint32(4))  # a numpy integer for a uint32
    with pytest.raises(AssertionError):
        CameraInfo(k=np.zeros(9, np.float32))
    with pytest.raises(AssertionError):
        Image(data=array.array("b", [1]))
    assert Image.get_fields_and_field_types()["data"] == "sequence<uint8>"
    assert CameraInfo.get_fields_and_field_types()["k"] == "double[9]"


# ----- the node --------------------------------------------------------------------------------------
def test_marker_poses_from_a_rendered_scene_are_within_3_percent_of_the_truth(ros):
    scene = demo_scene()
    node = make_node([{"type": "markers", "dictionary": scene.dictionary, "marker_length_m": scene.marker_length_m}],
                     publish_tf=True)
    assert node.camera_info_topic == "/camera/camera_info"
    publish(ros, node, "/camera/camera_info", m.model_to_camera_info(scene.camera, 0.0, "cam"), "sensor_msgs/CameraInfo")
    t, render = scene.frame(0)  # all five markers in view, 0.33-1.97 m
    publish(ros, node, "/camera/image_raw", m.array_to_image(render.image, "bgr8", 1.0 + t, "cam_optical"),
            "sensor_msgs/Image")
    assert node.processed == 1, dict(node.skipped)
    checked = 0
    for truth in render.truth:
        if truth.marker_id is None or not truth.in_view:
            continue
        msgs = ros.BUS.published.get(f"/robosight/markers/marker_{truth.marker_id}/pose", [])
        if not msgs:
            continue
        p = msgs[-1].pose.position
        err = np.linalg.norm(np.array([p.x, p.y, p.z]) - truth.T_cam_target.translation)
        assert err < 0.03 * truth.distance_m, (truth.marker_id, err, truth.distance_m)
        assert msgs[-1].header.frame_id == "cam_optical"
        checked += 1
    assert checked == 5
    tf = ros.BUS.published["/tf"][-1].transforms
    assert len(tf) == checked and {x.child_frame_id for x in tf} <= {f"marker_{i}" for i in (3, 17, 42, 101, 230)}


def test_poses_wait_for_a_camera_model(ros):
    node = make_node([{"type": "markers", "marker_length_m": 0.05}])
    publish(ros, node, "/camera/image_raw", m.array_to_image(blob_image(), "bgr8", 0.0, "cam"), "sensor_msgs/Image")
    assert node.processed == 0 and "no camera model yet" in next(iter(node.skipped))


def _param(name, value):
    from rclpy.parameter import Parameter

    return Parameter(name, value=value)


def test_a_colour_blob_on_a_compressed_topic_becomes_its_detection2darray_box(ros):
    node = make_node([{"type": "detect", "model": "color:red"}], image_topic="/cam/image/compressed")
    assert node.camera_info_topic == "/cam/camera_info"
    publish(ros, node, "/cam/image/compressed", m.array_to_compressed(blob_image(), 2.5, "cam", "png"),
            "sensor_msgs/CompressedImage")
    out = ros.BUS.published["/robosight/detections"][-1]
    (det,) = out.detections  # the blob covers columns 100..159, rows 50..89
    assert (det.bbox.center.position.x, det.bbox.center.position.y, det.bbox.size_x, det.bbox.size_y) == (130, 70, 60, 40)
    assert det.results[0].hypothesis.class_id == "0" and det.results[0].hypothesis.score > 0.99  # extent: the box is filled
    assert (out.header.stamp.sec, out.header.stamp.nanosec, out.header.frame_id) == (2, 500_000_000, "cam")


def test_setting_the_hsv_parameters_changes_what_is_detected(ros):
    node = make_node([{"type": "detect", "model": "color:red"}])
    assert node.node.get_parameter("hsv.red.lower").value == [0, 100, 70, 170, 100, 70]
    assert node.node.get_parameter("hsv.red.upper").value == [10, 255, 255, 179, 255, 255]
    raw = m.array_to_image(blob_image(), "bgr8", 3.0, "cam")
    publish(ros, node, "/camera/image_raw", raw, "sensor_msgs/Image")
    assert len(ros.BUS.published["/robosight/detections"][-1].detections) == 1
    green = [_param("hsv.red.lower", [35, 100, 70, 35, 100, 70]), _param("hsv.red.upper", [85, 255, 255, 85, 255, 255])]
    assert all(r.successful for r in node.node.set_parameters(green))
    publish(ros, node, "/camera/image_raw", raw, "sensor_msgs/Image")
    assert ros.BUS.published["/robosight/detections"][-1].detections == []
    publish(ros, node, "/camera/image_raw", m.array_to_image(blob_image(bgr=(0, 255, 0)), "bgr8", 4.0, "cam"),
            "sensor_msgs/Image")
    assert len(ros.BUS.published["/robosight/detections"][-1].detections) == 1  # a green blob now is "red"


@pytest.mark.parametrize("value,reason", [([0, 300, 70, 170, 100, 70], "S = 300 is outside 0..255"),
                                          ([0, 100], "three values (h, s, v) per range"),
                                          ([0.5, 100.0, 70.0, 170.0, 100.0, 70.0], "must be integers")])
def test_a_bad_hsv_value_is_refused_with_its_reason_and_the_old_ranges_stay(ros, value, reason):
    node = make_node([{"type": "detect", "model": "color:red"}])
    (result,) = node.node.set_parameters([_param("hsv.red.lower", value)])
    assert not result.successful and reason in result.reason and "hsv.red" in result.reason
    assert node.node.get_parameter("hsv.red.lower").value == [0, 100, 70, 170, 100, 70]
    publish(ros, node, "/camera/image_raw", m.array_to_image(blob_image(), "bgr8", 0.0, "cam"), "sensor_msgs/Image")
    assert len(ros.BUS.published["/robosight/detections"][-1].detections) == 1
    (result,) = node.node.set_parameters([_param("image_topic", "/other")])
    assert not result.successful and "read at start" in result.reason


def test_seed_001s_named_ranges_are_parameters_and_a_bad_override_stops_the_start(ros):
    from robosight.errors import InputError
    from robosight.io.ros.node import RobosightNode

    cfg = config_from_data({"source": {"input": "x"}, "stages": [
        {"type": "detect", "model": "color:ball=0,120,70:10,255,255;cube=35,80,60:85,255,255"}]})
    node = RobosightNode(cfg)
    assert node.node.get_parameter("hsv.cube.lower").value == [35, 80, 60]
    with pytest.raises(InputError, match="hsv.ball"):
        RobosightNode(cfg, name="other", parameter_overrides=[_param("hsv.ball.upper", [10, 255])])


def test_run_node_spins_until_max_frames_then_shuts_down(ros):
    from robosight.io.ros.node import message_class, run_node, to_rclpy

    ros.shutdown()
    cfg = config_from_data({"source": {"input": "ros2", "max_frames": 2},
                            "stages": [{"type": "detect", "model": "color:red"}, {"type": "track", "tracker": "sort"}]})
    msg = m.array_to_image(blob_image(), "bgr8", 1.0, "cam")

    def feed(node):
        for _ in range(2):
            ros.BUS.publish("/camera/image_raw", to_rclpy(msg, message_class("sensor_msgs/Image")))

    node = run_node(cfg, on_ready=feed)
    assert (node.received, node.processed) == (2, 2) and not ros.ok()


def test_the_command_runs_a_config_without_a_source_and_hands_ros_args_to_rclpy(ros, tmp_path, capsys, monkeypatch):
    from robosight.io.ros import node as node_module
    from robosight.io.ros.node import message_class, to_rclpy

    ros.shutdown()
    cfg = tmp_path / "node.yaml"
    cfg.write_text("stages:\n  - {type: detect, model: 'color:red'}\n")
    spin = node_module.RobosightNode.spin

    def feed_then_spin(self, max_frames=None):
        msg = m.array_to_image(blob_image(), "bgr8", 1.0, "cam")
        ros.BUS.publish(self.image_topic, to_rclpy(msg, message_class("sensor_msgs/Image")))
        spin(self, max_frames)

    monkeypatch.setattr(node_module.RobosightNode, "spin", feed_then_spin)
    args = ["--ros-args", "-p", "publish_tf:=true"]
    assert main(["ros2", "node", "--config", str(cfg), "--set", "source.max_frames=1", *args]) == 0
    assert ros.BUS.init_args == ["robosight", *args] and not ros.ok()
    assert capsys.readouterr().out.strip() == "images 1, processed 1, skipped 0"
    assert main(["ros2", "node", "--config", str(cfg), "stray"]) == 2
    assert "ROS arguments follow --ros-args" in capsys.readouterr().err


def test_unsupported_stages_are_named():
    from robosight.errors import InputError
    from robosight.io.ros.node import node_stages

    cfg = config_from_data({"source": {"input": "x"}, "stages": [{"type": "undistort"}]})
    with pytest.raises(InputError, match=r"stages\[0\] \(undistort\) is not run by the ros2 node"):
        node_stages(cfg, {})


@pytest.mark.skipif(REAL_RCLPY, reason="rclpy is importable here")
def test_without_rclpy_the_command_is_one_line_and_exit_2(tmp_path, capsys):
    _drop_fake_modules()
    cfg = tmp_path / "x.yaml"
    cfg.write_text("stages:\n  - {type: detect, model: 'color:red'}\n")
    assert main(["ros2", "node", "--config", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "rclpy" in err and "ROS 2" in err and "Traceback" not in err
