"""The live view's bookkeeping, without any network code: per-client counters (:class:`ClientCounters`)
and the pipeline's frame rate seen from the server (:class:`RateMeter`)."""

from __future__ import annotations

import collections
import threading
import time
from typing import Any

from robosight.io.live.encode import EncodedItem, capture_age_s


class RateMeter:
    """Items per second over the last ``window_s`` seconds, from samples of a running count.

    :meth:`rate` takes a sample (at most every ``window_s / 8``) and returns ``(count - old) / (now -
    t_old)`` for the oldest sample still inside the window, so the rate falls to 0 when the count stops.
    Thread-safe (the server's thread and :meth:`LiveServer.stats` callers both ask)."""

    def __init__(self, window_s: float = 2.0) -> None:
        self.window_s = float(window_s)
        self._samples: collections.deque[tuple[float, int]] = collections.deque()
        self._lock = threading.Lock()

    def rate(self, count: int, now: float | None = None) -> float:
        now = time.perf_counter() if now is None else now
        with self._lock:
            samples = self._samples
            if not samples or now - samples[-1][0] >= self.window_s / 8:
                samples.append((now, count))
            while len(samples) > 1 and now - samples[1][0] >= self.window_s:
                samples.popleft()
            t_old, n_old = samples[0]
        return (count - n_old) / (now - t_old) if now - t_old > 1e-3 else 0.0


class ClientCounters:
    """What one connected client got: ``sent`` (frames whose bytes were handed to its socket),
    ``dropped`` (frames written while it was connected that it never got: newer ones replaced them while
    it was busy), latencies of the frames it got, and whether a send is in progress.

    Latency: from ``write()`` to the frame's JPEG handed to the socket (``latency_ms``: the last frame's,
    ``latency_ms_mean``: over all). Capture latency: ``time.time() - frame.t`` when the JPEG went out,
    only for frames whose ``t`` is an epoch time (network stream sources)."""

    def __init__(self, number: int, peer: str, first_seq: int) -> None:
        self.number = number
        self.peer = peer
        self.connected_at = time.perf_counter()
        self.last_taken = first_seq - 1  # seq of the last item this client's sender took
        self.skipped = 0
        self.sent = 0
        self.latency_ms: float | None = None
        self.capture_latency_ms: float | None = None
        self.encode_ms: float | None = None
        self._latency_sum_ms = 0.0
        self.send_started: float | None = None  # perf_counter() while a send is in progress
        self.last_stats = 0.0

    def take(self, seq: int) -> None:
        """The sender took item ``seq`` to send: every item between its previous one and this was dropped."""
        self.skipped += max(0, seq - self.last_taken - 1)
        self.last_taken = max(self.last_taken, seq)

    def dropped(self, latest_seq: int) -> int:
        """Frames this client will never get: skipped ones, and all but the newest of those not yet taken."""
        return self.skipped + max(0, latest_seq - self.last_taken - 1)

    def sent_item(self, item: EncodedItem) -> None:
        """The frame ``item`` was handed to the socket just now."""
        now = time.perf_counter()
        self.sent += 1
        self.latency_ms = 1000.0 * (now - item.t_write)
        self._latency_sum_ms += self.latency_ms
        age = capture_age_s(item.frame_t)
        self.capture_latency_ms = None if age is None else 1000.0 * age
        self.encode_ms = item.encode_ms

    def snapshot(self, latest_seq: int) -> dict[str, Any]:
        """The counters as a JSON-able dict (times in ms and s, as named)."""
        now = time.perf_counter()
        return {
            "client": self.number,
            "peer": self.peer,
            "sent": self.sent,
            "dropped": self.dropped(latest_seq),
            "latency_ms": _round(self.latency_ms),
            "latency_ms_mean": _round(self._latency_sum_ms / self.sent if self.sent else None),
            "capture_latency_ms": _round(self.capture_latency_ms),
            "encode_ms": _round(self.encode_ms),
            "connected_s": round(now - self.connected_at, 3),
            "sending_for_s": None if self.send_started is None else round(now - self.send_started, 3),
        }


def _round(value: float | None, digits: int = 3) -> float | None:
    return None if value is None else round(value, digits)
