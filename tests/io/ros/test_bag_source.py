"""BagSource reads bags written by rosbags' own Writer with its own sensor_msgs types (pixels, cameras,
stamps and colour/depth pairing checked against what was written), the real ROS 1 bags of ../shared
(facts from their PROVENANCE.md) and a ROS 2 mcap bag made from one by rosbags-convert."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from ros_bag_helpers import REAL_BAGS, STORE, hdr, needs_real_bags, write_bag

from robosight.errors import InputError
from robosight.io.ros.bag_source import BagSource
from robosight.markers import MarkerDetector, solve_marker_poses

RNG = np.random.default_rng(11)
H, W = 24, 32
K = [300.0, 0, 16.0, 0, 305.0, 12.0, 0, 0, 1]


def raw(encoding: str, pixels: np.ndarray, t_ns: int):
    data = np.ascontiguousarray(pixels).reshape(pixels.shape[0], -1).view(np.uint8)
    return STORE.types["sensor_msgs/msg/Image"](header=hdr(t_ns), height=pixels.shape[0], width=pixels.shape[1],
                                                encoding=encoding, is_bigendian=0, step=data.shape[1],
                                                data=data.reshape(-1))


def png(pixels: np.ndarray, t_ns: int):
    return STORE.types["sensor_msgs/msg/CompressedImage"](header=hdr(t_ns), format="png",
                                                          data=cv2.imencode(".png", pixels)[1].reshape(-1))


def info(model: str, d: list[float], t_ns: int = 0):
    roi = STORE.types["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    return STORE.types["sensor_msgs/msg/CameraInfo"](
        header=hdr(t_ns), height=H, width=W, distortion_model=model, d=np.array(d, float), k=np.array(K),
        r=np.eye(3).reshape(9), p=np.zeros(12), binning_x=0, binning_y=0, roi=roi)


IMAGES = [RNG.integers(0, 256, (H, W, 3), dtype=np.uint8) for _ in range(4)]
STAMPS = [1_700_000_000_000_000_000 + k * 100_000_000 + 123 for k in range(4)]  # 10 Hz, header stamps


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
@pytest.mark.parametrize("encoding", ["bgr8", "rgb8", "mono8", "png"])
def test_pixels_are_exact_and_t_is_the_header_stamp(tmp_path, storage, encoding):
    msgs = [("/cam/camera_info", "sensor_msgs/msg/CameraInfo", STAMPS[0] - 5, info("plumb_bob", [0.1, -0.2, 0, 0, 0]))]
    for img, t in zip(IMAGES, STAMPS):
        if encoding == "png":
            msg, topic, kind = png(img, t), "/cam/image_raw/compressed", "sensor_msgs/msg/CompressedImage"
        else:
            pixels = {"bgr8": img, "rgb8": img[..., ::-1], "mono8": img[..., 0]}[encoding]
            msg, topic, kind = raw(encoding, pixels, t), "/cam/image_raw", "sensor_msgs/msg/Image"
        msgs.append((topic, kind, t + 7_000_000, msg))  # logged 7 ms after the stamp
    source = BagSource(write_bag(tmp_path / "bag", msgs, storage))
    frames = list(source)
    source.close()
    assert source.camera_topic == "/cam/camera_info" and len(source) == 4
    assert source.fps == pytest.approx(3 / 0.3, rel=0.1)
    assert [f.t for f in frames] == pytest.approx([t * 1e-9 for t in STAMPS], abs=1e-6)
    assert [f.index for f in frames] == [0, 1, 2, 3]
    for f, img in zip(frames, IMAGES):
        expected = np.dstack([img[..., 0]] * 3) if encoding == "mono8" else img
        assert np.array_equal(f.image, expected) and f.camera is source.camera


@pytest.mark.parametrize("ros_model,d,model", [
    ("plumb_bob", [0.1, -0.2, 0.001, 0.002, 0.03], "pinhole"),
    ("rational_polynomial", [0.1, -0.2, 0.001, 0.002, 0.03, 0.01, 0.02, 0.005], "pinhole"),
    ("equidistant", [0.05, -0.01, 0.002, -0.001], "fisheye"),
])
def test_camera_is_the_first_camera_info_unless_one_is_given(tmp_path, ros_model, d, model):
    msgs = [("/cam/camera_info", "sensor_msgs/msg/CameraInfo", 1, info(ros_model, d)),
            ("/cam/camera_info", "sensor_msgs/msg/CameraInfo", 2, info("plumb_bob", [])),
            ("/cam/image_raw", "sensor_msgs/msg/Image", 3, raw("bgr8", IMAGES[0], 3))]
    path = write_bag(tmp_path / "bag", msgs)
    with_camera = BagSource(path)
    assert with_camera.camera.model == model and np.array_equal(with_camera.camera.dist, d)
    assert np.array_equal(with_camera.camera.K.ravel(), K) and with_camera.camera.size == (W, H)
    with_camera.close()
    given = BagSource(path, camera=with_camera.camera.__class__.from_intrinsics(1, 1, 16, 12, W, H))
    assert given.camera.fx == 1
    given.close()


def test_colour_and_depth_pair_within_the_slop_and_the_unpaired_are_counted(tmp_path):
    t0 = 2_000_000_000
    colour_t = [t0 + k * 33_000_000 for k in range(5)]
    depth_t = [colour_t[0] + 4_000_000, colour_t[1] - 9_000_000, colour_t[2] + 30_000_000,  # 30 ms: too far
               colour_t[3], colour_t[4] + 1_000_000]
    depths = [RNG.integers(1, 5000, (H, W)).astype(np.uint16) for _ in range(4)]
    depth_f = RNG.random((H, W)).astype(np.float32) + 0.5
    msgs = []
    for k in range(5):
        msgs.append(("/camera/color/image_raw", "sensor_msgs/msg/Image", colour_t[k], raw("bgr8", IMAGES[k % 4], colour_t[k])))
        d = raw("32FC1", depth_f, depth_t[k]) if k == 4 else raw("16UC1", depths[k], depth_t[k])
        msgs.append(("/camera/depth/image_rect_raw", "sensor_msgs/msg/Image", depth_t[k], d))
    msgs.sort(key=lambda x: x[2])
    source = BagSource(write_bag(tmp_path / "rgbd", msgs), depth_topic="/camera/depth/image_rect_raw", slop_s=0.02)
    assert source.topic == "/camera/color/image_raw"  # the only image topic once depth is set aside
    got = [(f, source.depth_for(f)) for f in source]
    source.close()
    assert len(got) == 5 and source.unpaired_colour == 1 and source.unpaired_depth == 1
    for k in (0, 1, 3):
        assert np.allclose(got[k][1], depths[k] * 0.001, rtol=1e-6)
    assert got[2][1] is None
    assert np.array_equal(got[4][1], depth_f)


def test_bad_input_is_one_clear_error(tmp_path):
    with pytest.raises(InputError, match="bag not found"):
        BagSource(tmp_path / "missing.bag")
    msgs = [("/a/image_raw", "sensor_msgs/msg/Image", 1, raw("bgr8", IMAGES[0], 1)),
            ("/b/image_raw", "sensor_msgs/msg/Image", 2, raw("16UC1", IMAGES[0][..., 0].astype(np.uint16), 2)),
            ("/b/camera_info", "sensor_msgs/msg/CameraInfo", 3, info("plumb_bob", []))]
    path = write_bag(tmp_path / "two", msgs)
    with pytest.raises(InputError, match=r"2 image topics; choose one \(image topics: /a/image_raw, /b/image_raw\)"):
        BagSource(path)
    with pytest.raises(InputError, match=r"'/nope' does not exist .*image topics: /a/image_raw, /b/image_raw"):
        BagSource(path, topic="/nope")
    with pytest.raises(InputError, match="is a sensor_msgs/msg/CameraInfo topic, not an image topic"):
        BagSource(path, topic="/b/camera_info")
    source = BagSource(path, topic="/b/image_raw")
    with pytest.raises(InputError, match="'16UC1' is not a colour image"):
        list(source)
    source.close()
    assert BagSource(path, topic="/a/image_raw").camera is None  # no /a/camera_info, and two would be a guess


def test_an_undecodable_message_is_a_bad_frame_not_the_end(tmp_path):
    broken = STORE.types["sensor_msgs/msg/CompressedImage"](header=hdr(5), format="jpeg", data=np.zeros(9, np.uint8))
    msgs = [("/c/image/compressed", "sensor_msgs/msg/CompressedImage", 1, png(IMAGES[0], 1)),
            ("/c/image/compressed", "sensor_msgs/msg/CompressedImage", 5, broken),
            ("/c/image/compressed", "sensor_msgs/msg/CompressedImage", 9, png(IMAGES[1], 9))]
    source = BagSource(write_bag(tmp_path / "b", msgs))
    frames = list(source)
    source.close()
    assert [f.image is None for f in frames] == [False, True, False] and "does not decode" in frames[1].error


PROVENANCE = {  # ../shared/data/ros/PROVENANCE.md, "Facts a test can check"
    "aruco_images.bag": ((1280, 960), 1014.34, {100, 103, 106, 107, 110, 111, 112}, 1491682360.314066469),
    "aruco_marker.bag": ((1280, 720), 1276.70, {1}, 1480460739.410128053),
}


@needs_real_bags
@pytest.mark.parametrize("name", sorted(PROVENANCE))
def test_real_ros1_bags_give_the_camera_image_and_marker_ids_of_their_provenance(name):
    size, fx, ids, stamp = PROVENANCE[name]
    source = BagSource(REAL_BAGS / name)
    (frame,) = list(source)
    source.close()
    assert source.camera.fx == pytest.approx(fx, abs=0.01) and source.camera.size == size
    assert frame.image.shape == (size[1], size[0], 3) and frame.t == pytest.approx(stamp, abs=1e-6)
    # OpenCV's own detection (subpix corners), as the PROVENANCE facts were found
    det = MarkerDetector("5x5_1000", "subpix")(frame.image, source.camera)
    assert set(det.ids.tolist()) == ids
    if name == "aruco_marker.bag":
        (pose,) = solve_marker_poses(det, 0.145, source.camera)
        t = pose.T_cam_marker.translation
        assert np.all(np.isfinite(pose.T_cam_marker.matrix)) and t[2] > 0.1


@needs_real_bags
def test_a_ros2_mcap_bag_converted_by_rosbags_convert_reads_the_same(tmp_path):
    convert = Path(sys.executable).with_name("rosbags-convert")
    if not convert.exists():
        pytest.skip("rosbags-convert is not installed beside this Python")
    src, dst = REAL_BAGS / "aruco_images.bag", tmp_path / "aruco_images"
    subprocess.run([str(convert), "--src", str(src), "--dst", str(dst), "--dst-storage", "mcap",
                    "--src-typestore", "ros1_noetic", "--dst-typestore", "ros2_humble"],
                   check=True, capture_output=True, timeout=300, stdin=subprocess.DEVNULL)
    ros1, ros2 = BagSource(src), BagSource(dst)
    (f1,), (f2,) = list(ros1), list(ros2)
    ros1.close()
    ros2.close()
    assert ros2.camera == ros1.camera and np.array_equal(f2.image, f1.image) and f2.t == f1.t
    mcap = next(dst.glob("*.mcap"))
    bare = BagSource(mcap)  # a bare .mcap file, without its metadata.yaml
    (f3,) = list(bare)
    bare.close()
    assert np.array_equal(f3.image, f1.image) and bare.camera == ros1.camera


@needs_real_bags
def test_the_default_marker_detector_finds_every_marker_of_the_real_bag():
    """Id 111 (a 100 px low-contrast marker) needs the half-resolution level's second, wider window."""
    from robosight.markers import MarkerDetector

    source = BagSource(REAL_BAGS / "aruco_images.bag")
    try:
        frame = next(iter(source))
    finally:
        source.close()
    found = MarkerDetector("5x5_1000")(frame.image, frame.camera)
    assert sorted(found.ids.tolist()) == [100, 103, 106, 107, 110, 111, 112]
