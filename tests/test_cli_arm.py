"""``robosight arm track|demo`` and ``robosight bench arm`` end to end."""

from __future__ import annotations

import importlib.util
import json

import cv2
import numpy as np
import pytest

from robosight.camera import load_camera
from robosight.cli import main
from robosight.robot import data_path

needs_rerun = pytest.mark.skipif(
    importlib.util.find_spec("rerun") is None, reason="rerun-sdk not installed (pip install 'robosight[viewer]')"
)


def test_arm_track_writes_joint_angles_per_frame(arm_video, tmp_path, capsys):
    d, q_true = arm_video
    out = tmp_path / "out"
    code = main(["arm", "track", str(d / "arm.mp4"), "--arm", str(data_path("desktop_4dof")), "--camera",
                 str(d / "cam.yaml"), "--method", "both", "--out", str(out), "--no-progress"])
    assert code == 0, capsys.readouterr().err
    lines = (out / "arm.jsonl").read_text().splitlines()
    header = json.loads(lines[0])["header"]
    assert header["format"] == "robosight.arm_track" and header["joint_names"] == ["q1", "q2", "q3", "q4"]
    records = [json.loads(line) for line in lines[1:]]
    assert [r["index"] for r in records] == list(range(len(q_true)))
    est = np.array([r["arm"]["q_rad"] for r in records], dtype=float)
    err = np.degrees(np.abs(est - q_true))
    assert np.median(err) < 0.5 and err.max() < 3.0, err  # through mp4v compression
    r = records[3]["arm"]
    assert np.array(r["T_cam_base"]).shape == (4, 4) and len(r["T_base_end_xyz_m"]) == 3
    assert len(r["q_std_deg"]) == 4 and len(r["q_relative_deg"]) == 4 and r["observable"] == [True] * 4
    assert (out / "arm_arm.mp4").is_file() and (out / "arm_arm.mp4").stat().st_size > 0
    assert "arm estimated in 12" in capsys.readouterr().out


def test_arm_demo_prints_the_accuracy_table(tmp_path, capsys):
    out = tmp_path / "demo"
    code = main(["arm", "demo", "--out", str(out), "--duration", "1.5", "--fps", "10", "--no-progress",
                 "--no-video"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    for needle in ("q1 (turret)", "q4 (hand)", "median °", "p95 °", "end effector", "fps"):
        assert needle in captured.out
    assert (out / "summary.md").is_file() and (out / "arm.jsonl").is_file()


def test_arm_track_survives_the_demos_own_video(tmp_path, capsys):
    """Issue 12: ``arm track`` on ``arm demo``'s annotated ``arm.mp4`` aborted on frame 0 (the overlay hides
    the link markers, only base markers are found). Every frame must come out, a joint that could not be
    fitted flagged ``held`` (with its last value, or null), never a traceback."""
    from robosight.synth.arm import demo_arm_scene

    demo = tmp_path / "demo"
    code = main(["arm", "demo", "--out", str(demo), "--duration", "0.6", "--fps", "5", "--no-progress"])
    assert code == 0, capsys.readouterr().err
    capsys.readouterr()
    scene = demo_arm_scene(0.6, 5.0)[1]
    cam = demo / "camera.yaml"  # the demo writes the camera its video was rendered with
    loaded = load_camera(cam)
    assert np.array_equal(loaded.K, scene.camera.K) and np.array_equal(loaded.dist, scene.camera.dist)
    assert loaded.size == scene.camera.size
    out = tmp_path / "track"
    code = main(["arm", "track", str(demo / "arm.mp4"), "--arm", str(data_path("desktop_4dof")), "--camera",
                 str(cam), "--out", str(out), "--no-progress"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "Traceback" not in captured.err
    lines = (out / "arm.jsonl").read_text().splitlines()
    records = [json.loads(line) for line in lines[1:]]
    assert [r["index"] for r in records] == list(range(scene.n_frames))
    last: list = [None] * 4
    for r in records:
        a = r["arm"]
        assert a is not None and len(a["held"]) == 4 and len(a["q_rad"]) == 4
        for j, held in enumerate(a["held"]):
            if held:  # flagged, with the last estimate (null before any), no uncertainty
                assert a["q_rad"][j] == last[j] and a["q_std_deg"][j] is None and not a["observable"][j]
            else:
                assert a["q_rad"][j] is not None and a["observable"][j]
        last = a["q_rad"]
    estimated = sum(not all(r["arm"]["held"]) for r in records)
    assert f"arm estimated in {estimated}," in captured.out


def _bad_arm(tmp_path, edit):
    text = data_path("desktop_4dof").read_text()
    p = tmp_path / "bad_arm.yaml"
    p.write_text(edit(text))
    return p


@pytest.mark.parametrize(
    "edit,needle",
    [
        (lambda s: s.replace("  alpha: 1.5707963267948966\n", "", 1), "links[0].alpha"),
        (lambda s: s.replace("- id: 15\n", "- id: 999\n", 1), "999"),
        (lambda s: s.replace("format: robosight.arm", "format: something.else", 1), "format"),
        (lambda s: s.replace("  d: 0.1\n", "  d: 1.0e+300\n", 1), "links[0].d"),
        (lambda s: s.replace("  d: 0.1\n", "  d: .nan\n", 1), "links[0].d"),
    ],
)
def test_bad_arm_file_is_a_one_line_error_with_exit_2(arm_video, tmp_path, capsys, edit, needle):
    d, _ = arm_video
    bad = _bad_arm(tmp_path, edit)
    code = main(["arm", "track", str(d / "arm.mp4"), "--arm", str(bad), "--camera", str(d / "cam.yaml"),
                 "--out", str(tmp_path / "o"), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and err.startswith("robosight: error:") and needle in err, err


@pytest.mark.parametrize("args,needle", [(["--method", "magic"], "--method"), (["--tcp", "70000"], "--tcp")])
def test_bad_track_options_are_one_line_errors(arm_video, tmp_path, capsys, args, needle):
    d, _ = arm_video
    code = main(["arm", "track", str(d / "arm.mp4"), "--arm", str(data_path("desktop_4dof")), "--camera",
                 str(d / "cam.yaml"), "--out", str(tmp_path / "o"), "--no-progress", *args])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and needle in err


def _rrd_argv(command, arm_video, out, rrd, *extra):
    """``arm track`` (3 frames of the fixture video) or ``arm demo`` (2 frames), recording to ``rrd``."""
    if command == "track":
        d, _ = arm_video
        head = ["arm", "track", str(d / "arm.mp4"), "--arm", str(data_path("desktop_4dof")), "--camera",
                str(d / "cam.yaml"), "--max-frames", "3"]
    else:
        head = ["arm", "demo", "--duration", "0.4", "--fps", "5", "--no-video"]
    return [*head, "--out", str(out), "--rrd", str(rrd), "--no-progress", *extra]


def _one_error_line(code, captured) -> str:
    """The one stderr line of a command refused with exit 2."""
    assert code == 2, captured
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("robosight: error:"), captured.err
    return lines[0]


@pytest.mark.parametrize("command", ["track", "demo"])
def test_an_existing_rrd_is_refused_before_any_work_and_left_byte_for_byte(arm_video, tmp_path, capsys, command):
    rrd = tmp_path / "old.rrd"
    rrd.write_bytes(b"SENTINEL")
    out = tmp_path / "o"
    code = main(_rrd_argv(command, arm_video, out, rrd))
    captured = capsys.readouterr()
    line = _one_error_line(code, captured)
    assert str(rrd) in line and "exists" in line and "--overwrite" in line
    assert rrd.read_bytes() == b"SENTINEL"
    assert not (out / "arm.jsonl").exists() and "frames" not in captured.out  # refused before any work


@needs_rerun
@pytest.mark.parametrize("command", ["track", "demo"])
def test_overwrite_replaces_an_existing_rrd_with_the_recording(arm_video, tmp_path, capsys, command):
    rrd = tmp_path / "old.rrd"
    rrd.write_bytes(b"SENTINEL")
    code = main(_rrd_argv(command, arm_video, tmp_path / "o", rrd, "--overwrite"))
    assert code == 0, capsys.readouterr().err
    assert rrd.read_bytes()[:4] == b"RRF2"


@pytest.mark.parametrize("command", ["track", "demo"])
def test_rrd_in_a_read_only_folder_is_one_line_before_any_work(arm_video, read_only_dir, tmp_path, capsys, command):
    rrd = read_only_dir / "x.rrd"
    out = tmp_path / "o"
    code = main(_rrd_argv(command, arm_video, out, rrd))
    captured = capsys.readouterr()
    line = _one_error_line(code, captured)
    assert str(rrd) in line and "not writable" in line and "Traceback" not in captured.err
    assert not rrd.exists() and not (out / "arm.jsonl").exists() and "frames" not in captured.out


@needs_rerun
@pytest.mark.parametrize("command", ["track", "demo"])
def test_arm_lists_the_rrd_it_wrote_in_its_wrote_line(arm_video, tmp_path, capsys, command):
    rrd = tmp_path / "run.rrd"
    code = main(_rrd_argv(command, arm_video, tmp_path / "o", rrd))
    lines = capsys.readouterr().out.splitlines()
    assert code == 0 and rrd.read_bytes()[:4] == b"RRF2"
    wrote = [line for line in lines if line.startswith("wrote ")]
    assert len(wrote) == 1 and str(rrd) in wrote[0].removeprefix("wrote ").split(", "), lines
    assert not any(line.startswith("recording ") for line in lines), lines  # said once, in the wrote line


@needs_rerun
def test_arm_track_lists_no_rrd_when_no_frame_was_logged_and_keeps_the_old_one(arm_video, tmp_path, capsys):
    """A video without arm markers logs no frame, so the viewer writes no recording: an old one stays (even
    with --overwrite) and the wrote line does not claim it."""
    d, _ = arm_video
    blank = tmp_path / "blank.mp4"
    capture = cv2.VideoCapture(str(d / "arm.mp4"))  # the same size as the fixture's camera
    width, height = int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)), int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT))
    capture.release()
    writer = cv2.VideoWriter(str(blank), cv2.VideoWriter.fourcc(*"mp4v"), 10.0, (width, height))
    for _ in range(3):
        writer.write(np.full((height, width, 3), 128, np.uint8))
    writer.release()
    rrd = tmp_path / "old.rrd"
    rrd.write_bytes(b"SENTINEL")
    code = main(["arm", "track", str(blank), "--arm", str(data_path("desktop_4dof")), "--camera", str(d / "cam.yaml"),
                 "--out", str(tmp_path / "o"), "--rrd", str(rrd), "--overwrite", "--no-progress"])
    out = capsys.readouterr().out
    assert code == 0 and "no arm markers in 3" in out
    assert rrd.read_bytes() == b"SENTINEL" and str(rrd) not in out, out


def test_arm_track_announces_each_server_once_with_its_real_port(arm_video, tmp_path, capsys, joint_servers):
    servers = joint_servers
    d, _ = arm_video
    code = main(["arm", "track", str(d / "arm.mp4"), "--arm", str(data_path("desktop_4dof")), "--camera",
                 str(d / "cam.yaml"), "--out", str(tmp_path / "o"), "--max-frames", "2", "--tcp", "0", "--live",
                 "--no-progress"])
    lines = capsys.readouterr().out.splitlines()
    assert code == 0
    stream = [line for line in lines if line.startswith("joint stream:")]
    assert len(servers) == 1 and stream == [f"joint stream: tcp://127.0.0.1:{servers[0].port} (NDJSON)"], lines
    assert len([line for line in lines if line.startswith("live view: http://127.0.0.1:")]) == 1, lines


def test_bench_arm_prints_both_methods(capsys):
    code = main(["bench", "arm", "--duration", "0.6", "--fps", "10"])
    out = capsys.readouterr().out
    assert code == 0
    assert "(b) joint fit" in out and "(a) per-link IPPE poses" in out and "frames/s" in out
