"""The joint stream's reader: :class:`JointStreamReceiver`, a supervised thread that connects, reads, and
reconnects with backoff, leaving the decoding and counting to a
:class:`~robosight.io.joint_stream.decoder.JointStreamDecoder`."""

from __future__ import annotations

import logging
import socket
import threading
from collections.abc import Callable

from robosight.errors import InputError
from robosight.io.joint_stream.decoder import JointStreamDecoder
from robosight.io.joint_stream.protocol import MAX_LINE_BYTES, JointState, token_line
from robosight.io.joint_stream.sockets import enable_keepalive

# The package's logger, not this module's: its name is the one the docs promise and users filter on.
logger = logging.getLogger("robosight.io.joint_stream")


class JointStreamReceiver:
    """Reads a joint stream in a background thread, reconnecting while ``reconnect`` is true.

    ``latest``: the last valid :class:`JointState` (None until one arrives); a bad line never replaces it.
    ``received``: valid messages; ``rejected``: invalid ones, by reason in ``rejections`` (a Counter),
    the last one explained in ``last_rejection`` (see :class:`JointStreamDecoder`, which does the work).
    ``n_joints``: refuse messages with another joint count. ``max_line_bytes``: longer lines are dropped
    and counted. ``token``: sent as the first line (:func:`token_line`), for a server that needs one.
    ``timeout_s``: connect timeout. After a connection fails or ends, the receiver waits ``backoff_s``
    and reconnects; the wait doubles up to ``max_backoff_s`` while connections bring no valid message.
    ``on_message`` is called (in the receiver's thread) with each valid state. No bytes and no exception
    end the thread: unforeseen errors are counted in ``errors`` (the last in ``last_error``) and lead to a
    reconnect; only :meth:`close`, or a connection ending with ``reconnect=False``, stops it.
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 0,
        *,
        reconnect: bool = True,
        timeout_s: float = 2.0,
        n_joints: int | None = None,
        backoff_s: float = 0.05,
        max_backoff_s: float = 1.0,
        max_line_bytes: int = MAX_LINE_BYTES,
        on_message: Callable[[JointState], None] | None = None,
        token: str | None = None,
    ) -> None:
        if not (timeout_s > 0 and backoff_s > 0 and max_backoff_s >= backoff_s and max_line_bytes > 0):
            raise InputError("timeout_s, backoff_s and max_line_bytes must be > 0, max_backoff_s >= backoff_s")
        if not 0 < int(port) < 65536:
            raise InputError(f"port must be 1..65535, got {port}")
        self.host, self.port = host, int(port)
        self.reconnect = reconnect
        self.timeout_s = float(timeout_s)
        self.backoff_s, self.max_backoff_s = float(backoff_s), float(max_backoff_s)
        self._token_line = None if token is None else token_line(token)
        self._cond = threading.Condition()
        self.decoder = JointStreamDecoder(n_joints, max_line_bytes, on_message, self._cond)
        self.connections = 0  # successful connects so far
        self.connect_failures = 0
        self.errors = 0  # unforeseen exceptions the supervisor caught (each followed by a reconnect)
        self.last_error = ""
        self._connected = False
        self._stop = threading.Event()
        self._sock: socket.socket | None = None
        self._thread = threading.Thread(target=self._run, name="joint-stream-receiver", daemon=True)
        self._thread.start()

    # The decoder's counts, under the names this class always had.
    latest = property(lambda self: self.decoder.latest, doc="The last valid JointState, or None.")
    received = property(lambda self: self.decoder.received, doc="Valid messages so far.")
    rejected = property(lambda self: self.decoder.rejected, doc="Rejected lines so far.")
    rejections = property(lambda self: self.decoder.rejections, doc="Rejected lines by reason (a Counter).")
    last_rejection = property(lambda self: self.decoder.last_rejection, doc="'reason: detail' of the last one.")
    callback_errors = property(lambda self: self.decoder.callback_errors, doc="Exceptions from on_message.")
    last_callback_error = property(lambda self: self.decoder.last_callback_error)
    n_joints = property(lambda self: self.decoder.n_joints)
    max_line_bytes = property(lambda self: self.decoder.max_line_bytes)

    @property
    def on_message(self) -> Callable[[JointState], None] | None:
        return self.decoder.on_message

    @on_message.setter
    def on_message(self, fn: Callable[[JointState], None] | None) -> None:
        self.decoder.on_message = fn

    @property
    def connected(self) -> bool:
        return self._connected

    @property
    def reading(self) -> bool:
        """Whether the reader thread still runs: False after :meth:`close` and, with ``reconnect=False``,
        once the server has gone."""
        return self._thread.is_alive()

    def join(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` for the reader thread to end by itself (it does without ``reconnect``
        when the server goes); True if it has."""
        self._thread.join(timeout_s)
        return not self._thread.is_alive()

    def wait_for(self, received: int, timeout_s: float) -> bool:
        """Block until at least ``received`` valid messages arrived (True) or ``timeout_s`` passed."""
        with self._cond:
            return self._cond.wait_for(lambda: self.decoder.received >= received, timeout_s)

    def wait_connected(self, timeout_s: float, connections: int = 1) -> bool:
        """Block until connected with at least ``connections`` connects so far, or ``timeout_s`` passed."""
        with self._cond:
            return self._cond.wait_for(lambda: self._connected and self.connections >= connections, timeout_s)

    def _run(self) -> None:
        delay = self.backoff_s
        while not self._stop.is_set():
            received_before = self.decoder.received
            try:
                self._session()
            except Exception as exc:  # the supervisor: whatever went wrong, count it and reconnect
                with self._cond:
                    self.errors += 1
                    self.last_error = f"{type(exc).__name__}: {exc}"
                logger.warning("joint stream receiver %s:%d: %s; reconnecting", self.host, self.port, self.last_error)
            if not self.reconnect or self._stop.is_set():
                return
            # A connection that brought messages was healthy: back off from the start. One that brought none
            # (refused, cut at once, wrong token) backs off further, so a bad peer is not hammered.
            if self.decoder.received > received_before:
                delay = self.backoff_s
            self._stop.wait(delay)
            delay = min(delay * 2.0, self.max_backoff_s)

    def _session(self) -> None:
        """One connection: connect, send the token line if any, read until it ends."""
        try:
            sock = socket.create_connection((self.host, self.port), timeout=self.timeout_s)
        except OSError:
            self.connect_failures += 1
            return
        try:
            enable_keepalive(sock)
            if self._token_line is not None:
                sock.sendall(self._token_line)
            sock.settimeout(0.1)  # short reads: notice close() promptly; an idle stream is not an error
            self._sock = sock
            with self._cond:
                self._connected = True
                self.connections += 1
                self._cond.notify_all()
            self._read(sock)
        except OSError:
            pass  # reset while sending the token: reconnect like any other lost connection
        finally:
            self.decoder.end_of_stream()
            with self._cond:
                self._connected = False
                self._cond.notify_all()
            self._sock = None
            sock.close()

    def _read(self, sock: socket.socket) -> None:
        while not self._stop.is_set():
            try:
                data = sock.recv(65536)
            except TimeoutError:
                continue
            except OSError:
                return
            if not data:
                return
            self.decoder.feed(data)

    def close(self, timeout_s: float = 2.0) -> None:
        """Stop reading and disconnect (bounded wait). Idempotent."""
        self._stop.set()
        sock = self._sock
        if sock is not None:
            try:
                sock.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
        self._thread.join(timeout_s)

    def __enter__(self) -> JointStreamReceiver:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
