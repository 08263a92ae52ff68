"""The live view's web server: :class:`LiveServer`, an aiohttp app on its own asyncio loop in a daemon
thread. ``GET /`` is the page (:mod:`robosight.io.live.page`); ``GET /ws`` a WebSocket that pushes the
newest frame to each client as it can take it (see :mod:`robosight.io.live` for the messages).

The pipeline's thread only calls :meth:`LiveServer.publish`, which stores a reference to the newest item
and returns; everything else (annotating, JPEG, JSON, sending) happens on the server's side, only for the
frames a client will actually get. aiohttp is imported only when a server is made.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any
from urllib.parse import quote

from robosight.errors import InputError, MissingDependencyError, RobosightError, require_float, require_int
from robosight.frames import Frame, Result
from robosight.io.joint_stream import server_token
from robosight.io.live.access import abort_connection, limit_send_buffer, refusal, url_host
from robosight.io.live.clients import ClientCounters, RateMeter
from robosight.io.live.encode import EncodedItem, FrameEncoder, Published, to_json
from robosight.io.live.page import PAGE_HEADERS, PAGE_HTML

logger = logging.getLogger("robosight.io.live")

#: A stats message goes to each client at least this often (also when no frame comes), seconds.
STATS_INTERVAL_S = 0.5
#: How often the server looks for a new item while a client waits for one, seconds (the added latency);
#: after :data:`IDLE_AFTER_S` without a new item, every :data:`IDLE_POLL_S`.
POLL_S = 0.002
IDLE_AFTER_S = 1.0
IDLE_POLL_S = 0.02
#: Largest message a client may send (the stream is one-way; bigger ones close the connection), bytes.
MAX_CLIENT_MESSAGE_BYTES = 4096
#: Kernel send buffer per client: bounds what a client that stopped reading holds, bytes.
SEND_BUFFER_BYTES = 1 << 18
#: How long a closing handshake with a client may take before its connection is dropped, seconds.
CLOSE_TIMEOUT_S = 1.0
#: How long start() waits for the server to listen, seconds.
START_TIMEOUT_S = 10.0


def _require_aiohttp() -> None:
    try:
        import aiohttp  # noqa: F401
    except ImportError as exc:
        raise MissingDependencyError("aiohttp", "stream", "the live view (robosight.io.live)") from exc


@dataclass
class Connection:
    """One WebSocket client: its response, request (for the transport), counters and sender task."""

    ws: Any
    request: Any
    counters: ClientCounters
    task: asyncio.Task | None = None


class SendTimeout(Exception):
    """A client did not take a message within the send timeout (it stopped reading)."""


class LiveServer:
    """Serves the live page and streams the newest frame and record to every browser.

    ``host``: 127.0.0.1 by default; any address but a loopback one (127.x, ::1, localhost) needs
    ``token`` (else :class:`InputError`). ``token``: a shared secret of 16-256 printable characters;
    when set, ``GET /`` and ``/ws`` need ``?token=...`` (compared in constant time; 403 otherwise) and
    :attr:`url` carries it. Without a token, requests must name a loopback host (no DNS rebinding) and
    WebSockets from another origin are refused. ``port=0`` picks a free port (:attr:`port` after
    :meth:`start`). ``send_timeout_s``: a client that takes no message for this long is cut.
    ``max_clients``: more get 503. ``encoder``: makes what is sent from the newest item (default: the
    plain image and ``t``/``index``; :class:`~robosight.io.live.LiveSink` sets its own).
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 0,
        token: str | None = None,
        *,
        send_timeout_s: float = 5.0,
        stop_timeout_s: float = 5.0,
        max_clients: int = 8,
        encoder: FrameEncoder | None = None,
    ) -> None:
        if not isinstance(host, str):
            raise InputError(f"live view host must be a string, got {host!r}")
        token = server_token(host, token, "live view", "the page needs a token: pass token (a shared secret, "
                             "e.g. secrets.token_urlsafe()) and open the URL with ?token=...")
        self._port_wanted = require_int("port", port, 0)
        if self._port_wanted > 65535:
            raise InputError(f"port must be in 0..65535, got {port!r}")
        self.send_timeout_s = require_float("send_timeout_s", send_timeout_s, above=0)
        self.stop_timeout_s = require_float("stop_timeout_s", stop_timeout_s, above=0)
        self.max_clients = require_int("max_clients", max_clients, 1)
        _require_aiohttp()
        self.host = host
        self._token = token
        self.encoder = encoder or FrameEncoder()
        self.port: int | None = None
        self._seq = 0
        self._latest: Published | None = None
        self._waiters = 0  # senders waiting for a newer item (loop thread only)
        self._has_waiters: asyncio.Event | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._start_error: BaseException | None = None
        self._stopping: asyncio.Event | None = None
        self._new_item: asyncio.Event | None = None
        self._executor: ThreadPoolExecutor | None = None
        self._encoding: tuple[int, asyncio.Future] | None = None
        self._lock = threading.Lock()
        self._connections: dict[int, Connection] = {}
        self._numbers = 0
        self._fps = RateMeter()
        self._started_at = time.perf_counter()
        self.refused = 0  # requests refused: no or a wrong token, foreign host or origin, too many clients
        self.cut = 0  # clients cut because they stopped taking messages
        self._gone = {"sent": 0, "dropped": 0, "clients": 0}

    # ----- the pipeline's side --------------------------------------------------------------------------
    def publish(self, frame: Frame, result: Result) -> None:
        """Make (``frame``, ``result``) the newest item; returns at once, never waits for a client. Call it
        from one thread (the pipeline's). The objects are kept by reference until a newer item replaces
        them: don't change them after."""
        # No lock, no system call: waking the server's loop from here (call_soon_threadsafe writes to a
        # socket, releasing the GIL) made write() wait milliseconds for the server's threads to hand the
        # GIL back. The loop polls instead (_watch_items), while a client waits.
        seq = self._seq + 1
        self._latest = Published(seq, frame, result, time.perf_counter())
        self._seq = seq  # after _latest: the loop, seeing the new seq, finds the new item

    @property
    def written(self) -> int:
        """Items published so far."""
        return self._seq

    @property
    def requires_token(self) -> bool:
        return self._token is not None

    @property
    def url(self) -> str:
        """The page's address (with ``?token=`` when a token is set); needs :meth:`start`."""
        if self.port is None:
            raise InputError("the live view is not started: call start() first")
        query = f"?token={quote(self._token, safe='')}" if self._token is not None else ""
        return f"http://{url_host(self.host)}:{self.port}/{query}"

    @property
    def running(self) -> bool:
        """Whether the server's thread is alive (started and not yet stopped)."""
        return self._thread is not None and self._thread.is_alive()

    @property
    def clients(self) -> int:
        """WebSocket clients connected now."""
        with self._lock:
            return len(self._connections)

    def client_stats(self) -> list[dict[str, Any]]:
        """One dict per connected client (:meth:`ClientCounters.snapshot`), oldest first."""
        with self._lock:
            counters = [c.counters for c in self._connections.values()]
        return [c.snapshot(self._seq) for c in counters]

    def stats(self) -> dict[str, Any]:
        """The server's counters: ``written``, pipeline ``fps``, per-client dicts, ``refused``, ``cut``,
        ``encode_errors``, and ``gone`` (sent/dropped totals of clients that left)."""
        with self._lock:
            gone = dict(self._gone)
        return {"written": self._seq, "fps": round(self._fps.rate(self._seq), 3), "clients": self.client_stats(),
                "refused": self.refused, "cut": self.cut, "encode_errors": self.encoder.errors, "gone": gone}

    # ----- starting and stopping ------------------------------------------------------------------------
    def start(self) -> LiveServer:
        """Listen (in a daemon thread); returns once the port is bound. :class:`RobosightError` if it
        cannot be (port taken, unknown address). A stopped server cannot be started again."""
        if self._thread is not None:
            if self.running:
                return self
            raise InputError("this live view server was stopped (or failed to start): make a new one")
        self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="live-encode")
        self._thread = threading.Thread(target=self._run, name="live-view", daemon=True)
        self._thread.start()
        if not self._ready.wait(START_TIMEOUT_S):
            self.stop()
            raise RobosightError(f"live view did not start listening on {self.host}:{self._port_wanted} "
                                 f"within {START_TIMEOUT_S:g} s")
        if self._start_error is not None:
            self._thread.join(self.stop_timeout_s)
            self._executor.shutdown(wait=False)
            raise RobosightError(f"live view cannot listen on {self.host}:{self._port_wanted}: "
                                 f"{self._start_error}") from self._start_error
        logger.info("live view on %s:%d", url_host(self.host), self.port)
        return self

    def stop(self) -> None:
        """Close every client (going-away) and stop listening; waits at most ``stop_timeout_s``.
        Safe to call twice, and on a server never started."""
        thread, loop = self._thread, self._loop
        if thread is None:
            return
        if loop is not None and self._stopping is not None:
            with contextlib.suppress(RuntimeError):  # the loop already finished
                loop.call_soon_threadsafe(self._stopping.set)
        thread.join(self.stop_timeout_s)
        if thread.is_alive():
            logger.warning("live view on %s:%s did not stop within %g s", self.host, self.port, self.stop_timeout_s)
        if self._executor is not None:
            self._executor.shutdown(wait=False, cancel_futures=True)

    def __enter__(self) -> LiveServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _run(self) -> None:
        loop = asyncio.new_event_loop()
        try:
            asyncio.set_event_loop(loop)
            self._loop = loop
            loop.run_until_complete(self._serve())
        except BaseException as exc:  # a bind error before ready, or a bug: start() reports the first
            if not self._ready.is_set():
                self._start_error = exc
            else:
                logger.exception("live view on %s:%s stopped on an error", self.host, self.port)
        finally:
            self._ready.set()
            with contextlib.suppress(Exception):
                loop.run_until_complete(loop.shutdown_asyncgens())
            loop.close()

    async def _serve(self) -> None:
        from aiohttp import web

        self._stopping = asyncio.Event()
        self._new_item = asyncio.Event()
        self._has_waiters = asyncio.Event()
        watcher = asyncio.create_task(self._watch_items())
        app = web.Application(client_max_size=MAX_CLIENT_MESSAGE_BYTES)
        app.router.add_get("/", self._page)
        app.router.add_get("/ws", self._websocket)
        runner = web.AppRunner(app, handle_signals=False, access_log=None, shutdown_timeout=CLOSE_TIMEOUT_S)
        await runner.setup()
        try:
            bind = self.host.strip("[]")
            bind = "127.0.0.1" if bind == "localhost" else bind  # one port, not one per address family
            site = web.TCPSite(runner, bind, self._port_wanted, reuse_address=True)
            await site.start()
            self.port = int(runner.addresses[0][1])
            self._ready.set()
            await self._stopping.wait()
            await self._close_all()
        finally:
            watcher.cancel()
            await runner.cleanup()

    async def _close_all(self) -> None:
        with self._lock:
            connections = list(self._connections.values())
        for c in connections:
            if c.task is not None:
                c.task.cancel()
        await asyncio.gather(*(self._close(c, 1001, b"server stopping") for c in connections))

    async def _close(self, c: Connection, code: int, message: bytes) -> None:
        """Close ``c`` politely, or drop its connection when the close handshake does not finish."""
        try:
            await asyncio.wait_for(c.ws.close(code=code, message=message), CLOSE_TIMEOUT_S)
        except Exception:
            abort_connection(c.request)

    # ----- requests -------------------------------------------------------------------------------------
    async def _page(self, request: Any) -> Any:
        from aiohttp import web

        why = refusal(request, self._token, websocket=False)
        if why is not None:
            self.refused += 1
            return web.Response(status=403, text=why)
        return web.Response(text=PAGE_HTML, content_type="text/html", charset="utf-8", headers=PAGE_HEADERS)

    async def _websocket(self, request: Any) -> Any:
        from aiohttp import web

        why = refusal(request, self._token, websocket=True)
        status = 403
        if why is None and self.clients >= self.max_clients:
            why, status = f"the live view already has {self.max_clients} clients", 503
        if why is not None:
            self.refused += 1
            return web.Response(status=status, text=why)
        ws = web.WebSocketResponse(compress=False, max_msg_size=MAX_CLIENT_MESSAGE_BYTES,
                                   timeout=CLOSE_TIMEOUT_S, writer_limit=0)  # limit 0: drain after each message
        await ws.prepare(request)
        limit_send_buffer(request, SEND_BUFFER_BYTES)
        conn = self._register(ws, request)
        conn.task = asyncio.create_task(self._send_loop(conn))
        try:
            async for _ in ws:  # one-way stream: what a client sends is read (for close frames) and ignored
                pass
        finally:
            conn.task.cancel()
            with contextlib.suppress(BaseException):
                await conn.task
            self._unregister(conn)
        return ws

    def _register(self, ws: Any, request: Any) -> Connection:
        with self._lock:
            self._numbers += 1
            peer = request.remote or "?"
            conn = Connection(ws, request, ClientCounters(self._numbers, peer, max(self._seq, 1)))
            self._connections[conn.counters.number] = conn
        return conn

    def _unregister(self, conn: Connection) -> None:
        with self._lock:
            if self._connections.pop(conn.counters.number, None) is not None:
                self._gone["sent"] += conn.counters.sent
                self._gone["dropped"] += conn.counters.dropped(self._seq)
                self._gone["clients"] += 1

    # ----- sending --------------------------------------------------------------------------------------
    async def _watch_items(self) -> None:
        """In the loop, while any sender waits: look for a newly published item every ``POLL_S``
        (``IDLE_POLL_S`` once the pipeline paused) and wake the waiting senders when there is one."""
        seen, last_new = self._seq, time.perf_counter()
        while True:
            if self._waiters == 0:
                self._has_waiters.clear()  # type: ignore[union-attr]
                await self._has_waiters.wait()  # type: ignore[union-attr]
            idle = time.perf_counter() - last_new > IDLE_AFTER_S
            await asyncio.sleep(IDLE_POLL_S if idle else POLL_S)
            if self._seq != seen:
                seen, last_new = self._seq, time.perf_counter()
                event, self._new_item = self._new_item, asyncio.Event()
                event.set()  # type: ignore[union-attr]

    async def _next_item(self, after: int, timeout_s: float) -> Published | None:
        """The newest item if it is newer than seq ``after``, waiting up to ``timeout_s``; else None."""
        item = self._latest
        if item is not None and item.seq > after:
            return item
        event = self._new_item
        self._waiters += 1
        self._has_waiters.set()  # type: ignore[union-attr]
        try:
            with contextlib.suppress(TimeoutError, asyncio.TimeoutError):
                await asyncio.wait_for(event.wait(), timeout_s)  # type: ignore[union-attr]
        finally:
            self._waiters -= 1
        item = self._latest
        return item if item is not None and item.seq > after else None

    async def _encoded(self, item: Published) -> EncodedItem:
        """``item`` encoded once (in the encoder thread) however many clients send it."""
        cached = self._encoding
        if cached is None or cached[0] != item.seq:
            loop = asyncio.get_running_loop()
            cached = (item.seq, loop.run_in_executor(self._executor, self.encoder, item))
            self._encoding = cached
        return await asyncio.shield(cached[1])

    async def _send_loop(self, conn: Connection) -> None:
        """Per client: send the newest item whenever the previous send finished; stats twice a second."""
        c = conn.counters
        try:
            while not conn.ws.closed:
                item = await self._next_item(c.last_taken, STATS_INTERVAL_S)
                if item is not None:
                    c.take(item.seq)
                    await self._send_item(conn, await self._encoded(item))
                now = time.perf_counter()
                if item is None or now - c.last_stats >= STATS_INTERVAL_S:
                    c.last_stats = now
                    await self._send(conn, to_json(self._stats_message(c)))
        except SendTimeout:
            self.cut += 1
            logger.warning("live view: client %d (%s) took nothing for %g s; cut", c.number, c.peer,
                           self.send_timeout_s)
            abort_connection(conn.request)
        except (ConnectionError, RuntimeError):  # the client left mid-send (aiohttp: closing transport)
            pass
        except asyncio.CancelledError:
            raise
        except Exception:  # a bug must not take the server down: log it, drop this client
            logger.exception("live view: sending to client %d failed", c.number)
            abort_connection(conn.request)

    async def _send_item(self, conn: Connection, item: EncodedItem) -> None:
        c = conn.counters
        c.send_started = time.perf_counter()
        try:
            if item.jpeg is not None:
                await self._send(conn, item.jpeg)
            c.sent_item(item)
            await self._send(conn, item.text)
        finally:
            c.send_started = None

    async def _send(self, conn: Connection, data: bytes | str) -> None:
        """One message, handed to the socket (the writer drains after each), within the send timeout."""
        send = conn.ws.send_bytes(data) if isinstance(data, bytes) else conn.ws.send_str(data)
        try:
            await asyncio.wait_for(send, self.send_timeout_s)
        except (TimeoutError, asyncio.TimeoutError) as exc:
            raise SendTimeout from exc

    def _stats_message(self, c: ClientCounters) -> dict[str, Any]:
        snap = c.snapshot(self._seq)
        del snap["peer"]
        return {"type": "stats", "fps": round(self._fps.rate(self._seq), 3), "written": self._seq,
                "clients": self.clients, "encode_errors": self.encoder.errors,
                "uptime_s": round(time.perf_counter() - self._started_at, 3), **snap}
