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

import base64
import json
import os
import re
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from robosight.environment import environment
from robosight.errors import RobosightError, require_float, require_int
from robosight.frames import Frame
from robosight.tables import finite_percentile, format_cell

STREAM_PACKAGES = ("websockets", "aiohttp")
WIDTH, HEIGHT = 640, 480
#: Goals of the issue (ratios are ours / the baseline's).
SOURCE_RATIO_GOAL = 0.90
UNPACED_FPS_GOAL = 150.0
PACED_FPS = 30.0
PACED_P99_GOAL_MS = 15.0
STALLED_RATIO_GOAL = 0.95

_WAIT_S = 20.0  # bound on every setup wait (the sender's start includes Python's imports)
_STALLED_RCVBUF = 4096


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


# ----- the pieces ------------------------------------------------------------------------------------------
def free_port() -> int:
    """A TCP port free on 127.0.0.1 just now (the OS's pick)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def render_video(path: Path, n_frames: int = 90, fps: float = 30.0, seed: int = 0) -> tuple[Path, float]:
    """Write ``n_frames`` of the 640x480 demo marker scene (DICT_6X6_250) to ``path`` (mp4v); returns the
    path and the mean number of markers a detector finds per written frame (checked on the frames as
    rendered)."""
    import cv2

    from robosight.markers import MarkerDetector
    from robosight.synth.scenes import demo_scene

    scene = demo_scene(n_frames / fps, fps, seed)
    scene.supersample = 1  # 4 markers of 5 in view are found either way; 1 renders 10x faster
    if scene.camera.size != (WIDTH, HEIGHT):
        raise RobosightError(f"the demo scene is {scene.camera.size}, the bench needs {WIDTH}x{HEIGHT}")
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"mp4v"), fps, (WIDTH, HEIGHT))
    if not writer.isOpened():
        raise RobosightError(f"OpenCV cannot write an mp4v video to {path}")
    detector = MarkerDetector(scene.dictionary)
    found = 0
    try:
        for i in range(n_frames):
            image = scene.frame(i)[1].image
            found += len(detector(image, None))
            writer.write(image)
    finally:
        writer.release()
    return path, found / max(1, n_frames)


class SenderProcess:
    """``python -m robosight stream serve VIDEO --port P --fps F --loop`` in a child process; :meth:`stop`
    interrupts it (SIGINT, then kill) and reads how many frames it published."""

    def __init__(self, video: Path, fps: float, log_dir: Path) -> None:
        self.port = free_port()
        self.url = f"ws://127.0.0.1:{self.port}/"
        self._log = open(log_dir / f"sender-{self.port}.log", "w+b")  # noqa: SIM115 (closed in stop)
        self.published: int | None = None
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "robosight", "stream", "serve", str(video), "--port", str(self.port),
             "--fps", f"{fps:g}", "--loop"],
            stdin=subprocess.DEVNULL, stdout=self._log, stderr=subprocess.STDOUT, env=env,
        )
        try:
            self._wait_until_listening()
        except BaseException:
            self.stop()
            raise

    def _wait_until_listening(self) -> None:
        deadline = time.monotonic() + _WAIT_S
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RobosightError(f"the sender exited with {self.proc.returncode}: {self.output()[-500:]}")
            try:
                with socket.create_connection(("127.0.0.1", self.port), timeout=0.5):
                    return
            except OSError:
                time.sleep(0.05)
        raise RobosightError(f"the sender did not listen on 127.0.0.1:{self.port} within {_WAIT_S:g} s")

    def output(self) -> str:
        self._log.flush()
        self._log.seek(0)
        return self._log.read().decode("utf-8", "replace")

    def stop(self) -> None:
        """Interrupt (SIGINT: a clean stop that reports what it published), kill after 5 s. Safe twice."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(5.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5.0)
        if not self._log.closed:
            m = re.search(r"publishing (\d+) frame", self.output())
            self.published = int(m.group(1)) if m else None
            self._log.close()


class TimedSource:
    """Frames of ``source`` for ``warmup_s + seconds`` of wall time from its first frame; the last
    ``seconds`` are the counted part (``counted`` frames yielded between ``t_counted`` and ``t_end``,
    ``time.perf_counter()``; this process's CPU time then: ``cpu_counted``, ``cpu_end``; ``yielded_at``: their index → ``time.time()`` when yielded). When a frame is
    yielded, every earlier one has gone through the pipeline."""

    def __init__(self, source: Any, seconds: float, warmup_s: float) -> None:
        self.source, self.seconds, self.warmup_s = source, float(seconds), float(warmup_s)
        self.camera = getattr(source, "camera", None)
        self.counted = 0
        self.t_counted: float | None = None
        self.t_end: float | None = None
        self.cpu_counted = self.cpu_end = 0.0  # time.process_time() at t_counted and t_end
        self.yielded_at: dict[int, float] = {}  # frame index -> time.time() when the pipeline got it

    def __iter__(self) -> Iterator[Frame]:
        t_first = None
        try:
            for frame in self.source:
                now = time.perf_counter()
                if t_first is None:
                    t_first = now
                if now - t_first >= self.warmup_s + self.seconds:
                    break
                if now - t_first >= self.warmup_s:
                    if self.t_counted is None:
                        self.t_counted, self.cpu_counted = now, time.process_time()
                    self.counted += 1
                    self.yielded_at[frame.index] = time.time()
                yield frame
        finally:
            self.t_end, self.cpu_end = time.perf_counter(), time.process_time()

    @property
    def counted_s(self) -> float:
        if self.t_counted is None or self.t_end is None:
            return 0.0
        return self.t_end - self.t_counted

    def close(self) -> None:
        self.source.close()


class StampSink:
    """Passes each frame on to ``sink`` and keeps index → ``time.time()`` at its ``write()``."""

    def __init__(self, sink: Any) -> None:
        self.sink = sink
        self.written_at: dict[int, float] = {}

    def write(self, frame: Frame, result: Any) -> None:
        self.written_at[frame.index] = time.time()
        self.sink.write(frame, result)

    def close(self) -> None:
        self.sink.close()


class ReadingClient:
    """A browser stand-in on the live page's ``/ws`` (a thread, ``websockets`` sync client): counts JPEGs
    and, per record message, (perf_counter at receipt, time.time() at receipt, the record's ``t`` and
    ``index``)."""

    def __init__(self, url: str) -> None:
        from websockets.sync.client import connect

        self.jpegs = 0
        self.samples: list[tuple[float, float, float, int]] = []
        self.last_seq = 0
        self.error = ""
        self._stop = threading.Event()
        self._context = connect(url, open_timeout=5, close_timeout=1, max_size=1 << 24, compression=None,
                                proxy=None)
        self._conn = self._context.__enter__()  # websockets 15+: connect() is used as a context manager
        self._thread = threading.Thread(target=self._read, name="bench-reader", daemon=True)
        self._thread.start()

    def _read(self) -> None:
        while not self._stop.is_set():
            try:
                message = self._conn.recv(timeout=0.2)
            except TimeoutError:
                continue
            except Exception as exc:  # closed by the server (or by close())
                if not self._stop.is_set():
                    self.error = f"{type(exc).__name__}: {exc}"
                return
            now, perf = time.time(), time.perf_counter()
            if isinstance(message, bytes):
                self.jpegs += 1
                continue
            data = json.loads(message)
            if data.get("type") == "record":
                self.samples.append((perf, now, float(data["t"]), int(data["index"])))
                self.last_seq = int(data["seq"])

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        try:
            self._context.__exit__(None, None, None)
        except Exception:  # already closed by the server
            pass


class StalledClient:
    """A WebSocket client of the live page that completes the handshake and never reads again (receive
    buffer 4 KiB, set before connecting so that the TCP window stays small)."""

    def __init__(self, port: int, path: str = "/ws") -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        try:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, _STALLED_RCVBUF)
            self.sock.settimeout(5.0)
            self.sock.connect(("127.0.0.1", port))
            key = base64.b64encode(os.urandom(16)).decode()
            self.sock.sendall((f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
                               f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
                               "Sec-WebSocket-Version: 13\r\n\r\n").encode())
            head = b""
            while b"\r\n\r\n" not in head and len(head) < 8192:
                chunk = self.sock.recv(1)  # byte by byte: nothing of the stream itself is read
                if not chunk:
                    raise RobosightError("the live page closed a stalled client during the handshake")
                head += chunk
            if not head.startswith(b"HTTP/1.1 101"):
                raise RobosightError(f"the live page refused a WebSocket: {head[:80]!r}")
        except BaseException:
            self.sock.close()
            raise

    def close(self) -> None:
        self.sock.close()


def _wait(predicate: Callable[[], bool], what: str, timeout_s: float = _WAIT_S) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise RobosightError(f"stream bench: {what} within {timeout_s:g} s")
        time.sleep(0.01)


def _latency_summary(samples: list[float]) -> tuple[float, float, float]:
    return (finite_percentile(samples, 50), finite_percentile(samples, 99),
            max(samples) if samples else float("nan"))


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
        _wait(lambda: server.clients == stalled_clients + 1, "the live page's clients did not connect")
        source = WebSocketSource(sender_url, reconnect=False, open_timeout_s=_WAIT_S)
        timed = TimedSource(source, seconds, warmup_s)
        stage = MarkerDetectStage(MarkerDetector(dictionary))
        # A sender that stops sending without closing would leave the source waiting: a hard stop.
        watchdog = threading.Timer(warmup_s + seconds + _WAIT_S, source.close)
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
    t0 = timed.t_counted if timed.t_counted is not None else float("inf")
    counted = [(now, t, i) for perf, now, t, i in reader.samples if t0 <= perf]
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
        client_frames=len(counted), client_jpegs=reader.jpegs, latency_ms=_latency_summary(total_ms),
        to_pipeline_ms=_latency_summary(to_pipeline_ms), stages_ms=_latency_summary(stages_ms),
        to_client_ms=_latency_summary(to_client_ms),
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
        ("`dropped at source`: frames the WebSocketSource received (and decoded, in its receive thread) that "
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
        "- " + ", ".join(f"{k} {v}" for k, v in rep.environment.items()),
        "",
    ]
    return "\n".join(lines)

