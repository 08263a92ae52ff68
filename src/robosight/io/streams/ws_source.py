"""A WebSocket client source: JPEG frames from a sender (``robosight stream serve``, or any program that
pushes JPEGs), latest frame wins, reconnecting with backoff."""

from __future__ import annotations

import asyncio
import collections
import dataclasses
import logging
import threading
import time
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

from robosight.errors import InputError, MissingDependencyError
from robosight.frames import Frame
from robosight.io.streams.jpeg import MAX_PIXELS, decode_jpeg, jpeg_problem
from robosight.io.streams.latest import ReconnectingSource, check_url
from robosight.io.streams.wire import MAX_MESSAGE_BYTES, OVERSIZE, WireError, decode_message

if TYPE_CHECKING:
    from robosight.camera import CameraModel

logger = logging.getLogger("robosight.io.streams")

#: Close code of a sender that ended its stream on purpose (RFC 6455 "normal closure").
NORMAL_CLOSURE = 1000
_MESSAGE_TOO_BIG = 1009


def import_websockets() -> Any:
    """The ``websockets`` package, or :class:`MissingDependencyError` naming the ``stream`` extra."""
    try:
        import websockets
        import websockets.asyncio.client  # noqa: F401
        import websockets.asyncio.server  # noqa: F401
    except ImportError:
        raise MissingDependencyError("websockets", "stream", "WebSocket streams") from None
    return websockets


@dataclasses.dataclass(frozen=True, slots=True)
class _Received:
    """A frame received but not decoded yet (the consumer was busy: a newer one may replace it)."""

    jpeg: bytes | memoryview
    t: float
    index: int


class WebSocketSource(ReconnectingSource):
    """Frames from ``ws://host:port/path`` (or ``wss://``), received by a background thread.

    Messages are those of :mod:`robosight.io.streams.wire` (a 24-byte header + JPEG) or bare JPEGs. The
    thread keeps only the latest message: a frame replaced before the consumer took it is counted in
    ``dropped`` and never decoded. A JPEG is decoded in the receive thread when the consumer is already
    waiting for a frame (the decode then overlaps nothing the consumer does), and otherwise kept as bytes
    and decoded by the consumer when it takes it: unpaced, most frames are replaced, and decoding them
    would take CPU from the pipeline for nothing.

    Each :class:`Frame` has ``t`` = the sender's capture time (seconds, time.time() epoch; the receive
    time for a bare JPEG) and ``index`` = the sender's sequence number, kept strictly increasing: when a
    restarted sender counts from 0 again, the numbers are shifted to go on from the last one (so gaps in
    ``index`` are frames dropped here or by the sender; a bare JPEG's sequence is the receive count). A
    JPEG that cannot be decoded is yielded with ``image=None`` and ``error="corrupt JPEG"`` (or ``"JPEG
    too large"`` beyond ``max_pixels``), so the runner skips and counts it (the cheap checks, truncation,
    header and size, run on every message; a JPEG whose header is sound but whose data OpenCV rejects is
    found only if it is decoded, i.e. delivered); messages that are not frames
    (text, garbage, over ``max_message_bytes``) are counted in ``stats["rejected"]`` and skipped.
    Messages over 4 x ``max_message_bytes`` are refused by the WebSocket layer itself (which must hold a
    message to count it): that connection is dropped, counted as oversize, and reconnected.

    The sender closing with code 1000 ends the stream. Any other end of a connection (a sender stopped
    with 1001, a crash, a network drop) is retried after ``backoff`` delays (seconds, doubling from the
    first to the second) when ``reconnect``; after ``give_up_after_s`` seconds without a frame (a peer that
    accepts and closes again does not restart that clock) the stream ends, with the reason logged (logger
    ``robosight.io.streams``) and in ``end_reason``. If no connection ever succeeded, no frame ever came,
    or the server refused the token (HTTP 401/403), iterating raises
    :class:`InputError` instead. ``token`` is sent as ``Authorization: Bearer``; a ``?token=`` in the
    URL also works. Compression is off (permessage-deflate costs ~27x the rate on JPEG and saves nothing).
    """

    def __init__(
        self,
        url: str,
        camera: CameraModel | None = None,
        *,
        token: str | None = None,
        max_message_bytes: int = MAX_MESSAGE_BYTES,
        max_pixels: int = MAX_PIXELS,
        reconnect: bool = True,
        backoff: tuple[float, float] = (0.1, 2.0),
        give_up_after_s: float = 10.0,
        open_timeout_s: float = 5.0,
    ) -> None:
        check_url(url, ("ws", "wss"))
        if max_message_bytes < 1024 or max_pixels < 1 or not give_up_after_s > 0 or not open_timeout_s > 0:
            raise InputError("max_message_bytes must be >= 1024, max_pixels >= 1, give_up_after_s and "
                             "open_timeout_s > 0")
        self._websockets = import_websockets()
        # received: messages accepted as frames; delivered: frames yielded (corrupt ones among them have
        # image=None); corrupt: messages whose JPEG could not be decoded (corrupt, truncated, too large)
        super().__init__(url, camera, reconnect=reconnect, backoff=backoff, give_up_after_s=give_up_after_s)
        self.max_message_bytes = int(max_message_bytes)
        self.max_pixels = int(max_pixels)
        self.open_timeout_s = float(open_timeout_s)
        self._headers = {"Authorization": f"Bearer {token}"} if token else None
        self.bytes = 0  # bytes of every binary or text message received
        self.rejected: collections.Counter[str] = collections.Counter()
        self._offset = 0  # added to sender sequence numbers to keep index increasing
        self._last_index = -1
        self._loop: asyncio.AbstractEventLoop | None = None
        self._task: asyncio.Task[None] | None = None
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._thread_main, name="ws-source", daemon=True)
        self._thread.start()
        self._ready.wait(5.0)

    # ----- the consumer side ---------------------------------------------------------------------------
    def __iter__(self) -> Iterator[Frame]:
        for item in self._slot.items(self._stop):
            frame = item if isinstance(item, Frame) else self._decoded(item)
            with self._lock:
                self.delivered += 1
            yield frame

    @property
    def stats(self) -> dict[str, Any]:
        """Counts so far: ``received`` (messages accepted as frames) = ``delivered`` (yielded) + ``dropped``
        (replaced by a newer one before the consumer took it) + at most one waiting; ``corrupt`` (of the
        received, those whose JPEG did not decode: yielded with ``image=None`` unless dropped; a dropped
        frame is counted only if the cheap checks found it: see the class), ``rejected`` (by
        reason: messages that are not frames), ``oversize`` (part of them),
        ``reconnects``, ``receive_fps`` (accepted messages per second, recent), ``bytes`` (all messages)."""
        with self._lock:
            return {
                "received": self.received, "delivered": self.delivered, "dropped": self._slot.dropped,
                "corrupt": self.corrupt, "oversize": self.rejected[OVERSIZE], "rejected": dict(self.rejected),
                "reconnects": max(0, self.connections - 1), "receive_fps": self._meter.rate, "bytes": self.bytes,
            }

    def close(self) -> None:
        """Stop the receive thread (joined within about 2 s) and end iteration."""
        self._stop.set()
        loop, task = self._loop, self._task
        if loop is not None and task is not None and not loop.is_closed():
            try:
                loop.call_soon_threadsafe(task.cancel)
            except RuntimeError:  # the loop closed meanwhile
                pass
        if self._thread is not threading.current_thread():
            self._thread.join(2.0)
        self._slot.end("closed")

    # ----- the receive thread --------------------------------------------------------------------------
    def _thread_main(self) -> None:
        try:
            asyncio.run(self._main())
        except BaseException as exc:  # nothing may kill the thread silently: the consumer learns why
            self._slot.end(f"receive thread failed: {type(exc).__name__}: {exc}")

    async def _main(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._task = asyncio.current_task()
        self._ready.set()
        if self._stop.is_set():
            return
        try:
            await self._connect_loop()
        except asyncio.CancelledError:
            self._slot.end("closed")

    async def _connect_loop(self) -> None:
        lost_at = time.monotonic()
        reason = ""
        while not self._stop.is_set():
            received_before = self.received
            try:
                reason = await self._one_connection()
            except self._websockets.exceptions.InvalidStatus as exc:
                status = exc.response.status_code
                if status in (401, 403):
                    self._end(f"the server refused us (HTTP {status}): wrong or missing token",
                              InputError(f"{self.name}: the server refused us (HTTP {status}): a wrong or missing token"))
                    return
                reason = f"HTTP {status} instead of a WebSocket"
            except (OSError, asyncio.TimeoutError, self._websockets.exceptions.WebSocketException) as exc:
                reason = f"{type(exc).__name__}: {exc}"
            if reason == "":
                self._end("the sender ended the stream (close code 1000)", normal=True)
                return
            if self.received > received_before:  # frames came: the give-up clock starts now (a peer that
                lost_at = time.monotonic()          # only accepts and closes does not restart it)
                self._backoff.reset()
            if not self._retry(reason, lost_at):
                return
            await asyncio.sleep(self._backoff.next_delay())

    async def _one_connection(self) -> str:
        """Receive until the connection ends; "" for a normal end of stream (1000), else why it ended."""
        ws_client = self._websockets.asyncio.client
        async with ws_client.connect(
            self.url, compression=None, max_size=4 * self.max_message_bytes, additional_headers=self._headers,
            open_timeout=self.open_timeout_s, proxy=None, max_queue=4, close_timeout=1.0,
        ) as ws:
            with self._lock:
                self.connections += 1
            logger.info("connected to %s", self.name)
            try:
                async for message in ws:
                    self._handle(message)
            except self._websockets.exceptions.ConnectionClosedError as exc:
                if exc.sent is not None and exc.sent.code == _MESSAGE_TOO_BIG:
                    with self._lock:
                        self.rejected[OVERSIZE] += 1
                raise
            code = ws.close_code
        if code == NORMAL_CLOSURE:
            return ""
        return f"closed with code {code}"

    def _handle(self, message: bytes | str) -> None:
        now = time.time()
        with self._lock:
            self.bytes += len(message)
            try:
                wire = decode_message(message, max_bytes=self.max_message_bytes, fallback_sequence=self.received,
                                      receive_time=now)
            except WireError as exc:
                self.rejected[exc.reason] += 1
                return
            self.received += 1
            index = wire.sequence + self._offset
            if index <= self._last_index:  # a restarted sender counts from 0 again
                self._offset = self._last_index + 1 - wire.sequence
                index = self._last_index + 1
            self._last_index = index
        self._meter.tick()
        problem = jpeg_problem(wire.jpeg, self.max_pixels)
        received = _Received(wire.jpeg, wire.t, index)
        if problem:
            with self._lock:
                self.corrupt += 1
            self._slot.put(Frame(None, wire.t, index, self.camera, source=self.name, error=problem))
        elif self._slot.waiting:
            self._slot.put(self._decoded(received))
        else:
            self._slot.put(received)

    def _decoded(self, received: _Received) -> Frame:
        image, error = decode_jpeg(received.jpeg, self.max_pixels)
        if image is None:
            with self._lock:
                self.corrupt += 1
        return Frame(image, received.t, received.index, self.camera, source=self.name, error=error)

    def _give_up(self, reason: str, why: str) -> None:
        """End the stream; an :class:`InputError` for the consumer if no connection ever succeeded, or no
        frame ever came."""
        error = None
        if self.connections == 0:
            error = InputError(f"cannot connect to {self.name}: {reason} ({why})")
        elif self.received == 0:
            error = InputError(f"{self.name}: no frame came in {self.connections} connection(s): {reason} ({why})")
        self._end(f"stream ended: {reason} ({why})", error)
