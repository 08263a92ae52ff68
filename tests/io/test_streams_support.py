"""Helpers for the stream tests (no tests here): bounded iteration, known frames, PSNR, free ports."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator

import numpy as np

from robosight.frames import Frame

WAIT_S = 15.0  # an upper bound for waits on a loaded 2-core CI machine, never a measured time


def collect(source, limit_s: float = WAIT_S, n: int | None = None) -> list[Frame]:
    """The frames of ``source`` until it ends, ``n`` were read, or ``limit_s`` passed (then it is closed)."""
    timer = threading.Timer(limit_s, source.close)
    timer.daemon = True
    timer.start()
    frames = []
    try:
        for frame in source:
            frames.append(frame)
            if n is not None and len(frames) >= n:
                break
    finally:
        timer.cancel()
    return frames


def wait_until(condition, limit_s: float = WAIT_S) -> bool:
    """Poll ``condition()`` every 20 ms until true or ``limit_s`` passed; returns its last value."""
    end = time.monotonic() + limit_s
    while not condition():
        if time.monotonic() > end:
            return False
        time.sleep(0.02)
    return True


def pattern(i: int, height: int = 96, width: int = 128) -> np.ndarray:
    """A smooth, JPEG-friendly BGR frame unique to ``i``: a gradient and a bright square at column 4*i."""
    y, x = np.mgrid[0:height, 0:width].astype(np.float32)
    image = np.stack([x * 255 / width, y * 255 / height, np.full_like(x, (37 * i) % 200 + 20)], axis=2)
    image = image.astype(np.uint8)
    u = (4 * i) % (width - 24)
    image[30:54, u:u + 24] = 255
    return image


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = float(np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2))
    return float("inf") if mse == 0 else 10 * np.log10(255.0 ** 2 / mse)


class ListSource:
    """Frames ``pattern(i)`` for ``i`` in ``indices`` at ``fps``; records time.time() just before each yield."""

    def __init__(self, indices, fps: float = 0.0, offset: int = 0) -> None:
        self.indices = list(indices)
        self.fps = fps
        self.camera = None
        self.offset = offset
        self.yield_times: list[float] = []
        self.closed = False

    def __iter__(self) -> Iterator[Frame]:
        for i in self.indices:
            self.yield_times.append(time.time())
            yield Frame(pattern(i + self.offset), i / 10, i)

    def close(self) -> None:
        self.closed = True


class EndlessSource(ListSource):
    """``pattern(offset + i)`` for ever (until the server stops asking)."""

    def __init__(self, fps: float, offset: int = 0) -> None:
        super().__init__([], fps, offset)

    def __iter__(self) -> Iterator[Frame]:
        i = 0
        while True:
            yield Frame(pattern(self.offset + i), i / self.fps, i)
            i += 1


def closed_port() -> int:
    """A loopback TCP port nothing listens on (bound, then closed)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
