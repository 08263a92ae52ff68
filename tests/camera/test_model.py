"""CameraModel: projection round trips, undistortion against the ideal pinhole, constructor checks."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robosight.camera import DISTORTION_LENGTHS, CameraModel
from robosight.errors import InputError, ParameterError

PROPERTY = settings(max_examples=40, deadline=None, derandomize=True, database=None)

# Mild, realistic lenses on a 640x480 sensor. The field-of-view box is in normalised coordinates
# (x/z, y/z) and keeps every point inside the image, where these distortions are invertible.
CAMERAS = {
    "pinhole-0": (
        CameraModel.from_intrinsics(500.0, 505.0, 319.5, 239.5, 640, 480),
        (0.6, 0.45),
    ),
    "pinhole-5": (
        CameraModel.from_intrinsics(
            500.0, 505.0, 321.3, 238.1, 640, 480, dist=[-0.12, 0.03, 0.0008, -0.0005, -0.004]
        ),
        (0.6, 0.45),
    ),
    "pinhole-8": (
        CameraModel.from_intrinsics(
            498.0, 502.0, 318.2, 241.7, 640, 480,
            dist=[0.05, -0.02, 0.0005, -0.0003, 0.001, 0.01, -0.005, 0.002],
        ),
        (0.6, 0.45),
    ),
    "fisheye": (
        CameraModel.from_intrinsics(
            300.0, 301.0, 320.4, 239.2, 640, 480, dist=[0.03, -0.01, 0.002, -0.0005], model="fisheye"
        ),
        (1.3, 0.9),
    ),
}


def _points_in_view(half_width: float, half_height: float) -> st.SearchStrategy[np.ndarray]:
    """(N, 3) camera-frame points, metres, whose rays lie inside the normalised box."""
    point = st.tuples(
        st.floats(-half_width, half_width),
        st.floats(-half_height, half_height),
        st.floats(0.05, 20.0),
    )
    return st.lists(point, min_size=1, max_size=16).map(
        lambda rows: np.array([[x * z, y * z, z] for x, y, z in rows])
    )


def _ideal_pixels(camera: CameraModel, points_cam: np.ndarray) -> np.ndarray:
    uvw = points_cam @ camera.K.T
    return uvw[:, :2] / uvw[:, 2:]


@pytest.mark.parametrize("name", CAMERAS)
def test_unproject_at_true_depth_inverts_project(name: str) -> None:
    camera, (hw, hh) = CAMERAS[name]

    @PROPERTY
    @given(_points_in_view(hw, hh))
    def check(points_cam: np.ndarray) -> None:
        uv = camera.project(points_cam)
        assert np.all((uv >= 0) & (uv <= [camera.width - 1, camera.height - 1])), "premise: in image"
        back = camera.unproject(uv, depth=points_cam[:, 2])
        np.testing.assert_allclose(back, points_cam, rtol=0, atol=1e-8 * max(1.0, points_cam[:, 2].max()))

    check()


@pytest.mark.parametrize("name", CAMERAS)
def test_undistort_points_of_projection_is_ideal_pinhole_projection(name: str) -> None:
    camera, (hw, hh) = CAMERAS[name]

    @PROPERTY
    @given(_points_in_view(hw, hh))
    def check(points_cam: np.ndarray) -> None:
        undistorted = camera.undistort_points(camera.project(points_cam))
        np.testing.assert_allclose(undistorted, _ideal_pixels(camera, points_cam), rtol=0, atol=1e-6)

    check()


def test_unproject_without_depth_returns_rays_with_unit_z() -> None:
    camera, _ = CAMERAS["pinhole-5"]
    points_cam = np.array([[0.1, -0.2, 2.0], [-0.3, 0.1, 0.5]])
    rays = camera.unproject(camera.project(points_cam))
    np.testing.assert_allclose(rays, points_cam / points_cam[:, 2:], atol=1e-10)


def test_project_rejects_points_behind_the_camera() -> None:
    camera, _ = CAMERAS["pinhole-0"]
    with pytest.raises(InputError, match="behind the camera"):
        camera.project([[0.0, 0.0, -1.0]])


def _render_dots(camera: CameraModel, centres_uv: np.ndarray, sigma: float) -> np.ndarray:
    """Float32 gray image (H, W) with one Gaussian dot per (u, v) centre."""
    u = np.arange(camera.width, dtype=np.float64)
    v = np.arange(camera.height, dtype=np.float64)
    image = np.zeros((camera.height, camera.width), dtype=np.float64)
    for cu, cv in centres_uv:
        gu = np.exp(-((u - cu) ** 2) / (2 * sigma**2))
        gv = np.exp(-((v - cv) ** 2) / (2 * sigma**2))
        image += np.outer(gv, gu)
    return image.astype(np.float32)


def _centroid(image: np.ndarray, near_uv: np.ndarray, radius: int) -> np.ndarray:
    cu, cv = np.round(near_uv).astype(int)
    patch = image[cv - radius : cv + radius + 1, cu - radius : cu + radius + 1].astype(np.float64)
    du, dv = np.meshgrid(np.arange(-radius, radius + 1), np.arange(-radius, radius + 1))
    total = patch.sum()
    return np.array([cu + (patch * du).sum() / total, cv + (patch * dv).sum() / total])


@pytest.mark.parametrize("name", ["pinhole-5", "pinhole-8", "fisheye"])
def test_undistort_image_moves_dots_to_ideal_pinhole_positions(name: str) -> None:
    camera, _ = CAMERAS[name]
    # Dots on a grid of ideal pinhole pixels; each is drawn where the real lens puts it.
    margin = 60 if camera.model == "pinhole" else 120
    gu, gv = np.meshgrid(
        np.linspace(margin, camera.width - 1 - margin, 6), np.linspace(margin, camera.height - 1 - margin, 5)
    )
    ideal_uv = np.column_stack([gu.ravel(), gv.ravel()])
    rays = np.column_stack([ideal_uv, np.ones(len(ideal_uv))]) @ np.linalg.inv(camera.K).T
    distorted_uv = camera.project(rays * 2.0)
    assert np.abs(distorted_uv - ideal_uv).max() > 2.0, "premise: the lens visibly moves the dots"

    undistorted = camera.undistort_image(_render_dots(camera, distorted_uv, sigma=1.2))

    found = np.array([_centroid(undistorted, uv, radius=7) for uv in ideal_uv])
    np.testing.assert_allclose(found, ideal_uv, rtol=0, atol=0.1)


def test_undistort_image_rejects_an_image_of_another_size() -> None:
    camera, _ = CAMERAS["pinhole-5"]
    with pytest.raises(InputError, match="640x480"):
        camera.undistort_image(np.zeros((100, 100, 3), dtype=np.uint8))


@pytest.mark.parametrize("name", ["pinhole-8", "fisheye"])
def test_normalized_grid_matches_normalize_at_pixel_centres(name: str) -> None:
    full, _ = CAMERAS[name]
    # A small camera keeps the full grid cheap; non-square so swapped u/v would be caught.
    camera = CameraModel.from_intrinsics(60.0, 61.0, 39.3, 29.6, 80, 60, dist=full.dist, model=full.model)
    grid = camera.normalized_grid()
    assert grid.shape == (60, 80, 2) and grid.dtype == np.float32
    pixels = np.array([[0, 0], [79, 0], [0, 59], [79, 59], [40, 7], [13, 52]])
    expected = camera.normalize(pixels.astype(np.float64))
    np.testing.assert_allclose(grid[pixels[:, 1], pixels[:, 0]], expected, rtol=1e-6, atol=1e-6)


def test_replaced_camera_does_not_reuse_the_cached_grid_of_the_original() -> None:
    camera = CameraModel.from_intrinsics(60.0, 60.0, 39.5, 29.5, 80, 60)
    camera.normalized_grid()
    longer = dataclasses.replace(camera, K=np.array([[120.0, 0, 39.5], [0, 120.0, 29.5], [0, 0, 1]]))
    np.testing.assert_allclose(longer.normalized_grid()[0, 0], longer.normalize([0.0, 0.0])[0], atol=1e-6)


_K = np.array([[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]])


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        pytest.param({"K": np.eye(2)}, "K", id="K-2x2"),
        pytest.param({"K": np.ones(8)}, "K", id="K-8-numbers"),
        pytest.param({"K": [["a", 0, 0], [0, 1, 0], [0, 0, 1]]}, "K", id="K-non-numeric"),
        pytest.param({"K": _K * [[0, 1, 1], [1, 1, 1], [1, 1, 1]]}, "K", id="fx-zero"),
        pytest.param({"K": _K * [[1, 1, 1], [1, -1, 1], [1, 1, 1]]}, "K", id="fy-negative"),
        pytest.param({"K": np.where(np.eye(3, dtype=bool), _K, np.nan)}, "K", id="K-nan"),
        pytest.param({"K": _K * 2}, "K", id="K22-not-1"),
        pytest.param({"dist": np.zeros(6)}, "dist", id="pinhole-dist-6"),
        pytest.param({"dist": np.zeros(5), "model": "fisheye"}, "dist", id="fisheye-dist-5"),
        pytest.param({"dist": [0.1, np.nan, 0, 0, 0]}, "dist", id="dist-nan"),
        pytest.param({"width": 0}, "width", id="width-zero"),
        pytest.param({"height": -480}, "height", id="height-negative"),
        pytest.param({"width": 640.0}, "width", id="width-float"),
        pytest.param({"model": "orthographic"}, "model", id="unknown-model"),
        pytest.param({"K": _K * [[1, 1, 1], [1, 1e5, 1], [1, 1, 1]]}, "K", id="fy-absurd"),
        pytest.param({"K": np.array([[500.0, 0, -5000], [0, 500, 240], [0, 0, 1]])}, "K", id="cx-far-left"),
        pytest.param({"K": np.array([[500.0, 0, 320], [0, 500, 961], [0, 0, 1]])}, "K", id="cy-far-below"),
        pytest.param({"K": np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]]), "width": 100}, "K",
                     id="cx-beyond-a-small-image"),
        pytest.param({"width": 70000}, "width", id="width-absurd"),
        pytest.param({"height": True}, "height", id="height-bool"),
        pytest.param({"dist": [0.1, np.inf, 0, 0, 0]}, "dist", id="dist-inf"),
    ],
)
def test_constructor_rejects_bad_parameter_naming_the_field(kwargs: dict, field: str) -> None:
    args = {"K": _K, "dist": np.zeros(5), "width": 640, "height": 480, "model": "pinhole"} | kwargs
    with pytest.raises(ParameterError) as info:
        CameraModel(**args)
    assert info.value.field == field


@pytest.mark.parametrize(
    ("model", "length"), [(m, n) for m, lengths in DISTORTION_LENGTHS.items() for n in lengths]
)
def test_constructor_accepts_every_documented_distortion_length(model: str, length: int) -> None:
    camera = CameraModel(_K, np.zeros(length), 640, 480, model)  # type: ignore[arg-type]
    assert camera.dist.shape == (length,)


@pytest.mark.parametrize(("cx", "cy"), [(-640.0, -480.0), (1280.0, 960.0), (700.0, 10.0)])
def test_constructor_accepts_a_principal_point_within_one_image_size_of_the_image(cx: float, cy: float) -> None:
    camera = CameraModel.from_intrinsics(500.0, 500.0, cx, cy, 640, 480)
    assert (camera.cx, camera.cy) == (cx, cy)


def test_a_bad_entry_of_K_is_named_in_the_problem() -> None:
    with pytest.raises(ParameterError, match=r"^K: cx must be .*>= -640 px and <= 1280 px, got -5000 px") as info:
        CameraModel.from_intrinsics(500.0, 500.0, -5000.0, 240.0, 640, 480)
    assert info.value.field == "K"
    with pytest.raises(ParameterError, match=r"^K: fx must be .*> 0"):
        CameraModel.from_intrinsics(-1.0, 500.0, 320.0, 240.0, 640, 480)
