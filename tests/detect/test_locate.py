"""Detections + depth -> 3-D positions, grasp axes and monocular distances, against the exact truth of
synthetic RGB-D scenes (robosight.synth.rgbd): the truth comes from ray-box geometry, the estimates from
the degraded depth image only."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from robosight.camera import CameraModel
from robosight.detect import Detections
from robosight.detect.locate import (
    GraspAxis,
    distance_from_width,
    grasp_axis,
    locate_from_width,
    locate_in_depth,
    nearest_surface,
)
from robosight.errors import InputError
from robosight.geometry import Transform
from robosight.synth import demo_camera
from robosight.synth.rgbd import Cuboid, DepthNoise, random_rgbd_scene, render_rgbd

CAMERA = demo_camera()  # 640x480, f = 600 px, barrel distortion
PINHOLE = CameraModel.from_intrinsics(600.0, 600.0, 319.5, 239.5, 640, 480)
N_SCENES = 30
MIN_VISIBLE_PX = 30


@pytest.fixture(scope="module")
def scenes():
    """30 seeded scenes of 4 boxes at 0.5-3 m: 10 % holes, sigma = 1 mm + 2 mm/m² z², flying pixels."""
    return [
        random_rgbd_scene(CAMERA, 4, np.random.default_rng([2024, s]), distance_range=(0.5, 3.0), holes=0.1)
        for s in range(N_SCENES)
    ]


MODES = {
    "mask": {"use_mask": True},
    "loose-mask": {"use_mask": True},  # masks grown by 4 px onto whatever surrounds the object
    "box": {"use_mask": False},  # inner half of the box
    "full-box": {"use_mask": False, "box_shrink": 1.0},  # the whole box, background and all
}


@pytest.mark.parametrize("mode", list(MODES))
def test_median_position_error_is_below_one_percent_of_distance(scenes, mode):
    rel = []
    for frame in scenes:
        det = frame.detections(with_mask=mode.endswith("mask"), min_visible_px=MIN_VISIBLE_PX)
        if mode == "loose-mask":
            kernel = np.ones((9, 9), np.uint8)
            det = det.with_fields(
                mask=np.array([cv2.dilate(m.astype(np.uint8), kernel) > 0 for m in det.mask])
            )
        out = locate_in_depth(det, frame.depth, CAMERA, **MODES[mode])
        truth = frame.surface_cam[det.data["object_index"]]
        ok = np.all(np.isfinite(truth), axis=1)
        err = np.linalg.norm(out.data["position_cam"][ok] - truth[ok], axis=1)
        rel.extend(err / np.linalg.norm(truth[ok], axis=1))
    rel = np.asarray(rel)
    assert len(rel) >= 100 and np.all(np.isfinite(rel))  # every visible object located
    median, p90 = np.median(rel), np.percentile(rel, 90)
    print(
        f"\n[{mode}] {len(rel)} objects at 0.5-3 m, 10 % holes, noisy depth: "
        f"median error {100 * median:.3f} % of distance, 90th percentile {100 * p90:.3f} %"
    )
    assert median <= 0.01
    assert p90 <= 0.01  # a plain median of the whole box has a 90th percentile of ~3 % here


def test_uint16_millimetre_depth_gives_the_same_positions(scenes):
    frame = scenes[0]
    det = frame.detections(min_visible_px=MIN_VISIBLE_PX)
    metres = locate_in_depth(det, frame.depth, CAMERA).data["position_cam"]
    mm = np.round(frame.depth * 1000).astype(np.uint16)
    from_mm = locate_in_depth(det, mm, CAMERA).data["position_cam"]
    np.testing.assert_allclose(from_mm, metres, atol=2e-3)
    tenth_mm = np.round(frame.depth * 10000).astype(np.uint16)
    from_tenth = locate_in_depth(det, tenth_mm, CAMERA, depth_scale=1e-4).data["position_cam"]
    np.testing.assert_allclose(from_tenth, metres, atol=1e-3)


def test_position_base_is_T_base_cam_applied_to_position_cam(scenes):
    frame = scenes[1]
    T_base_cam = Transform.from_rpy(0.3, -0.2, 1.1, [0.5, -0.1, 0.8], "base", "cam")
    det = frame.detections()
    out = locate_in_depth(det, frame.depth, CAMERA, T_base_cam=T_base_cam)
    p_cam, p_base = out.data["position_cam"], out.data["position_base"]
    np.testing.assert_allclose(p_base, T_base_cam.apply(p_cam), atol=1e-12)
    np.testing.assert_allclose(T_base_cam.inverse().apply(p_base), p_cam, atol=1e-9)
    assert "position_base" not in locate_in_depth(det, frame.depth, CAMERA).data


def test_inputs_are_not_modified_and_a_new_detections_is_returned(scenes):
    frame = scenes[2]
    det = frame.detections().with_data(score=np.arange(len(frame.detections())))
    before = {k: np.copy(getattr(det, k)) for k in ("xyxy", "confidence", "class_id", "mask")}
    depth = frame.depth.copy()
    out = locate_in_depth(det, depth, CAMERA, T_base_cam=Transform.identity())
    assert out is not det and set(det.data) == {"object_index", "score"}
    for k, v in before.items():
        np.testing.assert_array_equal(getattr(det, k), v)
    np.testing.assert_array_equal(depth, frame.depth)
    np.testing.assert_array_equal(out.data["score"], det.data["score"])  # other columns carried over
    out2 = locate_from_width(det, CAMERA, 0.1)
    assert "position_cam" not in det.data and "position_cam" in out2.data


def test_no_valid_depth_gives_a_nan_row_and_zero_valid_fraction():
    depth = np.full((480, 640), 2.0, np.float32)
    depth[100:200, 100:200] = 0.0  # a hole where the first box is
    depth[305:315, 305:315] = np.nan
    det = Detections(
        xyxy=[[110, 110, 190, 190], [400, 50, 440, 90], [295, 295, 325, 325]],
        confidence=[1, 1, 1],
        class_id=[0, 0, 0],
    )
    out = locate_in_depth(det, depth, PINHOLE)
    pos, frac = out.data["position_cam"], out.data["depth_valid_fraction"]
    assert np.all(np.isnan(pos[0])) and frac[0] == 0.0
    assert pos[1, 2] == pytest.approx(2.0) and frac[1] == 1.0
    # The inner half of the third box (pixels 302..317) is NaN but for a rim of 3 pixels.
    assert frac[2] == pytest.approx(1 - 100 / 256) and pos[2, 2] == pytest.approx(2.0)
    empty = locate_in_depth(Detections.empty(), depth, PINHOLE, T_base_cam=Transform.identity())
    assert empty.data["position_cam"].shape == (0, 3) and empty.data["position_base"].shape == (0, 3)


def test_box_mode_picks_the_object_not_the_wall_behind_it():
    """A box drawn around a thin post: most of the box is wall, the estimate is still the post."""
    post = Cuboid(Transform.from_rt(np.eye(3), [0.0, 0.0, 1.0], "cam", "obj"), (0.03, 0.4, 0.03))
    frame = render_rgbd(
        PINHOLE,
        [post],
        1.6,
        holes=0.1,
        depth_noise=DepthNoise(),
        flying_pixels=1.0,
        rng=np.random.default_rng(0),
    )
    box = frame.xyxy[0] + np.array([-30, 0, 30, 0], np.float32)  # a loose box: 5x wider than the post
    det = Detections(xyxy=box[None], confidence=[1.0], class_id=[0])
    pos = locate_in_depth(det, frame.depth, PINHOLE, box_shrink=1.0).data["position_cam"][0]
    assert np.linalg.norm(pos - frame.surface_cam[0]) < 0.005


def test_nearest_surface_rejects_background_flying_pixels_and_stray_near_points():
    rng = np.random.default_rng(4)
    fg = rng.normal(1.0, 0.003, 300)
    bg = rng.normal(2.5, 0.02, 700)
    flying = rng.uniform(1.05, 2.4, 60)
    stray = rng.uniform(0.3, 0.9, 5)
    z = np.concatenate([fg, bg, flying, stray])
    keep = nearest_surface(z)
    assert keep[:300].mean() > 0.97
    assert not keep[300:].any()


def _bar(yaw=0.0, roll=0.0, centre=(0.05, 0.02, 0.8), size=(0.20, 0.04, 0.04)) -> Cuboid:
    """An elongated box, its long axis along its own x; yaw turns it about the camera's y (vertical)."""
    r = Rotation.from_euler("y", yaw).as_matrix() @ Rotation.from_euler("z", roll).as_matrix()
    return Cuboid(Transform.from_rt(r, centre, "cam", "obj"), size)


@pytest.mark.parametrize(
    "yaw_deg,roll_deg", [(0, 0), (20, 0), (-35, 0), (50, 0), (70, 0), (0, 30), (25, -60), (-40, 80)]
)
def test_grasp_axis_of_an_elongated_box_is_within_three_degrees(yaw_deg, roll_deg):
    bar = _bar(np.radians(yaw_deg), np.radians(roll_deg))
    frame = render_rgbd(
        CAMERA,
        [bar],
        1.5,
        holes=0.1,
        depth_noise=DepthNoise(),
        flying_pixels=0.5,
        rng=np.random.default_rng([abs(yaw_deg), abs(roll_deg)]),
    )
    g = grasp_axis(frame.mask[0], frame.depth, CAMERA)
    assert isinstance(g, GraspAxis)
    truth = bar.T_cam_obj.rotation[:, 0]
    angle = np.degrees(np.arccos(min(1.0, abs(float(g.axis_cam @ truth)))))
    assert angle <= 3.0, angle
    assert g.axis_cam[0] > 0 and np.linalg.norm(g.axis_cam) == pytest.approx(1.0)  # sign convention
    assert g.extent_m == pytest.approx(0.20, rel=0.1)
    assert g.ratio < 0.25 and g.n_points > 100


def test_distance_from_width_is_the_pinhole_formula():
    assert distance_from_width(120.0, 0.3, 600.0) == pytest.approx(1.5)
    np.testing.assert_allclose(distance_from_width([60, 120, 240], 0.3, 600.0), [3.0, 1.5, 0.75])
    with pytest.raises(InputError, match="width_px"):
        distance_from_width(0.0, 0.3, 600.0)
    with pytest.raises(InputError, match="object_width_m"):
        distance_from_width(10.0, -0.3, 600.0)


@pytest.mark.parametrize("centre", [(0.0, 0.0, 2.0), (0.2, -0.1, 1.2), (-0.5, 0.3, 3.5)])
def test_locate_from_width_is_exact_for_a_plate_facing_a_pinhole_camera(centre):
    X, Y, Z = centre
    W, H = 0.3, 0.2
    f, cx, cy = PINHOLE.fx, PINHOLE.cx, PINHOLE.cy
    # Box edges (pixel-edge convention) of the plate's exact projection.
    box = [
        cx + f * (X - W / 2) / Z + 0.5,
        cy + f * (Y - H / 2) / Z + 0.5,
        cx + f * (X + W / 2) / Z + 0.5,
        cy + f * (Y + H / 2) / Z + 0.5,
    ]
    det = Detections(xyxy=np.array([box], np.float64), confidence=[1.0], class_id=[0])
    width = float(det.xyxy[0, 2] - det.xyxy[0, 0])
    assert distance_from_width(width, W, f) == pytest.approx(Z, rel=1e-6)  # float32 boxes
    out = locate_from_width(det, PINHOLE, W, T_base_cam=Transform.from_rpy(0, 0, 0.5, [1, 2, 3]))
    np.testing.assert_allclose(out.data["position_cam"][0], centre, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(
        out.data["position_base"], Transform.from_rpy(0, 0, 0.5, [1, 2, 3]).apply(out.data["position_cam"])
    )


def test_locate_from_width_through_a_lens_from_a_rendered_mask():
    plate = Cuboid(Transform.from_rt(np.eye(3), [0.25, -0.15, 1.6], "cam", "obj"), (0.3, 0.2, 0.005))
    frame = render_rgbd(CAMERA, [plate], None)
    out = locate_from_width(frame.detections(), CAMERA, [0.3])
    front = np.array([0.25, -0.15, 1.6 - 0.0025])
    assert np.linalg.norm(out.data["position_cam"][0] - front) < 0.01 * 1.6
    zero_width = Detections(xyxy=[[10, 10, 10, 20]], confidence=[1], class_id=[0])
    assert np.all(np.isnan(locate_from_width(zero_width, CAMERA, 0.3).data["position_cam"]))


def test_bad_inputs_raise_input_error_with_a_clear_message(scenes):
    frame = scenes[0]
    det = frame.detections()
    with pytest.raises(InputError, match="depth image is 320x240 but the camera is 640x480"):
        locate_in_depth(det, np.zeros((240, 320), np.float32), CAMERA)
    with pytest.raises(InputError, match="2-D"):
        locate_in_depth(det, np.zeros((480, 640, 3), np.float32), CAMERA)
    with pytest.raises(InputError, match="depth_scale"):
        locate_in_depth(det, np.zeros((480, 640), np.int32), CAMERA)
    with pytest.raises(InputError, match="dtype bool"):
        locate_in_depth(det, np.zeros((480, 640), bool), CAMERA)
    with pytest.raises(InputError, match="depth_scale"):
        locate_in_depth(det, frame.depth, CAMERA, depth_scale=-1.0)
    with pytest.raises(InputError, match="masks are 320x240"):
        small = Detections(
            xyxy=det.xyxy,
            confidence=det.confidence,
            class_id=det.class_id,
            mask=np.zeros((len(det), 240, 320), bool),
        )
        locate_in_depth(small, frame.depth, CAMERA)
    with pytest.raises(InputError, match="Detections"):
        locate_in_depth(det.xyxy, frame.depth, CAMERA)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="CameraModel"):
        locate_in_depth(det, frame.depth, CAMERA.K)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="T_base_cam"):
        locate_in_depth(det, frame.depth, CAMERA, T_base_cam=np.eye(4))  # type: ignore[arg-type]
    with pytest.raises(InputError, match="box_shrink"):
        locate_in_depth(det, frame.depth, CAMERA, box_shrink=0.0)
    with pytest.raises(InputError, match="at least 10"):
        grasp_axis(np.zeros((480, 640), bool), frame.depth, CAMERA)
    with pytest.raises(InputError, match="mask must have"):
        grasp_axis(np.zeros((240, 320), bool), frame.depth, CAMERA)
    with pytest.raises(InputError, match="object_width_m"):
        locate_from_width(det, CAMERA, [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7])
