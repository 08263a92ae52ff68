"""`robosight bench stream`: a short run whose counts must hold (frames processed, frames the client got,
latencies, the stalled client's drops), the report's tables, and the CLI's flag checks. Never how fast
anything was; every wait is bounded and the sender processes are gone at the end."""

from __future__ import annotations

import math
import os
import threading
from pathlib import Path

import pytest

pytest.importorskip("aiohttp", reason="aiohttp not installed (pip install 'robosight[stream]')")
pytest.importorskip("websockets", reason="websockets not installed (pip install 'robosight[stream]')")

from robosight.bench.stream import (  # noqa: E402
    SenderProcess,
    format_stream_report,
    render_video,
    run_stream_bench,
)
from robosight.cli import main  # noqa: E402

_BOUND_S = 180.0  # the short run takes seconds; this only stops a hang from blocking the suite


def _children() -> list[int]:
    """Pids of this process's live child processes (Linux /proc; [] elsewhere)."""
    me, out = os.getpid(), []
    if not Path("/proc").is_dir():
        return out
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        if int(fields[1]) == me and fields[0] != "Z":
            out.append(int(entry.name))
    return out


def _bounded(fn, timeout_s: float = _BOUND_S):
    """``fn()`` in a thread, failing the test if it has not returned within ``timeout_s``."""
    box: dict = {}

    def run() -> None:
        try:
            box["value"] = fn()
        except BaseException as exc:  # re-raised in the test's thread
            box["error"] = exc

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    thread.join(timeout_s)
    assert not thread.is_alive(), f"the bench did not finish within {timeout_s:g} s"
    if "error" in box:
        raise box["error"]
    return box["value"]


@pytest.fixture(scope="module")
def report():
    before = set(_children())
    try:
        rep = _bounded(lambda: run_stream_bench(seconds=0.6, repeats=1, source_seconds=0.3, warmup_s=0.2,
                                                n_video_frames=20))
    finally:
        leftover = set(_children()) - before
    assert not leftover, f"child processes left running: {sorted(leftover)}"
    return rep


def test_the_source_alone_table_has_one_pair_of_rates_per_repeat(report):
    assert len(report.source_runs) == 1
    r = report.source_runs[0]
    assert r.bare_fps > 0 and r.source_fps > 0 and r.ratio > 0


def test_every_pipeline_run_processes_frames_and_the_client_gets_at_most_those(report):
    labels = sorted(r.label for r in report.runs)
    assert labels == ["A1", "A2", "B", "C1", "C2"]
    for r in report.runs:
        what = (f"{r.label}: processed {r.frames_processed}, written {r.live_written}, client got "
                f"{r.client_frames} counted records and {r.client_jpegs} JPEGs, client error {r.client_error!r}")
        assert r.frames_processed > 0 and r.pipeline_fps > 0, what
        assert r.frames_skipped == 0, what
        assert r.cpu_ms_per_frame > 0 and r.stage_ms_per_frame > 0, what
        assert 0 < r.client_frames <= r.frames_processed, what
        # Everything the pipeline took came from the sender, on this connection.
        assert r.live_written <= r.source_received
        for value in (*r.latency_ms, *r.to_pipeline_ms, *r.stages_ms, *r.to_client_ms):
            assert math.isfinite(value) and value > 0, what
        p50, p99, mx = r.latency_ms
        assert p50 <= p99 <= mx


def test_the_stalled_client_loses_frames_but_stays_counted(report):
    for r in report.runs_named("C"):
        assert r.stalled_clients == 1
        if r.stalled is None:  # it was cut instead of left stalled
            assert r.cut >= 1
        else:
            assert r.stalled["dropped"] > 0
            assert r.stalled["sent"] + r.stalled["dropped"] <= r.live_written
    for r in report.runs_named("A"):
        assert r.stalled_clients == 0 and r.stalled is None


def test_the_report_has_the_tables_and_the_goals(report):
    text = format_stream_report(report)
    for heading in ("## 1. WebSocketSource alone", "## 2. Sender → pipeline", "## 3. The stalled client"):
        assert heading in text
    for goal in (">= 0.90", ">= 150 frames/s", "<= 15 ms", ">= 0.95"):
        assert goal in text
    assert "| A1 | unpaced | 1 reading |" in text and "| C2 | unpaced | 1 reading + 1 stalled |" in text
    assert "websockets" in text and "aiohttp" in text  # the environment line


def test_a_sender_process_is_stopped_and_reports_what_it_published(tmp_path):
    video, markers = render_video(tmp_path / "v.mp4", n_frames=4)
    assert markers > 0
    sender = SenderProcess(video, 30.0, tmp_path)
    try:
        assert sender.proc.poll() is None
    finally:
        sender.stop()
    assert sender.proc.poll() is not None
    assert sender.published is not None and sender.published >= 0, sender.final_output


@pytest.mark.parametrize("args, message", [
    (["--seconds", "0"], "--seconds"),
    (["--seconds", "601"], "--seconds"),
    (["--seconds", "nan"], "--seconds"),
    (["--repeats", "0"], "--repeats"),
])
def test_bench_stream_flags_are_checked(capsys, args, message):
    assert main(["bench", "stream", *args]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


def test_bench_stream_refuses_an_existing_out_file_before_running(tmp_path, capsys):
    out = tmp_path / "stream.md"
    out.write_text("old")
    assert main(["bench", "stream", "--out", str(out)]) == 2
    assert out.read_text() == "old"
