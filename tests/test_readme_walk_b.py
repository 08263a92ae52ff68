"""Defects found by walking the README's pipelines, robot arm, live view / streams and ROS sections as a
newcomer would, each with the behaviour that fixes it."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from robosight.cli import main
from robosight.robot import data_path

ROS_DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "ros" / "ubiquity_fiducials"
needs_ros_data = pytest.mark.skipif(not (ROS_DATA / "aruco_marker.bag").is_file(),
                                    reason=f"real ROS bags not present in {ROS_DATA}")
needs_rosbags = pytest.mark.skipif(importlib.util.find_spec("rosbags") is None,
                                   reason="rosbags not installed (pip install 'robosight[ros]')")


def _one_error_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("robosight: error: ") and "Traceback" not in err, err
    return lines[0]


# ---- stream serve: --fps paces a looping one-image source (it was sent as fast as it looped) -----------
class _FakeClock:
    def __init__(self) -> None:
        self.now = 100.0
        self.waits: list[float] = []

    def __call__(self) -> float:
        return self.now

    def wait(self, seconds: float) -> None:
        self.waits.append(seconds)
        self.now += seconds


def test_pacer_keeps_one_schedule_across_the_passes_of_a_looping_source() -> None:
    from robosight.io.streams.sender import Pacer

    clock = _FakeClock()
    pacer = Pacer(clock.wait, clock)
    sent = []
    for _pass in range(5):  # a one-image source, looped: each pass is one frame
        pacer.next_frame(10.0)
        sent.append(clock.now)
    assert sent == pytest.approx([100.0, 100.1, 100.2, 100.3, 100.4])
    assert clock.waits == pytest.approx([0.1] * 4)


def test_pacer_restarts_from_now_after_falling_behind_and_does_not_pace_rate_zero() -> None:
    from robosight.io.streams.sender import Pacer

    clock = _FakeClock()
    pacer = Pacer(clock.wait, clock)
    pacer.next_frame(10.0)
    clock.now += 1.0  # a slow frame: ten frames behind
    pacer.next_frame(10.0)  # no burst: sent at once, and the next one a frame later
    assert clock.waits == []
    pacer.next_frame(10.0)
    assert clock.waits == pytest.approx([0.1])
    for _ in range(3):
        pacer.next_frame(0.0)
    assert clock.waits == pytest.approx([0.1])


def test_stream_server_paces_a_looping_single_image_through_the_pacer() -> None:
    pytest.importorskip("websockets")
    import numpy as np

    from robosight.frames import Frame
    from robosight.io.streams import StreamServer
    from robosight.io.streams.sender import Pacer

    image = np.full((24, 32, 3), 128, np.uint8)
    opened = []

    def open_source():  # six passes of one image, then an empty one, which ends the loop
        opened.append(1)
        return iter([Frame(image=image, t=0.0, index=0, source="x")] if len(opened) <= 6 else [])

    clock = _FakeClock()
    server = StreamServer(open_source, fps=5.0, loop=True, pacer=Pacer(clock.wait, clock))
    server.start()
    try:
        assert server.wait(30.0)
    finally:
        server.stop()
    assert server.published == 6 and len(opened) == 7
    assert clock.waits == pytest.approx([0.2] * 5)  # every frame after the first waited a fifth of a second


# ---- stream serve: option errors name the flags ------------------------------------------------------
@pytest.mark.parametrize(("args", "flag"), [
    (["--scale", "2"], "--scale must be in (0, 1]"),
    (["--quality", "0"], "--quality must be an integer"),
    (["--fps", "-1"], "--fps must be in [0, 1000]"),
    (["--port", "70000"], "--port must be an integer"),
    (["--host", "0.0.0.0"], "give --token"),
])
def test_stream_serve_option_errors_name_the_flag(tmp_path: Path, capsys, args: list[str], flag: str) -> None:
    code = main(["stream", "serve", str(tmp_path / "missing.mp4"), *args])
    assert code == 2
    assert flag in _one_error_line(capsys.readouterr().err)


# ---- arm track: --tcp-host / --token errors name the flags, not a config class --------------------------
@pytest.mark.parametrize(("extra", "expected"), [
    (["--tcp", "0", "--tcp-host", "0.0.0.0"], "--tcp-host '0.0.0.0' is not a loopback address, so the joint stream needs --token"),
    (["--tcp", "0", "--token", "short"], "--token (or ROBOSIGHT_STREAM_TOKEN) must be a printable string"),
])
def test_arm_track_joint_stream_errors_name_the_flags(arm_video, tmp_path: Path, capsys, monkeypatch,
                                                      extra: list[str], expected: str) -> None:
    monkeypatch.delenv("ROBOSIGHT_STREAM_TOKEN", raising=False)
    d, _ = arm_video
    out = tmp_path / "out"
    code = main(["arm", "track", str(d / "arm.mp4"), "--arm", str(data_path("desktop_4dof")), "--camera",
                 str(d / "cam.yaml"), "--out", str(out), "--no-progress", *extra])
    line = _one_error_line(capsys.readouterr().err)
    assert code == 2 and expected in line and "SinkConfig" not in line and not out.exists()


# ---- an arm file that is a folder is called a folder, not "not found" -----------------------------------
def test_arm_file_that_is_a_folder_is_named_as_one(arm_video, tmp_path: Path, capsys) -> None:
    from robosight.errors import InputError
    from robosight.robot import load_arm

    with pytest.raises(InputError, match="is a folder, not a file"):
        load_arm(tmp_path)
    d, _ = arm_video
    code = main(["arm", "track", str(d / "arm.mp4"), "--arm", str(tmp_path), "--camera", str(d / "cam.yaml"),
                 "--out", str(tmp_path / "out"), "--no-progress"])
    assert code == 2 and f"arm file {tmp_path} is a folder, not a file" in _one_error_line(capsys.readouterr().err)
    config = tmp_path / "p.yaml"
    config.write_text(f"source: {{input: {d / 'arm.mp4'}, camera: {d / 'cam.yaml'}}}\n"
                      f"stages: [{{type: arm, arm: {tmp_path}}}]\nsinks: []\n")
    assert main(["run", str(config), "--dry-run"]) == 2
    assert "is a folder, not a file" in _one_error_line(capsys.readouterr().err)


# ---- a bag given without bag: gets a hint, not "not a readable image" ------------------------------------
@pytest.mark.parametrize("name", ["recording.bag", "recording.mcap", "recording.db3"])
def test_a_bag_file_given_as_a_plain_input_says_to_use_bag_prefix(tmp_path: Path, capsys, monkeypatch,
                                                                  name: str) -> None:
    monkeypatch.chdir(tmp_path)
    Path(name).write_bytes(b"#ROSBAG V2.0\n")
    code = main(["markers", "detect", name, "--out", "out", "--no-progress"])
    assert code == 2 and f"give it as bag:{name}" in _one_error_line(capsys.readouterr().err)
    Path("p.yaml").write_text(f"source: {{input: {name}}}\nstages: [{{type: markers}}]\n"
                              "sinks: [{type: records, path: out/p.jsonl}]\n")
    assert main(["run", "p.yaml", "--dry-run"]) == 2
    assert f"give it as bag:{name}" in _one_error_line(capsys.readouterr().err)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([name, "p.yaml"])


def test_a_rosbag2_folder_given_as_a_plain_input_says_to_use_bag_prefix(tmp_path: Path, capsys) -> None:
    folder = tmp_path / "run_bag"
    folder.mkdir()
    (folder / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    code = main(["markers", "detect", str(folder), "--out", str(tmp_path / "out"), "--no-progress"])
    assert code == 2 and f"give it as bag:{folder}" in _one_error_line(capsys.readouterr().err)


# ---- bag info takes the bag:PATH spelling of the sources ---------------------------------------------
@needs_rosbags
@needs_ros_data
def test_bag_info_accepts_the_bag_prefix(capsys) -> None:
    assert main(["bag", "info", f"bag:{ROS_DATA / 'aruco_marker.bag'}"]) == 0
    out = capsys.readouterr().out
    assert "ros1, 2 messages" in out and "/raspicam_node/image/compressed" in out and "1280x720" in out


# ---- a camera taken from a bag's CameraInfo is recorded in the header -------------------------------
@needs_rosbags
@needs_ros_data
def test_poses_header_records_the_camera_a_bag_brought(tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    code = main(["markers", "detect", f"bag:{ROS_DATA / 'aruco_marker.bag'}", "--dict", "5x5_1000",
                 "--marker-mm", "145", "--out", str(out), "--no-progress"])
    assert code == 0, capsys.readouterr().err
    lines = (out / "poses.jsonl").read_text().splitlines()
    header = json.loads(lines[0])["header"]
    assert header["camera_file"] is None
    K = header["camera"]["K"]  # PROVENANCE.md: K = [1276.7046, 0, 634.8877; 0, 1274.3428, 379.8318; 0, 0, 1]
    assert K[0][0] == pytest.approx(1276.7046, abs=1e-3) and K[1][1] == pytest.approx(1274.3428, abs=1e-3)
    assert K[0][2] == pytest.approx(634.8877, abs=1e-3) and K[1][2] == pytest.approx(379.8318, abs=1e-3)
    assert header["camera"]["size"] == [1280, 720]
    assert header["camera"]["dist"][:2] == pytest.approx([0.146517, -0.284734], abs=1e-6)
    markers = json.loads(lines[1])["markers"]
    assert [m["id"] for m in markers] == [1]  # PROVENANCE.md: exactly id 1
    from robosight.io import read_records

    assert len(list(read_records(out / "poses.jsonl"))) == 1


def test_poses_header_with_a_camera_file_is_unchanged(arm_video, tmp_path: Path, capsys) -> None:
    d, _ = arm_video
    out = tmp_path / "out"
    assert main(["markers", "detect", str(d / "arm.mp4"), "--camera", str(d / "cam.yaml"), "--marker-mm", "50",
                 "--out", str(out), "--no-progress"]) == 0, capsys.readouterr().err
    header = json.loads((out / "poses.jsonl").read_text().splitlines()[0])["header"]
    assert header["camera_file"] == str(d / "cam.yaml") and "camera" not in header


# ---- bag info on robosight's Foxglove MCAP names the sink that writes it -------------------------------
@needs_rosbags
def test_bag_info_on_a_foxglove_mcap_names_the_mcap_sink(arm_video, tmp_path: Path, capsys) -> None:
    pytest.importorskip("mcap")
    pytest.importorskip("foxglove")
    d, _ = arm_video
    config = tmp_path / "p.yaml"
    config.write_text(f"source: {{input: {d / 'arm.mp4'}, camera: {d / 'cam.yaml'}, max_frames: 2}}\n"
                      f"stages: [{{type: markers, marker_length_m: 0.05}}]\n"
                      f"sinks: [{{type: mcap, path: {tmp_path / 'run.mcap'}}}]\n")
    assert main(["run", str(config), "--no-progress"]) == 0, capsys.readouterr().err
    capsys.readouterr()
    assert main(["bag", "info", str(tmp_path / "run.mcap")]) == 2
    line = _one_error_line(capsys.readouterr().err)
    assert "robosight's mcap sink writes such files" in line and "foxglove sink" not in line
