"""The sending side: :class:`StreamServer` publishes the frames of any robosight source as JPEG messages
(:mod:`robosight.io.streams.wire`) to every WebSocket client, latest frame wins per client."""

from __future__ import annotations

import asyncio
import contextlib
import hmac
import inspect
import logging
import socket
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from http import HTTPStatus
from typing import Any, cast

from robosight.errors import FrameError, InputError, RobosightError
from robosight.frames import Frame
from robosight.io.joint_stream.protocol import server_token
from robosight.io.streams.jpeg import check_quality_scale, encode_jpeg
from robosight.io.streams.latest import query_token
from robosight.io.streams.wire import encode_frame
from robosight.io.streams.ws_source import NORMAL_CLOSURE, import_websockets

logger = logging.getLogger("robosight.io.streams")

#: Close code of a server that stops (RFC 6455 "going away"): clients reconnect.
GOING_AWAY = 1001

SourceLike = Iterable[Frame] | Callable[[], Iterable[Frame]]


@dataclass
class ClientStats:
    """One client's counts: messages ``sent`` to it, frames ``dropped`` for it (published while it was
    still sending an earlier one), ``bytes`` sent; ``open`` while connected."""

    peer: str
    sent: int = 0
    dropped: int = 0
    bytes: int = 0
    open: bool = True


class _Client:
    def __init__(self, peer: str) -> None:
        self.stats = ClientStats(peer)
        self.wake = asyncio.Event()
        self.last_sequence: int | None = None


def check_server_options(host: str, port: int, token: str | None, scale: float, quality: int,
                         fps: float | None) -> str | None:
    """Check :class:`StreamServer`'s options (see there) before anything is opened; returns the token.
    :class:`InputError` naming the bad one; a non-loopback ``host`` without a token is refused."""
    check_quality_scale(quality, scale)
    if fps is not None and not (isinstance(fps, (int, float)) and 0 <= fps <= 1000):
        raise InputError(f"fps must be in [0, 1000] (0 = as fast as possible), got {fps!r}")
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise InputError(f"port must be an integer in [0, 65535], got {port!r}")
    return server_token(host, token, "stream server", "clients must authenticate: give a token (a shared "
                        "secret, e.g. secrets.token_urlsafe())")


class Pacer:
    """Paces frames at ``rate`` per second on ``clock`` (seconds), waiting with ``wait(seconds)``: each
    :meth:`next_frame` returns when the next frame is due. The schedule runs on across the passes of a
    looping source (a one-image source is paced too, not sent as fast as it loops); when the sender fell
    behind by more than a frame it restarts from now rather than bursting to catch up. ``rate`` <= 0:
    no pacing."""

    def __init__(self, wait: Callable[[float], object], clock: Callable[[], float] = time.monotonic) -> None:
        self._wait = wait
        self._clock = clock
        self._due: float | None = None

    def next_frame(self, rate: float) -> None:
        """Wait until the next frame at ``rate`` frames/s is due (at once for the first one)."""
        if rate <= 0:
            self._due = None
            return
        now = self._clock()
        if self._due is None or self._due - now < -1.0 / rate:  # first frame, or behind by over a frame
            self._due = now
        lag = self._due - now
        if lag > 0:
            self._wait(lag)
        self._due += 1.0 / rate


class StreamServer:
    """Serve ``source`` (a robosight source, any iterable of :class:`Frame`, or a zero-argument callable
    that opens one: needed with ``loop`` for sources that cannot be iterated twice, such as a video file)
    at ``ws://host:port/`` (any path).

    Each frame is scaled by ``scale`` (0, 1], encoded as JPEG at ``quality`` (1..100) and sent with its
    sequence number (0, 1, 2, ... per published frame) and capture time (time.time() when the frame came
    out of the source). Every client gets the newest frame whenever it is ready for one: a slow client
    gets fewer frames, counted per client in ``dropped``, never a growing buffer. ``fps``: publish at
    most this many frames per second; None = the source's own ``fps`` attribute (a video file plays at
    its frame rate), 0 = as fast as the source gives them. ``loop``: start the source again when it ends.
    ``wait_for_clients``: read nothing from the source until this many clients are connected (so that
    they get every frame from the first). ``pacer``: the frame pacing (default a :class:`Pacer` on the
    monotonic clock, woken by :meth:`stop`).
    When the source ends (without ``loop``) every client gets the last frame and a close with code 1000
    (end of stream); :meth:`stop` closes with 1001 (going away), which clients treat as a drop.

    ``host`` 127.0.0.1 by default; any non-loopback address needs ``token`` (16..256 printable
    characters), else :class:`InputError`. With a token, a client must present it as ``?token=...`` in
    the URL or an ``Authorization: Bearer ...`` header, else it is refused with HTTP 401 (compared in
    constant time, logged without the token). ``port=0`` picks a free port (see :attr:`port`).
    """

    def __init__(
        self,
        source: SourceLike,
        host: str = "127.0.0.1",
        port: int = 0,
        *,
        token: str | None = None,
        scale: float = 1.0,
        quality: int = 80,
        fps: float | None = None,
        loop: bool = False,
        max_clients: int = 16,
        wait_for_clients: int = 0,
        pacer: Pacer | None = None,
    ) -> None:
        token = check_server_options(host, port, token, scale, quality, fps)
        self._websockets = import_websockets()
        self.host = host
        self._port = int(port)
        self._token = token
        self.scale = float(scale)
        self.quality = int(quality)
        self.fps = fps
        self.loop = loop
        self.max_clients = int(max_clients)
        self.wait_for_clients = int(wait_for_clients)
        self._enough_clients = threading.Event()
        self._open_source = source if callable(source) and not hasattr(source, "__iter__") else None
        self._source = None if self._open_source is not None else source
        self._clients: set[_Client] = set()
        self._client_stats: list[ClientStats] = []
        self._latest: tuple[int, bytes] | None = None
        self._source_ended = False
        self.frames_read = 0
        self.published = 0
        self.source_errors = 0
        self.last_source_error: str | None = None  # why the last source error's frame was not published
        self.refused = 0
        self.error = ""
        self._stop = threading.Event()
        self._pacer = pacer if pacer is not None else Pacer(self._stop.wait)
        self._done = threading.Event()
        self._aloop: asyncio.AbstractEventLoop | None = None
        self._server: Any = None
        self._bound = threading.Event()
        self._bind_error: BaseException | None = None
        self._loop_thread = threading.Thread(target=self._loop_main, name="stream-server", daemon=True)
        self._producer = threading.Thread(target=self._produce, name="stream-producer", daemon=True)

    # ----- control -------------------------------------------------------------------------------------
    def start(self) -> StreamServer:
        """Bind and start serving; :class:`RobosightError` if the address cannot be bound."""
        self._loop_thread.start()
        if not self._bound.wait(10.0):
            raise RobosightError(f"stream server did not start on {self.host}:{self._port} within 10 s")
        if self._bind_error is not None:
            raise RobosightError(f"stream server cannot listen on {self.host}:{self._port}: {self._bind_error}")
        self._producer.start()
        logger.info("serving %s", self.url)
        return self

    @property
    def port(self) -> int:
        """The port bound (the one picked when constructed with 0)."""
        return self._port

    @property
    def url(self) -> str:
        host = "127.0.0.1" if self.host in ("", "0.0.0.0") else f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self._port}/"

    def wait(self, timeout_s: float | None = None) -> bool:
        """Block until the source ended and every client got its close (True), or ``timeout_s`` passed."""
        return self._done.wait(timeout_s)

    def stop(self, timeout_s: float = 3.0) -> None:
        """Stop publishing, close every client with 1001 (going away) and the listening socket, and join the
        threads (each within ``timeout_s``). The source is closed. Safe to call twice."""
        self._stop.set()
        aloop = self._aloop
        if aloop is not None and not aloop.is_closed():
            shutdown = self._shutdown()
            try:
                asyncio.run_coroutine_threadsafe(shutdown, aloop).result(timeout_s)
            except Exception:  # the loop is gone or stuck: the daemon threads die with the process
                if aloop.is_closed() and inspect.getcoroutinestate(shutdown) == inspect.CORO_CREATED:
                    shutdown.close()  # the loop closed before running it: no "never awaited" warning
        for thread in (self._producer, self._loop_thread):
            if thread.is_alive() and thread is not threading.current_thread():
                thread.join(timeout_s)

    def __enter__(self) -> StreamServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def stats(self) -> dict[str, Any]:
        """``frames_read`` from the source, ``published`` (frames encoded and offered to clients),
        ``source_errors`` (frames without an image, or that could not be encoded), ``refused`` clients
        (wrong token, full), ``clients`` (one :class:`ClientStats` per connection so far, as dicts),
        ``sent`` and ``dropped`` (their sums)."""
        clients = [vars(c).copy() for c in list(self._client_stats)]
        return {"frames_read": self.frames_read, "published": self.published, "source_errors": self.source_errors,
                "refused": self.refused, "clients": clients, "sent": sum(c["sent"] for c in clients),
                "dropped": sum(c["dropped"] for c in clients)}

    # ----- the producer thread: source -> JPEG -> latest ------------------------------------------------
    def _produce(self) -> None:
        while self.wait_for_clients and not self._stop.is_set() and not self._enough_clients.wait(0.1):
            pass
        try:
            if self._open_source is None:
                source_it = cast(Iterable[Frame], self._source)  # one of the two is set in __init__
                try:
                    while self._publish_all(source_it) and self.loop and not self._stop.is_set():
                        pass
                finally:
                    _close(self._source)
            else:
                while not self._stop.is_set():
                    source = self._open_source()
                    try:
                        n = self._publish_all(source)
                    finally:
                        _close(source)
                    if not self.loop or n == 0:
                        break
        except Exception as exc:  # a source that fails ends the stream, with the reason kept and logged
            self.error = f"{type(exc).__name__}: {exc}"
            logger.warning("stream source failed: %s", self.error)
        finally:
            aloop = self._aloop
            if aloop is not None and not aloop.is_closed() and not self._stop.is_set():  # stop() says 1001
                try:
                    aloop.call_soon_threadsafe(self._end_of_source)
                except RuntimeError:
                    pass

    def _frame_rate(self, source: Any) -> float:
        if self.fps is not None:
            return float(self.fps)
        fps = getattr(source, "fps", 0.0) or 0.0
        return float(fps) if fps > 0 else 0.0

    def _publish_all(self, source: Iterable[Frame]) -> int:
        """Publish every frame of one pass over ``source``, paced; returns how many frames it had."""
        rate = self._frame_rate(source)
        n = 0
        for frame in source:
            n += 1
            if self._stop.is_set():
                break
            self._pacer.next_frame(rate)  # one schedule over every pass of a looping source
            if self._stop.is_set():
                break
            self.frames_read += 1
            t_capture = time.time()
            if frame.image is None:
                self.source_errors += 1
                self.last_source_error = frame.error or "a frame without an image"
                continue
            try:
                jpeg = encode_jpeg(frame.image, self.quality, self.scale)
            except (FrameError, ValueError, TypeError) as exc:
                self.source_errors += 1
                self.last_source_error = str(exc)
                continue
            message = encode_frame(jpeg, self.published, t_capture)
            aloop = self._aloop
            if aloop is None or aloop.is_closed() or self._stop.is_set():
                break
            aloop.call_soon_threadsafe(self._publish, self.published, message)
            self.published += 1
        return n

    # ----- the event loop thread: clients ---------------------------------------------------------------
    def _loop_main(self) -> None:
        try:
            asyncio.run(self._serve())
        finally:
            self._done.set()
            self._bound.set()

    async def _serve(self) -> None:
        self._aloop = asyncio.get_running_loop()
        try:
            self._server = await self._websockets.asyncio.server.serve(
                self._handler, self.host, self._port, compression=None, max_size=4096, max_queue=4, close_timeout=1.0,
                process_request=self._check_request,
            )
        except OSError as exc:
            self._bind_error = exc
            self._bound.set()
            return
        self._port = int(self._server.sockets[0].getsockname()[1])
        self._bound.set()
        await self._server.wait_closed()

    def _check_request(self, connection: Any, request: Any) -> Any:
        peer = _peer(connection)
        if self._token is not None:
            auth = request.headers.get("Authorization", "")
            given = auth[7:] if auth.startswith("Bearer ") else query_token(request.path) or ""
            if not hmac.compare_digest(given.encode("utf-8", "replace"), self._token.encode("utf-8")):
                self.refused += 1
                logger.warning("refused %s: %s", peer, "no token" if not given else "wrong token")
                return connection.respond(HTTPStatus.UNAUTHORIZED, "a valid token is required\n")
        if len(self._clients) >= self.max_clients:
            self.refused += 1
            logger.warning("refused %s: %d clients already", peer, self.max_clients)
            return connection.respond(HTTPStatus.SERVICE_UNAVAILABLE, "too many clients\n")
        return None

    def _publish(self, sequence: int, message: bytes) -> None:
        self._latest = (sequence, message)
        for client in self._clients:
            client.wake.set()

    def _end_of_source(self) -> None:
        self._source_ended = True
        for client in self._clients:
            client.wake.set()
        if not self._clients and self._server is not None:
            self._server.close()  # nobody to tell: done

    async def _handler(self, ws: Any) -> None:
        client = _Client(_peer(ws))
        _limit_send_buffer(ws, SEND_BUFFER_BYTES)
        self._clients.add(client)
        self._client_stats.append(client.stats)
        if len(self._clients) >= self.wait_for_clients:
            self._enough_clients.set()
        try:
            while True:
                client.wake.clear()
                latest = self._latest  # a frame published before it joined is sent at once
                if latest is not None and (client.last_sequence is None or latest[0] > client.last_sequence):
                    await self._send(ws, client, *latest)
                    continue
                if self._source_ended:
                    await ws.close(NORMAL_CLOSURE, "end of stream")
                    break
                if self._stop.is_set():  # stop(): going away (a return would close with 1000 = the end)
                    await ws.close(GOING_AWAY, "server stopping")
                    break
                await client.wake.wait()
        except self._websockets.exceptions.ConnectionClosed:
            pass
        finally:
            client.stats.open = False
            self._clients.discard(client)
            if self._source_ended and not self._clients and self._server is not None:
                self._server.close()

    async def _send(self, ws: Any, client: _Client, sequence: int, message: bytes) -> None:
        if client.last_sequence is not None:
            client.stats.dropped += sequence - client.last_sequence - 1
        client.last_sequence = sequence
        await ws.send(message)
        client.stats.sent += 1
        client.stats.bytes += len(message)

    async def _shutdown(self) -> None:
        for client in self._clients:
            client.wake.set()  # handlers waiting for a frame see the stop and return
        if self._server is not None:
            self._server.close()  # closes every connection with 1001
            await self._server.wait_closed()


#: Kernel send buffer per client, bytes: a few frames. Loopback and LAN sockets otherwise grow theirs to
#: megabytes, a queue of a hundred frames in front of a slow receiver that "latest frame wins" cannot see.
SEND_BUFFER_BYTES = 128 * 1024


def _limit_send_buffer(connection: Any, size: int) -> None:
    sock = connection.transport.get_extra_info("socket") if getattr(connection, "transport", None) else None
    if sock is not None:
        with contextlib.suppress(OSError):
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, size)


def _peer(connection: Any) -> str:
    try:
        host, port = connection.remote_address[:2]
        return f"{host}:{port}"
    except (AttributeError, TypeError, ValueError):
        return "?"


def _close(source: Any) -> None:
    close = getattr(source, "close", None)
    if close is not None:
        close()
