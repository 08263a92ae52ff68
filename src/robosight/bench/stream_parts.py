"""The parts of `robosight bench stream` (:mod:`robosight.bench.stream`): the sender child process, a
source that stamps when the pipeline took each frame, the reading and the stalled live-page clients."""

from __future__ import annotations

import base64
import json
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from robosight.errors import RobosightError
from robosight.frames import Frame
from robosight.tables import finite_percentile

WIDTH, HEIGHT = 640, 480
WAIT_S = 20.0
"""Bound on every setup wait, seconds (the sender's start includes Python's imports)."""
STALLED_RCVBUF = 4096
"""Receive buffer of the stalled client's socket, bytes."""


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
        self.final_output = ""  # what it printed, read at stop()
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
        deadline = time.monotonic() + WAIT_S
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RobosightError(f"the sender exited with {self.proc.returncode}: {self.output()[-500:]}")
            try:
                with socket.create_connection(("127.0.0.1", self.port), timeout=0.5):
                    return
            except OSError:
                time.sleep(0.05)
        raise RobosightError(f"the sender did not listen on 127.0.0.1:{self.port} within {WAIT_S:g} s")

    def output(self) -> str:
        self._log.flush()
        self._log.seek(0)
        return self._log.read().decode("utf-8", "replace")

    def stop(self) -> None:
        """Interrupt (SIGINT: a clean stop that reports what it published), kill after 15 s. Safe twice."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(15.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5.0)
        if not self._log.closed:
            self.final_output = self.output()
            m = re.search(r"(?:publishing|sent) (\d+) frame", self.final_output)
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
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, STALLED_RCVBUF)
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


def wait_until(predicate: Callable[[], bool], what: str, timeout_s: float = WAIT_S) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise RobosightError(f"stream bench: {what} within {timeout_s:g} s")
        time.sleep(0.01)


def latency_summary(samples: list[float]) -> tuple[float, float, float]:
    return (finite_percentile(samples, 50), finite_percentile(samples, 99),
            max(samples) if samples else float("nan"))
