"""`--live` on the pipeline commands and the `live` sink in `robosight run`, end to end as processes: the
command prints the page's address, the page is served, a WebSocket client gets the run's last annotated
frame and record, and Ctrl-C ends the kept-up page cleanly."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import cv2
import numpy as np
import pytest

pytest.importorskip("aiohttp", reason="the stream extra (aiohttp) is not installed")
websockets_sync = pytest.importorskip("websockets.sync.client", reason="the stream extra (websockets) is not installed")

from robosight.cli import main  # noqa: E402
from robosight.io import SyntheticSource  # noqa: E402
from robosight.synth import demo_scene  # noqa: E402


@pytest.fixture(scope="module")
def marker_video(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("live") / "markers.mp4"
    scene = demo_scene(duration_s=0.5, fps=10.0, seed=3)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"mp4v"), 10.0, scene.camera.size)
    for frame in SyntheticSource(scene):
        writer.write(frame.image)
    writer.release()
    return path


def test_live_flag_prints_the_page_address_and_the_run_completes(marker_video, tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["markers", "detect", str(marker_video), "--live", "--out", str(out), "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "live view: http://127.0.0.1:" in text
    assert (out / "poses.jsonl").exists()


def test_every_pipeline_command_prints_the_live_page_address(marker_video, tmp_path, capsys):
    from robosight.camera import save_camera

    cam = tmp_path / "cam.yaml"
    save_camera(demo_scene(duration_s=0.5, fps=10.0, seed=3).camera, cam)
    commands = {
        "undistort": ["undistort", str(marker_video), "--camera", str(cam)],
        "detect": ["detect", str(marker_video), "--model", "color:red", "--no-progress"],
        "track run": ["track", "run", str(marker_video), "--model", "color:red", "--no-progress"],
    }
    for name, args in commands.items():
        assert main([*args, "--live", "--out", str(tmp_path / name.replace(" ", "_"))]) == 0, name
        assert "live view: http://127.0.0.1:" in capsys.readouterr().out, name


@pytest.mark.parametrize("args, message", [
    (["--live", "--live-host", "0.0.0.0"], "--live-host '0.0.0.0' is not a loopback address, so the live view needs --live-token"),
    (["--live", "--live-token", "short"], "--live-token (or ROBOSIGHT_LIVE_TOKEN) must be a printable string of 16"),
    (["--live-port", "8123"], "need --live"),
    (["--live", "--live-port", "70000"], "port number"),
])
def test_live_flags_are_checked_before_anything_runs(marker_video, tmp_path, capsys, args, message):
    out = tmp_path / "o"
    assert main(["markers", "detect", str(marker_video), *args, "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1 and "Config" not in err, err
    assert not out.exists() or not any(out.iterdir())


def test_a_kept_live_page_shows_the_last_frame_until_ctrl_c(marker_video, tmp_path):
    config = tmp_path / "live.yaml"
    config.write_text(json.dumps({
        "source": {"input": str(marker_video)},
        "stages": [{"type": "markers"}],
        "sinks": [{"type": "live", "keep_serving": True, "quality": 90}],
    }))
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "robosight", "run", str(config), "--no-progress"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        url, lines = None, []
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and proc.poll() is None:
            line = proc.stdout.readline()
            lines.append(line)
            if line.startswith("live view: "):
                url = line.split(": ", 1)[1].strip()
            if "keeps serving" in line:
                break
        assert url is not None and "keeps serving" in lines[-1], lines
        page = urllib.request.urlopen(url, timeout=10).read().decode()
        assert "<html" in page.lower()
        ws_url = url.replace("http://", "ws://").rstrip("/") + "/ws"
        frame_img, record = None, None
        with websockets_sync.connect(ws_url, open_timeout=10, compression=None) as ws:
            deadline = time.monotonic() + 20.0
            while time.monotonic() < deadline and (frame_img is None or record is None):
                msg = ws.recv(timeout=10)
                if isinstance(msg, bytes):
                    frame_img = cv2.imdecode(np.frombuffer(msg, np.uint8), cv2.IMREAD_COLOR)
                elif json.loads(msg).get("type") == "record":
                    record = json.loads(msg)
        scene = demo_scene(duration_s=0.5, fps=10.0, seed=3)
        assert frame_img is not None and frame_img.shape[:2] == (scene.camera.height, scene.camera.width)
        assert record["index"] == 4  # the last of the 5 frames: latest frame wins
        assert {m["id"] for m in record["record"]["markers"]} <= {3, 17, 42, 101, 230}
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
