"""CameraModel.pixel_rays and pixel_centre_xy: K^-1 by hand for a pinhole, projection round trips
through lenses, the pixel-centre convention, and that every back-projection in the library agrees."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from robosight.camera import CameraModel
from robosight.errors import InputError
from robosight.geometry import depth_to_points, pixels_to_rays

W, H = 640, 480
K_SKEW = np.array([[612.3, 0.71, 319.4], [0.0, 609.8, 241.2], [0.0, 0.0, 1.0]])

PINHOLES = {
    "square": CameraModel.from_intrinsics(500.0, 500.0, 319.5, 239.5, W, H),
    "fx!=fy": CameraModel.from_intrinsics(500.0, 505.0, 321.3, 238.1, W, H),
    "skew": CameraModel(K_SKEW, np.zeros(0), W, H),
    "zero-dist": CameraModel.from_intrinsics(498.0, 502.0, 318.2, 241.7, W, H, dist=[0.0, 0.0, 0.0, 0.0]),
}
LENSES = {
    "pinhole-5": CameraModel.from_intrinsics(
        500.0, 505.0, 321.3, 238.1, W, H, dist=[-0.12, 0.03, 0.0008, -0.0005, -0.004]
    ),
    "pinhole-8": CameraModel.from_intrinsics(
        498.0, 502.0, 318.2, 241.7, W, H, dist=[0.05, -0.02, 0.0005, -0.0003, 0.001, 0.01, -0.005, 0.002]
    ),
    "fisheye": CameraModel.from_intrinsics(
        300.0, 301.0, 320.4, 239.2, W, H, dist=[0.03, -0.01, 0.002, -0.0005], model="fisheye"
    ),
}


def _pixels(n: int = 200, seed: int = 0) -> np.ndarray:
    """Random continuous pixels over the whole image, edges included ((0, 0) = top-left pixel centre)."""
    rng = np.random.default_rng(seed)
    uv = np.column_stack([rng.uniform(-0.5, W - 0.5, n), rng.uniform(-0.5, H - 0.5, n)])
    return np.vstack([uv, [[0.0, 0.0], [W - 1.0, H - 1.0], [-0.5, -0.5], [W - 0.5, H - 0.5]]])


def _grid() -> np.ndarray:
    """Every pixel centre (H*W, 2), row-major."""
    u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    return np.column_stack([u.ravel(), v.ravel()])


@pytest.mark.parametrize("name", PINHOLES)
def test_pinhole_rays_are_k_inverse_by_hand(name: str) -> None:
    camera = PINHOLES[name]
    uv = _pixels()
    want = np.linalg.solve(camera.K, np.column_stack([uv, np.ones(len(uv))]).T).T
    rays = camera.pixel_rays(uv)
    assert rays.shape == (len(uv), 3)
    np.testing.assert_array_equal(rays[:, 2], 1.0)
    np.testing.assert_allclose(rays, want, rtol=1e-13, atol=1e-15)
    # undistort changes nothing without a lens; unit rays are the same directions with length 1.
    np.testing.assert_array_equal(camera.pixel_rays(uv, undistort=False), rays)
    unit = camera.pixel_rays(uv, unit=True)
    np.testing.assert_allclose(np.linalg.norm(unit, axis=1), 1.0, rtol=1e-15)
    np.testing.assert_allclose(unit * np.linalg.norm(rays, axis=1, keepdims=True), rays, rtol=1e-14)


def test_pixel_convention_principal_point_and_pixel_centres() -> None:
    camera = PINHOLES["square"]  # cx, cy = 319.5, 239.5: the exact middle of a 640x480 image
    np.testing.assert_array_equal(camera.pixel_rays([[319.5, 239.5]]), [[0.0, 0.0, 1.0]])
    # (0, 0) is the centre of the top-left pixel: half an image minus half a pixel left of the axis.
    np.testing.assert_allclose(camera.pixel_rays([0.0, 0.0]), [[-319.5 / 500, -239.5 / 500, 1.0]], rtol=1e-15)


@pytest.mark.parametrize("name", PINHOLES)
def test_pinhole_rays_are_geometrys_and_bit_identical_to_the_other_back_projections(name: str) -> None:
    camera = PINHOLES[name]
    uv = _pixels()
    rays = camera.pixel_rays(uv)
    np.testing.assert_array_equal(rays, pixels_to_rays(uv, camera.K))
    np.testing.assert_array_equal(camera.normalize_fast(uv), rays[:, :2])
    np.testing.assert_array_equal(camera.pixel_centre_xy(), pixels_to_rays(_grid(), camera.K)[:, :2])
    depth = np.full((H, W), 2.0)
    want = np.column_stack([camera.pixel_centre_xy() * 2.0, np.full(H * W, 2.0)])
    np.testing.assert_array_equal(depth_to_points(depth, camera.K), want)


@pytest.mark.parametrize("name", LENSES)
def test_lens_rays_project_back_to_their_pixels(name: str) -> None:
    camera = LENSES[name]
    uv = _pixels()
    rays = camera.pixel_rays(uv)
    np.testing.assert_array_equal(rays[:, 2], 1.0)
    assert np.abs(camera.project(rays) - uv).max() < 1e-6
    # Ground truth independent of CameraModel.project: OpenCV's own projection.
    zero = np.zeros(3)
    if camera.model == "fisheye":
        cv_uv, _ = cv2.fisheye.projectPoints(rays.reshape(-1, 1, 3), zero, zero, camera.K, camera.dist)
    else:
        cv_uv, _ = cv2.projectPoints(rays, zero, zero, camera.K, camera.dist)
    assert np.abs(cv_uv.reshape(-1, 2) - uv).max() < 1e-6
    unit = camera.pixel_rays(uv, unit=True)
    np.testing.assert_allclose(np.linalg.norm(unit, axis=1), 1.0, rtol=1e-15)
    assert np.abs(camera.project(unit) - uv).max() < 1e-6


@pytest.mark.parametrize("name", LENSES)
def test_without_undistort_the_pixels_are_the_ideal_pinholes(name: str) -> None:
    camera = LENSES[name]
    uv = _pixels()
    rays = camera.pixel_rays(uv, undistort=False)
    np.testing.assert_array_equal(rays, pixels_to_rays(uv, camera.K))
    np.testing.assert_allclose(camera.distort_ideal_pixels(uv), camera.project(rays), atol=1e-9)
    assert np.abs(camera.undistort_points(camera.distort_ideal_pixels(uv)) - uv).max() < 1e-6


@pytest.mark.parametrize("name", LENSES)
def test_pixel_centre_xy_reads_the_normalized_grid_through_a_lens(name: str) -> None:
    camera = LENSES[name]
    grid = camera.normalized_grid()
    rows, cols = np.array([0, 5, H - 1, 200]), np.array([0, W - 1, 3, 321])
    np.testing.assert_array_equal(camera.pixel_centre_xy(rows, cols), grid[rows, cols].astype(np.float64))
    np.testing.assert_array_equal(camera.pixel_centre_xy(), grid.reshape(-1, 2).astype(np.float64))
    exact = camera.pixel_rays(np.column_stack([cols, rows]).astype(np.float64))[:, :2]
    np.testing.assert_allclose(camera.pixel_centre_xy(rows, cols), exact, atol=1e-6)


@pytest.mark.parametrize("name", PINHOLES)
def test_pixel_centre_xy_of_chosen_pixels_is_exact_for_a_pinhole(name: str) -> None:
    camera = PINHOLES[name]
    rows, cols = np.array([0, 5, H - 1, 200]), np.array([0, W - 1, 3, 321])
    np.testing.assert_array_equal(
        camera.pixel_centre_xy(rows, cols), camera.pixel_rays(np.column_stack([cols, rows]))[:, :2]
    )
    np.testing.assert_array_equal(camera.pixel_centre_xy().reshape(H, W, 2)[rows, cols],
                                  camera.pixel_centre_xy(rows, cols))


def test_empty_single_and_bad_shapes() -> None:
    for camera in (PINHOLES["square"], LENSES["pinhole-5"], LENSES["fisheye"]):
        assert camera.pixel_rays(np.zeros((0, 2))).shape == (0, 3)
        assert camera.pixel_rays(np.zeros((0, 2)), unit=True).shape == (0, 3)
        assert camera.pixel_rays([10.0, 20.0]).shape == (1, 3)
        with pytest.raises(InputError):
            camera.pixel_rays(np.zeros((4, 3)))
        with pytest.raises(InputError):
            camera.pixel_centre_xy(rows=[1, 2])
