"""Speed of the WebSocket source against a bare ``websockets`` loop, measured in the same run, and its
capture-to-delivery latency; the pieces a ``robosight bench stream`` can call.

Every sender here runs in a thread of this process on 127.0.0.1, so the figures include the sender's
share of the CPU; compare them only with each other, on the same machine.
"""

from __future__ import annotations

import asyncio
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from robosight.frames import Frame
from robosight.io.streams.sender import StreamServer
from robosight.io.streams.wire import encode_frame
from robosight.io.streams.ws_source import WebSocketSource, import_websockets


@dataclass(frozen=True)
class Rate:
    """``frames`` decoded in ``seconds`` of wall time (``fps`` frames per second), using ``cpu_s`` seconds of
    this process's CPU time (sender included)."""

    frames: int
    seconds: float
    cpu_s: float = 0.0

    @property
    def fps(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else 0.0


@dataclass(frozen=True)
class Latency:
    """Capture (sender's time.time()) to delivery (decoded, on the receiver's clock) in milliseconds."""

    frames: int
    p50_ms: float
    p99_ms: float
    max_ms: float


def synthetic_scene(width: int = 640, height: int = 480, seed: int = 0) -> np.ndarray:
    """A BGR test scene (gradient, shapes, mild noise) whose JPEG at quality 80 is about 30 KB at 640x480."""
    rng = np.random.default_rng(seed)
    x = np.linspace(0, 1, width, dtype=np.float32)[None, :]
    y = np.linspace(0, 1, height, dtype=np.float32)[:, None]
    image = np.stack([120 + 80 * x + 0 * y, 90 + 100 * y + 0 * x, 160 - 60 * x * y], axis=2).astype(np.uint8)
    for _ in range(40):
        p = (int(rng.integers(0, width)), int(rng.integers(0, height)))
        colour = tuple(int(c) for c in rng.integers(0, 256, 3))
        if rng.random() < 0.5:
            cv2.circle(image, p, int(rng.integers(5, 60)), colour, -1)
        else:
            q = (p[0] + int(rng.integers(10, 120)), p[1] + int(rng.integers(10, 90)))
            cv2.rectangle(image, p, q, colour, -1)
    noise = rng.normal(0, 4, image.shape)
    return np.clip(image + noise, 0, 255).astype(np.uint8)


def scene_jpeg(width: int = 640, height: int = 480, quality: int = 80) -> bytes:
    """The JPEG of :func:`synthetic_scene`."""
    return cv2.imencode(".jpg", synthetic_scene(width, height), [cv2.IMWRITE_JPEG_QUALITY, quality])[1].tobytes()


class BlastServer:
    """A bare ``websockets`` server (compression off) that sends ``jpeg`` as framed messages to each client
    as fast as it takes them, until the client leaves or :meth:`stop`. ``url`` after :meth:`start`."""

    def __init__(self, jpeg: bytes) -> None:
        self._websockets = import_websockets()
        self.jpeg = jpeg
        self.url = ""
        self._loop: asyncio.AbstractEventLoop | None = None
        self._server: Any = None
        self._ready = threading.Event()
        self._thread = threading.Thread(target=lambda: asyncio.run(self._serve()), name="blast", daemon=True)

    async def _send_all(self, ws: Any) -> None:
        sequence = 0
        try:
            while True:
                await ws.send(encode_frame(self.jpeg, sequence, time.time()))
                sequence += 1
        except self._websockets.exceptions.ConnectionClosed:
            pass

    async def _serve(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._server = await self._websockets.asyncio.server.serve(self._send_all, "127.0.0.1", 0, compression=None)
        self.url = f"ws://127.0.0.1:{self._server.sockets[0].getsockname()[1]}/"
        self._ready.set()
        await self._server.wait_closed()

    def start(self) -> BlastServer:
        self._thread.start()
        self._ready.wait(10.0)
        return self

    def stop(self) -> None:
        if self._loop is not None and self._server is not None:
            self._loop.call_soon_threadsafe(self._server.close)
        self._thread.join(5.0)


def bare_loop_rate(jpeg: bytes, seconds: float = 3.0) -> Rate:
    """Frames/s of the baseline: ``websockets`` client ``recv()`` → ``cv2.imdecode``, nothing else, against
    a :class:`BlastServer` (unpaced), for ``seconds`` of wall time."""
    websockets = import_websockets()
    server = BlastServer(jpeg).start()

    async def run() -> Rate:
        async with websockets.asyncio.client.connect(server.url, compression=None, max_size=None, proxy=None,
                                                    close_timeout=1.0) as ws:
            await ws.recv()  # connected and flowing
            n, t0, c0 = 0, time.perf_counter(), time.process_time()
            while (elapsed := time.perf_counter() - t0) < seconds:
                message = await ws.recv()
                if cv2.imdecode(np.frombuffer(message, np.uint8)[24:], cv2.IMREAD_COLOR) is not None:
                    n += 1
            return Rate(n, elapsed, time.process_time() - c0)

    try:
        return asyncio.run(run())
    finally:
        server.stop()


def source_rate(jpeg: bytes, seconds: float = 3.0) -> Rate:
    """Frames/s delivered (decoded) by :class:`WebSocketSource` against the same unpaced :class:`BlastServer`
    as :func:`bare_loop_rate`, for ``seconds`` of wall time."""
    server = BlastServer(jpeg).start()
    source = WebSocketSource(server.url, reconnect=False)
    try:
        frames = iter(source)
        next(frames)  # connected and flowing
        n, t0, c0 = 0, time.perf_counter(), time.process_time()
        while (elapsed := time.perf_counter() - t0) < seconds:
            if next(frames).image is not None:
                n += 1
        return Rate(n, elapsed, time.process_time() - c0)
    finally:
        source.close()
        server.stop()


class _RepeatSource:
    """``n`` copies of one image at ``fps`` (the server paces them)."""

    def __init__(self, image: np.ndarray, n: int, fps: float) -> None:
        self.image, self.n, self.fps, self.camera = image, n, fps, None

    def __iter__(self) -> Iterator[Frame]:
        for i in range(self.n):
            yield Frame(self.image, i / self.fps, i)

    def close(self) -> None:
        pass


def delivery_latency(fps: float = 30.0, seconds: float = 5.0, width: int = 640, height: int = 480) -> Latency:
    """Capture-to-delivery latency of :class:`StreamServer` → :class:`WebSocketSource` at ``fps`` for about
    ``seconds``: for each delivered frame, time.time() after decoding minus the sender's capture time."""
    image = synthetic_scene(width, height)
    server = StreamServer(_RepeatSource(image, max(1, round(fps * seconds)), fps), fps=fps, wait_for_clients=1)
    server.start()
    source = WebSocketSource(server.url, reconnect=False)
    latencies = []
    try:
        for frame in source:
            if frame.image is not None:
                latencies.append((time.time() - frame.t) * 1000.0)
    finally:
        source.close()
        server.stop()
    a = np.array(latencies or [np.nan])
    return Latency(len(latencies), float(np.percentile(a, 50)), float(np.percentile(a, 99)), float(a.max()))
