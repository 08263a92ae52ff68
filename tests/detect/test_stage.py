"""Detection pipeline stages on synthetic RGB-D frames with known geometry."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from robosight.detect import Detections
from robosight.detect.stage import DepthLocateStage, DetectStage, WidthLocateStage
from robosight.frames import Frame, Result
from robosight.geometry import Transform
from robosight.synth.rgbd import Cuboid, DepthNoise, render_rgbd
from robosight.synth.scenes import demo_camera

CAMERA = demo_camera()


class TruthDetector:
    """Returns the render's own boxes and masks: isolates the 3-D stages from detection errors."""

    class_names = ("bar",)

    def __init__(self, truth: Detections) -> None:
        self.truth = truth

    def __call__(self, image):
        return self.truth


def test_depth_stage_adds_positions_grasp_axes_and_base_frame():
    r = Rotation.from_euler("y", np.radians(30)).as_matrix()
    bar = Cuboid(Transform.from_rt(r, (0.05, 0.02, 0.8), "cam", "obj"), (0.20, 0.04, 0.04))
    frame = render_rgbd(CAMERA, [bar], 1.5, holes=0.1, depth_noise=DepthNoise(), rng=np.random.default_rng(1))
    truth = Detections(frame.xyxy, [0.9], [0], mask=frame.mask, class_names=("bar",))
    T_base_cam = Transform.from_rt(Rotation.from_euler("x", 90, degrees=True).as_matrix(), (0.1, 0, 0.5),
                                   "base", "cam")
    f = Frame(frame.image, 0.0, 0, CAMERA)
    res = Result()
    DetectStage(TruthDetector(truth))(f, res)
    DepthLocateStage(CAMERA, lambda _: frame.depth, T_base_cam=T_base_cam)(f, res)
    det = res.detections
    pos = det.data["position_cam"][0]
    truth_point = frame.surface_cam[0]
    assert np.linalg.norm(pos - truth_point) < 0.01 * np.linalg.norm(truth_point)
    np.testing.assert_allclose(det.data["position_base"][0], T_base_cam.apply(pos), atol=1e-12)
    axis = det.data["grasp_axis_cam"][0]
    angle = np.degrees(np.arccos(min(1.0, abs(float(axis @ bar.T_cam_obj.rotation[:, 0])))))
    assert angle < 3.0
    assert truth.data == {}  # the stage made a new Detections


def test_missing_depth_is_reported_not_fatal():
    f = Frame(np.zeros((480, 640, 3), np.uint8), 0.0, 0, CAMERA)
    res = Result()
    DetectStage(TruthDetector(Detections(np.array([[10, 10, 50, 50]]), [0.9], [0])))(f, res)
    DepthLocateStage(CAMERA, lambda _: None)(f, res)
    assert res.slots["depth_missing"] and "position_cam" not in res.detections.data


def test_width_stage_pinhole_distance():
    # A 0.3 m wide object facing the camera at z = 1.5 m, centred: 600 * 0.3 / 1.5 = 120 px wide.
    cam = CAMERA.__class__.from_intrinsics(600.0, 600.0, 319.5, 239.5, 640, 480)
    det = Detections(np.array([[260.0, 200.0, 380.0, 280.0]]), [0.9], [0])
    f = Frame(np.zeros((480, 640, 3), np.uint8), 0.0, 0, cam)
    res = Result(detections=det)
    WidthLocateStage(cam, 0.3)(f, res)
    np.testing.assert_allclose(res.detections.data["position_cam"][0], [0.0, 0.0, 1.5], atol=1e-9)
