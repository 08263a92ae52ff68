"""Tests for robosight.geometry.rays: pinhole pixels <-> rays and depth images -> camera-frame points.

Pixel convention under test: (u, v) = (column, row), (0, 0) is the centre of the top-left pixel; camera frame
x right, y down, z forward.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robosight.errors import InputError
from robosight.geometry import depth_to_points, pixels_to_rays, rays_to_pixels

GEOMETRY_PROPERTY = settings(deadline=None, max_examples=60, derandomize=True, database=None)

# 640 x 480 camera, principal point at the image centre in the pixel-centre convention.
K_VGA = np.array([[500.0, 0.0, 319.5], [0.0, 520.0, 239.5], [0.0, 0.0, 1.0]])


def make_k(fx: float, fy: float, cx: float, cy: float, skew: float = 0.0) -> np.ndarray:
    return np.array([[fx, skew, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


# ----- strategies ----------------------------------------------------------------------------------
focal = st.floats(min_value=50.0, max_value=3000.0)
centre = st.floats(min_value=0.0, max_value=2000.0)
intrinsics = st.builds(
    make_k, fx=focal, fy=focal, cx=centre, cy=centre,
    skew=st.one_of(st.just(0.0), st.floats(min_value=-5.0, max_value=5.0)),
)
pixel = st.floats(min_value=-0.5, max_value=4000.0, allow_nan=False)
pixels_n2 = st.lists(st.tuples(pixel, pixel), min_size=1, max_size=20).map(np.array)
coord = st.floats(min_value=-5.0, max_value=5.0, allow_nan=False)
depth_z = st.floats(min_value=0.05, max_value=50.0)
points_in_front = st.lists(st.tuples(coord, coord, depth_z), min_size=1, max_size=20).map(np.array)


# ----- pixels <-> rays -----------------------------------------------------------------------------
@GEOMETRY_PROPERTY
@given(uv=pixels_n2, K=intrinsics)
def test_pixels_to_rays_then_rays_to_pixels_gives_back_the_pixels(uv, K):
    rays = pixels_to_rays(uv, K)
    assert rays.shape == (len(uv), 3)
    assert np.array_equal(rays[:, 2], np.ones(len(uv)))
    assert np.allclose(rays_to_pixels(rays, K), uv, atol=1e-8)


@GEOMETRY_PROPERTY
@given(points=points_in_front, K=intrinsics)
def test_rays_to_pixels_then_pixels_to_rays_gives_back_the_points_direction(points, K):
    rays = pixels_to_rays(rays_to_pixels(points, K), K)
    # The ray has z = 1, so scaling it by the point's depth gives the point back.
    assert np.allclose(rays * points[:, 2:3], points, atol=1e-9)


@GEOMETRY_PROPERTY
@given(points=points_in_front, scale=st.floats(min_value=0.1, max_value=10.0))
def test_points_along_one_ray_project_to_the_same_pixel(points, scale):
    assert np.allclose(rays_to_pixels(points * scale, K_VGA), rays_to_pixels(points, K_VGA), atol=1e-9)


@GEOMETRY_PROPERTY
@given(K=intrinsics)
def test_principal_point_maps_to_the_optical_axis(K):
    ray = pixels_to_rays([[K[0, 2], K[1, 2]]], K)
    assert np.allclose(ray, [[0.0, 0.0, 1.0]], atol=1e-12)
    assert np.allclose(rays_to_pixels([[0.0, 0.0, 1.0]], K), [[K[0, 2], K[1, 2]]], atol=1e-12)


@pytest.mark.parametrize(
    ("uv", "expected_ray"),
    [
        ((319.5, 239.5), (0.0, 0.0, 1.0)),  # centre of a 640x480 image: optical axis
        ((819.5, 239.5), (1.0, 0.0, 1.0)),  # fx pixels to the right: 45 deg towards +x (right)
        ((319.5, 759.5), (0.0, 1.0, 1.0)),  # fy pixels down: 45 deg towards +y (down)
        ((69.5, 109.5), (-0.5, -0.25, 1.0)),  # up and to the left: negative x and y
        ((0.0, 0.0), (-319.5 / 500.0, -239.5 / 520.0, 1.0)),  # centre of the top-left pixel
    ],
    ids=["principal_point", "right", "down", "up_left", "top_left_pixel_centre"],
)
def test_pixels_to_rays_matches_hand_computed_rays(uv, expected_ray):
    assert np.allclose(pixels_to_rays([uv], K_VGA), [expected_ray], atol=1e-12)
    assert np.allclose(rays_to_pixels([expected_ray], K_VGA), [uv], atol=1e-9)


def test_skew_shifts_u_by_skew_times_y():
    k = make_k(500.0, 500.0, 300.0, 200.0, skew=10.0)
    # Point (0, 1, 1): u = fx*0 + s*1 + cx = 310, v = fy*1 + cy = 700.
    assert np.allclose(rays_to_pixels([[0.0, 1.0, 1.0]], k), [[310.0, 700.0]], atol=1e-12)
    assert np.allclose(pixels_to_rays([[310.0, 700.0]], k), [[0.0, 1.0, 1.0]], atol=1e-12)


def test_rays_to_pixels_agrees_with_opencv_project_points():
    cv2 = pytest.importorskip("cv2")
    points = np.array([[0.1, -0.2, 1.0], [-0.5, 0.3, 2.5], [0.0, 0.0, 4.0]])
    expected, _ = cv2.projectPoints(points, np.zeros(3), np.zeros(3), K_VGA, np.zeros(5))
    assert np.allclose(rays_to_pixels(points, K_VGA), expected.reshape(-1, 2), atol=1e-9)


def test_pixels_to_rays_agrees_with_opencv_undistort_points_without_distortion():
    cv2 = pytest.importorskip("cv2")
    uv = np.array([[10.0, 20.0], [319.5, 239.5], [600.0, 470.0]])
    normalised = cv2.undistortPoints(uv.reshape(-1, 1, 2), K_VGA, np.zeros(5)).reshape(-1, 2)
    assert np.allclose(pixels_to_rays(uv, K_VGA)[:, :2], normalised, atol=1e-9)


def test_empty_inputs_give_empty_outputs():
    assert pixels_to_rays(np.zeros((0, 2)), K_VGA).shape == (0, 3)
    assert rays_to_pixels(np.zeros((0, 3)), K_VGA).shape == (0, 2)


@pytest.mark.parametrize(
    "bad_uv",
    [np.zeros(2), np.zeros((4, 3)), np.zeros((4, 1)), np.zeros((2, 2, 2))],
    ids=["(2,)", "(4,3)", "(4,1)", "(2,2,2)"],
)
def test_pixels_to_rays_rejects_uv_not_n_by_2(bad_uv):
    with pytest.raises(InputError):
        pixels_to_rays(bad_uv, K_VGA)


@pytest.mark.parametrize(
    "bad_points",
    [
        np.zeros(3) + 1.0,
        np.ones((4, 2)),
        np.ones((2, 2, 3)),
        np.array([[0.0, 0.0, 0.0]]),
        np.array([[0.1, 0.1, 1.0], [0.1, 0.1, -1.0]]),
        np.array([[0.1, 0.1, np.nan]]),
    ],
    ids=["(3,)", "(4,2)", "(2,2,3)", "z_zero", "z_negative", "z_nan"],
)
def test_rays_to_pixels_rejects_bad_shapes_and_points_not_in_front(bad_points):
    with pytest.raises(InputError):
        rays_to_pixels(bad_points, K_VGA)


_BAD_KS = {
    "2x2": np.eye(2),
    "3x4_projection": np.hstack([K_VGA, np.zeros((3, 1))]),
    "fx_zero": make_k(0.0, 500.0, 320.0, 240.0),
    "fy_negative": make_k(500.0, -500.0, 320.0, 240.0),
    "nan_fx": make_k(np.nan, 500.0, 320.0, 240.0),
    "nan_cx": make_k(500.0, 500.0, np.nan, 240.0),
    # K scaled as a whole (a common slip when resizing): pixels_to_rays and rays_to_pixels would disagree.
    "scaled_bottom_row": 0.5 * K_VGA,
    "bottom_row_not_001": np.vstack([K_VGA[:2], [0.0, 0.001, 1.0]]),
    "nonzero_k10": np.array([[500.0, 0.0, 320.0], [3.0, 500.0, 240.0], [0.0, 0.0, 1.0]]),
}


@pytest.mark.parametrize("bad_k", list(_BAD_KS.values()), ids=list(_BAD_KS))
def test_every_ray_function_rejects_a_matrix_that_is_not_a_pinhole_k(bad_k):
    with pytest.raises(InputError):
        pixels_to_rays([[1.0, 2.0]], bad_k)
    with pytest.raises(InputError):
        rays_to_pixels([[0.0, 0.0, 1.0]], bad_k)
    with pytest.raises(InputError):
        depth_to_points(np.ones((2, 2)), bad_k)


# ----- depth -> points -----------------------------------------------------------------------------
H, W = 6, 8
K_SMALL = make_k(100.0, 110.0, (W - 1) / 2, (H - 1) / 2)


def pixel_grid(h: int, w: int) -> np.ndarray:
    """(h*w, 2) array of (u, v) = (column, row) in row-major order."""
    v, u = np.mgrid[0:h, 0:w]
    return np.column_stack([u.ravel(), v.ravel()]).astype(np.float64)


def test_depth_of_a_fronto_parallel_plane_gives_points_at_that_depth_reprojecting_to_the_grid():
    depth = np.full((H, W), 1.5, dtype=np.float32)
    points = depth_to_points(depth, K_SMALL)
    assert points.shape == (H * W, 3)
    assert np.allclose(points[:, 2], 1.5)
    assert np.allclose(rays_to_pixels(points, K_SMALL), pixel_grid(H, W), atol=1e-9)
    # x right, y down: the top-left pixel is up and to the left of the optical axis.
    assert points[0, 0] < 0 and points[0, 1] < 0
    assert points[-1, 0] > 0 and points[-1, 1] > 0


def test_depth_points_match_hand_computed_back_projection():
    depth = np.full((H, W), 2.0)
    points = depth_to_points(depth, K_SMALL)
    row, col = 1, 6
    expected = [(col - 3.5) / 100.0 * 2.0, (row - 2.5) / 110.0 * 2.0, 2.0]
    assert np.allclose(points[row * W + col], expected, atol=1e-12)


@GEOMETRY_PROPERTY
@given(
    K=intrinsics,
    a=st.floats(min_value=0.5, max_value=5.0),
    b=st.floats(min_value=-0.01, max_value=0.01),
    c=st.floats(min_value=-0.01, max_value=0.01),
)
def test_depth_of_a_tilted_plane_gives_z_equal_to_depth_and_reprojects_to_the_grid(K, a, b, c):
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    depth = a + b * u + c * v  # stays in [0.3, 5.2] metres: every pixel valid
    points = depth_to_points(depth, K)
    assert np.allclose(points[:, 2], depth.ravel(), atol=0)
    assert np.allclose(rays_to_pixels(points, K), pixel_grid(H, W), atol=1e-8)
    # Every point lies on the ray through its pixel, at the pixel's depth.
    assert np.allclose(points, pixels_to_rays(pixel_grid(H, W), K) * depth.reshape(-1, 1), atol=1e-12)


def test_organized_depth_points_keep_the_image_layout():
    depth = np.linspace(0.5, 3.0, H * W).reshape(H, W)
    organized = depth_to_points(depth, K_SMALL, organized=True)
    assert organized.shape == (H, W, 3)
    assert np.allclose(organized[..., 2], depth)
    assert np.allclose(organized.reshape(-1, 3), depth_to_points(depth, K_SMALL))
    row, col = 4, 2
    assert np.allclose(rays_to_pixels(organized[row, col][None], K_SMALL), [[col, row]], atol=1e-9)


def _depth_with_holes() -> tuple[np.ndarray, np.ndarray]:
    depth = np.full((H, W), 2.0, dtype=np.float32)
    invalid = np.zeros((H, W), dtype=bool)
    for (row, col), value in {
        (0, 0): 0.0, (1, 3): np.nan, (2, 7): -1.0, (5, 5): np.inf, (3, 3): -0.0, (4, 0): -np.inf
    }.items():
        depth[row, col] = value
        invalid[row, col] = True
    return depth, invalid


def test_zero_nan_negative_and_infinite_depth_are_dropped():
    depth, invalid = _depth_with_holes()
    points = depth_to_points(depth, K_SMALL)
    assert points.shape == (H * W - invalid.sum(), 3)
    assert np.all(np.isfinite(points))
    assert np.allclose(points[:, 2], 2.0)
    # The survivors are the valid pixels, in row-major order.
    valid_uv = pixel_grid(H, W)[~invalid.ravel()]
    assert np.allclose(rays_to_pixels(points, K_SMALL), valid_uv, atol=1e-9)


def test_organized_mode_puts_nan_where_there_is_no_reading_and_keeps_the_rest():
    depth, invalid = _depth_with_holes()
    organized = depth_to_points(depth, K_SMALL, organized=True)
    assert organized.shape == (H, W, 3)
    assert np.all(np.isnan(organized[invalid]))  # all three coordinates, not just z
    assert np.all(np.isfinite(organized[~invalid]))
    assert np.allclose(organized[~invalid][:, 2], 2.0)


def test_depth_with_no_valid_reading_gives_no_points():
    depth = np.zeros((H, W), dtype=np.float32)
    assert depth_to_points(depth, K_SMALL).shape == (0, 3)
    assert np.all(np.isnan(depth_to_points(depth, K_SMALL, organized=True)))


def test_depth_to_points_does_not_modify_the_callers_depth():
    depth, _ = _depth_with_holes()
    before = depth.copy()
    depth_to_points(depth, K_SMALL, organized=True)
    assert np.array_equal(depth, before, equal_nan=True)


@pytest.mark.parametrize(
    "bad_depth",
    [np.ones(5), np.ones((H, W, 1)), np.ones((H, W, 3)), np.float32(1.0)],
    ids=["1d", "HxWx1", "HxWx3", "scalar"],
)
def test_depth_to_points_rejects_depth_that_is_not_2d(bad_depth):
    with pytest.raises(InputError):
        depth_to_points(bad_depth, K_SMALL)
