"""Regressions from walking the README's Calibration, Detection and Tracking sections as a newcomer:
each test pins one defect that walk found (a failed ``calibrate`` leaving empty report folders, images
without the pattern not said on the terminal, messages in the library's names and units instead of the
command's flags, ``handeye`` silently using a camera file made for another image size and not printing
its answer, ``track eval --benchmark`` errors naming ``benchmark='MOT17'``). Every test builds its own
data in tmp_path, or uses ``../shared/data`` and skips with a reason where it is absent."""

from __future__ import annotations

import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from robosight.calib import run_calibration
from robosight.calib.handeye import run_hand_eye
from robosight.camera import CameraModel, save_camera
from robosight.cli import main
from robosight.errors import InputError

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"
CHESSBOARD = SHARED / "real" / "chessboard"
needs_chessboard = pytest.mark.skipif(not CHESSBOARD.is_dir(), reason="../shared/data/real/chessboard is absent")


def one_error_line(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    """The single stderr line of a command that must exit 2 (no traceback)."""
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("robosight: error:") and "Traceback" not in err, err
    return err


def blank_images(folder: Path, n: int = 3, size: tuple[int, int] = (160, 120)) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for k in range(n):
        p = folder / f"blank_{k}.png"
        cv2.imwrite(str(p), np.full((size[1], size[0]), 128, np.uint8))
        paths.append(p)
    return paths


# ---- calibrate: a failed run leaves no folder it made ------------------------------------------------
@pytest.mark.parametrize("case", ["missing-input", "no-pattern", "one-view"])
def test_a_failed_calibrate_removes_the_report_and_out_folders_it_created(tmp_path, capsys, case):
    images = tmp_path / "images"
    blank_images(images)
    if case == "missing-input":
        inputs = [str(tmp_path / "nothere")]
    elif case == "no-pattern":
        inputs = [str(images)]
    else:  # the pattern is found, but in too few views: the solve itself fails
        board = np.full((300, 400), 255, np.uint8)
        for r in range(7):
            for c in range(10):
                if (r + c) % 2 == 0:
                    board[30 + r * 30:60 + r * 30, 50 + c * 30:80 + c * 30] = 0
        cv2.imwrite(str(images / "board.png"), board)
        inputs = [str(images / "board.png")]
    out = tmp_path / "new" / "deeper" / "cam.yaml"
    one_error_line(capsys, ["calibrate", *inputs, "--square-mm", "25", "--out", str(out)])
    assert not (tmp_path / "new").exists()  # neither cam_report/ nor the --out folders are left behind
    # A report folder that existed before the run is never removed, even when empty.
    kept = tmp_path / "kept"
    kept.mkdir()
    one_error_line(capsys, ["calibrate", *inputs, "--square-mm", "25", "--out", str(tmp_path / "c.yaml"),
                            "--report", str(kept)])
    assert kept.is_dir() and not (tmp_path / "c.yaml").exists()


def test_run_calibration_removes_only_the_empty_folders_it_made(tmp_path):
    views = [(p.name, cv2.imread(str(p))) for p in blank_images(tmp_path / "in")]
    with pytest.raises(InputError, match=r"pattern not found in any of 3 images: check cols and rows \(the inner"):
        run_calibration(views, out_path=tmp_path / "a" / "cam.yaml", report_dir=tmp_path / "a" / "b" / "report")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in"]


# ---- calibrate: what the terminal says -----------------------------------------------------------------
@needs_chessboard
def test_calibrate_names_the_images_without_the_pattern_and_keeps_the_readme_figures(tmp_path, capsys):
    images = tmp_path / "images"
    shutil.copytree(CHESSBOARD, images)
    cv2.imwrite(str(images / "zz_blank.png"), np.full((480, 640), 128, np.uint8))
    out = tmp_path / "cam.yaml"
    assert main(["calibrate", str(images), "--cols", "9", "--rows", "6", "--square-mm", "25", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    # The README's figures on the 13 real views, unchanged by the extra image without a board.
    assert "RMS 0.409 px over 13 of 13 views found; fx 536.07 fy 536.02 cx 342.37 cy 235.54 px" in printed
    assert "pattern found in 13 of 14 images; not in zz_blank.png" in printed
    report = (tmp_path / "cam_report" / "report.md").read_text()
    assert "no pattern in zz_blank.png" in report


@needs_chessboard
def test_run_calibration_reports_images_read_and_those_without_the_pattern(tmp_path):
    views = [(p.name, cv2.imread(str(p))) for p in sorted(CHESSBOARD.glob("*.jpg"))]
    views.append(("blank.png", np.full((480, 640, 3), 128, np.uint8)))
    result = run_calibration(views, cols=9, rows=6, square_m=0.025)
    assert result.n_images == 14 and result.no_pattern == ("blank.png",)
    assert result.n_views_found == 13 and round(result.rms_px, 3) == 0.409


CHARUCO = ["--pattern", "charuco", "--squares-x", "5", "--squares-y", "7"]


def calibrate_blank(tmp_path, capsys, *flags: str) -> str:
    """The one error line of ``calibrate`` on blank images (no pattern anywhere) with ``flags``."""
    blank_images(tmp_path / "in")
    return one_error_line(capsys, ["calibrate", str(tmp_path / "in"), *flags, "--out", str(tmp_path / "c.yaml")])


def test_charuco_board_not_found_names_the_calibrate_flags(tmp_path, capsys):
    err = calibrate_blank(tmp_path, capsys, *CHARUCO, "--square-mm", "40", "--marker-mm", "20")
    assert "check --squares-x and --squares-y (the squares across and down), --dict and --marker-mm" in err
    err = calibrate_blank(tmp_path, capsys, "--square-mm", "25")
    assert "check --cols and --rows (the inner corners across and down)" in err


def test_charuco_marker_not_smaller_than_square_is_said_in_flags_and_millimetres(tmp_path, capsys):
    err = calibrate_blank(tmp_path, capsys, *CHARUCO, "--square-mm", "20", "--marker-mm", "40")
    assert "--marker-mm (40 mm) must be smaller than --square-mm (20 mm)" in err
    assert not (tmp_path / "c.yaml").exists() and not (tmp_path / "c_report").exists()


def test_calibrate_help_names_the_default_report_folder(capsys):
    from typer.testing import CliRunner

    from robosight.cli.app import app

    result = CliRunner().invoke(app, ["calibrate", "--help"], env={"COLUMNS": "200"})
    assert result.exit_code == 0 and "OUT_report beside --out" in result.output


# ---- handeye: camera size and the printed answer --------------------------------------------------------
def _grid_board_views(tmp_path: Path) -> tuple[Path, Path, Path, CameraModel]:
    """Rendered views of a 5x4 GridBoard at known poses, the robot poses of an eye-in-hand loop (CSV with
    image names), the board's body file; returns (images, poses.csv, board.yaml, camera)."""
    from scipy.spatial.transform import Rotation

    from robosight.geometry import Transform
    from robosight.markers import get_dictionary, grid_board_body, save_body

    camera = CameraModel.from_intrinsics(600.0, 600.0, 319.5, 239.5, 640, 480)
    board = cv2.aruco.GridBoard((5, 4), 0.04, 0.01, get_dictionary("6x6_250"))
    body = grid_board_body("6x6_250", 5, 4, 0.04, 0.01)
    points = body.object_points().reshape(-1, 3)
    X = Transform.from_rpy(0.3, -0.2, 1.2, [0.05, -0.03, 0.10], "gripper", "cam")  # the truth
    Y = Transform.from_rpy(np.pi, 0.1, 0.4, [0.60, 0.10, 0.02], "base", "target")
    rng = np.random.default_rng(11)
    images = tmp_path / "imgs"
    images.mkdir()
    lines = ["image,x,y,z,qx,qy,qz,qw"]
    ppm, margin = 4000.0, 0.01
    w_m, h_m = 5 * 0.05 - 0.01, 4 * 0.05 - 0.01
    tex = board.generateImage((round((w_m + 2 * margin) * ppm), round((h_m + 2 * margin) * ppm)),
                              marginSize=round(margin * ppm), borderBits=1)
    S = np.array([[1 / ppm, 0, 0.5 / ppm - margin], [0, 1 / ppm, 0.5 / ppm - margin], [0, 0, 1]])
    k = 0
    while k < 10:
        axis = np.r_[rng.normal(size=2), 0.0]
        R = (Rotation.from_rotvec(axis / np.linalg.norm(axis) * np.radians(rng.uniform(15, 40)))
             * Rotation.from_rotvec([0, 0, np.radians(rng.uniform(-60, 60))])).as_matrix()
        t = np.array([rng.uniform(-0.05, 0.05), rng.uniform(-0.04, 0.04), rng.uniform(0.35, 0.55)]) - R @ points.mean(0)
        uv = camera.project(points @ R.T + t)
        if not (np.all(uv > 10) and np.all(uv[:, 0] < 630) and np.all(uv[:, 1] < 470)):
            continue
        C = Transform.from_rt(R, t, "cam", "target")
        H = camera.K @ np.column_stack([R[:, 0], R[:, 1], t]) @ S
        img = cv2.warpPerspective(tex, H, (640, 480), flags=cv2.INTER_AREA, borderValue=90)
        cv2.imwrite(str(images / f"view_{k:02d}.png"), cv2.cvtColor(img, cv2.COLOR_GRAY2BGR))
        T = Transform((Y @ C.inverse() @ X.inverse()).matrix, "base", "gripper")
        lines.append(f"view_{k:02d}.png," + ",".join(repr(float(v)) for v in (*T.translation, *T.as_quaternion())))
        k += 1
    poses = tmp_path / "poses.csv"
    poses.write_text("\n".join(lines) + "\n")
    save_body(body, tmp_path / "board.yaml")
    return images, poses, tmp_path / "board.yaml", camera


def test_handeye_refuses_a_camera_file_made_for_another_image_size(tmp_path, capsys):
    images, poses, board, camera = _grid_board_views(tmp_path)
    wrong = CameraModel.from_intrinsics(600.0, 600.0, 639.5, 359.5, 1280, 720)
    save_camera(wrong, tmp_path / "cam_720p.yaml")
    out = tmp_path / "he.yaml"
    err = one_error_line(capsys, ["handeye", "--robot", str(poses), "--images", str(images), "--board", str(board),
                                  "--camera", str(tmp_path / "cam_720p.yaml"), "--out", str(out)])
    assert "is for 1280x720 images but" in err and "is 640x480" in err and not out.exists()
    with pytest.raises(InputError, match="the camera is for 1280x720 images but image 0 is 640x480"):
        run_hand_eye(poses, images=[np.zeros((480, 640, 3), np.uint8)] * 10, board={
            "type": "charuco", "squares": [5, 4], "square_length_m": 0.04, "marker_length_m": 0.03,
            "dictionary": "6x6_250"}, camera=wrong)


def test_handeye_prints_the_answer_in_millimetres_and_degrees(tmp_path, capsys):
    images, poses, board, camera = _grid_board_views(tmp_path)
    save_camera(camera, tmp_path / "cam.yaml")
    out = tmp_path / "he.yaml"
    assert main(["handeye", "--robot", str(poses), "--images", str(images), "--board", str(board),
                 "--camera", str(tmp_path / "cam.yaml"), "--out", str(out)]) == 0
    line = next(s for s in capsys.readouterr().out.splitlines() if s.startswith("T_gripper_cam ("))
    xyz = [float(v) for v in line.split("xyz ")[1].split(" mm")[0].split()]
    rpy = [float(v) for v in line.split("rpy ")[1].split(" deg")[0].split()]
    assert np.allclose(xyz, [50.0, -30.0, 100.0], atol=0.5)  # the rendered truth, mm
    assert np.allclose(rpy, np.degrees([0.3, -0.2, 1.2]), atol=0.1)  # degrees, intrinsic Z-Y-X
    assert out.is_file()


# ---- track eval: --benchmark errors in the command's spelling ---------------------------------------
def test_benchmark_flag_spelling_respells_the_library_names():
    from robosight.cli.track import benchmark_flag_spelling

    lib = ("benchmark='MOT17' does not fit this ground truth (MOT15 layout): it would read column 8 as a class; "
           "use benchmark='MOT15', or None to choose from the columns")
    assert benchmark_flag_spelling(lib) == (
        "--benchmark MOT17 does not fit this ground truth (MOT15 layout): it would read column 8 as a class; "
        "use --benchmark MOT15, or leave --benchmark out to choose from the columns")
    assert benchmark_flag_spelling("sequence X: no gt.txt") == "sequence X: no gt.txt"


def test_track_eval_wrong_benchmark_names_the_flag(tmp_path, capsys):
    pytest.importorskip("trackeval", reason="TrackEval (robosight[eval]) is not installed")
    seq = tmp_path / "Toy-01"
    (seq / "gt").mkdir(parents=True)
    (seq / "det").mkdir()
    (seq / "seqinfo.ini").write_text("[Sequence]\nname=Toy-01\nimDir=img1\nframeRate=25\nseqLength=12\n"
                                     "imWidth=640\nimHeight=480\nimExt=.jpg\n")
    (seq / "gt" / "gt.txt").write_text("".join(f"{f},{i + 1},{50 + 150 * i + 3 * f},100,40,100,1,-1,-1,-1\n"
                                               for f in range(1, 13) for i in range(3)))
    (seq / "det" / "det.txt").write_text("".join(f"{f},-1,{50 + 150 * i + 3 * f},100,40,100,0.9,-1,-1,-1\n"
                                                 for f in range(1, 13) for i in range(3)))
    err = one_error_line(capsys, ["track", "eval", "--data", str(tmp_path), "--benchmark", "mot17"])
    assert "--benchmark MOT17 does not fit" in err and "use --benchmark MOT15" in err
    assert "benchmark='" not in err and "None" not in err
    assert main(["track", "eval", "--data", str(tmp_path), "--benchmark", "mot15"]) == 0
    printed = capsys.readouterr().out
    assert "protocol: MOT15, --benchmark MOT15, which fits" in printed
    combined = next(s for s in printed.splitlines() if s.startswith("COMBINED")).split()
    assert float(combined[1]) > 90 and combined[4] == "0"  # perfect detections: near-perfect HOTA, no ID switch
