"""The ROS camera_info YAML that save_camera writes: P is the rectified image's camera matrix, as ROS'
camera_calibration computes it (OpenCV, alpha = 0), R = I; reading it back gives the same K and D."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import yaml
from ros_bag_helpers import REAL_BAGS, needs_real_bags

from robosight.camera import CameraModel, load_camera, save_camera

CAMERAS = {
    "plumb_bob": CameraModel.from_intrinsics(800, 805, 330, 238, 640, 480, [0.12, -0.3, 0.001, -0.002, 0.1]),
    "rational": CameraModel.from_intrinsics(800, 805, 330, 238, 640, 480, [0.12, -0.3, 0.001, -0.002, 0.1, 0.01, 0.02, 0.03]),
    "fisheye": CameraModel.from_intrinsics(300, 301, 320, 240, 640, 480, [0.05, -0.01, 0.002, -0.001], "fisheye"),
    "none": CameraModel.from_intrinsics(800, 805, 330, 238, 640, 480),
}


def opencv_new_k(camera: CameraModel) -> np.ndarray:
    if not camera.has_distortion:
        return camera.K
    if camera.model == "fisheye":
        return cv2.fisheye.estimateNewCameraMatrixForUndistortRectify(
            camera.K, camera.dist.reshape(4, 1), camera.size, np.eye(3), balance=0.0)
    return cv2.getOptimalNewCameraMatrix(camera.K, camera.dist, camera.size, 0)[0]


@pytest.mark.parametrize("name", sorted(CAMERAS))
def test_p_is_the_rectified_camera_matrix_and_k_d_read_back_unchanged(tmp_path, name):
    camera = CAMERAS[name]
    path = save_camera(camera, tmp_path / "c.yaml", "ros")
    data = yaml.safe_load(path.read_text())
    P = np.array(data["projection_matrix"]["data"]).reshape(3, 4)
    assert np.allclose(P[:, :3], opencv_new_k(camera), rtol=1e-12, atol=1e-9) and not P[:, 3].any()
    assert np.array_equal(np.array(data["rectification_matrix"]["data"]).reshape(3, 3), np.eye(3))
    if name == "none":
        assert np.array_equal(P[:, :3], camera.K)
    back = load_camera(path)
    assert back == camera


def test_rectified_camera_really_has_no_black_border():
    """alpha = 0: undistorting with P's matrix leaves every pixel of the rectified image valid."""
    camera = CAMERAS["plumb_bob"]
    from robosight.camera.io import rectified_camera_matrix

    new_k = rectified_camera_matrix(camera)
    white = np.full((camera.height, camera.width), 255, np.uint8)
    rect = cv2.undistort(white, camera.K, camera.dist, None, new_k)
    assert rect[2:-2, 2:-2].min() > 0


@needs_real_bags
def test_p_agrees_with_the_p_ros_calibrator_wrote_into_the_real_bags():
    from robosight.camera.io import rectified_camera_matrix
    from robosight.io.ros.bag_source import open_bag
    from robosight.io.ros.messages import camera_info_to_model

    for name in ("aruco_images.bag", "aruco_marker.bag"):
        reader = open_bag(REAL_BAGS / name)
        try:
            conn = next(c for c in reader.connections if c.msgtype == "sensor_msgs/msg/CameraInfo")
            _, _, raw = next(iter(reader.messages(connections=[conn])))
            msg = reader.deserialize(raw, conn.msgtype)
        finally:
            reader.close()
        ours = rectified_camera_matrix(camera_info_to_model(msg))
        theirs = np.asarray(msg.P).reshape(3, 4)[:, :3]
        # the same construction (alpha = 0); OpenCV versions sample the border differently: 0.2 %
        assert np.allclose(ours, theirs, rtol=2e-3), name
