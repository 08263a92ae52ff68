"""Joint angles over TCP as newline-delimited JSON (NDJSON): one sender, any number of late-joining readers.

One message per line, UTF-8 JSON, format version :data:`FORMAT_VERSION`::

    {"t": 12.5, "index": 375, "q_rad": [0.1, -0.4, ...], "q_deg": [5.73, -22.9, ...],
     "joint_names": ["q1", "q2", ...], "T_cam_base": [[...4x4...]] or null,
     "end_effector_xyz_m": [x, y, z] or null, "quality": {...} or null, "version": 1}

``t`` seconds, ``index`` the frame index, angles radians (``q_deg`` the same in degrees, for people),
``T_cam_base`` the base pose in the camera frame (``p_cam = T_cam_base @ p_base``), end effector in the base
frame, metres. Required: ``t``, ``index``, ``q_rad``, ``joint_names``; ``q_rad`` (and ``q_deg`` if sent)
must be finite numbers, one per announced joint name.

:class:`JointStreamServer` broadcasts to every connected client from a thread per client with a bounded
queue, so a slow or stalled client never blocks :meth:`JointStreamServer.send` (its oldest messages are
dropped and counted). :class:`JointStreamReceiver` reconnects with backoff and keeps the last good state:
a malformed or partial line is counted in ``rejected`` with its reason and never replaces ``latest``.
Both bind or connect to 127.0.0.1 by default.
"""

from __future__ import annotations

import collections
import json
import math
import socket
import threading
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robosight.errors import InputError, RobosightError

FORMAT_VERSION = 1
REQUIRED_FIELDS = ("t", "index", "q_rad", "joint_names")

# Rejection reasons (keys of JointStreamReceiver.rejections).
INVALID_JSON = "invalid_json"
NOT_AN_OBJECT = "not_an_object"
MISSING_FIELD = "missing_field"
WRONG_TYPE = "wrong_type"
WRONG_LENGTH = "wrong_length"
NON_FINITE = "non_finite"
INCONSISTENT = "inconsistent"
PARTIAL_LINE = "partial_line"
LINE_TOO_LONG = "line_too_long"


class MessageError(InputError):
    """A joint message breaks the schema; ``reason`` is one of the module's rejection reasons."""

    def __init__(self, reason: str, detail: str) -> None:
        self.reason = reason
        self.detail = detail
        super().__init__(f"joint message rejected ({reason}): {detail}")


@dataclass(frozen=True)
class JointState:
    """One validated joint message. Arrays are float64 and read-only; angles radians, lengths metres."""

    t: float
    index: int
    q_rad: NDArray[np.float64]
    joint_names: tuple[str, ...]
    T_cam_base: NDArray[np.float64] | None = None
    end_effector_xyz_m: NDArray[np.float64] | None = None
    quality: dict[str, Any] = field(default_factory=dict)
    message: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @property
    def q_deg(self) -> NDArray[np.float64]:
        return np.degrees(self.q_rad)


# ----- schema -------------------------------------------------------------------------------------------
def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _finite_vector(msg: Mapping[str, Any], key: str, length: int | None) -> NDArray[np.float64]:
    v = msg[key]
    if not isinstance(v, list) or not all(_is_number(x) for x in v):
        raise MessageError(WRONG_TYPE, f"'{key}' must be a list of numbers")
    if length is not None and len(v) != length:
        raise MessageError(WRONG_LENGTH, f"'{key}' has {len(v)} values, expected {length}")
    a = np.array(v, dtype=np.float64)
    if not np.all(np.isfinite(a)):
        raise MessageError(NON_FINITE, f"'{key}' has non-finite values")
    a.setflags(write=False)
    return a


def validate_joint_message(msg: Any, n_joints: int | None = None) -> JointState:
    """Check one decoded message against the schema and return it as a :class:`JointState`.

    ``n_joints``: the joint count the reader expects (None: whatever ``joint_names`` announces).
    Raises :class:`MessageError` whose ``reason`` says what was wrong.
    """
    if not isinstance(msg, dict):
        raise MessageError(NOT_AN_OBJECT, f"a message is a JSON object, got {type(msg).__name__}")
    missing = [k for k in REQUIRED_FIELDS if k not in msg]
    if missing:
        raise MessageError(MISSING_FIELD, f"missing {missing}")
    t, index, names = msg["t"], msg["index"], msg["joint_names"]
    if not _is_number(t):
        raise MessageError(WRONG_TYPE, "'t' must be a number (seconds)")
    if not math.isfinite(float(t)):
        raise MessageError(NON_FINITE, "'t' is not finite")
    if not isinstance(index, int) or isinstance(index, bool) or index < 0:
        raise MessageError(WRONG_TYPE, "'index' must be an integer >= 0")
    if not isinstance(names, list) or not all(isinstance(n, str) and n for n in names):
        raise MessageError(WRONG_TYPE, "'joint_names' must be a list of non-empty strings")
    if n_joints is not None and len(names) != n_joints:
        raise MessageError(WRONG_LENGTH, f"{len(names)} joint names announced, expected {n_joints}")
    q = _finite_vector(msg, "q_rad", len(names))
    if msg.get("q_deg") is not None:
        q_deg = _finite_vector(msg, "q_deg", len(names))
        if np.abs(q_deg - np.degrees(q)).max(initial=0.0) > 1e-4:
            raise MessageError(INCONSISTENT, "'q_deg' does not match 'q_rad'")
    T = None
    if msg.get("T_cam_base") is not None:
        raw = msg["T_cam_base"]
        if not (isinstance(raw, list) and len(raw) == 4 and all(isinstance(r, list) for r in raw)):
            raise MessageError(WRONG_TYPE, "'T_cam_base' must be a 4x4 nested list or null")
        rows = [_finite_vector({"row": r}, "row", 4) for r in raw]
        T = np.array(rows)
        if np.abs(T[3] - [0.0, 0.0, 0.0, 1.0]).max() > 1e-6:
            raise MessageError(INCONSISTENT, "'T_cam_base' bottom row must be [0, 0, 0, 1]")
        T.setflags(write=False)
    ee = None
    if msg.get("end_effector_xyz_m") is not None:
        ee = _finite_vector(msg, "end_effector_xyz_m", 3)
    quality = msg.get("quality")
    if quality is None:
        quality = {}
    elif not isinstance(quality, dict):
        raise MessageError(WRONG_TYPE, "'quality' must be an object or null")
    return JointState(float(t), int(index), q, tuple(names), T, ee, dict(quality), msg)


def _reject_constant(name: str) -> Any:
    # json.loads accepts NaN / Infinity / -Infinity by default; the schema does not.
    raise MessageError(NON_FINITE, f"non-finite number {name}")


def parse_joint_line(line: bytes | str, n_joints: int | None = None) -> JointState:
    """Decode and validate one NDJSON line; raises :class:`MessageError`."""
    try:
        msg = json.loads(line, parse_constant=_reject_constant)
    except MessageError:
        raise
    except (ValueError, UnicodeDecodeError) as exc:
        raise MessageError(INVALID_JSON, str(exc)) from None
    return validate_joint_message(msg, n_joints)


def _jsonable(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(f"{type(x).__name__} is not JSON serializable")


def encode_message(message: Mapping[str, Any]) -> bytes:
    """One NDJSON line (with its newline). NumPy arrays and scalars become lists and numbers.

    Raises :class:`InputError` for values JSON cannot carry (NaN, infinities, objects).
    """
    try:
        text = json.dumps(message, default=_jsonable, allow_nan=False, separators=(",", ":"))
    except (TypeError, ValueError) as exc:
        raise InputError(f"joint message cannot be sent as JSON: {exc}") from exc
    return text.encode("utf-8") + b"\n"


def joint_message(
    t: float,
    index: int,
    q_rad: ArrayLike,
    joint_names: Sequence[str] | None = None,
    *,
    T_cam_base: ArrayLike | None = None,
    end_effector_xyz_m: ArrayLike | None = None,
    quality: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Build a message in the stream's schema (``q_deg`` is derived; joint names default to q1..qn)."""
    q = np.asarray(q_rad, dtype=np.float64).reshape(-1)
    names = [f"q{i + 1}" for i in range(q.size)] if joint_names is None else [str(n) for n in joint_names]
    return {
        "version": FORMAT_VERSION,
        "t": float(t),
        "index": int(index),
        "q_rad": q.tolist(),
        "q_deg": np.degrees(q).tolist(),
        "joint_names": names,
        "T_cam_base": None if T_cam_base is None else np.asarray(T_cam_base, dtype=np.float64).tolist(),
        "end_effector_xyz_m": (
            None if end_effector_xyz_m is None else np.asarray(end_effector_xyz_m, np.float64).tolist()
        ),
        "quality": dict(quality) if quality is not None else None,
    }


# ----- server -------------------------------------------------------------------------------------------
class _Client:
    def __init__(self, sock: socket.socket, addr: Any, queue_size: int) -> None:
        self.sock = sock
        self.addr = addr
        self.queue: collections.deque[bytes] = collections.deque()
        self.queue_size = queue_size
        self.cond = threading.Condition()
        self.closed = False
        self.dropped = 0
        self.thread: threading.Thread | None = None

    def push(self, line: bytes) -> int:
        """Queue a line; returns how many old lines were dropped to make room."""
        with self.cond:
            dropped = 0
            while len(self.queue) >= self.queue_size:
                self.queue.popleft()
                dropped += 1
            self.queue.append(line)
            self.dropped += dropped
            self.cond.notify()
            return dropped


class JointStreamServer:
    """Broadcasts joint messages as NDJSON to every TCP client (thread per client, bounded queues).

    ``port=0`` picks a free port; :attr:`port` is the one bound. ``queue_size``: lines kept per client
    (oldest dropped first when a client falls behind; counted in :attr:`dropped`). A client whose socket
    stays blocked for ``send_timeout_s`` is disconnected (a half-written line cannot be taken back).
    ``replay_latest``: a client that connects late first gets the most recent message. ``max_clients``:
    further connections are closed at once. ``validate``: :meth:`send` refuses messages that break the
    schema (:class:`MessageError`), so receivers never see them.
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 0,
        *,
        queue_size: int = 64,
        send_timeout_s: float = 2.0,
        replay_latest: bool = True,
        max_clients: int = 16,
        validate: bool = True,
    ) -> None:
        if queue_size < 1 or max_clients < 1 or not send_timeout_s > 0:
            raise InputError("queue_size and max_clients must be >= 1 and send_timeout_s > 0")
        self.host = host
        self.queue_size = int(queue_size)
        self.send_timeout_s = float(send_timeout_s)
        self.replay_latest = replay_latest
        self.max_clients = int(max_clients)
        self.validate = validate
        try:
            # create_server sets SO_REUSEADDR on POSIX, so a restarted server gets the same port back.
            self._sock = socket.create_server((host, int(port)))
        except OSError as exc:
            raise RobosightError(f"joint stream cannot listen on {host}:{port}: {exc}") from exc
        self._sock.settimeout(0.1)  # accept() wakes up to notice close()
        self.port: int = int(self._sock.getsockname()[1])
        self._lock = threading.Lock()
        self._clients: list[_Client] = []
        self._latest: bytes | None = None
        self._closing = threading.Event()
        self.sent = 0  # messages handed to send()
        self._dropped_gone = 0  # drops counted on clients that have since left
        self.connections = 0  # clients accepted so far
        self._accept_thread = threading.Thread(target=self._accept_loop, name="joint-stream-accept", daemon=True)
        self._accept_thread.start()

    @property
    def clients(self) -> int:
        """Clients connected now."""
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

    def _accept_loop(self) -> None:
        while not self._closing.is_set():
            try:
                sock, addr = self._sock.accept()
            except TimeoutError:
                continue
            except OSError:
                return  # listening socket closed
            sock.settimeout(self.send_timeout_s)
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            client = _Client(sock, addr, self.queue_size)
            with self._lock:
                if len(self._clients) >= self.max_clients or self._closing.is_set():
                    sock.close()
                    continue
                # Under the lock with send(): a message is either replayed here or pushed by send().
                if self.replay_latest and self._latest is not None:
                    client.push(self._latest)
                self._clients.append(client)
                self.connections += 1
            client.thread = threading.Thread(
                target=self._client_loop, args=(client,), name="joint-stream-client", daemon=True
            )
            client.thread.start()

    def _client_loop(self, client: _Client) -> None:
        try:
            while True:
                with client.cond:
                    while not client.queue and not client.closed:
                        client.cond.wait()
                    if client.closed:
                        return
                    # Everything queued goes out in one write: fewer syscalls when a client catches up.
                    data = b"".join(client.queue)
                    client.queue.clear()
                client.sock.sendall(data)
        except OSError:
            pass  # reset, broken pipe, or blocked for send_timeout_s: drop this client
        finally:
            self._remove(client)

    def _remove(self, client: _Client) -> None:
        with client.cond:
            client.closed = True
            client.cond.notify()
        with self._lock:
            if client in self._clients:
                self._clients.remove(client)
                self._dropped_gone += client.dropped
        try:
            client.sock.close()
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
            try:
                c.sock.shutdown(socket.SHUT_RDWR)  # wakes a sendall() blocked on a stalled client
            except OSError:
                pass
            self._remove(c)
        for c in clients:
            if c.thread is not None:
                c.thread.join(timeout_s)

    def __enter__(self) -> JointStreamServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ----- receiver -----------------------------------------------------------------------------------------
class JointStreamReceiver:
    """Reads a joint stream in a background thread, reconnecting while ``reconnect`` is true.

    ``latest``: the last valid :class:`JointState` (None until one arrives); a bad line never replaces it.
    ``received``: valid messages; ``rejected``: invalid ones, by reason in ``rejections`` (a Counter),
    the last one explained in ``last_rejection``. ``n_joints``: refuse messages with another joint count.
    ``timeout_s``: connect timeout; failed connects retry with backoff from ``backoff_s`` up to
    ``max_backoff_s``. ``on_message`` is called (in the receiver's thread) with each valid state.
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
        max_line_bytes: int = 1 << 20,
        on_message: Callable[[JointState], None] | None = None,
    ) -> None:
        if not (timeout_s > 0 and backoff_s > 0 and max_backoff_s >= backoff_s and max_line_bytes > 0):
            raise InputError("timeout_s, backoff_s and max_line_bytes must be > 0, max_backoff_s >= backoff_s")
        if not 0 < int(port) < 65536:
            raise InputError(f"port must be 1..65535, got {port}")
        self.host, self.port = host, int(port)
        self.reconnect = reconnect
        self.timeout_s = float(timeout_s)
        self.n_joints = n_joints
        self.backoff_s, self.max_backoff_s = float(backoff_s), float(max_backoff_s)
        self.max_line_bytes = int(max_line_bytes)
        self.on_message = on_message
        self.latest: JointState | None = None
        self.received = 0
        self.rejected = 0
        self.callback_errors = 0
        self.last_callback_error = ""
        self.rejections: collections.Counter[str] = collections.Counter()
        self.last_rejection: str | None = None
        self.connections = 0  # successful connects so far
        self._connected = False
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._sock: socket.socket | None = None
        self._thread = threading.Thread(target=self._run, name="joint-stream-receiver", daemon=True)
        self._thread.start()

    @property
    def connected(self) -> bool:
        return self._connected

    def wait_for(self, received: int, timeout_s: float) -> bool:
        """Block until at least ``received`` valid messages arrived (True) or ``timeout_s`` passed."""
        with self._cond:
            return self._cond.wait_for(lambda: self.received >= received, timeout_s)

    def wait_connected(self, timeout_s: float, connections: int = 1) -> bool:
        """Block until connected with at least ``connections`` connects so far, or ``timeout_s`` passed."""
        with self._cond:
            return self._cond.wait_for(lambda: self._connected and self.connections >= connections, timeout_s)

    def _reject(self, reason: str, detail: str) -> None:
        with self._cond:
            self.rejected += 1
            self.rejections[reason] += 1
            self.last_rejection = f"{reason}: {detail}"
            self._cond.notify_all()

    def _handle_line(self, line: bytes) -> None:
        if not line.strip():
            return  # blank lines are keep-alives, not messages
        if len(line) > self.max_line_bytes:
            self._reject(LINE_TOO_LONG, f"a line of {len(line)} bytes (limit {self.max_line_bytes})")
            return
        try:
            state = parse_joint_line(line, self.n_joints)
        except MessageError as exc:
            self._reject(exc.reason, exc.detail)
            return
        with self._cond:
            self.latest = state
            self.received += 1
            self._cond.notify_all()
        if self.on_message is not None:
            try:
                self.on_message(state)
            except Exception as exc:  # a user's callback must not end the receiver: count it, keep reading
                self.callback_errors += 1
                self.last_callback_error = f"{type(exc).__name__}: {exc}"

    def _run(self) -> None:
        delay = self.backoff_s
        while not self._stop.is_set():
            try:
                sock = socket.create_connection((self.host, self.port), timeout=self.timeout_s)
            except OSError:
                if not self.reconnect:
                    return
                self._stop.wait(delay)
                delay = min(delay * 2.0, self.max_backoff_s)
                continue
            delay = self.backoff_s
            self._sock = sock
            sock.settimeout(0.1)  # short reads: notice close() promptly; an idle stream is not an error
            with self._cond:
                self._connected = True
                self.connections += 1
                self._cond.notify_all()
            try:
                self._read(sock)
            finally:
                with self._cond:
                    self._connected = False
                    self._cond.notify_all()
                self._sock = None
                sock.close()
            if not self.reconnect:
                return

    def _read(self, sock: socket.socket) -> None:
        buf = bytearray()
        skipping = False  # inside an over-long line: discard up to its newline
        while not self._stop.is_set():
            try:
                data = sock.recv(65536)
            except TimeoutError:
                continue
            except OSError:
                data = b""
            if not data:
                if buf and not skipping:
                    self._reject(PARTIAL_LINE, f"{len(buf)} bytes without a newline when the connection ended")
                return
            buf += data
            while True:
                nl = buf.find(b"\n")
                if nl < 0:
                    break
                line = bytes(buf[:nl])
                del buf[: nl + 1]
                if skipping:
                    skipping = False
                    continue
                self._handle_line(line)
            if len(buf) > self.max_line_bytes and not skipping:
                self._reject(LINE_TOO_LONG, f"a line longer than {self.max_line_bytes} bytes")
                skipping = True
            if skipping:
                buf.clear()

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
