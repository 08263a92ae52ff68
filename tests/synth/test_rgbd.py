"""The RGB-D ray caster is exact: depths, masks and boxes match the analytic geometry of the cuboids, and
the depth sensor effects (holes, noise, flying pixels) have the statistics asked for."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from robosight.camera import CameraModel
from robosight.detect import Detections
from robosight.errors import InputError
from robosight.geometry import Transform
from robosight.synth import demo_camera
from robosight.synth.rgbd import Cuboid, DepthNoise, random_rgbd_scene, ray_cuboid, render_rgbd

PINHOLE = CameraModel.from_intrinsics(600.0, 600.0, 319.5, 239.5, 640, 480)
DISTORTED = demo_camera()
CAMERAS = pytest.mark.parametrize("camera", [PINHOLE, DISTORTED], ids=["pinhole", "distorted"])


def _cuboid(rotation, centre, size, class_id=0) -> Cuboid:
    return Cuboid(Transform.from_rt(rotation, centre, "cam", "obj"), size, class_id)


def _signed_distance_to_box(points_cam, cuboid: Cuboid):
    """max_axis(|q| - half): 0 on the surface, < 0 inside, > 0 outside (exact on faces)."""
    q = cuboid.T_cam_obj.inverse().apply(points_cam)
    return np.max(np.abs(q) - np.asarray(cuboid.size_m) / 2, axis=1)


@CAMERAS
@pytest.mark.parametrize("spin", [0.0, 0.4, -1.1])
def test_depth_of_a_fronto_parallel_face_equals_its_analytic_z_exactly(camera, spin):
    # The optical axis passes through the box, so only its front face (z = 1.2 - 0.15) is visible.
    box = _cuboid(Rotation.from_euler("z", spin).as_matrix(), [0.01, -0.02, 1.2], (0.2, 0.1, 0.3))
    frame = render_rgbd(camera, [box], 3.0)
    face = frame.instance == 0
    assert face.sum() > 5000
    expected = np.float32(1.2 - 0.15)
    np.testing.assert_array_equal(frame.depth[face], expected)
    np.testing.assert_array_equal(frame.depth, frame.depth_true)  # no sensor effects asked for
    np.testing.assert_array_equal(frame.depth[~face], np.float32(3.0))  # the fronto-parallel wall


@CAMERAS
def test_every_pixel_back_projects_onto_the_surface_it_shows(camera):
    frame = random_rgbd_scene(
        camera,
        5,
        np.random.default_rng(11),
        holes=0.0,
        depth_noise=None,
        flying_pixels=0.0,
        background_tilt_rad=0.3,
    )
    v, u = np.mgrid[0 : camera.height, 0 : camera.width]
    for i, obj in enumerate(frame.objects):
        sel = frame.mask[i]
        uv = np.column_stack([u[sel], v[sel]]).astype(np.float64)
        p = camera.unproject(uv, frame.depth_true[sel])
        assert np.abs(_signed_distance_to_box(p, obj)).max() < 2e-5
    # Background pixels lie on the tilted plane through (0, 0, 4) with normal (0, sin, cos).
    bg = frame.instance < 0
    p = camera.unproject(np.column_stack([u[bg], v[bg]]).astype(np.float64), frame.depth_true[bg])
    n = np.array([0.0, np.sin(0.3), np.cos(0.3)])
    np.testing.assert_allclose(p @ n, frame.background_depth_m * np.cos(0.3), atol=2e-5)


@pytest.mark.parametrize(
    "rpy,centre",
    [
        ((0.0, 0.0, 0.0), (0.1, 0.05, 1.0)),
        ((0.3, 0.5, -0.7), (-0.2, 0.1, 1.4)),
        ((1.2, -0.4, 2.0), (0.3, -0.2, 2.0)),
    ],
)
def test_mask_box_matches_the_projection_of_the_corners(rpy, centre):
    box = Cuboid(Transform.from_rpy(*rpy, centre), (0.15, 0.08, 0.12))
    frame = render_rgbd(PINHOLE, [box], None)
    uv = PINHOLE.project(box.corners_cam())  # a convex body's silhouette is the hull of its corners
    x1, y1, x2, y2 = frame.xyxy[0].astype(np.float64)
    # Columns c0..c1 hold mask pixels: their centres lie inside the silhouette, at most ~2 px short of it.
    c0, r0, c1, r1 = x1, y1, x2 - 1, y2 - 1
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    assert lo[0] - 1e-6 <= c0 <= lo[0] + 2 and lo[1] - 1e-6 <= r0 <= lo[1] + 2
    assert hi[0] - 2 <= c1 <= hi[0] + 1e-6 and hi[1] - 2 <= r1 <= hi[1] + 1e-6
    assert frame.visible_fraction[0] == 1.0


def test_occlusion_truth_describes_only_what_is_visible():
    far = _cuboid(np.eye(3), [0.0, 0.0, 2.0], (0.4, 0.3, 0.2))
    near = _cuboid(np.eye(3), [0.15, 0.0, 1.0], (0.1, 0.4, 0.1))  # a post in front of its right half
    frame = render_rgbd(PINHOLE, [far, near], 4.0)
    alone = render_rgbd(PINHOLE, [far], 4.0)
    assert not np.any(frame.mask[0] & frame.mask[1])
    np.testing.assert_array_equal(frame.mask[0], alone.mask[0] & ~frame.mask[1])
    assert 0.5 < frame.visible_fraction[0] < 1.0 and frame.visible_fraction[1] == 1.0
    assert frame.xyxy[0, 2] < alone.xyxy[0, 2]  # its right edge is hidden
    # The truth point of each object lies on its own cuboid, on the ray through its box centre.
    for i, obj in enumerate(frame.objects):
        s = frame.surface_cam[i]
        assert abs(_signed_distance_to_box(s[None], obj)[0]) < 1e-9
        centre = (frame.xyxy[i, :2] + frame.xyxy[i, 2:]) / 2 - 0.5
        np.testing.assert_allclose(PINHOLE.project(s[None])[0], centre, atol=1e-6)


@pytest.mark.parametrize("fraction", [0.02, 0.1, 0.3])
def test_hole_fraction_is_as_requested_in_blobs_and_single_pixels(fraction):
    frame = render_rgbd(
        DISTORTED,
        [_cuboid(np.eye(3), [0.0, 0.0, 1.0], (0.3, 0.2, 0.2))],
        3.0,
        holes=fraction,
        rng=np.random.default_rng(5),
    )
    had = frame.depth_true > 0
    assert had.all()
    holes = had & (frame.depth == 0)
    assert abs(holes.mean() - fraction) < 0.002
    _, labels, stats, _ = cv2.connectedComponentsWithStats(holes.astype(np.uint8), connectivity=8)
    sizes = stats[1:, cv2.CC_STAT_AREA]
    in_blobs = sizes[sizes >= 20].sum() / holes.sum()
    scattered = sizes[sizes < 20].sum() / holes.sum()
    assert 0.3 < in_blobs < 0.7 and 0.3 < scattered < 0.7  # hole_blob_share = 0.5
    assert (sizes == 1).sum() > 0.02 * holes.sum()  # single-pixel holes among them


def test_depth_noise_is_unbiased_with_the_requested_sigma():
    noise = DepthNoise(0.001, 0.002)
    frame = render_rgbd(PINHOLE, [], 2.5, depth_noise=noise, rng=np.random.default_rng(2))
    err = (frame.depth - frame.depth_true).astype(np.float64)
    sigma = float(noise.sigma_m(2.5))
    assert abs(err.mean()) < 0.02 * sigma
    assert abs(err.std() / sigma - 1) < 0.02


def test_flying_pixels_lie_between_the_two_sides_of_a_depth_step():
    box = _cuboid(np.eye(3), [0.0, 0.0, 1.0], (0.3, 0.2, 0.2))
    clean = render_rgbd(PINHOLE, [box], 3.0)
    flying = render_rgbd(PINHOLE, [box], 3.0, flying_pixels=1.0, rng=np.random.default_rng(1))
    changed = flying.depth != clean.depth
    assert changed.sum() > 500  # both sides of the silhouette outline
    d = flying.depth[changed]
    assert np.all((d > 0.9) & (d < 3.0))
    ring = cv2.dilate(clean.mask[0].astype(np.uint8), np.ones((3, 3))) - cv2.erode(
        clean.mask[0].astype(np.uint8), np.ones((3, 3))
    )
    assert np.all(ring[changed] > 0)  # only next to the edge


def test_random_scene_places_separate_objects_inside_the_view():
    rng = np.random.default_rng(3)
    frame = random_rgbd_scene(DISTORTED, 6, rng, distance_range=(0.5, 3.0))
    assert len(frame) == 6
    z = frame.centre_cam[:, 2]
    assert np.all((z >= 0.5) & (z <= 3.0))
    for i, obj in enumerate(frame.objects):
        uv = DISTORTED.project(obj.corners_cam())
        assert uv.min() >= 0 and uv[:, 0].max() <= 639 and uv[:, 1].max() <= 479
        for j in range(i):  # bounding spheres apart: no interpenetration
            r = (np.linalg.norm(obj.size_m) + np.linalg.norm(frame.objects[j].size_m)) / 2
            assert np.linalg.norm(frame.centre_cam[i] - frame.centre_cam[j]) > r
    det = frame.detections()
    assert isinstance(det, Detections) and len(det) == int((frame.visible_px > 0).sum())
    np.testing.assert_array_equal(det.mask, frame.mask[det.data["object_index"]])
    again = random_rgbd_scene(DISTORTED, 6, np.random.default_rng(3), distance_range=(0.5, 3.0))
    np.testing.assert_array_equal(again.depth, frame.depth)
    np.testing.assert_array_equal(again.image, frame.image)


def test_ray_cuboid_reports_the_entry_face_and_misses():
    box = _cuboid(np.eye(3), [0.0, 0.0, 2.0], (0.2, 0.2, 0.2))
    t, face = ray_cuboid([[0.0, 0.0, 1.0], [0.04, 0.0, 1.0], [0.06, 0.0, 1.0]], box)
    assert t[0] == pytest.approx(1.9) and face[0] == 4  # the -z face, facing the camera
    assert t[1] == pytest.approx(1.9) and face[1] == 4
    assert np.isinf(t[2]) and face[2] == -1  # passes the +x side before reaching z = 1.9
    side = _cuboid(np.eye(3), [0.3, 0.0, 2.0], (0.2, 0.2, 0.2))  # x in [0.2, 0.4], z in [1.9, 2.1]
    t, face = ray_cuboid([[0.1, 0.0, 1.0]], side)
    assert t[0] == pytest.approx(2.0) and face[0] == 0  # enters through the -x face at x = 0.2


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"holes": 1.5}, "holes"),
        ({"holes": 0.1}, "rng"),
        ({"background_depth_m": -1.0}, "background_depth_m"),
        ({"background_tilt_rad": 2.0}, "background_tilt_rad"),
        ({"depth_noise": 0.01}, "DepthNoise"),
    ],
)
def test_bad_render_arguments_raise_input_error(kwargs, match):
    args = {"background_depth_m": 2.0, **kwargs}
    with pytest.raises(InputError, match=match):
        render_rgbd(PINHOLE, [], args.pop("background_depth_m"), **args)


def test_bad_cuboids_and_impossible_scenes_raise_input_error():
    with pytest.raises(InputError, match="size_m"):
        _cuboid(np.eye(3), [0, 0, 1], (0.1, -0.1, 0.1))
    with pytest.raises(InputError, match="Transform"):
        Cuboid(np.eye(4), (0.1, 0.1, 0.1))  # type: ignore[arg-type]
    with pytest.raises(InputError, match="could not place"):
        random_rgbd_scene(
            PINHOLE, 3, np.random.default_rng(0), distance_range=(0.5, 0.5), size_range_m=(0.5, 0.6)
        )
