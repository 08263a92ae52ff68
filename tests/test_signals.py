"""Interrupted runs: SIGINT exits 130 and SIGTERM 143 after a clean shutdown (the MP4 plays, every JSONL
line is complete); SIGKILL cannot be handled, and then the previous good files are untouched and only a
hidden temporary file is left. Each run is a real ``robosight demo`` process on the synthetic scene."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import pytest

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")

START_TIMEOUT_S = 120.0  # bounded waits only; nothing here asserts a duration


def _start(out: Path, *extra: str) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "robosight", "demo", "--out", str(out), "--duration", "60", "--no-progress", *extra]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})


def _wait_for_records(out: Path, proc: subprocess.Popen, n: int = 5) -> None:
    """Until the run's hidden temporary poses file holds ``n`` lines (the run is under way)."""
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()
        for tmp in out.glob(".poses.*"):
            try:
                if tmp.read_text(encoding="utf-8").count("\n") >= n:
                    return
            except FileNotFoundError:
                pass
        time.sleep(0.05)
    proc.kill()
    pytest.fail("the demo did not start writing records in time")


def _video_frames(path: Path) -> int:
    cap = cv2.VideoCapture(str(path))
    n = 0
    while cap.read()[0]:
        n += 1
    cap.release()
    return n


def _records(path: Path) -> list[dict]:
    lines = path.read_text(encoding="utf-8").splitlines()
    return [json.loads(line) for line in lines]  # every line complete: json.loads would fail otherwise


@pytest.mark.parametrize("signum,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)], ids=["SIGINT", "SIGTERM"])
def test_a_signal_stops_the_run_cleanly_with_its_exit_code(tmp_path, signum, code):
    out = tmp_path / "run"
    proc = _start(out)
    _wait_for_records(out, proc)
    proc.send_signal(signum)
    stdout, stderr = proc.communicate(timeout=START_TIMEOUT_S)
    assert proc.returncode == code, stderr
    assert "interrupted after" in stderr and "Traceback" not in stderr
    records = _records(out / "poses.jsonl")
    assert "header" in records[0] and len(records) >= 5  # header + the 4 frames seen before the signal, or more
    frames = len(records) - 1
    assert _video_frames(out / "demo.mp4") == frames  # finalised: plays, one frame per record
    assert not list(out.glob(".*")), "no temporary file is left after a clean shutdown"


def test_a_second_ctrl_c_aborts_at_once_and_still_closes_the_files(tmp_path):
    out = tmp_path / "run"
    proc = _start(out)
    _wait_for_records(out, proc)
    proc.send_signal(signal.SIGINT)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=START_TIMEOUT_S)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    records = _records(out / "poses.jsonl")
    assert _video_frames(out / "demo.mp4") == len(records) - 1


def test_sigkill_leaves_the_previous_good_run_untouched(tmp_path):
    out = tmp_path / "run"
    first = subprocess.run([sys.executable, "-m", "robosight", "demo", "--out", str(out), "--duration", "0.5",
                            "--no-progress"], capture_output=True, text=True, timeout=START_TIMEOUT_S)
    assert first.returncode == 0, first.stderr
    before = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in out.iterdir()}
    assert set(before) == {"poses.jsonl", "demo.mp4", "summary.md", "camera.yaml"}
    proc = _start(out, "--overwrite")
    _wait_for_records(out, proc)
    proc.kill()
    proc.communicate(timeout=START_TIMEOUT_S)
    after = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in out.iterdir() if not p.name.startswith(".")}
    assert after == before  # the new run never reached the targets
    assert list(out.glob(".poses.*"))  # what SIGKILL leaves: the hidden temporary file (documented)


def test_a_rerun_without_overwrite_is_refused_before_any_work(tmp_path):
    out = tmp_path / "run"
    args = [sys.executable, "-m", "robosight", "demo", "--out", str(out), "--duration", "0.3", "--no-progress"]
    assert subprocess.run(args, capture_output=True, timeout=START_TIMEOUT_S).returncode == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    again = subprocess.run(args, capture_output=True, text=True, timeout=START_TIMEOUT_S)
    assert again.returncode == 2
    assert again.stderr.strip().count("\n") == 0 and "--overwrite" in again.stderr
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


@pytest.mark.parametrize("signum, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_one_signal_stops_a_run_waiting_on_a_silent_stream(tmp_path, signum, code):
    """A live stream that connects and never sends a frame: the run waits in the source, not between
    frames; the first signal must still end it (the source is woken), with the signal's exit code."""
    import threading

    from websockets.sync.server import serve

    release = threading.Event()

    def silent(ws):  # accept, then send nothing until the test ends
        release.wait(START_TIMEOUT_S)

    with serve(silent, "127.0.0.1", 0) as server:
        port = server.socket.getsockname()[1]
        threading.Thread(target=server.serve_forever, daemon=True).start()
        cmd = [sys.executable, "-m", "robosight", "detect", f"ws://127.0.0.1:{port}/", "--model", "hog",
               "--out", str(tmp_path / "o"), "--no-progress"]
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                env={**os.environ, "PYTHONUNBUFFERED": "1"})
        try:
            deadline = time.monotonic() + START_TIMEOUT_S
            while time.monotonic() < deadline and proc.poll() is None and not _connected(port):
                time.sleep(0.05)
            time.sleep(0.5)  # connected: the run is past its start-up, waiting for its first frame
            proc.send_signal(signum)
            out, err = proc.communicate(timeout=60)  # one signal: no second one, no kill
        finally:
            release.set()
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
            server.shutdown()
    assert proc.returncode == code, err
    assert "interrupted" in err and "after 0 frame(s)" in err and "Traceback" not in err


def _connected(port: int) -> bool:
    """Whether a TCP connection to ``port`` from another process exists (Linux /proc/net/tcp)."""
    try:
        rows = Path("/proc/net/tcp").read_text().splitlines()[1:]
    except OSError:
        return True  # no /proc: the fixed wait above has to do
    hexport = f"{port:04X}"
    return any(r.split()[1].endswith(":" + hexport) and r.split()[3] == "01" for r in rows)


@pytest.mark.parametrize("signum,code,word", [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated")])
def test_a_signal_outside_a_pipeline_is_said_with_its_own_exit_code(tmp_path, capsys, monkeypatch, signum, code, word):
    """A command that runs no pipeline (here track eval, its scoring stubbed to receive the signal): Typer
    would turn the interrupt into a silent exit 130, SIGTERM's too; main says it, 130 for SIGINT, 143 for SIGTERM."""
    import robosight.track.evaluate as evaluate
    from robosight.cli import main
    from robosight.pipeline import Terminated

    def interrupted(*args, **kwargs):
        raise Terminated(signum) if signum == signal.SIGTERM else KeyboardInterrupt

    seq = tmp_path / "Toy-01"
    (seq / "det").mkdir(parents=True)
    (seq / "gt").mkdir()
    (seq / "seqinfo.ini").write_text("[Sequence]\nname=Toy-01\nimDir=img1\nframeRate=25\nseqLength=2\n"
                                     "imWidth=640\nimHeight=480\nimExt=.jpg\n")
    (seq / "det" / "det.txt").write_text("1,-1,10,10,20,40,0.9,-1,-1,-1\n")
    (seq / "gt" / "gt.txt").write_text("1,1,10,10,20,40,1,-1,-1,-1\n")
    monkeypatch.setattr(evaluate, "evaluate_mot", interrupted)
    assert main(["track", "eval", "--data", str(tmp_path)]) == code
    assert capsys.readouterr().err.strip() == f"robosight: {word}"
