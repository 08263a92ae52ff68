"""The joint stream's sender: :class:`JointStreamServer` broadcasts to TCP clients, one thread and one bounded
queue per client (:class:`Client`), and accepts, authenticates, reaps and cuts them."""

from __future__ import annotations

import collections
import hmac
import logging
import selectors
import socket
import threading
import time
from collections.abc import Mapping
from typing import Any

from robosight.errors import InputError, RobosightError
from robosight.io.joint_stream.protocol import (
    MAX_CLIENT_BYTES,
    MAX_TOKEN_LINE_BYTES,
    SEND_BUFFER_BYTES,
    encode_message,
    parse_joint_line,
    parse_token_line,
    server_token,
)
from robosight.io.joint_stream.sockets import (
    close_quietly,
    enable_keepalive,
    peer_name,
    tell_reason,
)

# The package's logger, not this module's: its name is the one the docs promise and users filter on.
logger = logging.getLogger("robosight.io.joint_stream")


class Client:
    """One connected client of a :class:`JointStreamServer`: its socket, its bounded queue and its counts."""

    def __init__(self, sock: socket.socket, addr: Any, queue_size: int, needs_token: bool) -> None:
        self.sock = sock
        self.addr = addr
        self.queue: collections.deque[bytes] = collections.deque()
        self.queue_size = queue_size
        self.cond = threading.Condition()
        self.closed = False
        self.dropped = 0
        self.needs_token = needs_token
        self.streaming = not needs_token  # data goes out (and the reaper reads) only once authenticated
        self.lagging_since: float | None = None  # monotonic time of the first drop since the last full write
        self.bytes_in = 0  # bytes the client sent after its token line
        self.thread: threading.Thread | None = None

    def push(self, line: bytes) -> int:
        """Queue a line; returns how many old lines were dropped to make room."""
        with self.cond:
            dropped = 0
            while len(self.queue) >= self.queue_size:
                self.queue.popleft()
                dropped += 1
            self.queue.append(line)
            if dropped:
                self.dropped += dropped
                if self.lagging_since is None:
                    self.lagging_since = time.monotonic()
            self.cond.notify()
            return dropped


class JointStreamServer:
    """Broadcasts joint messages as NDJSON to every TCP client (thread per client, bounded queues).

    ``host``: the address to bind, 127.0.0.1 by default; any non-loopback address (see
    :func:`is_loopback_host`) needs ``token``, else :class:`InputError`. ``token``: a shared secret
    (:func:`check_token`); when given (on any host), each client must send :func:`token_line` as its first
    line within ``handshake_timeout_s`` seconds, compared in constant time, before anything is streamed to
    it. ``port=0`` picks a free port; :attr:`port` is the one bound. ``queue_size``: lines kept per client
    (oldest dropped first when a client falls behind; counted in :attr:`dropped`). A client whose socket
    stays full for ``send_timeout_s`` seconds is cut (a half-written line cannot be taken back).
    ``replay_latest``: a client that connects late first gets the most recent message. ``max_clients``:
    when every slot is taken, a client that has fallen a whole queue behind is cut to make room, else the
    newcomer is refused. ``validate``: :meth:`send` refuses messages that break the schema
    (:class:`MessageError`), so receivers never see them.

    Clients that closed are reaped within about 0.1 s, even when nothing is being sent. Every refusal and
    cut is logged (logger ``robosight.io.joint_stream``, warning level; clients that simply left at info)
    with its reason, and counted in :attr:`refused` and :attr:`cut`; a refused client is also told why in
    one ``{"error": "..."}`` line (a receiver counts it as ``SERVER_ERROR``). The token is never logged.
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 0,
        *,
        token: str | None = None,
        queue_size: int = 64,
        send_timeout_s: float = 2.0,
        handshake_timeout_s: float = 2.0,
        replay_latest: bool = True,
        max_clients: int = 16,
        validate: bool = True,
    ) -> None:
        if queue_size < 1 or max_clients < 1 or not send_timeout_s > 0 or not handshake_timeout_s > 0:
            raise InputError("queue_size and max_clients must be >= 1, send_timeout_s and handshake_timeout_s > 0")
        token = server_token(host, token, "joint stream", "clients must authenticate: pass token (a shared "
                             "secret, e.g. secrets.token_urlsafe()) to the server and to each receiver")
        self.host = host
        self.queue_size = int(queue_size)
        self.send_timeout_s = float(send_timeout_s)
        self.handshake_timeout_s = float(handshake_timeout_s)
        self.replay_latest = replay_latest
        self.max_clients = int(max_clients)
        self.validate = validate
        self._token = token
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        try:
            # create_server sets SO_REUSEADDR on POSIX, so a restarted server gets the same port back.
            self._sock = socket.create_server((host.strip("[]"), int(port)), family=family)
        except (OSError, OverflowError) as exc:
            raise RobosightError(f"joint stream cannot listen on {host}:{port}: {exc}") from exc
        self._sock.settimeout(0.1)  # accept() wakes up to notice close() and to reap closed clients
        self.port: int = int(self._sock.getsockname()[1])
        self._lock = threading.Lock()
        self._clients: list[Client] = []
        self._latest: bytes | None = None
        self._closing = threading.Event()
        self.sent = 0  # messages handed to send()
        self._dropped_gone = 0  # drops counted on clients that have since left
        self.connections = 0  # clients accepted so far
        self.refused = 0  # connections refused: server full, or no / a wrong token
        self.cut = 0  # clients cut by the server: not reading, lagging when full, talking too much
        self._accept_thread = threading.Thread(target=self._accept_loop, name="joint-stream-accept", daemon=True)
        self._accept_thread.start()

    @property
    def address(self) -> tuple[str, int]:
        """The (host, port) the listening socket is bound to, as the operating system reports it."""
        name = self._sock.getsockname()
        return str(name[0]), int(name[1])

    @property
    def requires_token(self) -> bool:
        """Whether clients must send a token line first."""
        return self._token is not None

    @property
    def clients(self) -> int:
        """Clients connected now (including any still sending their token)."""
        with self._lock:
            return len(self._clients)

    @property
    def dropped(self) -> int:
        """Messages dropped from slow clients' queues, over the server's life."""
        with self._lock:
            return self._dropped_gone + sum(c.dropped for c in self._clients)

    def send(self, message: Mapping[str, Any]) -> None:
        """Queue ``message`` for every client; never blocks on a client. Raises :class:`InputError`
        (:class:`MessageError`) for a message JSON cannot carry or, with ``validate``, that breaks the schema."""
        if self._closing.is_set():
            raise InputError("joint stream server is closed")
        line = encode_message(message)
        if self.validate:
            parse_joint_line(line)
        with self._lock:
            self._latest = line
            self.sent += 1
            clients = list(self._clients)
        for c in clients:
            c.push(line)

    # -- accepting and reaping (one thread) --
    def _accept_loop(self) -> None:
        while not self._closing.is_set():
            try:
                self._accept_one()
                self._reap()
            except Exception:  # a bug here must not stop the server accepting: log it, go on
                logger.exception("joint stream on %s:%d: unexpected error while accepting", self.host, self.port)
                self._closing.wait(0.1)

    def _accept_one(self) -> None:
        try:
            sock, addr = self._sock.accept()
        except TimeoutError:
            return
        except OSError as exc:
            if not self._closing.is_set():  # EMFILE, ECONNABORTED...: transient, retry shortly
                logger.warning("joint stream on %s:%d: accept failed (%s); retrying", self.host, self.port, exc)
                self._closing.wait(0.1)
            return
        try:
            sock.settimeout(self.send_timeout_s)
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SEND_BUFFER_BYTES)
            enable_keepalive(sock)
        except OSError:
            sock.close()  # the peer is already gone
            return
        client = Client(sock, addr, self.queue_size, self._token is not None)
        if self.clients >= self.max_clients:
            self._reap()  # a slot held by a client that already closed is free
            victim = self._lagging_client() if self.clients >= self.max_clients else None
            if victim is not None:
                self._remove(victim, "cut", f"fell behind ({victim.dropped} messages dropped) and a new client "
                             f"needed its slot (max_clients={self.max_clients})", logging.WARNING)
        with self._lock:
            full = len(self._clients) >= self.max_clients
            if not full and not self._closing.is_set():
                # Under the lock with send(): a message is either replayed here or pushed by send().
                if self.replay_latest and self._latest is not None:
                    client.push(self._latest)
                self._clients.append(client)
                self.connections += 1
        if full or self._closing.is_set():
            if full:
                self._refuse(client, f"server full: {self.max_clients} clients connected (max_clients)")
            else:
                sock.close()
            return
        client.thread = threading.Thread(
            target=self._client_loop, args=(client,), name="joint-stream-client", daemon=True
        )
        client.thread.start()

    def _lagging_client(self) -> Client | None:
        with self._lock:
            lagging = [c for c in self._clients if c.streaming and c.lagging_since is not None and not c.closed]
        return min(lagging, key=lambda c: c.lagging_since or 0.0, default=None)

    def _reap(self) -> None:
        """Remove clients that closed or reset (their socket reads EOF or an error); discard what others
        sent, cutting one that sends more than :data:`MAX_CLIENT_BYTES`."""
        with self._lock:
            candidates = [c for c in self._clients if c.streaming and not c.closed]
        if not candidates:
            return
        try:
            with selectors.DefaultSelector() as sel:  # not select(): fds above 1024 are fine
                for c in candidates:
                    try:
                        sel.register(c.sock, selectors.EVENT_READ, c)
                    except (ValueError, KeyError, OSError):
                        pass  # closed meanwhile
                events = sel.select(0)
        except (OSError, ValueError):
            return
        for key, _ in events:
            c = key.data  # a Client (registered above)
            try:
                data = c.sock.recv(65536, socket.MSG_DONTWAIT)
            except (BlockingIOError, InterruptedError, TimeoutError):
                continue
            except OSError as exc:
                self._remove(c, "removed", f"connection lost ({type(exc).__name__}: {exc})", logging.INFO)
                continue
            if not data:
                self._remove(c, "removed", "closed the connection", logging.INFO)
                continue
            c.bytes_in += len(data)
            if c.bytes_in > MAX_CLIENT_BYTES:
                self._remove(c, "cut", f"sent {c.bytes_in} bytes; the stream is one-way (limit {MAX_CLIENT_BYTES})",
                             logging.WARNING)

    # -- one client (its own thread) --
    def _handshake(self, client: Client) -> str | None:
        """Read and check the client's token line; None when it is right, else why not."""
        assert self._token is not None
        deadline = time.monotonic() + self.handshake_timeout_s
        buf = bytearray()
        while (nl := buf.find(b"\n")) < 0:
            if len(buf) > MAX_TOKEN_LINE_BYTES:
                return f"its first line is over {MAX_TOKEN_LINE_BYTES} bytes (expected a token line)"
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return f"sent no token line within {self.handshake_timeout_s:g} s (handshake_timeout_s)"
            client.sock.settimeout(remaining)
            try:
                data = client.sock.recv(MAX_TOKEN_LINE_BYTES + 1)
            except TimeoutError:
                continue
            if not data:
                return "closed the connection before sending its token"
            buf += data
        token = parse_token_line(bytes(buf[:nl]))
        if token is None:
            return 'its first line is not a token line ({"token": "..."})'
        # compare_digest: the time taken does not tell an attacker how much of a guess was right.
        if not hmac.compare_digest(token.encode("utf-8"), self._token.encode("utf-8")):
            return "wrong token"
        return None

    def _client_loop(self, client: Client) -> None:
        verb, reason, level = "removed", "left", logging.INFO
        try:
            if client.needs_token:
                why = self._handshake(client)
                if why is not None:
                    verb, reason, level = "refused", why, logging.WARNING
                    with self._lock:
                        self.refused += 1
                    tell_reason(client.sock, f"token refused: {why}")
                    return
                client.sock.settimeout(self.send_timeout_s)
                client.streaming = True
            while True:
                with client.cond:
                    while not client.queue and not client.closed:
                        client.cond.wait()
                    if client.closed:
                        return
                    # Everything queued goes out in one write: fewer syscalls when a client catches up.
                    data = b"".join(client.queue)
                    client.queue.clear()
                client.sock.sendall(data)  # the timeout bounds the whole call, not each chunk
                with client.cond:
                    client.lagging_since = None
        except TimeoutError:
            verb, level = "cut", logging.WARNING
            reason = f"did not read for {self.send_timeout_s:g} s (send_timeout_s): its socket stayed full"
        except OSError as exc:
            reason = f"connection lost ({type(exc).__name__}: {exc})"
        except Exception:  # a bug must cost one client, not the server
            logger.exception("joint stream on %s:%d: unexpected error serving %s", self.host, self.port,
                             peer_name(client.addr))
            verb, reason, level = "cut", "internal error", logging.ERROR
        finally:
            self._remove(client, verb, reason, level)
            close_quietly(client.sock)  # only this thread closes: another may still be inside a call on it

    def _refuse(self, client: Client, reason: str) -> None:
        """Turn away a connection that was never registered: count, log, tell it why, close."""
        with self._lock:
            self.refused += 1
        logger.warning("joint stream on %s:%d: refused client %s: %s", self.host, self.port, peer_name(client.addr), reason)
        tell_reason(client.sock, reason)
        close_quietly(client.sock)

    def _remove(self, client: Client, verb: str, reason: str, level: int) -> None:
        """Unregister ``client`` and wake its thread (which closes the socket). ``verb``: "cut" (counted in
        :attr:`cut`), "refused" or "removed", logged with ``reason`` at ``level`` by the first caller only."""
        with client.cond:
            client.closed = True
            client.cond.notify()
        with self._lock:
            first = client in self._clients
            if first:
                self._clients.remove(client)
                self._dropped_gone += client.dropped
                if verb == "cut" and not self._closing.is_set():
                    self.cut += 1
        if first:
            logger.log(logging.DEBUG if self._closing.is_set() else level, "joint stream on %s:%d: %s client %s: %s",
                       self.host, self.port, verb, peer_name(client.addr), reason)
        try:
            client.sock.shutdown(socket.SHUT_RDWR)  # wakes a sendall() or recv() blocked on this client
        except OSError:
            pass

    def close(self, timeout_s: float = 2.0) -> None:
        """Stop accepting, disconnect every client and wait (bounded) for the threads. Idempotent."""
        if self._closing.is_set():
            return
        self._closing.set()
        self._sock.close()
        self._accept_thread.join(timeout_s)
        with self._lock:
            clients = list(self._clients)
        for c in clients:
            self._remove(c, "removed", "server closing", logging.DEBUG)
        for c in clients:
            if c.thread is not None:
                c.thread.join(timeout_s)
            if c.thread is None or not c.thread.is_alive():
                close_quietly(c.sock)

    def __enter__(self) -> JointStreamServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
