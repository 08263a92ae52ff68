"""`robosight stream serve` as a subprocess: a client receives the video's frames, SIGINT stops it with exit
code 130 and one line; bad flags give exit 2 and one line."""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import threading

import cv2
import numpy as np
import pytest
from test_streams_support import WAIT_S, collect

from robosight.cli import main
from robosight.io.streams import WebSocketSource

pytest.importorskip("websockets")

N_FRAMES = 12


def _grey(i: int) -> int:
    return 20 + 18 * i


def _video(path, n: int = N_FRAMES, fps: float = 20.0):
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (128, 96))
    assert writer.isOpened()
    for i in range(n):
        writer.write(np.full((96, 128, 3), _grey(i), np.uint8))
    writer.release()
    return path


def _read_line(stream, limit_s: float = WAIT_S) -> str:
    """One line of a pipe, or "" after ``limit_s`` (a reader thread, so a silent process cannot hang us)."""
    box: list[str] = []
    reader = threading.Thread(target=lambda: box.append(stream.readline()), daemon=True)
    reader.start()
    reader.join(limit_s)
    return box[0] if box else ""


@pytest.mark.parametrize("signum,code,name", [(signal.SIGINT, 130, "Ctrl-C"), (signal.SIGTERM, 143, "SIGTERM")])
def test_serve_streams_a_video_and_a_signal_stops_it_with_its_code_and_one_line(tmp_path, signum, code, name):
    video = _video(tmp_path / "grey.mp4")
    proc = subprocess.Popen([sys.executable, "-u", "-m", "robosight", "stream", "serve", str(video), "--port", "0",
                             "--loop", "--quality", "95"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = _read_line(proc.stdout)
        match = re.search(r"ws://127\.0\.0\.1:(\d+)/", line)
        assert match, f"no URL in {line!r}; stderr: {proc.stderr.read() if proc.poll() is not None else ''}"
        source = WebSocketSource(match.group(0))
        frames = collect(source, n=5)
        source.close()
        assert len(frames) == 5
        for f in frames:  # with --loop the sender's sequence s shows video frame s mod N_FRAMES
            assert abs(float(f.image.mean()) - _grey(f.index % N_FRAMES)) < 6
        proc.send_signal(signum)
        out, err = proc.communicate(timeout=WAIT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == code, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"robosight: interrupted ({name}) after publishing "), err


def test_serve_ends_with_the_video_and_reports_what_it_sent(tmp_path, capsys):
    video = _video(tmp_path / "grey.mp4", n=4)
    assert main(["stream", "serve", str(video), "--port", "0", "--fps", "0"]) == 0
    assert "sent 4 frame(s) to 0 client(s)" in capsys.readouterr().out


@pytest.mark.parametrize("flags,message", [
    (["--host", "0.0.0.0"], "not a loopback address"),
    (["--quality", "0"], "quality must be"),
    (["--scale", "2"], "scale must be"),
    (["--token", "short"], "token must be"),
])
def test_bad_flags_give_one_line_and_exit_2(tmp_path, capsys, flags, message):
    video = _video(tmp_path / "grey.mp4", n=2)
    assert main(["stream", "serve", str(video), *flags]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("robosight: error:") and message in err[0]


def test_missing_input_gives_one_line_and_exit_2(tmp_path, capsys):
    assert main(["stream", "serve", str(tmp_path / "missing.mp4")]) == 2
    assert capsys.readouterr().err.strip() == f"robosight: error: input not found: {tmp_path / 'missing.mp4'}"


def test_a_source_with_no_readable_frame_serves_nothing_and_exits_1_with_its_reason(tmp_path, capsys):
    ok, jpg = cv2.imencode(".jpg", np.full((48, 64, 3), 128, np.uint8))
    cut = tmp_path / "cut.jpg"
    cut.write_bytes(jpg.tobytes()[: len(jpg) // 2])  # a copy interrupted half way
    assert main(["stream", "serve", str(cut), "--port", "0", "--fps", "0"]) == 1
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and "no frame of" in err[0] and "truncated JPEG" in err[0]
