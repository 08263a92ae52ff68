"""``robosight calibrate|undistort|handeye`` end to end, and their one-line errors."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from robosight.camera import load_camera, save_camera
from robosight.cli import main
from robosight.synth.scenes import demo_camera

REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "real"


@pytest.mark.skipif(not (REAL / "chessboard").is_dir(), reason="../shared/data/real/chessboard is absent")
def test_calibrate_real_chessboard_writes_camera_and_report(tmp_path, capsys):
    out = tmp_path / "cam.yaml"
    assert main(["calibrate", str(REAL / "chessboard"), "--cols", "9", "--rows", "6", "--square-mm", "25",
                 "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "worst view left02.jpg" in printed
    cam = load_camera(out)
    assert cam.fx == pytest.approx(536, rel=0.01) and cam.fy == pytest.approx(536, rel=0.01)
    report = tmp_path / "cam_report"
    assert {p.name for p in report.iterdir()} >= {"report.md", "coverage.png", "view_errors.png"}


def test_calibrate_without_any_pattern_is_a_one_line_error(tmp_path, capsys):
    for k in range(3):
        cv2.imwrite(str(tmp_path / f"blank_{k}.png"), np.full((120, 160), 128, np.uint8))
    code = main(["calibrate", str(tmp_path), "--out", str(tmp_path / "cam.yaml"), "--square-mm", "25"])
    err = capsys.readouterr().err
    assert code == 2 and "pattern not found in any of 3 images" in err and "Traceback" not in err


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--pattern", "circles"], "--pattern"),
        (["--pattern", "charuco"], "--squares-x"),
        (["--square-mm", "0"], "--square-mm"),
    ],
    ids=["pattern", "charuco-needs-squares", "square"],
)
def test_calibrate_bad_options_are_one_line_errors(tmp_path, capsys, args, needle):
    code = main(["calibrate", str(tmp_path), "--out", str(tmp_path / "c.yaml"), "--square-mm", "25", *args])
    err = capsys.readouterr().err
    assert code == 2 and needle in err and len(err.strip().splitlines()) == 1


def test_undistort_writes_the_ideal_pinhole_image(tmp_path):
    cam = demo_camera()
    save_camera(cam, tmp_path / "cam.yaml")
    img = np.zeros((480, 640, 3), np.uint8)
    cv2.rectangle(img, (40, 40), (600, 440), (255, 255, 255), 3)
    cv2.imwrite(str(tmp_path / "shot.png"), img)
    out = tmp_path / "out"
    assert main(["undistort", str(tmp_path / "shot.png"), "--camera", str(tmp_path / "cam.yaml"), "--out", str(out)]) == 0
    result = cv2.imread(str(out / "shot_undistorted.png"))
    assert np.array_equal(result, cam.undistort_image(img))
    assert not np.array_equal(result, img)


def test_handeye_with_mismatched_counts_is_a_one_line_error(tmp_path, capsys):
    from robosight.markers import grid_board_body, save_body

    save_camera(demo_camera(), tmp_path / "cam.yaml")
    save_body(grid_board_body("6x6_250", 3, 2, 0.04, 0.01), tmp_path / "board.yaml")
    (tmp_path / "robot.csv").write_text("x,y,z,qx,qy,qz,qw\n" + "0,0,0.5,0,0,0,1\n" * 4)
    (tmp_path / "img").mkdir()
    for k in range(3):
        cv2.imwrite(str(tmp_path / "img" / f"v{k}.png"), np.full((480, 640, 3), 90, np.uint8))
    code = main(["handeye", "--robot", str(tmp_path / "robot.csv"), "--images", str(tmp_path / "img"),
                 "--camera", str(tmp_path / "cam.yaml"), "--board", str(tmp_path / "board.yaml"),
                 "--out", str(tmp_path / "he.yaml")])
    err = capsys.readouterr().err
    assert code == 2 and "4 robot poses but 3 images" in err and "Traceback" not in err


def test_calibrate_from_a_missing_live_camera_is_a_one_line_error(capsys, tmp_path):
    code = main(["calibrate", "camera:57", "--out", str(tmp_path / "c.yaml"), "--square-mm", "25"])
    err = capsys.readouterr().err
    assert code == 2 and "cannot open camera 57" in err and "Traceback" not in err
