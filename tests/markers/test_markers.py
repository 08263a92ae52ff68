"""Marker detection and pose against synthetic ground truth."""

from __future__ import annotations

import numpy as np
import pytest

from robosight.camera import CameraModel
from robosight.errors import InputError
from robosight.geometry import Transform
from robosight.markers import (
    DICTIONARY_NAMES,
    MarkerDetector,
    get_dictionary,
    marker_object_points,
    solve_marker_pose,
)
from robosight.synth import Imaging, Placement, Renderer, marker_target
from robosight.synth.scenes import cluttered_background, demo_camera, viewed_pose

CAMERA = demo_camera()
PINHOLE = CameraModel.from_intrinsics(600.0, 600.0, 319.5, 239.5, 640, 480)
FISHEYE = CameraModel.from_intrinsics(300.0, 300.0, 320.0, 240.0, 640, 480, [0.05, -0.01, 0.002, 0.0], "fisheye")
_RENDERER: dict[int, Renderer] = {}


def _render(camera, placements, imaging=Imaging(), seed=0, background=None):
    r = _RENDERER.setdefault(id(camera), Renderer(camera, 4))
    bg = cluttered_background(camera.size, seed) if background is None else background
    return r.render(placements, bg, imaging, np.random.default_rng(seed))


def _marker_pose(distance, tilt_deg, axis_deg, spin_deg, direction=(0.05, -0.03)):
    T = viewed_pose(direction, distance, np.radians(tilt_deg), np.radians(axis_deg), np.radians(spin_deg))
    return Transform(T.matrix)  # unnamed frames: tests name their own


@pytest.mark.parametrize("camera", [CAMERA, PINHOLE, FISHEYE], ids=["distorted", "pinhole", "fisheye"])
@pytest.mark.parametrize(
    "distance,tilt,axis,spin", [(0.3, 0, 0, 10), (0.5, 30, 40, -60), (1.0, 50, 120, 170), (0.8, 65, -30, 45)]
)
def test_pose_from_exact_corners_recovers_the_true_pose(camera, distance, tilt, axis, spin):
    T = _marker_pose(distance, tilt, axis, spin)
    corners = camera.project(T.apply(marker_object_points(0.05)))
    pose = solve_marker_pose(corners, 0.05, camera, marker_id=7)
    dt, da = T.distance_to(pose.T_cam_marker)
    assert dt < 1e-6 and da < 1e-6
    assert pose.reprojection_error_px < 1e-6
    if tilt > 0:  # exactly frontal squares can defeat both IPPE variants; then SQPNP gives one pose
        assert pose.alternative is not None
    assert pose.T_cam_marker.to_frame == "cam" and pose.T_cam_marker.from_frame == "marker_7"


def test_frontal_marker_is_flagged_ambiguous_and_strong_tilt_is_not():
    def flag(distance, tilt):
        T = _marker_pose(distance, tilt, 0, 0, direction=(0.0, 0.0))
        c = PINHOLE.project(T.apply(marker_object_points(0.05)))
        c = c + np.random.default_rng(1).normal(0, 0.2, c.shape)
        return solve_marker_pose(c, 0.05, PINHOLE).ambiguous

    assert flag(1.5, 0.0)
    assert not flag(0.5, 60.0)


@pytest.mark.parametrize("bad", [np.zeros((3, 2)), np.full((4, 2), np.nan), np.zeros((4, 3))])
def test_pose_rejects_malformed_corners(bad):
    with pytest.raises(InputError):
        solve_marker_pose(bad, 0.05, PINHOLE)


@pytest.mark.parametrize("length", [0.0, -0.05, float("nan")])
def test_marker_length_must_be_a_positive_length(length):
    with pytest.raises(InputError):
        marker_object_points(length)


def test_unknown_dictionary_lists_the_valid_names():
    with pytest.raises(InputError) as err:
        get_dictionary("6x6_251")
    assert "6x6_250" in str(err.value) and "apriltag_36h11" in str(err.value)
    assert len(DICTIONARY_NAMES) == 22
    assert get_dictionary("DICT_6X6_250").markerSize == 6


def _corner_errors(refinement, camera=CAMERA):
    """Signed radial corner offsets and errors (px) over a set of rendered views."""
    det = MarkerDetector("6x6_250", refinement)
    radial, err, found, total = [], [], 0, 0
    rng = np.random.default_rng(5)
    for k in range(24):
        T = _marker_pose(rng.uniform(0.3, 1.2), rng.uniform(0, 60), rng.uniform(0, 360), rng.uniform(0, 360),
                         direction=tuple(rng.uniform(-0.25, 0.25, 2)))
        res = _render(camera, [Placement(marker_target("6x6_250", 17, 0.05), T)],
                      Imaging(blur_sigma_px=0.7, noise_sigma=2.5), seed=k)
        truth = res.truth[0].keypoints_px
        d = det(res.image, camera)
        total += 1
        if len(d) != 1 or d.ids[0] != 17:
            continue
        found += 1
        c = d.corners[0]
        centre = truth.mean(axis=0)
        out = (truth - centre) / np.linalg.norm(truth - centre, axis=1, keepdims=True)
        radial += list(((c - truth) * out).sum(axis=1))
        err += list(np.linalg.norm(c - truth, axis=1))
    return np.array(radial), np.array(err), found, total


def test_edge_refined_corners_are_unbiased_and_sub_tenth_pixel_accurate():
    radial, err, found, total = _corner_errors("edges")
    assert found == total
    assert abs(radial.mean()) < 0.05  # OpenCV's unrefined corners sit ~0.5 px inside
    assert np.sqrt((err**2).mean()) < 0.2


def test_edge_refinement_beats_opencv_unrefined_corners_on_the_same_views():
    _, err_edges, _, _ = _corner_errors("edges")
    radial_none, err_none, _, _ = _corner_errors("none")
    assert radial_none.mean() < -0.2  # the documented inward bias, measured
    assert np.sqrt((err_edges**2).mean()) < 0.5 * np.sqrt((err_none**2).mean())


def test_no_false_detections_on_cluttered_noisy_backgrounds():
    det = MarkerDetector("6x6_250")
    for seed in range(6):
        res = _render(CAMERA, [], Imaging(gain=0.8, blur_sigma_px=0.8, noise_sigma=4.0), seed=seed)
        assert len(det(res.image, CAMERA)) == 0


def test_detector_rejects_unknown_refinement_and_bad_images():
    with pytest.raises(InputError):
        MarkerDetector("6x6_250", "magic")  # type: ignore[arg-type]
    with pytest.raises(InputError):
        MarkerDetector()(np.zeros((4, 4, 4, 4), np.uint8))


def test_custom_dictionary_file_is_read_with_error_correction(tmp_path):
    """Dictionaries not predefined in OpenCV (e.g. the one of OpenCV's tutorial grid board) load from
    OpenCV's dictionary file format, with the correctable bits derived from the codes' spacing."""
    import cv2

    d = cv2.aruco.extendDictionary(12, 5, cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_5X5_50), 7)
    path = tmp_path / "custom.yml"
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    d.writeDictionary(fs)
    fs.release()
    loaded = get_dictionary(str(path))
    assert loaded.markerSize == 5 and len(loaded.bytesList) == 12
    assert loaded.maxCorrectionBits >= 1
    T = _marker_pose(0.4, 20, 30, 40)
    res = _render(PINHOLE, [Placement(marker_target(str(path), 9, 0.05), T)], Imaging(blur_sigma_px=0.6, noise_sigma=2.0))
    found = MarkerDetector(str(path))(res.image, PINHOLE)
    assert found.ids.tolist() == [9]
    assert np.abs(found.corners[0] - res.truth[0].keypoints_px).max() < 0.5
    with pytest.raises(InputError):
        get_dictionary(str(tmp_path / "missing.yml"))


def test_detector_rejects_empty_and_non_uint8_images():
    det = MarkerDetector()
    for bad in (np.zeros((0, 0), np.uint8), np.zeros((10, 10), np.float32), np.zeros((10, 10, 2), np.uint8)):
        with pytest.raises(InputError):
            det(bad)


def test_pose_reports_camera_pose_rpy_size_and_view_angle():
    T = _marker_pose(0.6, 35, 20, 50)
    corners = PINHOLE.project(T.apply(marker_object_points(0.05)))
    pose = solve_marker_pose(corners, 0.05, PINHOLE, marker_id=3)
    assert np.allclose((pose.T_marker_cam @ pose.T_cam_marker).matrix, np.eye(4), atol=1e-9)
    assert np.allclose(pose.rpy_deg, np.degrees(T.as_rpy()), atol=1e-4)
    assert pose.view_angle_rad == pytest.approx(np.radians(35), abs=1e-6)
    assert pose.side_px == pytest.approx(np.linalg.norm(corners - np.roll(corners, -1, axis=0), axis=1).mean())
