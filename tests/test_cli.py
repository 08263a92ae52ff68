"""The command line: one-line errors with non-zero exits on bad input; the demo end to end."""

from __future__ import annotations

import json
import subprocess
import sys

import cv2
import pytest

from robosight import __version__
from robosight.cli import main


def test_version_prints_the_package_version(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"robosight {__version__}"


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["demo", "--duration", "-1"], "--duration"),
        (["demo", "--duration", "0"], "--duration"),
        (["demo", "--fps", "abc"], "--fps"),
        (["demo", "--fps", "1000"], "--fps"),
        (["demo", "--no-such-option"], "no-such-option"),
        (["no-such-command"], "no-such-command"),
    ],
)
def test_bad_input_prints_one_line_and_exits_non_zero(capsys, argv, needle):
    code = main(argv)
    err = capsys.readouterr().err
    assert code != 0
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("robosight: error:") and needle in lines[0]


def test_out_path_that_is_a_file_is_a_user_error(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["demo", "--out", str(f), "--no-progress"]) == 2
    assert "not a folder" in capsys.readouterr().err


def test_bad_input_in_a_real_process_has_no_traceback():
    proc = subprocess.run(
        [sys.executable, "-m", "robosight", "demo", "--fps", "-3"],
        capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and proc.stderr.count("\n") == 1


def test_demo_end_to_end_at_a_small_size_writes_the_three_outputs(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--duration", "1", "--fps", "8", "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "t med mm" in printed and "< 1 m" in printed and "false positives 0" in printed
    lines = (out / "poses.jsonl").read_text().splitlines()
    header = json.loads(lines[0])["header"]
    assert header["marker_length_m"] == 0.05 and header["format_version"] == 2
    records = [json.loads(line) for line in lines[1:]]
    assert [r["index"] for r in records] == list(range(8))
    assert {r["source"] for r in records} == {"synthetic"}
    assert records[0]["markers"], "the first frame has visible markers"
    m = records[0]["markers"][0]
    assert {"id", "corners_px", "T_cam_marker", "xyz_m", "quat_xyzw", "rpy_deg", "reprojection_error_px"} <= set(m)
    cap = cv2.VideoCapture(str(out / "demo.mp4"))
    n = 0
    while cap.read()[0]:
        n += 1
    assert n == 8
    summary = (out / "summary.md").read_text()
    assert "| distance |" in summary and "false positives" in summary


def test_the_demo_camera_file_lets_markers_detect_find_the_poses_again(tmp_path, capsys):
    """The demo writes the camera its frames were rendered with (camera.yaml): the same model as the
    scene's, and with it markers detect on the raw demo frames gives the demo's own poses."""
    import numpy as np

    from robosight.camera import load_camera
    from robosight.io import SyntheticSource
    from robosight.synth import demo_scene

    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--duration", "0.5", "--fps", "6", "--no-progress", "--no-video"]) == 0
    assert str(out / "camera.yaml") in capsys.readouterr().out
    scene = demo_scene(duration_s=0.5, fps=6, seed=0)
    camera = load_camera(out / "camera.yaml")
    assert np.array_equal(camera.K, scene.camera.K) and np.array_equal(camera.dist, scene.camera.dist)
    frames = tmp_path / "frames"
    frames.mkdir()
    for frame in SyntheticSource(scene):
        cv2.imwrite(str(frames / f"{frame.index:03d}.png"), frame.image)
    again = tmp_path / "again"
    assert main(["markers", "detect", str(frames), "--camera", str(out / "camera.yaml"), "--marker-mm", "50",
                 "--dict", scene.dictionary, "--out", str(again), "--no-progress"]) == 0
    demo = [json.loads(line) for line in (out / "poses.jsonl").read_text().splitlines()[1:]]
    found = [json.loads(line) for line in (again / "poses.jsonl").read_text().splitlines()[1:]]
    assert len(found) == len(demo) == 3
    for d, f in zip(demo, found):
        truth = {m["id"]: np.array(m["xyz_m"]) for m in d["markers"] if "xyz_m" in m}
        seen = {m["id"]: np.array(m["xyz_m"]) for m in f["markers"] if "xyz_m" in m}
        assert truth and set(truth) == set(seen)
        assert max(float(np.linalg.norm(truth[i] - seen[i])) for i in truth) < 0.005  # 5 mm


@pytest.mark.parametrize("wrote", [True, False])
def test_an_interrupted_run_claims_files_only_when_it_wrote_some(tmp_path, capsys, wrote):
    """A run whose only sinks write no file (a Foxglove server, DDS topics) is interrupted: the line says how
    far it got, without "the files written hold those frames", which it says when a sink wrote a file."""
    import signal as signals
    from types import SimpleNamespace

    import typer

    from robosight.cli.common import finish_run
    from robosight.pipeline import RunStats

    written = tmp_path / "records.jsonl"
    written.write_text("{}\n")
    sink = SimpleNamespace(written=[written] if wrote else [])
    stats = RunStats(frames_read=4, frames_processed=4, interrupted=True, signal=signals.SIGTERM)
    with pytest.raises(typer.Exit) as exc:
        finish_run(stats, [sink], "bag:x", tmp_path)
    assert exc.value.exit_code == 143
    line = capsys.readouterr().err.strip()
    assert line.startswith("robosight: interrupted (SIGTERM) after 4 frame(s)")
    assert ("the files written hold those frames" in line) is wrote
