"""Multi-marker bodies and boards: pose against synthetic ground truth, body files, OpenCV boards."""

from __future__ import annotations

import tempfile
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robosight.camera import CameraModel
from robosight.errors import FileFormatError, InputError
from robosight.geometry import Transform
from robosight.markers import (
    BodyPose,
    MarkerBody,
    MarkerDetections,
    MarkerDetector,
    body_from_opencv_board,
    get_dictionary,
    grid_board_body,
    load_body,
    save_body,
    solve_body_pose,
    solve_charuco_pose,
    solve_marker_pose,
)
from robosight.synth import Imaging, Placement, PlanarTarget, Renderer, flat_target, marker_target
from robosight.synth.scenes import cluttered_background, demo_camera, facing_rotation
from robosight.synth.targets import INK_LEVEL, PAPER_LEVEL

CAMERA = demo_camera()
PINHOLE = CameraModel.from_intrinsics(600.0, 600.0, 319.5, 239.5, 640, 480)
FISHEYE = CameraModel.from_intrinsics(300.0, 300.0, 320.0, 240.0, 640, 480, [0.05, -0.01, 0.002, 0.0], "fisheye")
DICT = "6x6_250"
FLIP_X = np.diag([1.0, -1.0, -1.0])  # OpenCV board frame (y down, z in) <-> marker-style frame (y up, z out)

# A 6 cm cube with a 4 cm marker on each face (ids 0-5), body frame at the cube's centre.
CUBE_FACES_RPY_DEG = {0: (0, 0, 0), 1: (180, 0, 0), 2: (0, 90, 0), 3: (0, -90, 0), 4: (-90, 0, 0), 5: (90, 0, 0)}


def _cube() -> MarkerBody:
    markers = {}
    for mid, rpy in CUBE_FACES_RPY_DEG.items():
        r = Transform.from_rpy(*np.radians(rpy)).rotation
        markers[mid] = (Transform.from_rt(r, 0.03 * r[:, 2]), 0.04)
    return MarkerBody("cube", DICT, markers)


CUBE = _cube()
BOARD = grid_board_body(DICT, 4, 3, 0.04, 0.01)  # 19 x 14 cm
BOARD_SIZE = (0.19, 0.14)

_RENDERERS: dict[int, Renderer] = {}
_TARGETS: dict[tuple[int, float, float], PlanarTarget] = {}
_DETECTOR = MarkerDetector(DICT)
_CARD = flat_target("cube_face", 0.06, 0.06, level=200)


def _renderer(camera: CameraModel) -> Renderer:
    return _RENDERERS.setdefault(id(camera), Renderer(camera, 4))


def _target(mid: int, length: float, quiet_cells: float = 1.0) -> PlanarTarget:
    key = (mid, length, quiet_cells)
    if key not in _TARGETS:
        _TARGETS[key] = marker_target(DICT, mid, length, quiet_zone_cells=quiet_cells)
    return _TARGETS[key]


def _faces_camera(T_cam_marker: Transform) -> bool:
    return bool(T_cam_marker.rotation[:, 2] @ T_cam_marker.translation < 0)


def _render_body(body, T_cam_body, camera=CAMERA, seed=0, imaging=Imaging(blur_sigma_px=0.7, noise_sigma=2.5),
                 cube_cards=False):
    """Each marker of ``body`` facing the camera as its own target (back faces culled: an opaque body)."""
    placements = []
    for mid in body.ids:
        T = T_cam_body @ body.T_body_marker(mid)
        if not _faces_camera(T):
            continue
        if cube_cards:  # the cube's white face, just behind the marker
            placements.append(Placement(_CARD, Transform.from_rt(T.rotation, T.translation - 1e-4 * T.rotation[:, 2])))
        placements.append(Placement(_target(int(mid), body.marker_length_m(mid)), T))
    bg = cluttered_background(camera.size, seed)
    return _renderer(camera).render(placements, bg, imaging, np.random.default_rng(seed)).image


def _exact_detections(body, T_cam_body, camera, ids=None):
    ids = [m for m in body.ids if _faces_camera(T_cam_body @ body.T_body_marker(m))] if ids is None else ids
    corners = camera.project(T_cam_body.apply(body.object_points(ids).reshape(-1, 3))).reshape(-1, 4, 2)
    return MarkerDetections(np.asarray(ids), corners)


def _cube_view(direction_body, distance, roll_deg=0.0, offset_deg=(0.0, 0.0)) -> Transform:
    """T_cam_cube for a camera at ``distance`` along ``direction_body`` looking at the cube centre."""
    d = np.asarray(direction_body, dtype=np.float64)
    d /= np.linalg.norm(d)
    z = -d
    up = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(up, z)
    x /= np.linalg.norm(x)
    r_body_cam = np.column_stack([x, np.cross(z, x), z]) @ Transform.from_rpy(0, 0, np.radians(roll_deg)).rotation
    T_cam_body = Transform.from_rt(r_body_cam, distance * d).inverse()
    # Turn the camera a little so the cube is not always at the image centre.
    shift = Transform.from_rpy(np.radians(offset_deg[0]), np.radians(offset_deg[1]), 0.0)
    return Transform((shift @ T_cam_body).matrix, "cam", "cube")


def _board_view(distance, tilt_deg, axis_deg, spin_deg, direction=(0.03, -0.02), body=BOARD, size=BOARD_SIZE):
    """T_cam_board: the board's centre on the line of sight ``direction``, its face tilted from the
    camera by ``tilt_deg`` about an in-plane axis at ``axis_deg``, spun in-plane by ``spin_deg``."""
    d = np.array([direction[0], direction[1], 1.0])
    p = distance * d / np.linalg.norm(d)
    a = np.radians(axis_deg)
    tilt = Transform.from_rvec_tvec(np.radians(tilt_deg) * np.array([np.cos(a), np.sin(a), 0.0]), [0, 0, 0])
    spin = Transform.from_rvec_tvec([0.0, 0.0, np.radians(spin_deg)], [0, 0, 0])
    T_cam_centre = Transform.from_rt(facing_rotation(p) @ tilt.rotation @ spin.rotation, p)
    centre = np.array([size[0] / 2, size[1] / 2, 0.0])
    T_centre_board = Transform.from_rt(FLIP_X, -FLIP_X @ centre)
    return Transform((T_cam_centre @ T_centre_board).matrix, "cam", body.name)


def _mean_corner_error(body, T_true, T_est) -> float:
    """Mean 3-D displacement of the body's marker corners between two poses (metres)."""
    pts = body.object_points().reshape(-1, 3)
    return float(np.linalg.norm(T_true.apply(pts) - T_est.apply(pts), axis=1).mean())


# ----- the body ------------------------------------------------------------------------------------
def test_object_points_follow_the_marker_corner_convention():
    # Face +z (id 0): TL, TR, BR, BL at (-L/2, L/2), (L/2, L/2), (L/2, -L/2), (-L/2, -L/2), 3 cm out.
    expected = np.array([[-0.02, 0.02, 0.03], [0.02, 0.02, 0.03], [0.02, -0.02, 0.03], [-0.02, -0.02, 0.03]])
    np.testing.assert_allclose(CUBE.object_points([0])[0], expected, atol=1e-15)
    # Face +x (id 2): the marker's z is the body's +x.
    assert np.allclose(CUBE.object_points([2])[0][:, 0], 0.03)
    assert CUBE.object_points([3, 0, 3]).shape == (3, 4, 3)
    assert CUBE.T_body_marker(4).to_frame == "cube" and CUBE.T_body_marker(4).from_frame == "marker_4"


def test_body_stores_the_canonical_dictionary_name_and_per_marker_lengths():
    body = MarkerBody("b", "DICT_6X6_250", {3: (Transform.identity(), 0.05), 1: (Transform.identity(), 0.02)})
    assert body.dictionary == "6x6_250"
    assert body.ids.tolist() == [1, 3]
    assert body.marker_length_m(1) == 0.02 and body.marker_length_m(3) == 0.05
    assert body == MarkerBody("b", "6x6_250", {1: (Transform.identity(), 0.02), 3: (Transform.identity(), 0.05)})
    assert hash(body) == hash(MarkerBody("b", "6x6_250", {1: (Transform.identity(), 0.02), 3: (Transform.identity(), 0.05)}))


@pytest.mark.parametrize(
    "name,dictionary,markers",
    [
        ("", DICT, {0: (Transform.identity(), 0.04)}),
        ("b", "7x7_9", {0: (Transform.identity(), 0.04)}),
        ("b", DICT, {}),
        ("b", DICT, {250: (Transform.identity(), 0.04)}),
        ("b", DICT, {0: (Transform.identity(), 0.0)}),
        ("b", DICT, {0: (Transform.identity(), float("nan"))}),
        ("b", DICT, {0: (np.eye(4), 0.04)}),
        ("b", DICT, {0: (Transform.identity("marker_0", "b"), 0.04)}),
        ("b", DICT, {0: (Transform.identity("b", "marker_1"), 0.04)}),
    ],
    ids=["empty-name", "unknown-dict", "no-markers", "id-out-of-dict", "zero-length", "nan-length",
         "not-a-transform", "inverse-transform", "wrong-marker-frame"],
)
def test_body_rejects_invalid_definitions(name, dictionary, markers):
    with pytest.raises(InputError):
        MarkerBody(name, dictionary, markers)


def test_object_points_of_an_unknown_id_raise():
    with pytest.raises(InputError, match="not on body"):
        CUBE.object_points([0, 17])


def test_normals_and_centres_are_each_faces_axis_and_middle():
    # The 6 cm cube: face +z (id 0) is 3 cm out along +z, face +x (id 2) along +x; normals point outwards.
    np.testing.assert_allclose(CUBE.normals([0, 2]), [[0, 0, 1], [1, 0, 0]], atol=1e-12)
    np.testing.assert_allclose(CUBE.centres([2, 0]), [[0.03, 0, 0], [0, 0, 0.03]], atol=1e-12)
    # Both agree with the corners: the centre is the corners' mean, the normal their plane's.
    pts = CUBE.object_points()
    np.testing.assert_allclose(CUBE.centres(), pts.mean(axis=1), atol=1e-15)
    across = np.cross(pts[:, 1] - pts[:, 0], pts[:, 3] - pts[:, 0])  # TR-TL x BL-TL: into the face
    np.testing.assert_allclose(CUBE.normals(), -across / np.linalg.norm(across, axis=1, keepdims=True), atol=1e-12)
    with pytest.raises(InputError, match="not on body"):
        CUBE.normals([17])
    with pytest.raises(InputError, match="not on body"):
        CUBE.centres([0, 17])


# ----- boards and OpenCV -----------------------------------------------------------------------------
@pytest.mark.parametrize("cols,rows,length,sep,first_id", [(4, 3, 0.04, 0.01, 0), (5, 7, 0.033, 0.0071, 20), (1, 1, 0.1, 0.005, 3)])
def test_grid_board_body_matches_opencv_grid_board(cols, rows, length, sep, first_id):
    body = grid_board_body(DICT, cols, rows, length, sep, first_id=first_id)
    ids = np.arange(first_id, first_id + cols * rows)
    board = cv2.aruco.GridBoard((cols, rows), length, sep, get_dictionary(DICT), ids)
    np.testing.assert_array_equal(body.ids, np.asarray(board.getIds()).reshape(-1))
    # OpenCV's board frame exactly (it stores float32): origin top-left, x right, y down, z into the board.
    np.testing.assert_allclose(body.object_points(ids), np.asarray(board.getObjPoints()), atol=1e-7)
    # ... while each marker's own z points out of the printed face, i.e. along the board's -z.
    for mid in body.ids:
        np.testing.assert_allclose(body.T_body_marker(mid).rotation[:, 2], [0.0, 0.0, -1.0])
    from_cv = body_from_opencv_board(board, name=body.name)
    assert from_cv.ids.tolist() == body.ids.tolist()
    for mid in body.ids:
        (T_a, L_a), (T_b, L_b) = body.markers[mid], from_cv.markers[mid]
        assert L_a == L_b  # the float32 length is read back as the decimal it came from
        np.testing.assert_allclose(T_a.matrix, T_b.matrix, atol=1e-12)


def test_body_from_a_charuco_board_has_its_markers_in_the_chessboard_frame():
    board = cv2.aruco.CharucoBoard((5, 4), 0.04, 0.03, get_dictionary(DICT))
    body = body_from_opencv_board(board, "charuco")
    ids = np.asarray(board.getIds()).reshape(-1)
    np.testing.assert_allclose(body.object_points(ids), np.asarray(board.getObjPoints()), atol=1e-7)
    assert body.marker_length_m(0) == 0.03
    np.testing.assert_array_equal(body.T_body_marker(0).rotation, FLIP_X)


def test_body_from_a_board_with_a_custom_dictionary_is_refused():
    custom = cv2.aruco.extendDictionary(4, 5)
    board = cv2.aruco.GridBoard((2, 2), 0.04, 0.01, custom)
    with pytest.raises(InputError, match="custom dictionaries"):
        body_from_opencv_board(board)


# ----- pose from exact corners -------------------------------------------------------------------------
CUBE_VIEWS = [([1.0, 0.8, 0.6], 0.4, 10.0), ([-0.7, 0.2, 1.0], 0.5, -40.0), ([0.3, -1.0, -0.6], 0.35, 100.0)]
BOARD_VIEWS = [(0.5, 30, 40, 10), (0.8, 55, 120, -60), (0.4, 5, 0, 170)]


@pytest.mark.parametrize("camera", [CAMERA, PINHOLE, FISHEYE], ids=["distorted", "pinhole", "fisheye"])
@pytest.mark.parametrize("view", range(3))
def test_exact_corners_recover_the_body_pose(camera, view):
    for body, T in ((CUBE, _cube_view(*CUBE_VIEWS[view])), (BOARD, _board_view(*BOARD_VIEWS[view]))):
        det = _exact_detections(body, T, camera)
        assert len(det) >= 2
        pose = solve_body_pose(det, body, camera)
        dt, da = T.distance_to(pose.T_cam_body)
        assert dt < 1e-6 and da < 1e-6
        assert pose.reprojection_error_px < 1e-6
        assert pose.T_cam_body.to_frame == "cam" and pose.T_cam_body.from_frame == body.name
        assert sorted(pose.inlier_ids) == sorted(det.ids.tolist()) and pose.outlier_ids == ()
        assert not pose.ambiguous and pose.n_points == 4 * len(det)


def test_board_pose_is_the_pose_opencv_solvepnp_gives_on_the_board_points():
    board = cv2.aruco.GridBoard((4, 3), 0.04, 0.01, get_dictionary(DICT))
    T = _board_view(0.6, 35, 60, 10)
    det = _exact_detections(BOARD, T, PINHOLE)
    obj, img = board.matchImagePoints(list(det.corners.astype(np.float32)), det.ids)
    _, rvec, tvec = cv2.solvePnP(obj, img, PINHOLE.K, None)
    ours = solve_body_pose(det, BOARD, PINHOLE).T_cam_body
    dt, da = Transform.from_rvec_tvec(rvec, tvec).distance_to(ours)
    assert dt < 1e-5 and da < 1e-5  # float32 object points and image points on OpenCV's side


def test_a_single_marker_gives_its_ippe_pose_with_the_ambiguity_passed_through():
    T = _board_view(1.5, 0, 0, 0, direction=(0.0, 0.0))
    det = _exact_detections(BOARD, T, PINHOLE, ids=[5])
    det = MarkerDetections(det.ids, det.corners + np.random.default_rng(1).normal(0, 0.2, det.corners.shape))
    pose = solve_body_pose(det, BOARD, PINHOLE)
    single = solve_marker_pose(det.corners[0], 0.04, PINHOLE, 5)
    assert single.ambiguous and pose.ambiguous
    assert pose.alternative is not None and pose.alternative.from_frame == BOARD.name
    expected = single.T_cam_marker @ BOARD.T_body_marker(5).inverse()
    dt, da = expected.distance_to(pose.T_cam_body)
    assert dt < 1e-3 and da < np.radians(1.0)  # LM-refined IPPE: the same solution
    assert pose.inlier_ids == (5,)


def test_detections_without_body_markers_give_no_pose():
    det = MarkerDetections(np.array([100, 101]), np.tile([[300.0, 200], [340, 200], [340, 240], [300, 240]], (2, 1, 1)))
    assert solve_body_pose(det, CUBE, CAMERA) is None
    assert solve_body_pose(MarkerDetections.empty(), CUBE, CAMERA) is None
    with pytest.raises(InputError):
        solve_body_pose(det, CUBE, CAMERA, ransac_threshold_px=0.0)


def test_wrong_detections_of_body_ids_are_rejected_as_outliers_exact():
    T = _cube_view([1.0, 0.8, 0.6], 0.4, 10.0)  # faces 0, 2, 4 visible
    good = _exact_detections(CUBE, T, CAMERA)
    # Id 1 (the hidden -z face) seen where face 2 is, and a second id 0 off by 30 px.
    fake_ids = np.array([1, 0])
    fake_corners = np.stack([good.corners[list(good.ids).index(2)][[1, 2, 3, 0]], good.corners[0] + [30.0, -12.0]])
    det = MarkerDetections(np.concatenate([good.ids, fake_ids]), np.concatenate([good.corners, fake_corners]))
    pose = solve_body_pose(det, CUBE, CAMERA)
    assert sorted(pose.outlier_ids) == [0, 1]
    assert pose.inlier_mask == (True, True, True, False, False)
    dt, da = T.distance_to(pose.T_cam_body)
    assert dt < 1e-6 and da < 1e-6


# ----- pose from rendered images -------------------------------------------------------------------------
def _random_cube_views(n, seed):
    rng = np.random.default_rng(seed)
    views = []
    for k in range(n):
        mag = rng.uniform(0.45, 1.0, 3)
        if k % 2:  # every other view: two faces
            mag[rng.integers(3)] = rng.uniform(0.0, 0.15)
        direction = np.sign(rng.standard_normal(3)) * mag
        views.append(_cube_view(direction, rng.uniform(0.33, 0.5), rng.uniform(-180, 180), rng.uniform(-10, 10, 2)))
    return views


def test_cube_pose_from_rendered_views_is_better_than_1mm_and_0_2_degrees():
    errors = []
    for k, T in enumerate(_random_cube_views(8, seed=11)):
        image = _render_body(CUBE, T, seed=k, cube_cards=True)
        det = _DETECTOR(image, CAMERA)
        pose = solve_body_pose(det, CUBE, CAMERA)
        assert pose is not None and len(pose.inlier_ids) >= 2, det.ids
        assert pose.outlier_ids == ()
        dt, da = T.distance_to(pose.T_cam_body)
        errors.append((dt, np.degrees(da)))
    errors = np.array(errors)
    assert errors[:, 0].max() < 1e-3 and errors[:, 1].max() < 0.2, errors


def _single_marker_body_poses(det, body, camera):
    out = []
    for mid, quad in zip(det.ids, det.corners):
        mp = solve_marker_pose(quad, body.marker_length_m(mid), camera, int(mid))
        out.append(mp.T_cam_marker @ body.T_body_marker(mid).inverse())
    return out


@pytest.mark.parametrize("view", [(0.5, 30, 40, 10), (0.7, 45, 120, -20), (0.6, 15, -30, 5)])
def test_grid_board_pose_beats_the_best_single_marker(view):
    T = _board_view(*view)
    det = _DETECTOR(_render_body(BOARD, T, seed=1, imaging=Imaging(blur_sigma_px=0.8, noise_sigma=3.0)), CAMERA)
    assert len(det) == 12
    pose = solve_body_pose(det, BOARD, CAMERA)
    singles = _single_marker_body_poses(det, BOARD, CAMERA)
    body_err = _mean_corner_error(BOARD, T, pose.T_cam_body)
    single_errs = [_mean_corner_error(BOARD, T, S) for S in singles]
    assert body_err < min(single_errs), (body_err, min(single_errs))
    single_rot = [T.distance_to(S)[1] for S in singles]
    assert T.distance_to(pose.T_cam_body)[1] < np.median(single_rot)
    assert body_err < 1e-4  # 0.1 mm mean over the board's corners


def test_a_misplaced_duplicate_marker_is_an_outlier_and_the_board_pose_holds():
    T = _board_view(0.6, 35, 60, 10)
    det = _DETECTOR(_render_body(BOARD, T, seed=2), CAMERA)
    k3 = list(det.ids).index(3)
    fake = det.corners[k3] + np.array([55.0, 20.0])  # a second "marker 3" elsewhere in the image
    det = MarkerDetections(np.append(det.ids, 3), np.concatenate([det.corners, fake[None]]))
    pose = solve_body_pose(det, BOARD, CAMERA)
    assert pose.outlier_ids == (3,)
    assert pose.detection_indices[pose.inlier_mask.index(False)] == len(det) - 1
    dt, da = T.distance_to(pose.T_cam_body)
    assert dt < 2e-4 and np.degrees(da) < 0.05


def test_frontal_board_is_not_ambiguous_although_its_markers_are():
    T = _board_view(0.9, 0, 0, 0, direction=(0.0, 0.0))
    det = _DETECTOR(_render_body(BOARD, T, seed=3), CAMERA)
    singles = [solve_marker_pose(q, 0.04, CAMERA, int(i)).ambiguous for i, q in zip(det.ids, det.corners)]
    assert sum(singles) >= 6  # most markers alone cannot tell their tilt's sign
    pose = solve_body_pose(det, BOARD, CAMERA)
    assert not pose.ambiguous
    dt, da = T.distance_to(pose.T_cam_body)
    assert dt < 5e-4 and np.degrees(da) < 0.2


def test_covariance_is_positive_definite_and_predicts_the_spread_of_noisy_renders():
    T = _board_view(0.6, 35, 60, 10)
    imaging = Imaging(blur_sigma_px=1.0, noise_sigma=8.0)
    t, sigma, sigma_unfloored = [], [], []
    # Edge-refined corners: their noise is what the 0.1 px floor is set at. (The whole-pattern fit that
    # the detector applies to these wide edges scatters 3-5x less; the floored sigma is then conservative.)
    detector = MarkerDetector(DICT)
    detector.deblur = False
    for seed in range(20):
        image = _render_body(BOARD, T, seed=100 + seed, imaging=imaging)
        pose = solve_body_pose(detector(image, CAMERA), BOARD, CAMERA)
        assert isinstance(pose, BodyPose) and len(pose.inlier_ids) == 12
        assert np.all(np.linalg.eigvalsh(pose.covariance) > 0)
        t.append(pose.T_cam_body.translation)
        sigma.append(pose.translation_sigma_m)
        # The same Gauss-Newton covariance without the 0.1 px floor: sigma^2 from the residuals alone.
        n = 2 * pose.n_points
        raw = pose.reprojection_error_px * np.sqrt(n / (n - 6))
        sigma_unfloored.append(pose.translation_sigma_m * raw / pose.sigma_px)
    empirical = np.std(t, axis=0, ddof=1)
    for predicted in (np.mean(sigma, axis=0), np.mean(sigma_unfloored, axis=0)):
        ratio = predicted / empirical
        assert np.all((ratio > 1 / 3) & (ratio < 3)), (predicted, empirical)


def test_covariance_is_not_zero_on_perfect_data():
    T = _board_view(0.5, 30, 40, 10)
    pose = solve_body_pose(_exact_detections(BOARD, T, CAMERA), BOARD, CAMERA)
    assert pose.sigma_px == pytest.approx(0.1)
    assert np.all(np.linalg.eigvalsh(pose.covariance) > 0)
    assert np.all(pose.translation_sigma_m < 1e-3) and np.all(pose.rotation_sigma_rad < 1e-2)


# ----- ChArUco ---------------------------------------------------------------------------------------------
def _charuco_target(board, px_per_square=96):
    cols, rows = board.getChessboardSize()
    sq = board.getSquareLength()
    image = board.generateImage((cols * px_per_square, rows * px_per_square), marginSize=0, borderBits=1)
    m = px_per_square // 2  # half a square of white paper around the board
    tex = cv2.copyMakeBorder(image, m, m, m, m, cv2.BORDER_CONSTANT, value=255)
    tex = np.where(tex > 127, PAPER_LEVEL, INK_LEVEL).astype(np.uint8)
    return PlanarTarget("charuco", tex, (cols + 1) * sq, (rows + 1) * sq)


def test_charuco_pose_from_a_rendered_board():
    board = cv2.aruco.CharucoBoard((5, 4), 0.04, 0.03, get_dictionary(DICT))  # 96 px squares: 9 px per cell
    w, h = 5 * 0.04, 4 * 0.04
    T_target_board = Transform.from_rt(FLIP_X, [-w / 2, h / 2, 0.0])  # target frame: centre, y up, z out
    T = _board_view(0.6, 30, 57, 0, size=(w, h))
    T_cam_target = Transform(T.matrix) @ T_target_board.inverse()
    bg = cluttered_background(CAMERA.size, 0)
    image = _renderer(CAMERA).render(
        [Placement(_charuco_target(board), T_cam_target)], bg, Imaging(blur_sigma_px=0.8, noise_sigma=3.0),
        np.random.default_rng(0),
    ).image
    pose = solve_charuco_pose(image, board, CAMERA, name=BOARD.name)
    assert pose is not None and pose.n_points == 12
    assert sorted(pose.marker_ids_used) == list(range(10))
    dt, da = T.distance_to(pose.T_cam_body)
    assert dt < 5e-4 and np.degrees(da) < 0.2
    assert pose.reprojection_error_px < 0.2 and not pose.ambiguous
    assert solve_charuco_pose(np.full((480, 640), 128, np.uint8), board, CAMERA) is None


# ----- body files ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("rotation", ["rpy_deg", "quat_xyzw"])
@pytest.mark.parametrize("body", [CUBE, BOARD], ids=["cube", "board"])
def test_body_file_round_trip(tmp_path, body, rotation):
    path = save_body(body, tmp_path / "body.yaml", rotation=rotation)
    text = path.read_text()
    assert "format_version: 1" in text and rotation in text
    loaded = load_body(path)
    assert (loaded.name, loaded.dictionary, loaded.ids.tolist()) == (body.name, body.dictionary, body.ids.tolist())
    for mid in body.ids:
        assert loaded.marker_length_m(mid) == body.marker_length_m(mid)
        np.testing.assert_allclose(loaded.T_body_marker(mid).matrix, body.T_body_marker(mid).matrix, atol=1e-12)
    if rotation == "rpy_deg":  # tidy angles: saving what was loaded writes the same file
        assert save_body(loaded, tmp_path / "again.yaml", rotation=rotation).read_text() == text


def test_body_file_is_readable():
    with tempfile.TemporaryDirectory() as d:
        text = save_body(CUBE, Path(d) / "cube.yaml").read_text()
    assert "rpy_deg: [0.0, 90.0, 0.0]" in text  # gimbal lock handled, numbers tidy
    assert "xyz_m: [0.03, 0.0, 0.0]" in text


@settings(max_examples=30, deadline=None)
@given(
    st.lists(st.floats(-179.0, 179.0), min_size=3, max_size=3),
    st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3),
    st.floats(0.001, 0.5),
    st.sampled_from(["rpy_deg", "quat_xyzw"]),
)
def test_body_file_round_trip_property(rpy_deg, xyz, length, rotation):
    T = Transform.from_rpy(*np.radians(rpy_deg), translation=xyz)
    body = MarkerBody("prop", "apriltag_36h11", {7: (T, length)})
    with tempfile.TemporaryDirectory() as d:
        loaded = load_body(save_body(body, Path(d) / "b.yaml", rotation=rotation))
    assert loaded.marker_length_m(7) == pytest.approx(length, rel=1e-12)
    np.testing.assert_allclose(loaded.T_body_marker(7).matrix, T.matrix, atol=1e-9)


def test_default_marker_length_and_yaml12_floats_are_accepted(tmp_path):
    p = tmp_path / "b.yaml"
    p.write_text(
        "format_version: 1\nname: b\ndictionary: DICT_4X4_50\nmarker_length_m: 4e-2\n"
        "markers:\n  - {id: 2, xyz_m: [0, 0, 0], rpy_deg: [0, 0, 0]}\n"
        "  - {id: 3, length_m: 0.02, xyz_m: [0.1, 0, 0], quat_xyzw: [0, 0, 0, 2]}\n"
    )
    body = load_body(p)
    assert body.dictionary == "4x4_50"
    assert body.marker_length_m(2) == 0.04 and body.marker_length_m(3) == 0.02
    np.testing.assert_array_equal(body.T_body_marker(3).rotation, np.eye(3))


_GOOD_MARKER = "{id: 0, length_m: 0.04, xyz_m: [0, 0, 0], rpy_deg: [0, 0, 0]}"
_HEAD = "format_version: 1\nunits: {length: m, angles: deg}\nname: b\ndictionary: 6x6_250\n"


@pytest.mark.parametrize(
    "text,field",
    [
        (_HEAD + f"markers:\n  - {_GOOD_MARKER}\n  - {_GOOD_MARKER}\n", "markers[1].id"),
        (_HEAD + "markers:\n  - {id: 0, xyz_m: [0, 0, 0], rpy_deg: [0, 0, 0]}\n", "markers[0].length_m"),
        (_HEAD + "markers:\n  - {id: 0, length_m: -0.04, xyz_m: [0, 0, 0], rpy_deg: [0, 0, 0]}\n", "markers[0].length_m"),
        (_HEAD + "markers:\n  - {id: 0, length_m: 0.04, xyz_m: [0, 0, 0], rpy_deg: [0, 0]}\n", "markers[0].rpy_deg"),
        (_HEAD + "markers:\n  - {id: 0, length_m: 0.04, xyz_m: [0, 0, 0], quat_xyzw: [0, 0, 0, 0]}\n", "markers[0].quat_xyzw"),
        (_HEAD + "markers:\n  - {id: 0, length_m: 0.04, xyz_m: [0, 0, 0], quat_xyzw: [0, 0, .nan, 1]}\n", "markers[0].quat_xyzw[2]"),
        (_HEAD + "markers:\n  - {id: 0, length_m: 0.04, xyz_m: [0, 0, 0], rpy_deg: [0, 0, 0], quat_xyzw: [0, 0, 0, 1]}\n", "markers[0].quat_xyzw"),
        (_HEAD + "markers:\n  - {id: 0, length_m: 0.04, xyz_m: [0, 0, 0]}\n", "markers[0].rpy_deg"),
        (_HEAD + "markers:\n  - {id: 0, length_m: 0.04, rpy_deg: [0, 0, 0]}\n", "markers[0].xyz_m"),
        (_HEAD + "markers:\n  - {id: 0, length_m: 0.04, xyz_m: [a, 0, 0], rpy_deg: [0, 0, 0]}\n", "markers[0].xyz_m[0]"),
        (_HEAD + "markers:\n  - {id: 250, length_m: 0.04, xyz_m: [0, 0, 0], rpy_deg: [0, 0, 0]}\n", "markers[0].id"),
        (_HEAD + "markers:\n  - {id: true, length_m: 0.04, xyz_m: [0, 0, 0], rpy_deg: [0, 0, 0]}\n", "markers[0].id"),
        (_HEAD + "markers:\n  - {length_m: 0.04, xyz_m: [0, 0, 0], rpy_deg: [0, 0, 0]}\n", "markers[0].id"),
        (_HEAD + "markers:\n  - {id: 0, size: 0.04, xyz_m: [0, 0, 0], rpy_deg: [0, 0, 0]}\n", "markers[0].size"),
        (_HEAD + "markers:\n  - 5\n", "markers[0]"),
        (_HEAD + "markers: []\n", "markers"),
        (_HEAD.replace("6x6_250", "9x9_1") + f"markers:\n  - {_GOOD_MARKER}\n", "dictionary"),
        (_HEAD.replace("format_version: 1", "format_version: 2") + f"markers:\n  - {_GOOD_MARKER}\n", "format_version"),
        (_HEAD.replace("format_version: 1\n", "") + f"markers:\n  - {_GOOD_MARKER}\n", "format_version"),
        (_HEAD.replace("length: m", "length: mm") + f"markers:\n  - {_GOOD_MARKER}\n", "units.length"),
        (_HEAD.replace("name: b\n", "") + f"markers:\n  - {_GOOD_MARKER}\n", "name"),
        (_HEAD + f"dictonary: 4x4_50\nmarkers:\n  - {_GOOD_MARKER}\n", "dictonary"),
        ("markers: [1, 2\n", None),
        ("- 1\n- 2\n", None),
    ],
    ids=["duplicate-id", "missing-length", "negative-length", "rpy-2-angles", "zero-quaternion", "nan-quaternion",
         "two-rotations", "no-rotation", "no-position", "non-numeric-xyz", "id-beyond-dictionary", "bool-id",
         "missing-id", "unknown-marker-field", "marker-not-mapping", "no-markers", "unknown-dictionary",
         "version-too-new", "version-missing", "wrong-units", "missing-name", "unknown-top-field", "bad-yaml",
         "not-a-mapping"],
)
def test_malformed_body_files_name_the_field(tmp_path, text, field):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(FileFormatError) as info:
        load_body(p)
    assert info.value.field == field
    assert str(p) in str(info.value)


def test_missing_body_file_is_an_input_error(tmp_path):
    with pytest.raises(InputError, match="not found"):
        load_body(tmp_path / "nope.yaml")
