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


# ----- what the terminal says: flags, views used of views found, the final solve ---------------------
needs_chess = pytest.mark.skipif(not (REAL / "chessboard").is_dir(), reason="../shared/data/real/chessboard is absent")


def _calibrate(tmp_path, capsys, *args, inputs=None):
    out = tmp_path / "cam.yaml"
    code = main(["calibrate", str(inputs or REAL / "chessboard"), "--square-mm", "25", "--out", str(out),
                 "--overwrite", *args])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    return captured.out, (tmp_path / "cam_report" / "report.md").read_text()


@needs_chess
def test_calibrate_messages_name_the_cli_flags_not_library_parameters(tmp_path, capsys):
    printed, report = _calibrate(tmp_path, capsys)
    assert "consider --reject-outliers" in printed and "reject_outliers" not in printed
    assert "consider --reject-outliers" in report and "reject_outliers" not in report
    printed, report = _calibrate(tmp_path, capsys, "--max-views", "6")
    assert "--max-views 6 reached" in report and "max_views" not in report
    assert "max_views" not in printed


@needs_chess
def test_calibrate_terminal_counts_views_against_the_views_found_and_says_what_it_dropped(tmp_path, capsys):
    printed, _ = _calibrate(tmp_path, capsys)
    assert printed.startswith("RMS 0.409 px over 13 of 13 views found; fx 536.07 ")
    assert "dropped" not in printed
    capped, _ = _calibrate(tmp_path, capsys, "--max-views", "20")
    assert capped.splitlines()[0] == printed.splitlines()[0]
    six, _ = _calibrate(tmp_path, capsys, "--max-views", "6")
    assert " over 6 of 13 views found;" in six.splitlines()[0]
    dropped = [line for line in six.splitlines() if line.startswith("dropped ")]
    assert len(dropped) == 1 and dropped[0].startswith("dropped 7 of 13 views: ") and "--max-views 6" in dropped[0]


@needs_chess
def test_calibrate_reject_outliers_names_the_worst_view_of_the_final_solve(tmp_path, capsys):
    printed, _ = _calibrate(tmp_path, capsys, "--reject-outliers")
    first = printed.splitlines()[0]
    assert " over 12 of 13 views found;" in first and "worst view left02.jpg" not in first
    assert any(line.startswith("dropped 1 of 13 views: left02.jpg (outlier") for line in printed.splitlines())


@needs_chess
def test_calibrate_from_a_video_of_the_stills_says_how_many_views_it_dropped_and_why(tmp_path, capsys):
    video = tmp_path / "chessboard.mp4"
    paths = sorted((REAL / "chessboard").glob("*.jpg"))
    vw = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 5, (640, 480))
    if not vw.isOpened():
        pytest.skip("no mp4v video writer in this OpenCV build")
    for p in paths:
        vw.write(cv2.imread(str(p)))
    vw.release()
    printed, report = _calibrate(tmp_path, capsys, "--every", "1", inputs=video)
    first = printed.splitlines()[0]
    used = int(first.split(" over ")[1].split(" of ")[0])
    assert f" over {used} of 13 views found;" in first
    line = next(line for line in report.splitlines() if line.startswith("- Views used:"))
    if used < 13:
        assert line.startswith(f"- Views used: {used} of 13 found ({13 - used} dropped: ")
        dropped = [line for line in printed.splitlines() if line.startswith("dropped ")]
        assert len(dropped) == 1 and dropped[0].startswith(f"dropped {13 - used} of 13 views: ")
    assert "blurred" not in line  # the video's frames are the sharp stills


def test_undistort_says_undistorted_images_and_takes_no_progress(tmp_path, capsys, monkeypatch):
    import robosight.apps.compose as compose

    cam = demo_camera()
    save_camera(cam, tmp_path / "cam.yaml")
    img = np.zeros((480, 640, 3), np.uint8)
    cv2.rectangle(img, (40, 40), (600, 440), (255, 255, 255), 3)
    cv2.imwrite(str(tmp_path / "shot.png"), img)
    progress: list[bool] = []
    real_run_config = compose.run_config

    def spy(config, **kwargs):  # what the command asked of the runner
        progress.append(kwargs.get("progress", False))
        return real_run_config(config, **kwargs)

    monkeypatch.setattr(compose, "run_config", spy)
    base = ["undistort", str(tmp_path / "shot.png"), "--camera", str(tmp_path / "cam.yaml")]
    assert main([*base, "--out", str(tmp_path / "a")]) == 0
    printed = capsys.readouterr().out
    assert f"wrote 1 undistorted image in {tmp_path / 'a'}" in printed and "annotated" not in printed
    assert main([*base, "--out", str(tmp_path / "b"), "--no-progress"]) == 0
    assert progress == [True, False]
    assert np.array_equal(cv2.imread(str(tmp_path / "b" / "shot_undistorted.png")), cam.undistort_image(img))
