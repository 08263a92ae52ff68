"""ROS message <-> robosight conversions, checked against messages built with rosbags' own types and
serializer, known pixels and OpenCV's own camera maths."""

from __future__ import annotations

from types import SimpleNamespace

import cv2
import numpy as np
import pytest
from ros_bag_helpers import STORE, hdr

from robosight.camera import CameraModel
from robosight.detect.detections import Detections
from robosight.errors import FrameError, InputError
from robosight.geometry import Transform
from robosight.io.ros import messages as m
from robosight.io.ros import result_messages as rm

RNG = np.random.default_rng(7)
BGR = RNG.integers(0, 256, (5, 7, 3), dtype=np.uint8)


def ros_image(encoding: str, pixels: np.ndarray, pad: int = 0, bigendian: bool = False):
    """A sensor_msgs/Image built by hand: rows of ``pixels`` bytes, each padded by ``pad`` bytes."""
    h, w = pixels.shape[:2]
    order = ">" if bigendian else "<"
    raw = np.ascontiguousarray(pixels, dtype=pixels.dtype.newbyteorder(order)).reshape(h, -1).view(np.uint8)
    rows = np.hstack([raw, np.full((h, pad), 0xAB, np.uint8)])
    msg = STORE.types["sensor_msgs/msg/Image"](header=hdr(0), height=h, width=w, encoding=encoding,
                                               is_bigendian=int(bigendian), step=rows.shape[1], data=rows.reshape(-1))
    return STORE.deserialize_cdr(STORE.serialize_cdr(msg, "sensor_msgs/msg/Image"), "sensor_msgs/msg/Image")


@pytest.mark.parametrize("pad", [0, 3])
def test_colour_encodings_decode_to_the_exact_bgr_pixels(pad):
    assert np.array_equal(m.image_to_bgr(ros_image("bgr8", BGR, pad)), BGR)
    assert np.array_equal(m.image_to_bgr(ros_image("rgb8", BGR[..., ::-1].copy(), pad)), BGR)
    gray = BGR[..., 0].copy()
    assert np.array_equal(m.image_to_bgr(ros_image("mono8", gray, pad)), np.dstack([gray] * 3))


@pytest.mark.parametrize("bigendian", [False, True])
def test_depth_16uc1_is_millimetres_and_32fc1_metres_with_bad_readings_zero(bigendian):
    mm = np.array([[0, 1000, 65535], [1, 250, 4000]], np.uint16)
    got = m.image_msg_to_depth(ros_image("16UC1", mm, pad=2, bigendian=bigendian))
    assert got.dtype == np.float32 and np.allclose(got, mm * 0.001, rtol=1e-7, atol=0)
    metres = np.array([[1.5, np.nan, -1.0], [np.inf, 0.25, 3.0]], np.float32)
    got = m.image_msg_to_depth(ros_image("32FC1", metres, bigendian=bigendian))
    assert np.array_equal(got, np.array([[1.5, 0, 0], [0, 0.25, 3.0]], np.float32))


@pytest.mark.parametrize("encoding,array", [("bgr8", BGR), ("mono8", BGR[..., 1].copy()),
                                            ("16UC1", RNG.integers(0, 65535, (4, 6)).astype(np.uint16)),
                                            ("32FC1", RNG.random((4, 6)).astype(np.float32))])
def test_array_to_image_is_read_back_exactly_by_the_rosbags_serializer(encoding, array):
    msg = m.array_to_image(array, encoding, 12.5, "cam")
    back = STORE.deserialize_cdr(STORE.serialize_cdr(msg, "sensor_msgs/msg/Image"), "sensor_msgs/msg/Image")
    assert back.encoding == encoding and back.step == array.shape[1] * array.itemsize * (3 if array.ndim == 3 else 1)
    assert np.array_equal(m.image_to_array(back), array)
    assert m.stamp_to_seconds(back.header.stamp) == 12.5 and back.header.frame_id == "cam"


def test_unsupported_encoding_and_short_data_are_clear_errors():
    msg = ros_image("bgr8", BGR)
    msg.encoding = "yuv422"
    with pytest.raises(InputError, match="unsupported image encoding 'yuv422'.*bgr8"):
        m.image_to_array(msg)
    with pytest.raises(InputError, match="not a colour image"):
        m.image_to_bgr(ros_image("16UC1", np.zeros((2, 2), np.uint16)))
    short = ros_image("bgr8", BGR)
    short.data = short.data[:-1]
    with pytest.raises(FrameError, match="do not fit"):
        m.image_to_array(short)


def test_png_compressed_image_decodes_to_the_exact_pixels_and_jpeg_within_its_loss():
    ok, png = cv2.imencode(".png", BGR)
    msg = STORE.types["sensor_msgs/msg/CompressedImage"](header=hdr(0), format="png", data=png.reshape(-1))
    assert np.array_equal(m.compressed_to_array(msg), BGR)
    smooth = cv2.GaussianBlur(RNG.integers(0, 256, (48, 64, 3), dtype=np.uint8), (0, 0), 3)
    jpeg = m.array_to_compressed(smooth, 3.0, "cam", "jpeg", quality=95)
    assert jpeg.format == "bgr8; jpeg compressed bgr8"
    decoded = cv2.imdecode(np.asarray(jpeg.data), cv2.IMREAD_COLOR)
    assert np.abs(decoded.astype(int) - smooth).mean() < 2.0
    bad = STORE.types["sensor_msgs/msg/CompressedImage"](header=hdr(0), format="jpeg", data=np.zeros(10, np.uint8))
    with pytest.raises(FrameError, match="does not decode"):
        m.compressed_to_array(bad)


def camera_info(model: str, d: list[float], k=(600.0, 0, 320.0, 0, 610.0, 240.0, 0, 0, 1.0)):
    roi = STORE.types["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    return STORE.types["sensor_msgs/msg/CameraInfo"](
        header=hdr(0), height=480, width=640, distortion_model=model, d=np.array(d, float), k=np.array(k, float),
        r=np.eye(3).reshape(9), p=np.zeros(12), binning_x=0, binning_y=0, roi=roi)


@pytest.mark.parametrize("ros_model,d,model", [
    ("plumb_bob", [0.1, -0.2, 0.001, 0.002, 0.05], "pinhole"),
    ("rational_polynomial", [0.1, -0.2, 0.001, 0.002, 0.05, 0.01, 0.02, 0.03], "pinhole"),
    ("equidistant", [0.05, -0.01, 0.002, -0.001], "fisheye"),
])
def test_camera_info_gives_k_d_size_and_model(ros_model, d, model):
    cam = m.camera_info_to_model(camera_info(ros_model, d))
    assert cam.model == model and cam.size == (640, 480)
    assert np.array_equal(cam.K, np.array([[600, 0, 320], [0, 610, 240], [0, 0, 1.0]])) and np.array_equal(cam.dist, d)


def test_camera_info_with_ros1_field_names_and_uncalibrated_or_unknown_models():
    ros1 = SimpleNamespace(K=[500.0, 0, 10, 0, 500, 8, 0, 0, 1], D=[0.0] * 5, distortion_model="plumb_bob",
                           width=20, height=16)
    cam = m.camera_info_to_model(ros1)
    assert cam.fx == 500 and cam.size == (20, 16) and not cam.has_distortion
    assert m.camera_info_to_model(camera_info("plumb_bob", [], k=[0.0] * 9)) is None
    with pytest.raises(InputError, match="distortion_model 'fov'"):
        m.camera_info_to_model(camera_info("fov", [0.1]))


@pytest.mark.parametrize("camera", [
    CameraModel.from_intrinsics(600, 610, 320, 240, 640, 480, [0.1, -0.2, 0.001, 0.002, 0.05]),
    CameraModel.from_intrinsics(600, 610, 320, 240, 640, 480, [0.1, -0.2, 0.001, 0.002, 0.05, 0.01, 0.02, 0.03]),
    CameraModel.from_intrinsics(300, 300, 320, 240, 640, 480, [0.05, -0.01, 0.002, -0.001], "fisheye"),
    CameraModel.from_intrinsics(600, 610, 320, 240, 640, 480),
])
def test_model_to_camera_info_round_trips_and_p_is_the_rectified_camera(camera):
    msg = m.model_to_camera_info(camera, 1.0, "cam")
    back = STORE.deserialize_cdr(STORE.serialize_cdr(msg, "sensor_msgs/msg/CameraInfo"), "sensor_msgs/msg/CameraInfo")
    assert m.camera_info_to_model(back) == camera
    assert np.array_equal(back.r, np.eye(3).reshape(9))
    P = back.p.reshape(3, 4)
    if not camera.has_distortion:
        expected = camera.K
    elif camera.model == "fisheye":
        expected = cv2.fisheye.estimateNewCameraMatrixForUndistortRectify(
            camera.K, camera.dist.reshape(4, 1), camera.size, np.eye(3), balance=0.0)
    else:
        expected = cv2.getOptimalNewCameraMatrix(camera.K, camera.dist, camera.size, 0)[0]
    assert np.allclose(P[:, :3], expected, rtol=1e-12, atol=1e-9) and not P[:, 3].any()


def test_stamps_round_trip_in_nanoseconds():
    h = m.header(1491682360.314066469, "raspicam")
    assert (h.stamp.sec, h.frame_id) == (1491682360, "raspicam")
    assert abs(h.stamp.nanosec - 314066469) <= 128  # a float64 of 1.5e9 s resolves ~0.24 us
    assert m.stamp_to_seconds(m.header(2.000000001, "").stamp) == pytest.approx(2.000000001, abs=1e-12)
    with pytest.raises(InputError, match=">= 0"):
        m.header(-1.0, "")


def roundtrip(msg, msgtype):
    store = m.ros_typestore()
    return store.deserialize_cdr(store.serialize_cdr(msg, msgtype), msgtype)


def test_detections_become_detection2d_and_3d_arrays():
    det = Detections(np.array([[10, 20, 30, 60], [0, 0, 5.5, 4]], np.float32), [0.9, 0.25], [3, 0], tracker_id=[5, 8],
                     data={"position_cam": np.array([[0.1, 0.2, 2.0], [np.nan] * 3]),
                           "size_m": np.array([[0.3, 0.2, 0.1], [1, 1, 1.0]])})
    a2 = roundtrip(rm.detection2d_array(det, 4.25, "cam"), "vision_msgs/msg/Detection2DArray")
    assert a2.header.frame_id == "cam" and len(a2.detections) == 2
    d0, d1 = a2.detections
    assert (d0.bbox.center.position.x, d0.bbox.center.position.y, d0.bbox.size_x, d0.bbox.size_y) == (20, 40, 20, 40)
    assert (d1.bbox.center.position.x, d1.bbox.size_x) == (2.75, 5.5)
    assert [d.results[0].hypothesis.class_id for d in a2.detections] == ["3", "0"]
    assert [d.results[0].hypothesis.score for d in a2.detections] == pytest.approx([0.9, 0.25], abs=1e-7)
    assert [d.id for d in a2.detections] == ["5", "8"]
    a3 = roundtrip(rm.detection3d_array(det, 4.25, "cam"), "vision_msgs/msg/Detection3DArray")
    assert len(a3.detections) == 1  # the NaN row has no position
    b = a3.detections[0].bbox
    assert (b.center.position.x, b.center.position.y, b.center.position.z) == (0.1, 0.2, 2.0)
    assert (b.size.x, b.size.y, b.size.z) == (0.3, 0.2, 0.1) and b.center.orientation.w == 1.0
    assert rm.detection3d_array(Detections(np.zeros((0, 4)), [], []), 0.0, "cam") is None


def test_poses_transforms_and_joints():
    T = Transform.from_rpy(0.1, -0.4, 2.0, [0.3, -0.2, 1.5])
    ps = roundtrip(rm.pose_stamped(T, 1.0, "camera"), "geometry_msgs/msg/PoseStamped")
    p, q = ps.pose.position, ps.pose.orientation
    back = Transform.from_quaternion([q.x, q.y, q.z, q.w], [p.x, p.y, p.z])
    assert np.allclose(back.matrix, T.matrix, atol=1e-12) and ps.header.frame_id == "camera"
    tf = roundtrip(rm.tf_message([rm.transform_stamped(T, 1.0, "camera", "marker_7")]), "tf2_msgs/msg/TFMessage")
    (ts,) = tf.transforms
    assert (ts.header.frame_id, ts.child_frame_id) == ("camera", "marker_7")
    assert (ts.transform.translation.x, ts.transform.rotation.w) == (0.3, pytest.approx(T.as_quaternion()[3]))
    js = roundtrip(rm.joint_state(["q1", "q2"], [0.5, -1.25], 2.0), "sensor_msgs/msg/JointState")
    assert js.name == ["q1", "q2"] and js.position.tolist() == [0.5, -1.25]
    with pytest.raises(InputError, match="2 names but 3 positions"):
        rm.joint_state(["a", "b"], [1, 2, 3], 0.0)
