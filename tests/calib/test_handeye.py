"""Hand-eye calibration on synthetic ground truth (fixed seeds): every method, both setups, noise, refinement,
motion diagnostics, outlier flags, pose files and the end-to-end runner."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from robosight.calib.handeye import (
    METHODS,
    TargetObservations,
    load_hand_eye,
    load_robot_poses,
    run_hand_eye,
    save_hand_eye,
    solve_hand_eye,
)
from robosight.camera import CameraModel
from robosight.errors import FileFormatError, InputError
from robosight.geometry import Transform

CAMERA = CameraModel.from_intrinsics(600.0, 600.0, 319.5, 239.5, 640, 480)
# 7 x 5 grid, 3 cm spacing, in the target frame (OpenCV board convention: z into the board).
GRID = np.array([[c * 0.03, r * 0.03, 0.0] for r in range(5) for c in range(7)])

T_GRIPPER_CAM = Transform.from_rpy(0.3, -0.2, 1.2, [0.05, -0.03, 0.10], "gripper", "cam")
T_BASE_TARGET = Transform.from_rpy(np.pi, 0.1, 0.4, [0.60, 0.10, 0.02], "base", "target")
T_BASE_CAM = Transform.from_rpy(-2.2, 0.3, 0.8, [1.10, -0.40, 0.80], "base", "cam")
T_GRIPPER_TARGET = Transform.from_rpy(0.2, 0.1, -0.5, [0.02, 0.04, 0.12], "gripper", "target")


def views(n: int, seed: int, points: np.ndarray = GRID) -> list[Transform]:
    """``n`` target poses T_cam_target, board fully in view 0.35-0.55 m away, tilted 15-40 deg about
    varied axes and spun up to +-60 deg about the optical axis (relative rotations ~20-60 deg)."""
    rng = np.random.default_rng(seed)
    out: list[Transform] = []
    while len(out) < n:
        axis = np.r_[rng.normal(size=2), 0.0]
        tilt = Rotation.from_rotvec(axis / np.linalg.norm(axis) * np.radians(rng.uniform(15, 40)))
        spin = Rotation.from_rotvec([0, 0, np.radians(rng.uniform(-60, 60))])
        R = (tilt * spin).as_matrix()
        centre = np.array([rng.uniform(-0.05, 0.05), rng.uniform(-0.04, 0.04), rng.uniform(0.35, 0.55)])
        t = centre - R @ points.mean(axis=0)
        pc = points @ R.T + t
        uv = CAMERA.project(pc)
        if np.all(uv > 10) and np.all(uv[:, 0] < 630) and np.all(uv[:, 1] < 470):
            out.append(Transform.from_rt(R, t, "cam", "target"))
    return out


def scene(
    setup: str, n: int = 15, seed: int = 0, points: np.ndarray = GRID
) -> tuple[list[Transform], list[Transform], Transform, Transform]:
    """(T_base_gripper, T_cam_target, true X, true Y) consistent with the setup's loop."""
    cams = views(n, seed, points)
    if setup == "eye_in_hand":
        X, Y = T_GRIPPER_CAM, T_BASE_TARGET
        robot = [Y @ T.inverse() @ X.inverse() for T in cams]  # T_base_gripper
    else:
        X, Y = T_BASE_CAM, T_GRIPPER_TARGET
        robot = [X @ T @ Y.inverse() for T in cams]  # T_base_gripper = T_base_cam T_cam_target T_target_gripper
    robot = [Transform(T.matrix, "base", "gripper") for T in robot]
    return robot, cams, X, Y


def noisy_observations(cams: list[Transform], sigma_px: float, seed: int) -> tuple[list[Transform], TargetObservations]:
    rng = np.random.default_rng(seed)
    poses, imgs = [], []
    for T in cams:
        uv = CAMERA.project(T.apply(GRID)) + rng.normal(scale=sigma_px, size=(len(GRID), 2))
        ok, rvec, tvec = cv2.solvePnP(GRID, uv, CAMERA.K, np.zeros(4), flags=cv2.SOLVEPNP_ITERATIVE)
        assert ok
        poses.append(Transform.from_rvec_tvec(rvec, tvec, "cam", "target"))
        imgs.append(uv)
    return poses, TargetObservations(CAMERA, tuple(GRID for _ in cams), tuple(imgs))


def errors(T: Transform, truth: Transform) -> tuple[float, float]:
    dt, dr = T.distance_to(truth)
    return dt, dr


# ----- noise-free: every method recovers X exactly ------------------------------------------------
@pytest.mark.parametrize("setup", ["eye_in_hand", "eye_to_hand"])
def test_every_method_recovers_the_exact_transform_from_noise_free_poses(setup):
    robot, cams, X, Y = scene(setup)
    result = solve_hand_eye(robot, cams, setup=setup, method="all")
    assert set(result.methods) == set(METHODS)
    for name, m in result.methods.items():
        dt, dr = errors(m.X, X)
        assert dt < 1e-6 and dr < 1e-6, (name, dt, dr)
        dt, dr = errors(m.Y, Y)
        assert dt < 1e-6 and dr < 1e-6, (name, dt, dr)
        assert m.translation_residual_mm.max() < 1e-3
    assert result.inconsistent_poses == ()
    assert result.warnings == ()
    x_frames = ("gripper", "cam") if setup == "eye_in_hand" else ("base", "cam")
    assert (result.transform.to_frame, result.transform.from_frame) == x_frames
    assert "tsai" in result.table() and "daniilidis" in result.table()


def test_result_names_the_setups_transforms_and_refuses_the_other_setups():
    robot, cams, _X, _Y = scene("eye_in_hand")
    r = solve_hand_eye(robot, cams, method="park")
    assert r.method == "park" and list(r.methods) == ["park"]
    assert r.T_gripper_cam is r.transform and r.T_base_target is r.target_transform
    with pytest.raises(InputError, match="eye_to_hand"):
        _ = r.T_base_cam


# ----- noisy corners: millimetre / sub-0.1-degree accuracy -----------------------------------------
@pytest.mark.parametrize("setup", ["eye_in_hand", "eye_to_hand"])
def test_noisy_corners_give_submillimetre_and_subtenth_degree_accuracy_after_refinement(setup):
    robot, cams, X, _Y = scene(setup, n=15, seed=1)
    poses, obs = noisy_observations(cams, 0.2, seed=2)
    result = solve_hand_eye(robot, poses, setup=setup, method="all", refine=obs)
    report = []
    for name, m in result.methods.items():
        dt, dr = errors(m.X, X)
        report.append(f"{name}: {dt * 1e3:.3f} mm {np.degrees(dr):.4f} deg reproj {m.reprojection_rms_px:.3f} px")
        # Andreff and Li (linear, rotation and translation solved together) come out ~3 mm here; the others
        # and the refinement well under 1 mm. The bound per method is loose, the best answer's is tight.
        # Across seeds the closed forms land at 0.3-1.1 mm and 0.02-0.12 deg (biased by the single-view PnP
        # poses); the joint refinement at <= 0.15 mm and <= 0.03 deg (see the seed sweep below).
        assert dt <= 5e-3 and np.degrees(dr) <= 0.15, report[-1]
    print(f"\n[{setup}]\n" + "\n".join(report))
    best = min((m for k, m in result.methods.items() if k != "refined"), key=lambda m: m.reprojection_rms_px)
    dt, dr = errors(best.X, X)
    assert dt <= 1e-3 and np.degrees(dr) <= 0.1, ("best closed form", best.method, dt, dr)
    assert result.refined
    assert result.reprojection_rms_after_px <= result.reprojection_rms_before_px
    # 0.2 px per coordinate -> ~0.28 px per point, a little less after fitting.
    assert result.reprojection_rms_after_px < 0.35
    dt, dr = errors(result.transform, X)
    assert dt <= 1e-3 and np.degrees(dr) <= 0.1
    assert result.inconsistent_poses == ()


@pytest.mark.parametrize("seed", range(4))
def test_refinement_beats_a_tenth_of_a_millimetre_scale_across_seeds(seed):
    setup = ("eye_in_hand", "eye_to_hand")[seed % 2]
    robot, cams, X, _ = scene(setup, n=15, seed=20 + seed)
    poses, obs = noisy_observations(cams, 0.2, seed=40 + seed)
    result = solve_hand_eye(robot, poses, setup=setup, method="all", refine=obs)
    dt, dr = errors(result.transform, X)
    assert result.refined and dt <= 0.5e-3 and np.degrees(dr) <= 0.05, (dt, np.degrees(dr))


# ----- diagnostics --------------------------------------------------------------------------------
def test_rotations_about_one_axis_warn_of_degenerate_motion():
    rng = np.random.default_rng(3)
    X = T_GRIPPER_CAM
    robot = [
        Transform.from_rpy(0.0, 0.0, np.radians(a), [0.5 + rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), 0.4], "base", "gripper")
        for a in np.linspace(-60, 60, 10)
    ]
    cams = [(X.inverse() @ T.inverse() @ T_BASE_TARGET) for T in robot]
    cams = [Transform(T.matrix, "cam", "target") for T in cams]
    result = solve_hand_eye(robot, cams, method="tsai")
    assert any("degenerate motion" in w for w in result.warnings), result.warnings
    assert result.axis_spread_deg < 1.0


def test_tiny_rotations_warn():
    robot, cams, X, Y = scene("eye_in_hand", n=10)
    base = robot[0]
    rng = np.random.default_rng(4)
    robot = [base @ Transform.from_rt(Rotation.from_rotvec(rng.normal(size=3) * 0.01).as_matrix(), rng.normal(size=3) * 0.05) for _ in range(10)]
    robot = [Transform(T.matrix, "base", "gripper") for T in robot]
    cams = [Transform((X.inverse() @ T.inverse() @ Y).matrix, "cam", "target") for T in robot]
    result = solve_hand_eye(robot, cams, method="all")
    assert any("small rotations" in w for w in result.warnings), result.warnings
    # OpenCV's Tsai returns the identity here (after logging an error); that must not pass as an answer.
    assert "tsai" not in result.methods
    assert any("tsai" in w and "identity" in w for w in result.warnings)
    with pytest.raises(InputError, match="every hand-eye method failed"):
        solve_hand_eye(robot, cams, method="tsai")


def test_fewer_than_three_poses_is_an_error_and_fewer_than_eight_a_warning():
    robot, cams, _, _ = scene("eye_in_hand", n=5)
    with pytest.raises(InputError, match="at least 3"):
        solve_hand_eye(robot[:2], cams[:2])
    result = solve_hand_eye(robot, cams, method="tsai")
    assert any("only 5 poses" in w for w in result.warnings)


def test_a_robot_pose_off_by_5_cm_is_flagged_inconsistent():
    robot, cams, _, _ = scene("eye_in_hand", n=15, seed=5)
    poses, _ = noisy_observations(cams, 0.2, seed=6)
    bad = 7
    m = robot[bad].matrix.copy()
    m[:3, 3] += [0.05, 0.0, 0.0]
    robot[bad] = Transform(m, "base", "gripper")
    result = solve_hand_eye(robot, poses, method="all")
    assert result.inconsistent_poses == (bad,)
    assert any(f"pose {bad} is inconsistent" in w for w in result.warnings)


def test_mismatched_counts_and_bad_arguments_are_errors():
    robot, cams, _, _ = scene("eye_in_hand", n=6)
    with pytest.raises(InputError, match="6 robot poses but 5 target poses"):
        solve_hand_eye(robot, cams[:5])
    with pytest.raises(InputError, match="unknown hand-eye method"):
        solve_hand_eye(robot, cams, method="magic")
    with pytest.raises(InputError, match="unknown setup"):
        solve_hand_eye(robot, cams, setup="eye_on_hand")
    with pytest.raises(InputError, match="looks inverted"):
        solve_hand_eye([T.inverse() for T in robot], cams)


# ----- robot pose files ---------------------------------------------------------------------------
def _write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_csv_pose_files_round_trip_in_every_rotation_format(tmp_path):
    robot, _, _, _ = scene("eye_in_hand", n=4)
    rows = {"quat": [], "rotvec": [], "rpy": []}
    for k, T in enumerate(robot):
        xyz_mm = T.translation * 1000
        q = T.as_quaternion()
        rv = Rotation.from_matrix(T.rotation).as_rotvec()
        rpy = np.degrees(T.as_rpy())
        rows["quat"].append(f"img_{k:03d}.png," + ",".join(repr(float(v)) for v in (*xyz_mm, *q)))
        rows["rotvec"].append(",".join(repr(float(v)) for v in (*xyz_mm, *rv)))
        rows["rpy"].append(",".join(repr(float(v)) for v in (*xyz_mm, *rpy)))
    files = {
        "quat": ("name,x,y,z,qx,qy,qz,qw", None),
        "rotvec": ("x,y,z,rx,ry,rz", "rotvec"),
        "rpy": ("x,y,z,roll,pitch,yaw", "rpy_deg"),
    }
    for kind, (header, rot) in files.items():
        p = _write(tmp_path, f"{kind}.csv", header + "\n" + "\n".join(rows[kind]) + "\n")
        loaded = load_robot_poses(p, unit="mm", rotation=rot)
        assert len(loaded) == 4
        for a, b in zip(loaded, robot):
            dt, dr = a.distance_to(b)
            assert dt < 1e-12 and dr < 1e-9, kind
            assert (a.to_frame, a.from_frame) == ("base", "gripper")
    assert load_robot_poses(tmp_path / "quat.csv", unit="mm").names[2] == "img_002.png"


def test_yaml_pose_file_round_trips_with_units(tmp_path):
    robot, _, _, _ = scene("eye_in_hand", n=3)
    lines = ["units: {length: mm, angles: deg}", "poses:"]
    kinds = ["quat_xyzw", "rpy", "rotvec"]
    for k, T in enumerate(robot):
        xyz = [float(v) for v in T.translation * 1000]
        if kinds[k] == "quat_xyzw":
            rot = [float(v) for v in T.as_quaternion()]
        elif kinds[k] == "rpy":
            rot = [float(v) for v in np.degrees(T.as_rpy())]
        else:
            rot = [float(v) for v in np.degrees(Rotation.from_matrix(T.rotation).as_rotvec())]
        lines.append(f"  - {{name: img_{k}.png, xyz: {xyz}, {kinds[k]}: {rot}}}")
    p = _write(tmp_path, "poses.yaml", "\n".join(lines) + "\n")
    loaded = load_robot_poses(p)
    for a, b in zip(loaded, robot):
        dt, dr = a.distance_to(b)
        assert dt < 1e-12 and dr < 1e-9
    assert loaded.names == ("img_0.png", "img_1.png", "img_2.png")


def test_slightly_unnormalised_quaternions_are_normalised(tmp_path):
    p = _write(tmp_path, "q.csv", "x,y,z,qx,qy,qz,qw\n0,0,0,0,0,0,1.004\n0.1,0,0,0,0.7071,0,0.7071\n")
    poses = load_robot_poses(p)
    assert np.allclose(poses[0].rotation, np.eye(3))


@pytest.mark.parametrize(
    ("name", "text", "kwargs", "field", "match"),
    [
        ("short.csv", "x,y,z,qx,qy,qz,qw\n0,0,0,0,0,0,1\n0,0,0,0,0,1\n", {}, "row 2", "6 values"),
        ("nan.csv", "x,y,z,qx,qy,qz,qw\n0,0,abc,0,0,0,1\n", {}, "row 1", "column 'z' is not a number"),
        ("inf.csv", "x,y,z,qx,qy,qz,qw\n0,0,inf,0,0,0,1\n", {}, "row 1", "finite"),
        ("quat.csv", "x,y,z,qx,qy,qz,qw\n0,0,0,0,0,0,1\n0,0,0,0.5,0,0,2\n", {}, "row 2", "norm"),
        ("norot.csv", "x,y,z,a,b,c\n0,0,0,0,0,0\n", {}, "header", "no rotation columns"),
        ("noz.csv", "x,y,qx,qy,qz,qw\n0,0,0,0,0,1\n", {}, "header", "missing column 'z'"),
        ("rpy.csv", "x,y,z,roll,pitch,yaw\n0,0,0,0,0,0\n", {}, "header", "rpy_deg"),
        ("empty.csv", "x,y,z,qx,qy,qz,qw\n", {}, None, "no poses"),
        ("unit.yaml", "units: {length: inch}\nposes:\n  - {xyz: [0, 0, 0], rpy: [0, 0, 0]}\n", {}, "units.length", "must be 'm' or 'mm', got 'inch'"),
        ("two.yaml", "poses:\n  - {xyz: [0, 0, 0], rpy: [0, 0, 0], rotvec: [0, 0, 0]}\n", {}, "row 1.rpy", "together with 'rotvec'; keep only one"),
        ("xyz.yaml", "poses:\n  - {xyz: [0, 0], rpy: [0, 0, 0]}\n", {}, "row 1.xyz", "3 numbers"),
        ("yquat.yaml", "poses:\n  - {xyz: [0, 0, 0], rpy: [0, 0, 0]}\n  - {xyz: [0, 0, 0], quat_xyzw: [0, 0, 0, 0.5]}\n", {}, "row 2", "norm"),
        ("bad.yaml", "poses: [\n", {}, None, "not valid YAML"),
    ],
)
def test_malformed_pose_files_name_the_row_and_the_problem(tmp_path, name, text, kwargs, field, match):
    p = _write(tmp_path, name, text)
    with pytest.raises(FileFormatError, match=match) as info:
        load_robot_poses(p, **kwargs)
    assert info.value.field == field


def test_bad_pose_file_arguments_are_input_errors(tmp_path):
    p = _write(tmp_path, "ok.csv", "x,y,z,qx,qy,qz,qw\n0,0,0,0,0,0,1\n")
    with pytest.raises(InputError, match="unknown length unit"):
        load_robot_poses(p, unit="inch")
    with pytest.raises(InputError, match="not found"):
        load_robot_poses(tmp_path / "missing.csv")
    with pytest.raises(FileFormatError, match="needs columns rx,ry,rz"):
        load_robot_poses(p, rotation="rotvec")


# ----- result files and the runner ----------------------------------------------------------------
def test_hand_eye_result_file_round_trips(tmp_path):
    robot, cams, _, _ = scene("eye_to_hand", n=8)
    result = solve_hand_eye(robot, cams, setup="eye_to_hand", method="all")
    path = save_hand_eye(result, tmp_path / "he.yaml")
    text = path.read_text()
    assert "format_version: 1" in text and "T_base_cam" in text
    back = load_hand_eye(path)
    assert back.setup == "eye_to_hand" and back.method == result.method
    dt, dr = back.T_base_cam.distance_to(result.T_base_cam)
    assert dt < 1e-12 and dr < 1e-12
    assert back.T_base_cam.to_frame == "base"
    np.testing.assert_allclose(back.translation_residual_mm, result.translation_residual_mm)
    assert set(back.methods) == set(result.methods)


def test_runner_with_target_poses_writes_the_result_and_checks_counts(tmp_path):
    robot, cams, X, _ = scene("eye_in_hand", n=9)
    lines = ["x,y,z,qx,qy,qz,qw"] + [
        ",".join(repr(float(v)) for v in (*T.translation, *T.as_quaternion())) for T in robot
    ]
    p = _write(tmp_path, "robot.csv", "\n".join(lines) + "\n")
    result = run_hand_eye(p, target_poses=cams, method="daniilidis", out_path=tmp_path / "out.yaml")
    assert result.skipped == ()
    dt, dr = result.T_gripper_cam.distance_to(X)
    assert dt < 1e-6 and dr < 1e-6
    assert (tmp_path / "out.yaml").is_file()
    with pytest.raises(InputError, match="9 robot poses but 8 target poses"):
        run_hand_eye(p, target_poses=cams[:8])
    with pytest.raises(InputError, match="9 robot poses but 8 images"):
        run_hand_eye(p, images=[np.zeros((480, 640, 3), np.uint8)] * 8, board={}, camera=CAMERA)


# ----- end to end from rendered board images -------------------------------------------------------
def _render_board(board, T_cam_target: Transform, ppm: float = 4000.0) -> np.ndarray:
    """A 640x480 BGR image of an OpenCV GridBoard at ``T_cam_target`` (board frame = OpenCV's)."""
    w_m = board.getGridSize()[0] * (board.getMarkerLength() + board.getMarkerSeparation()) - board.getMarkerSeparation()
    h_m = board.getGridSize()[1] * (board.getMarkerLength() + board.getMarkerSeparation()) - board.getMarkerSeparation()
    margin = 0.01
    size = (round((w_m + 2 * margin) * ppm), round((h_m + 2 * margin) * ppm))
    tex = board.generateImage(size, marginSize=round(margin * ppm), borderBits=1)
    # texture pixel (u, v) (centre at integer coordinates) -> board metres (x, y)
    S = np.array([[1 / ppm, 0, 0.5 / ppm - margin], [0, 1 / ppm, 0.5 / ppm - margin], [0, 0, 1]])
    R, t = T_cam_target.rotation, T_cam_target.translation
    H = CAMERA.K @ np.column_stack([R[:, 0], R[:, 1], t]) @ S
    img = cv2.warpPerspective(tex, H, (640, 480), flags=cv2.INTER_AREA, borderValue=90)
    return cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)


def test_runner_detects_the_board_in_images_pairs_them_by_name_and_skips_empty_ones(tmp_path):
    from robosight.markers import get_dictionary, grid_board_body

    board = cv2.aruco.GridBoard((5, 4), 0.04, 0.01, get_dictionary("6x6_250"))
    body = grid_board_body("6x6_250", 5, 4, 0.04, 0.01)
    corners = body.object_points().reshape(-1, 3)
    robot, cams, X, _ = scene("eye_in_hand", n=10, seed=11, points=corners)
    lines = ["image,x,y,z,qx,qy,qz,qw"]
    paths = []
    for k, (T, C) in enumerate(zip(robot, cams)):
        img = _render_board(board, C) if k != 4 else np.full((480, 640, 3), 90, np.uint8)
        path = tmp_path / f"view_{k:02d}.png"
        cv2.imwrite(str(path), img)
        paths.append(path)
        lines.append(f"{path.name}," + ",".join(repr(float(v)) for v in (*T.translation, *T.as_quaternion())))
    poses = _write(tmp_path, "robot.csv", "\n".join(lines) + "\n")
    result = run_hand_eye(
        poses, images=paths[::-1], board=body, camera=CAMERA, method="all", out_path=tmp_path / "he.yaml"
    )
    notes = result.skipped
    assert len(notes) == 1 and "pose 4" in notes[0] and "view_04.png" in notes[0]
    assert result.pose_names == tuple(f"view_{k:02d}.png" for k in range(10) if k != 4)
    assert any("board not found" in w for w in result.warnings)
    assert result.n_poses == 9 and result.refined
    dt, dr = result.T_gripper_cam.distance_to(X)
    print(f"\nfrom rendered images: {dt * 1e3:.3f} mm, {np.degrees(dr):.4f} deg, "
          f"reprojection {result.reprojection_rms_before_px:.3f} -> {result.reprojection_rms_after_px:.3f} px")
    assert dt < 2e-3 and np.degrees(dr) < 0.2
    back = load_hand_eye(tmp_path / "he.yaml")
    assert back.method == result.method and back.skipped == result.skipped and back.pose_names == result.pose_names

    with pytest.raises(InputError, match="10 robot poses but 9 images"):
        run_hand_eye(poses, images=paths[:9], board=body, camera=CAMERA)
    blank = [np.full((480, 640, 3), 90, np.uint8)] * 10
    no_names = _write(tmp_path, "plain.csv", "\n".join(["x,y,z,qx,qy,qz,qw"] + [line.split(",", 1)[1] for line in lines[1:]]) + "\n")
    with pytest.raises(InputError, match="found in only 0 of 10 images"):
        run_hand_eye(no_names, images=blank, board=body, camera=CAMERA)
    spec = {"type": "charuco", "squares": [5, 4], "square_length_m": 0.04, "marker_length_m": 0.03, "dictionary": "9x9_1"}
    with pytest.raises(InputError, match="unknown marker dictionary"):
        run_hand_eye(no_names, images=blank, board=spec, camera=CAMERA)


def test_runner_with_a_charuco_spec_solves_from_rendered_charuco_images(tmp_path):
    """The ChArUco path of run_hand_eye, end to end: board textures rendered through the camera."""
    from robosight.synth import Placement, PlanarTarget, Renderer

    spec = {"type": "charuco", "squares": [5, 4], "square_length_m": 0.04, "marker_length_m": 0.03,
            "dictionary": "6x6_250"}
    board = cv2.aruco.CharucoBoard((5, 4), 0.04, 0.03, cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_6X6_250))
    W, H = 5 * 0.04, 4 * 0.04
    tex = board.generateImage((500, 400), marginSize=0, borderBits=1)
    target = PlanarTarget("charuco", tex, W, H)
    # OpenCV's board frame (origin top-left, y down, z into the board) in the target frame (centre, y up).
    T_target_board = Transform.from_rt(np.diag([1.0, -1.0, -1.0]), [-W / 2, H / 2, 0.0])
    corners = board.getChessboardCorners().astype(np.float64)
    robot, cams, X, _ = scene("eye_in_hand", n=8, seed=5, points=corners)
    renderer = Renderer(CAMERA)
    lines = ["image,x,y,z,qx,qy,qz,qw"]
    paths = []
    for k, (T, C) in enumerate(zip(robot, cams)):
        res = renderer.render([Placement(target, C @ T_target_board.inverse())], background=90.0)
        path = tmp_path / f"c_{k:02d}.png"
        cv2.imwrite(str(path), res.image)
        paths.append(path)
        lines.append(f"{path.name}," + ",".join(repr(float(v)) for v in (*T.translation, *T.as_quaternion())))
    poses = _write(tmp_path, "robot.csv", "\n".join(lines) + "\n")
    result = run_hand_eye(poses, images=paths, board=spec, camera=CAMERA, method="all")
    assert result.n_poses == 8 and not result.skipped
    dt, dr = result.T_gripper_cam.distance_to(X)
    assert dt < 2e-3 and np.degrees(dr) < 0.2, (dt, np.degrees(dr))


def test_method_table_columns_are_separated_and_aligned_under_their_headers():
    robot, cams, _, _ = scene("eye_in_hand")
    poses, obs = noisy_observations(cams, 0.2, seed=1)
    table = solve_hand_eye(robot, poses, refine=obs).table()
    lines = table.splitlines()
    header = lines[0]
    assert [c.strip() for c in header.split("|")] == [
        "method", "rot med (deg)", "rot max (deg)", "trans med (mm)", "trans max (mm)", "reproj (px)"]
    bars = [i for i, ch in enumerate(header) if ch == "|"]
    rows = [line for line in lines[2:] if "|" in line]
    assert len(rows) == 8 and {r.split("|")[0].strip() for r in rows} >= {"tsai", "park", "refined"}
    for row in rows:  # every separator sits under the header's: columns line up
        assert [i for i, ch in enumerate(row) if ch == "|"] == bars, row
    assert set(lines[1]) <= {"-", "+"} and [i for i, ch in enumerate(lines[1]) if ch == "+"] == bars
