"""What the stream sources share: a latest-wins slot between a receive thread and the consumer, backoff
for reconnecting, a receive-rate meter, the reconnecting source's common state and end of stream
(:class:`ReconnectingSource`), and URL helpers (tokens are never shown)."""

from __future__ import annotations

import collections
import logging
import threading
import time
import urllib.parse
from abc import ABC, abstractmethod
from collections.abc import Iterator
from typing import Any

from robosight.errors import InputError, RobosightError

logger = logging.getLogger("robosight.io.streams")


class LatestSlot:
    """Holds at most one item: :meth:`put` replaces an item not yet taken (counted in ``dropped``), so a
    slow consumer never builds a queue. :meth:`end` marks the producer finished (with a reason and an
    optional error for the consumer to raise); items put before it are still taken. :attr:`waiting` says
    whether a consumer is blocked in :meth:`take` right now (a producer can then do work for it that it
    would skip for an item likely to be replaced)."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._item: Any = None
        self._full = False
        self._waiting = 0
        self.dropped = 0
        self.ended = False
        self.end_reason = ""
        self.error: BaseException | None = None

    def put(self, item: Any) -> None:
        with self._cond:
            if self._full:
                self.dropped += 1
            self._item, self._full = item, True
            self._cond.notify_all()

    def end(self, reason: str, error: BaseException | None = None) -> None:
        with self._cond:
            if not self.ended:
                self.ended, self.end_reason, self.error = True, reason, error
            self._cond.notify_all()

    def take(self, timeout_s: float) -> tuple[bool, Any]:
        """(True, item) once one is there, within ``timeout_s`` seconds; (False, None) on timeout or when
        the producer ended and nothing is left (see :attr:`finished`)."""
        with self._cond:
            if not self._full and not self.ended:
                self._waiting += 1
                try:
                    self._cond.wait(timeout_s)
                finally:
                    self._waiting -= 1
            if not self._full:
                return False, None
            item, self._item, self._full = self._item, None, False
            return True, item

    @property
    def waiting(self) -> bool:
        """A consumer is waiting in :meth:`take` for an item (read without the lock: a hint)."""
        return self._waiting > 0

    @property
    def finished(self) -> bool:
        """The producer ended and the last item was taken."""
        with self._cond:
            return self.ended and not self._full

    def items(self, stop: threading.Event, step_s: float = 0.1) -> Iterator[Any]:
        """Every item taken, until the producer finished or ``stop`` is set (checked every ``step_s``);
        then the producer's error, if it ended with a :class:`~robosight.errors.RobosightError`, is raised."""
        while not stop.is_set():
            ok, item = self.take(step_s)
            if ok:
                yield item
            elif self.finished:
                break
        if isinstance(self.error, RobosightError):
            raise self.error


class Backoff:
    """Exponential reconnect delays: ``initial_s``, doubling up to ``maximum_s`` (seconds); :meth:`reset`
    after a successful connection."""

    def __init__(self, initial_s: float = 0.1, maximum_s: float = 2.0) -> None:
        if not 0 < initial_s <= maximum_s:
            raise InputError(f"backoff must be 0 < initial <= maximum seconds, got ({initial_s}, {maximum_s})")
        self.initial_s = float(initial_s)
        self.maximum_s = float(maximum_s)
        self._next = self.initial_s

    def next_delay(self) -> float:
        delay = self._next
        self._next = min(self.maximum_s, self._next * 2)
        return delay

    def reset(self) -> None:
        self._next = self.initial_s


class RateMeter:
    """Events per second over the last ``window`` events (0.0 with fewer than two)."""

    def __init__(self, window: int = 30) -> None:
        self._times: collections.deque[float] = collections.deque(maxlen=window)

    def tick(self, t: float | None = None) -> None:
        self._times.append(time.monotonic() if t is None else t)

    @property
    def rate(self) -> float:
        if len(self._times) < 2 or self._times[-1] <= self._times[0]:
            return 0.0
        return (len(self._times) - 1) / (self._times[-1] - self._times[0])


class ReconnectingSource(ABC):
    """The state and end of stream that the URL sources share (:class:`~robosight.io.streams.WebSocketSource`,
    :class:`~robosight.io.streams.UrlCaptureSource`): a background thread receives into a
    :class:`LatestSlot`, reconnects after ``backoff`` delays while ``reconnect``, and gives up
    ``give_up_after_s`` seconds after its last frame. Counters: ``received``, ``delivered``, ``corrupt``,
    ``connections`` (written under ``_lock``). A subclass starts its thread and says how it gives up
    (:meth:`_give_up`)."""

    def __init__(self, url: str, camera: Any, *, reconnect: bool, backoff: tuple[float, float],
                 give_up_after_s: float) -> None:
        self.url = url
        self.name = redact_url(url)
        self.camera = camera
        self.fps = 0.0
        self.reconnect = reconnect
        self.give_up_after_s = float(give_up_after_s)
        self._backoff = Backoff(*backoff)
        self._slot = LatestSlot()
        self._meter = RateMeter()
        self._lock = threading.Lock()
        self.received = 0
        self.delivered = 0
        self.corrupt = 0
        self.connections = 0
        self._stop = threading.Event()

    @property
    def end_reason(self) -> str:
        """Why the stream ended ("" while it runs)."""
        return self._slot.end_reason

    def interrupt(self) -> None:
        """End iteration within a poll step (0.1 s), even while no frame comes; safe in a signal handler
        (it only sets an event). ``close()`` still has to be called."""
        self._stop.set()

    @abstractmethod
    def close(self) -> None:
        """Stop the receive thread and end iteration."""

    def __enter__(self) -> Any:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _retry(self, reason: str, lost_at: float) -> bool:
        """After a connection ended for ``reason``: True to connect again (after a backoff delay); False
        when the stream has ended instead (reconnect off, or ``give_up_after_s`` passed since
        ``lost_at``, the monotonic time of the last frame or of the start)."""
        if not self.reconnect:
            self._give_up(reason, "reconnect is off")
            return False
        if time.monotonic() - lost_at > self.give_up_after_s:
            self._give_up(reason, f"gave up after {self.give_up_after_s:g} s")
            return False
        return True

    @abstractmethod
    def _give_up(self, reason: str, why: str) -> None:
        """End the stream after a lost connection (:meth:`_end`), with the error the consumer should get."""

    def _end(self, reason: str, error: BaseException | None = None, normal: bool = False) -> None:
        """End the stream for ``reason`` (logged: info if ``normal``, else a warning), with ``error`` for
        the consumer to raise; an error is not also logged (the consumer reports it)."""
        if error is None:
            (logger.info if normal else logger.warning)("%s: %s", self.name, reason)
        self._slot.end(reason, error)


def check_url(url: str, schemes: tuple[str, ...]) -> urllib.parse.SplitResult:
    """The parsed ``url`` if its scheme is one of ``schemes`` and it names a host; :class:`InputError`
    otherwise (the message shows the URL without its token)."""
    if not isinstance(url, str):
        raise InputError(f"a stream URL must be a string, got {type(url).__name__}")
    try:
        parts = urllib.parse.urlsplit(url)
        port = parts.port  # raises ValueError for a port that is not a number or out of range
    except ValueError as exc:
        raise InputError(f"bad stream URL {redact_url(url)}: {exc}") from None
    if parts.scheme.lower() not in schemes or not parts.hostname:
        raise InputError(f"bad stream URL {redact_url(url)}: expected {' or '.join(s + '://host[:port]/path' for s in schemes)}")
    del port
    return parts


def redact_url(url: str) -> str:
    """``url`` with the value of a ``token`` query parameter and any password replaced by ``***`` (for
    names, logs and messages)."""
    try:
        parts = urllib.parse.urlsplit(url)
    except ValueError:
        return "<unparsable URL>"
    query = urllib.parse.parse_qsl(parts.query, keep_blank_values=True)
    if any(k == "token" for k, _ in query):
        query = [(k, "***" if k == "token" else v) for k, v in query]
        parts = parts._replace(query=urllib.parse.urlencode(query, safe="*"))
    if parts.password:
        netloc = parts.netloc.rsplit("@", 1)[1]
        parts = parts._replace(netloc=f"{parts.username}:***@{netloc}")
    return urllib.parse.urlunsplit(parts)


def query_token(target: str) -> str | None:
    """The ``token`` query parameter of a request target (``/path?token=...``), or None."""
    try:
        values = urllib.parse.parse_qs(urllib.parse.urlsplit(target).query).get("token")
    except ValueError:
        return None
    return values[0] if values else None
