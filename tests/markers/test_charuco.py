"""The one ChArUco description (CharucoBoard, reading old spellings) and the one detector (detect_charuco)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from robosight.camera import load_camera
from robosight.errors import InputError
from robosight.imagefile import read_image
from robosight.markers import CharucoBoard, detect_charuco, get_dictionary, solve_charuco_pose

CHARUCO = Path(__file__).resolve().parents[3] / "shared" / "data" / "real" / "charuco"
needs_charuco = pytest.mark.skipif(not CHARUCO.is_dir(), reason=f"real ChArUco images not found at {CHARUCO}")
BOARD = CharucoBoard(5, 7, 0.04, 0.02, "6x6_250")


@pytest.mark.parametrize(
    "mapping",
    [
        {"type": "charuco", "squares": [5, 7], "square_length_m": 0.04, "marker_length_m": 0.02, "dictionary": "6x6_250"},
        {"squares_x": 5, "squares_y": 7, "square_m": 0.04, "marker_m": 0.02, "dictionary": "6x6_250"},
        BOARD.to_mapping(),
    ],
    ids=["hand-eye-spec", "old-calib-names", "round-trip"],
)
def test_every_spelling_a_user_wrote_loads_as_the_one_board(mapping):
    assert CharucoBoard.from_mapping(mapping) == BOARD


@pytest.mark.parametrize(
    "mapping,needle",
    [
        ({"squares": [5, 7], "square_length_m": 0.04, "marker_length_m": 0.02}, "dictionary"),
        ({"type": "grid", "squares": [5, 7], "square_length_m": 0.04, "marker_length_m": 0.02, "dictionary": "6x6_250"}, "type"),
        ({"squares": [5], "square_length_m": 0.04, "marker_length_m": 0.02, "dictionary": "6x6_250"}, "squares"),
        ({"squares": [5, 7], "square_length_m": 0.02, "marker_length_m": 0.04, "dictionary": "6x6_250"}, "smaller"),
        ({"squares": [5, 7], "square_length_m": 0.04, "marker_length_m": 0.02, "dictionary": "9x9_1"}, "unknown marker dictionary"),
    ],
    ids=["no-dictionary", "wrong-type", "one-count", "marker-too-big", "bad-dictionary"],
)
def test_bad_board_descriptions_are_clear_errors(mapping, needle):
    with pytest.raises(InputError, match=needle):
        CharucoBoard.from_mapping(mapping)


def test_opencv_board_matches_the_description():
    b = BOARD.opencv()
    assert isinstance(b, cv2.aruco.CharucoBoard) and tuple(b.getChessboardSize()) == (5, 7)
    assert b.getSquareLength() == pytest.approx(0.04) and b.getMarkerLength() == pytest.approx(0.02)
    assert BOARD.object_points.shape == (4 * 6, 3)


def test_nothing_seen_is_an_empty_unusable_detection():
    det = detect_charuco(np.full((120, 160), 128, np.uint8), BOARD)
    assert det.n_corners == 0 and not det.usable() and det.marker_ids.shape == (0,)
    assert det.corners.shape == (0, 2) and det.object_points.shape == (0, 3) and det.image_size == (160, 120)
    with pytest.raises(InputError):
        detect_charuco(np.zeros((4, 4), np.float32), BOARD)


@needs_charuco
def test_detect_charuco_is_opencvs_detector_and_feeds_the_pose():
    image = read_image(CHARUCO / "img_00.jpg")
    camera = load_camera(CHARUCO / "tutorial_camera_charuco.yml")
    cv_board = cv2.aruco.CharucoBoard((5, 7), 0.04, 0.02, get_dictionary("6x6_250"))
    for cam in (None, camera):
        det = detect_charuco(image, BOARD, cam)
        params = cv2.aruco.CharucoParameters()
        if cam is not None:
            params.cameraMatrix, params.distCoeffs = cam.K, cam.dist
        corners, ids, _, _ = cv2.aruco.CharucoDetector(cv_board, params).detectBoard(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY))
        np.testing.assert_array_equal(det.ids, ids.reshape(-1))
        np.testing.assert_array_equal(det.corners, corners.reshape(-1, 2).astype(np.float64))
        np.testing.assert_array_equal(det.object_points, cv_board.getChessboardCorners()[ids.reshape(-1)])
        assert det.usable(6) and set(det.marker_ids) <= set(range(17))
        same = detect_charuco(image, cv_board, cam)  # an OpenCV board is accepted as it is
        np.testing.assert_array_equal(same.corners, det.corners)
    pose = solve_charuco_pose(image, BOARD, camera)
    pose_cv = solve_charuco_pose(image, cv_board, camera)
    assert pose is not None and pose_cv is not None
    np.testing.assert_array_equal(pose.T_cam_body.matrix, pose_cv.T_cam_body.matrix)
    assert pose.n_points == det.n_corners
