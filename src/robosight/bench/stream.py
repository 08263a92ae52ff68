"""`robosight bench stream`: 640x480 JPEG over loopback WebSocket, measured in one run.

1. **Source alone.** :class:`~robosight.io.streams.WebSocketSource` (receive + decode, no stages)
   against a bare ``websockets`` ``recv()`` → ``cv2.imdecode`` loop, both fed by the same unpaced
   in-process sender (:mod:`robosight.io.streams.measure`), alternating ``repeats`` times. Goal: the
   median ratio >= 0.90.
2. **Sender → pipeline → live page.** A child process ``python -m robosight stream serve VIDEO --loop``
   (a 640x480 marker video rendered here, :func:`robosight.synth.scenes.demo_scene`) sends; this process
   runs ``WebSocketSource → MarkerDetectStage → LiveSink`` with :func:`robosight.pipeline.run_pipeline`;
   a reading client (a thread with the ``websockets`` sync client, standing in for a browser) takes the
   live page's ``/ws`` messages. Latency per frame = ``time.time()`` when the client received the
   frame's record message (sent right after its JPEG) minus the record's ``t``, the sender's capture time
   (same host, same clock): capture → sender's JPEG → socket → source decode → detection → live
   encoder (annotate + JPEG) → socket → client.

   - *A*: unpaced (``--fps 0``): pipeline frames/s. Goal >= 150.
   - *B*: paced at 30 frames/s: latency p50/p99/max. Goal p99 <= 15 ms.
   - *C*: as A, plus a stalled client on the live page (handshake done, never reads, 4 KiB receive
     buffer): pipeline frames/s against A's, A and C alternated twice, medians compared. Goal >= 0.95;
     the stalled client's drops are reported.

The first ``warmup_s`` of each pipeline run (connections, first frames) are run but not counted. The
bench asserts nothing about times; it reports them (:func:`format_stream_report`).
"""

from __future__ import annotations

import statistics
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from robosight.bench.stream_parts import (
    HEIGHT,
    WAIT_S,
    WIDTH,
    ReadingClient,
    SenderProcess,
    StalledClient,
    StampSink,
    TimedSource,
    latency_summary,
    render_video,
    wait_until,
)
from robosight.environment import environment, environment_line
from robosight.errors import require_float, require_int
from robosight.tables import format_cell

STREAM_PACKAGES = ("websockets", "aiohttp")
#: Goals of the issue (ratios are ours / the baseline's).
SOURCE_RATIO_GOAL = 0.90
UNPACED_FPS_GOAL = 150.0
PACED_FPS = 30.0
PACED_P99_GOAL_MS = 15.0
STALLED_RATIO_GOAL = 0.95



# ----- reports ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SourceRun:
    """One alternation of table 1: frames/s of the bare loop and of the source, same sender."""

    bare_fps: float
    source_fps: float
    bare_cpu_s: float
    source_cpu_s: float

    @property
    def ratio(self) -> float:
        return self.source_fps / self.bare_fps if self.bare_fps > 0 else float("nan")


@dataclass(frozen=True)
class PipelineRun:
    """One sender → pipeline → live page run (counted part only, after the warm-up).

    ``pipeline_fps``: frames the pipeline processed per second of wall time. ``client_frames``: record
    messages the reading client got (each after its JPEG). ``latency_ms``: (p50, p99, max) of those
    frames' capture → client latency, split into ``to_pipeline_ms`` (capture → the pipeline took the frame
    from the source: sender, socket, decode), ``stages_ms`` (→ the live sink's ``write()``) and
    ``to_client_ms`` (→ the client had the record: live page, socket, client); ``client_jpegs``: JPEGs it got in the whole run. ``source_received`` / ``source_dropped``: messages the sender sent
    on this connection and those the source replaced before the pipeline took them (whole run).
    ``stage_ms_per_frame``: the stages' time per frame (whole run); ``cpu_ms_per_frame``: this process's
    CPU time (all its threads: source, stages, live page, reading client) per counted frame.
    ``stalled``: the stalled client's counters (:meth:`LiveServer.client_stats`) after the run, None
    when it had none (or it was cut: see ``cut``)."""

    label: str
    paced_fps: float
    seconds: float
    frames_processed: int
    frames_skipped: int
    pipeline_fps: float
    client_frames: int
    client_jpegs: int
    latency_ms: tuple[float, float, float]
    to_pipeline_ms: tuple[float, float, float]
    stages_ms: tuple[float, float, float]
    to_client_ms: tuple[float, float, float]
    source_received: int
    source_dropped: int
    live_written: int
    stalled_clients: int = 0
    stalled: dict[str, Any] | None = None
    cut: int = 0
    stage_ms_per_frame: float = float("nan")
    cpu_ms_per_frame: float = float("nan")
    client_error: str = ""


@dataclass(frozen=True)
class StreamBenchReport:
    width: int
    height: int
    seconds: float
    repeats: int
    warmup_s: float
    source_seconds: float
    jpeg_bytes: int
    source_runs: tuple[SourceRun, ...]
    runs: tuple[PipelineRun, ...]
    sender_published: dict[str, int | None] = field(default_factory=dict)
    dictionary: str = "6x6_250"
    markers_per_frame: float = float("nan")
    environment: dict[str, str] = field(default_factory=dict)

    @property
    def source_ratio(self) -> float:
        return statistics.median(r.ratio for r in self.source_runs) if self.source_runs else float("nan")

    def runs_named(self, prefix: str) -> list[PipelineRun]:
        return [r for r in self.runs if r.label.startswith(prefix)]

    @property
    def unpaced_fps(self) -> float:
        a = [r.pipeline_fps for r in self.runs_named("A")]
        return statistics.median(a) if a else float("nan")

    @property
    def stalled_fps(self) -> float:
        c = [r.pipeline_fps for r in self.runs_named("C")]
        return statistics.median(c) if c else float("nan")

    @property
    def stalled_ratio(self) -> float:
        a = self.unpaced_fps
        return self.stalled_fps / a if a > 0 else float("nan")

    @property
    def paced(self) -> PipelineRun | None:
        b = self.runs_named("B")
        return b[0] if b else None


def run_pipeline_once(sender_url: str, label: str, paced_fps: float, seconds: float, warmup_s: float,
                      stalled_clients: int = 0, dictionary: str = "6x6_250") -> PipelineRun:
    """One run: ``WebSocketSource(sender_url) → MarkerDetectStage → LiveSink`` for ``warmup_s + seconds``,
    with one reading client on the live page and ``stalled_clients`` stalled ones (connected first)."""
    from robosight.io.live import LiveServer, LiveSink
    from robosight.io.sinks import pose_record
    from robosight.io.streams import WebSocketSource
    from robosight.markers import MarkerDetector
    from robosight.markers.stage import MarkerDetectStage
    from robosight.pipeline import run_pipeline
    from robosight.viz import annotate_markers

    # A stalled client must stay stalled for the whole run (not be cut half-way), so the send timeout
    # outlasts it; the default (5 s) cuts it, which is the server's other defence.
    server = LiveServer(send_timeout_s=warmup_s + seconds + 10.0, max_clients=stalled_clients + 2)
    stalled: list[StalledClient] = []
    reader: ReadingClient | None = None
    source = None
    try:
        sink = LiveSink(server, record=pose_record, annotate=annotate_markers, keep_serving=True)
        port = int(server.port or 0)
        stalled = [StalledClient(port) for _ in range(stalled_clients)]
        reader = ReadingClient(f"ws://127.0.0.1:{port}/ws")
        wait_until(lambda: server.clients == stalled_clients + 1, "the live page's clients did not connect")
        source = WebSocketSource(sender_url, reconnect=False, open_timeout_s=WAIT_S)
        timed = TimedSource(source, seconds, warmup_s)
        stage = MarkerDetectStage(MarkerDetector(dictionary))
        # A sender that stops sending without closing would leave the source waiting: a hard stop.
        watchdog = threading.Timer(warmup_s + seconds + WAIT_S, source.close)
        watchdog.daemon = True
        watchdog.start()
        try:
            stamps = StampSink(sink)
            stats = run_pipeline(timed, [stage], [stamps])
        finally:
            watchdog.cancel()
        # The last frames may still be on their way to the client: give it (bounded) time to get the newest.
        written = server.written
        deadline = time.monotonic() + 2.0
        while reader.last_seq < written and not reader.error and time.monotonic() < deadline:
            time.sleep(0.01)
        client_stats = server.client_stats()
        live_stats = server.stats()
        src = source.stats
    finally:
        if reader is not None:
            reader.close()
        for s in stalled:
            s.close()
        if source is not None:
            source.close()
        server.stop()
    # The client's records of the frames the counted part yielded (a warm-up frame's record can arrive
    # after the counted part began: it is not one of them).
    counted = [(now, t, i) for _, now, t, i in reader.samples if i in timed.yielded_at]
    total_ms = [1000.0 * (now - t) for now, t, _ in counted]
    # The split: capture -> the pipeline took the frame -> the stages were done -> the client had it.
    got, wrote = timed.yielded_at, stamps.written_at
    split = [(t, got[i], wrote[i], now) for now, t, i in counted if i in got and i in wrote]
    to_pipeline_ms = [1000.0 * (b - a) for a, b, _, _ in split]
    stages_ms = [1000.0 * (c - b) for _, b, c, _ in split]
    to_client_ms = [1000.0 * (d - c) for _, _, c, d in split]
    stalled_stats = None
    if stalled_clients:
        by_number = sorted(client_stats, key=lambda c: c["client"])
        stalled_stats = by_number[0] if len(by_number) > 1 else None  # the stalled one connected first
    return PipelineRun(
        label=label, paced_fps=paced_fps, seconds=timed.counted_s, frames_processed=timed.counted,
        frames_skipped=stats.frames_skipped,
        pipeline_fps=timed.counted / timed.counted_s if timed.counted_s > 0 else 0.0,
        client_frames=len(counted), client_jpegs=reader.jpegs, latency_ms=latency_summary(total_ms),
        to_pipeline_ms=latency_summary(to_pipeline_ms), stages_ms=latency_summary(stages_ms),
        to_client_ms=latency_summary(to_client_ms),
        source_received=int(src["received"]), source_dropped=int(src["dropped"]),
        live_written=int(live_stats["written"]), stalled_clients=stalled_clients, stalled=stalled_stats,
        cut=int(live_stats["cut"]),
        stage_ms_per_frame=1000.0 * stats.processing_time_s / max(1, stats.frames_processed),
        cpu_ms_per_frame=1000.0 * (timed.cpu_end - timed.cpu_counted) / timed.counted if timed.counted else float("nan"),
        client_error=reader.error,
    )


def run_stream_bench(seconds: float = 5.0, repeats: int = 5, source_seconds: float = 2.0,
                     warmup_s: float = 0.5, n_video_frames: int = 90,
                     progress: Callable[[str], None] | None = None) -> StreamBenchReport:
    """All three parts in one run (see the module docstring). ``seconds``: counted length of each pipeline
    run (0 < seconds <= 600); ``repeats`` (>= 1): alternations of the source-alone table,
    ``source_seconds`` each. ``progress(text)`` is told what runs next. :class:`InputError` for values out
    of range; :class:`RobosightError` when the loopback setup fails."""
    from robosight.io.streams.measure import bare_loop_rate, scene_jpeg, source_rate
    from robosight.io.streams.ws_source import import_websockets

    seconds = require_float("seconds", seconds, maximum=600.0, above=0)
    repeats = require_int("repeats", repeats, 1)
    source_seconds = require_float("source_seconds", source_seconds, above=0)
    warmup_s = require_float("warmup_s", warmup_s, 0)
    n_video_frames = require_int("n_video_frames", n_video_frames, 2)
    import_websockets()
    say = progress or (lambda text: None)

    jpeg = scene_jpeg(WIDTH, HEIGHT)
    source_runs = []
    for i in range(repeats):
        say(f"source alone {i + 1}/{repeats}")
        bare = bare_loop_rate(jpeg, source_seconds)
        ours = source_rate(jpeg, source_seconds)
        source_runs.append(SourceRun(bare.fps, ours.fps, bare.cpu_s, ours.cpu_s))

    runs: list[PipelineRun] = []
    published: dict[str, int | None] = {}
    with tempfile.TemporaryDirectory(prefix="robosight-bench-stream-") as tmp:
        say("rendering the marker video")
        video, markers_per_frame = render_video(Path(tmp) / "markers.mp4", n_video_frames)
        sender = SenderProcess(video, 0.0, Path(tmp))
        try:
            for k in (1, 2):
                say(f"run A{k}: unpaced")
                runs.append(run_pipeline_once(sender.url, f"A{k}", 0.0, seconds, warmup_s))
                say(f"run C{k}: unpaced, stalled client")
                runs.append(run_pipeline_once(sender.url, f"C{k}", 0.0, seconds, warmup_s, stalled_clients=1))
        finally:
            sender.stop()
        published["unpaced"] = sender.published
        sender = SenderProcess(video, PACED_FPS, Path(tmp))
        try:
            say(f"run B: paced at {PACED_FPS:g} frames/s")
            runs.append(run_pipeline_once(sender.url, "B", PACED_FPS, seconds, warmup_s))
        finally:
            sender.stop()
        published["paced"] = sender.published
    return StreamBenchReport(WIDTH, HEIGHT, seconds, repeats, warmup_s, source_seconds, len(jpeg),
                             tuple(source_runs), tuple(runs),
                             published, "6x6_250", markers_per_frame, environment(STREAM_PACKAGES))


# ----- the report ------------------------------------------------------------------------------------------
def _median_cpu(rep: StreamBenchReport, prefix: str) -> float:
    values = [r.cpu_ms_per_frame for r in rep.runs_named(prefix) if np.isfinite(r.cpu_ms_per_frame)]
    return statistics.median(values) if values else float("nan")


def _verdict(ok: bool | None) -> str:
    return "–" if ok is None else ("met" if ok else "missed")


def _check(value: float, goal: float, at_least: bool) -> bool | None:
    if not np.isfinite(value):
        return None
    return bool(value >= goal) if at_least else bool(value <= goal)


def format_stream_report(rep: StreamBenchReport) -> str:
    """Markdown: the source-alone table, the pipeline runs, the stalled-client comparison, the goals
    beside the figures, and the machine."""
    f = format_cell
    lines = [
        f"# Streams: {rep.width}x{rep.height} JPEG over loopback WebSocket",
        "",
        "## 1. WebSocketSource alone vs a bare websockets loop",
        "",
        (f"Both receive the same {rep.jpeg_bytes / 1000:.0f} KB JPEG from one unpaced in-process sender "
         "(`robosight.io.streams.measure.BlastServer`) and decode it; the bare loop is `websockets` "
         "`recv()` → `cv2.imdecode`, nothing else. Alternated, "
         f"{rep.repeats} time(s), {f(rep.source_seconds, 1)} s each; CPU = this process's (sender included)."),
        "",
        "| run | bare loop frames/s | WebSocketSource frames/s | ratio | bare CPU s | source CPU s |",
        "|---|---|---|---|---|---|",
    ]
    for i, sr in enumerate(rep.source_runs, 1):
        lines.append(f"| {i} | {f(sr.bare_fps, 0)} | {f(sr.source_fps, 0)} | {f(sr.ratio, 3)} | "
                     f"{f(sr.bare_cpu_s, 2)} | {f(sr.source_cpu_s, 2)} |")
    ratio = rep.source_ratio
    lines += [
        f"| **median** | | | **{f(ratio, 3)}** | | |",
        "",
        f"Goal: median ratio >= {SOURCE_RATIO_GOAL:.2f}: **{_verdict(_check(ratio, SOURCE_RATIO_GOAL, True))}**.",
        "",
        "## 2. Sender → pipeline (markers) → live page",
        "",
        ("Sender: a child process `python -m robosight stream serve markers.mp4 --loop` (the demo marker "
         f"scene, DICT_{rep.dictionary.upper()}, {f(rep.markers_per_frame, 1)} markers per frame). "
         "Pipeline, in this process: `WebSocketSource` → `MarkerDetectStage` → `LiveSink` (record "
         "`pose_record`, picture `annotate_markers`), `run_pipeline`. A reading client (a thread, "
         "`websockets` sync client) on the live page's `/ws` stands in for the browser. Latency = "
         "receipt of a frame's record message (sent after its JPEG) by that client − the sender's capture "
         "time (`time.time()`, one host). "
         f"Each run: {f(rep.warmup_s, 1)} s warm-up (not counted), then {f(rep.seconds, 1)} s counted."),
        "",
        ("| run | sender | live clients | pipeline frames/s | frames processed | client got | "
         "latency p50 ms | p99 ms | max ms | sent to source | dropped at source | stage ms/frame | CPU ms/frame |"),
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in sorted(rep.runs, key=lambda r: r.label):
        sender = "unpaced" if r.paced_fps == 0 else f"{f(r.paced_fps, 0)} fps"
        clients = "1 reading" + (f" + {r.stalled_clients} stalled" if r.stalled_clients else "")
        p50, p99, mx = r.latency_ms
        lines.append(
            f"| {r.label} | {sender} | {clients} | {f(r.pipeline_fps, 1)} | {r.frames_processed} | "
            f"{r.client_frames} | {f(p50, 2)} | {f(p99, 2)} | {f(mx, 2)} | {r.source_received} | "
            f"{r.source_dropped} | {f(r.stage_ms_per_frame, 2)} | {f(r.cpu_ms_per_frame, 2)} |")
    lines += [
        "",
        ("Where the latency goes, per frame the client got (p50 / p99 ms): capture → the pipeline took the "
         "frame from the source (sender's JPEG, socket, receive, decode, latest-wins slot); → the stages "
         "were done (the live sink's `write()`); → the client had its record (the live page's poll, "
         "annotate + JPEG, socket, client). Percentiles of each part separately: they do not add up."),
        "",
        "| run | capture → pipeline p50 | p99 | stages p50 | p99 | live page → client p50 | p99 |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in sorted(rep.runs, key=lambda r: r.label):
        lines.append(f"| {r.label} | {f(r.to_pipeline_ms[0], 2)} | {f(r.to_pipeline_ms[1], 2)} | "
                     f"{f(r.stages_ms[0], 2)} | {f(r.stages_ms[1], 2)} | "
                     f"{f(r.to_client_ms[0], 2)} | {f(r.to_client_ms[1], 2)} |")
    b = rep.paced
    p99 = b.latency_ms[1] if b is not None else float("nan")
    lines += [
        "",
        "| goal | figure | verdict |",
        "|---|---|---|",
        (f"| unpaced pipeline >= {UNPACED_FPS_GOAL:g} frames/s (median of A) | {f(rep.unpaced_fps, 1)} | "
         f"{_verdict(_check(rep.unpaced_fps, UNPACED_FPS_GOAL, True))} |"),
        (f"| at {PACED_FPS:g} fps, p99 capture → live client <= {PACED_P99_GOAL_MS:g} ms (B) | {f(p99, 2)} ms | "
         f"{_verdict(_check(p99, PACED_P99_GOAL_MS, False))} |"),
        (f"| stalled client: pipeline rate C / A >= {STALLED_RATIO_GOAL:.2f} (medians) | "
         f"{f(rep.stalled_fps, 1)} / {f(rep.unpaced_fps, 1)} = {f(rep.stalled_ratio, 3)} | "
         f"{_verdict(_check(rep.stalled_ratio, STALLED_RATIO_GOAL, True))} |"),
        (f"| (no goal) this process's CPU per frame, C / A (medians) | {f(_median_cpu(rep, 'C'), 2)} / "
         f"{f(_median_cpu(rep, 'A'), 2)} ms | |"),
        "",
        ("`dropped at source`: frames the WebSocketSource received (never decoded: it decodes only frames it delivers) that "
         "a newer one replaced before the pipeline took them. The unpaced sender encodes frames as fast as "
         "it can whether or not a client takes them (its total below), on the same machine."),
        "",
        "## 3. The stalled client (runs C)",
        "",
        ("A raw TCP socket (4 KiB receive buffer) that completes the WebSocket handshake on `/ws` and never "
         "reads; connected before the reading client. The live server's send timeout outlasts the run, so "
         "it stays connected and stalled throughout. Its counters from `LiveServer.client_stats()` at the "
         "end of the run (whole run, warm-up included):"),
        "",
        "| run | frames written | stalled: sent | stalled: dropped | stalled: stuck in one send for s | clients cut |",
        "|---|---|---|---|---|---|",
    ]
    for r in rep.runs_named("C"):
        s = r.stalled or {}
        stuck = s.get("sending_for_s")
        lines.append(f"| {r.label} | {r.live_written} | {s.get('sent', '–')} | {s.get('dropped', '–')} | "
                     f"{'–' if stuck is None else f(float(stuck), 2)} | {r.cut} |")
    pub = ", ".join(f"{k} {'?' if v is None else v}" for k, v in rep.sender_published.items())
    lines += [
        "",
        f"- frames the sender processes published in all (they publish whether or not a client takes them): {pub}",
        environment_line(rep.environment),
        "",
    ]
    return "\n".join(lines)

