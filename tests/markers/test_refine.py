"""The edge fit of marker corners: its compiled (numba) and NumPy paths against rendered truth and
against each other."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from robosight.camera import CameraModel
from robosight.geometry import Transform
from robosight.markers import refine
from robosight.markers.refine import edge_width_px, refine_corners_edges
from robosight.synth import Imaging, Placement, Renderer, marker_target
from robosight.synth.scenes import cluttered_background, demo_camera, viewed_pose

DISTORTED = demo_camera()
# The rational and thin-prism terms too, so that the compiled lens model is checked in full.
RATIONAL = CameraModel.from_intrinsics(
    600.0, 600.0, 319.5, 239.5, 640, 480,
    dist=[-0.2, 0.05, 0.001, -0.0005, 0.01, 0.1, -0.02, 0.005, 0.001, -0.0005, 0.0008, 0.0002],
)
PINHOLE = CameraModel.from_intrinsics(600.0, 600.0, 319.5, 239.5, 640, 480)
FISHEYE = CameraModel.from_intrinsics(300.0, 300.0, 320.0, 240.0, 640, 480, [0.05, -0.01, 0.002, 0.0], "fisheye")
CAMERAS = {"distorted": DISTORTED, "rational": RATIONAL, "pinhole": PINHOLE, "fisheye": FISHEYE}

_RENDERERS: dict[str, Renderer] = {}
needs_numba = pytest.mark.skipif(refine.compiled_kernels() is None, reason="numba (the `fast` extra) not installed")


def _scene(name, seed, blur_px=0.0):
    """Three 6x6 markers at 0.4-1.1 m (at f = 600 px; nearer for a shorter lens) with sensor noise; grey image, truth corners, OpenCV's corners."""
    camera = CAMERAS[name]
    rng = np.random.default_rng(seed)
    placements = []
    for k, direction in enumerate([(-0.25, -0.1), (0.05, 0.12), (0.3, -0.05)]):
        T = viewed_pose(direction, float(rng.uniform(0.4, 1.1)) * camera.fx / 600.0, np.radians(rng.uniform(0, 50)),
                        float(rng.uniform(0, 2 * np.pi)), float(rng.uniform(0, 2 * np.pi)))
        placements.append(Placement(marker_target("6x6_250", 10 + k, 0.05), Transform(T.matrix)))
    imaging = Imaging(blur_sigma_px=0.6, noise_sigma=2.5, motion_blur_px=blur_px, motion_blur_angle_rad=0.5)
    res = _RENDERERS.setdefault(name, Renderer(camera, 4)).render(placements, cluttered_background(camera.size, seed), imaging, rng)
    gray = cv2.cvtColor(res.image, cv2.COLOR_BGR2GRAY)
    truth = np.stack([t.keypoints_px[:4] for t in res.truth])
    # Start from the truth moved inwards by 0.5 px, where OpenCV's contour corners sit.
    start = refine.offset_sides(truth, -0.5) + rng.normal(0, 0.1, truth.shape)
    return gray, truth, start


@pytest.mark.parametrize("compiled", [False, pytest.param(True, marks=needs_numba)], ids=["numpy", "numba"])
@pytest.mark.parametrize("name", list(CAMERAS))
def test_refined_corners_match_the_rendered_truth(name, compiled):
    camera = CAMERAS[name]
    errs = []
    for seed in range(3):
        gray, truth, start = _scene(name, seed)
        got = refine_corners_edges(gray, start, 8, camera, compiled=compiled)
        errs.append(np.linalg.norm(got - truth, axis=2))
    err = np.concatenate(errs)
    assert np.sqrt((err**2).mean()) < 0.12, err  # the start was 0.5 px inside: refinement must move there
    assert err.max() < 0.4


@needs_numba
@pytest.mark.parametrize("name", list(CAMERAS))
def test_compiled_and_numpy_paths_agree(name):
    """Same samples (cv2.remap) and the same arithmetic: they differ only where float rounding moves a
    sample across remap's 1/32 px grid in the second pass."""
    camera = CAMERAS[name]
    for seed in range(3):
        gray, _, start = _scene(name, seed, blur_px=5.0 if seed == 2 else 0.0)
        for cam in (camera, None):
            a = refine_corners_edges(gray, start, 8, cam, compiled=False)
            b = refine_corners_edges(gray, start, 8, cam, compiled=True)
            assert np.abs(a - b).max() < 0.01
        wa = edge_width_px(gray, start, 8, compiled=False)
        wb = edge_width_px(gray, start, 8, compiled=True)
        np.testing.assert_allclose(wb, wa, rtol=1e-5, atol=1e-5)


@needs_numba
@pytest.mark.parametrize("name", ["distorted", "rational", "pinhole"])
def test_compiled_lens_model_is_opencvs(name):
    camera = CAMERAS[name]
    rng = np.random.default_rng(4)
    ideal = rng.uniform([-50, -50], [690, 530], (40, 2))
    want = camera.distort_ideal_pixels(ideal)
    dist = np.zeros(12)
    dist[: camera.dist.size] = camera.dist
    z = (ideal[:, 0] + 1j * ideal[:, 1]).reshape(-1, 4)
    got = refine.compiled_kernels().distort_pinhole(z, camera.fx, camera.fy, camera.cx, camera.cy, dist).ravel()
    np.testing.assert_allclose(np.column_stack([got.real, got.imag]), want, atol=1e-9)


@pytest.mark.parametrize("compiled", [False, pytest.param(True, marks=needs_numba)], ids=["numpy", "numba"])
def test_a_quad_with_no_edges_keeps_its_corners(compiled):
    flat = np.full((480, 640), 128, np.uint8)
    quad = np.array([[[100.0, 100.0], [140.0, 100.0], [140.0, 140.0], [100.0, 140.0]]])
    np.testing.assert_array_equal(refine_corners_edges(flat, quad, 8, DISTORTED, compiled=compiled), quad)
    assert refine_corners_edges(flat, quad[:0], 8, compiled=compiled).shape == (0, 4, 2)


@pytest.mark.parametrize("compiled", [False, pytest.param(True, marks=needs_numba)], ids=["numpy", "numba"])
def test_edge_width_grows_with_motion_blur(compiled):
    widths = []
    for blur in (0.0, 4.0, 8.0):
        gray, truth, _ = _scene("pinhole", 1, blur_px=blur)
        widths.append(edge_width_px(gray, truth, 8, compiled=compiled))
    widths = np.array(widths)
    # Sharp edges are below the deblurring threshold (robosight.markers.detect.BLUR_WIDTH_PX, 3 px), a
    # 4 px streak is above it, and the width keeps growing with the streak.
    assert (widths[0] < 2.6).all() and (widths[1] > 3.1).all()
    assert (widths[2] > widths[1] + 0.8).all()
