"""Joint angles over TCP as newline-delimited JSON (NDJSON): one sender, any number of late-joining readers.

One message per line, UTF-8 JSON, format version :data:`FORMAT_VERSION`::

    {"t": 12.5, "index": 375, "q_rad": [0.1, -0.4, ...], "q_deg": [5.73, -22.9, ...],
     "joint_names": ["q1", "q2", ...], "T_cam_base": [[...4x4...]] or null,
     "end_effector_xyz_m": [x, y, z] or null, "quality": {...} or null, "version": 1}

``t`` seconds, ``index`` the frame index, angles radians (``q_deg`` the same in degrees, for people),
``T_cam_base`` the base pose in the camera frame (``p_cam = T_cam_base @ p_base``), end effector in the base
frame, metres. Required: ``t``, ``index``, ``q_rad``, ``joint_names``; ``q_rad`` (and ``q_deg`` if sent)
must be finite numbers, one per announced joint name.

Limits every line must keep, whoever sent it: at most ``max_line_bytes`` (default :data:`MAX_LINE_BYTES`),
UTF-8, brackets nested at most :data:`MAX_NESTING_DEPTH` deep, integers of at most :data:`MAX_INT_DIGITS`
digits, no NaN or infinity anywhere (``1e999`` included). A line that breaks one is rejected with its
reason (one of the module's reason constants: ``LINE_TOO_LONG``, ``TOO_DEEP``, ``OUT_OF_RANGE``, ...),
counted, and never replaces the last good state; the checks run before ``json.loads``, so no line can make
a reader recurse, overflow or hold more than one line's limit in memory.

:class:`JointStreamServer` broadcasts to every connected client from a thread per client with a bounded
queue, so a slow or stalled client never blocks :meth:`JointStreamServer.send` (its oldest messages are
dropped and counted). It reaps clients that closed, cuts clients that do not read within
``send_timeout_s``, and logs (logger ``robosight.io.joint_stream``) every client it refuses or cuts, with the
reason. :class:`JointStreamReceiver` reconnects with backoff and keeps the last good state; nothing a
server sends can end its thread.

Both bind or connect to 127.0.0.1 by default. Binding any other address needs a shared ``token``: each
client's first line is then ``{"token": "..."}`` (:func:`token_line`), checked before anything is streamed
to it. The token is a password, not encryption: the stream itself is plain TCP.
"""

from __future__ import annotations

import collections
import hmac
import ipaddress
import json
import logging
import math
import selectors
import socket
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robosight.errors import InputError, RobosightError

logger = logging.getLogger(__name__)

FORMAT_VERSION = 1
REQUIRED_FIELDS = ("t", "index", "q_rad", "joint_names")

#: Longest line a reader accepts by default, bytes without the newline: bounds a reader's memory per line.
MAX_LINE_BYTES = 1 << 20
#: Deepest ``[``/``{`` nesting accepted; a message needs 3 (``T_cam_base``), json.loads recurses per level.
MAX_NESTING_DEPTH = 64
#: Most digits in a JSON integer (20 holds any 64-bit value); longer ones overflow float64 or cost CPU to parse.
MAX_INT_DIGITS = 20
#: Longest first line (the token line) a server reads from a client that must authenticate, bytes.
MAX_TOKEN_LINE_BYTES = 4096
#: Bytes a client may send after its token line before it is cut: the stream is one-way.
MAX_CLIENT_BYTES = 1 << 16
#: Kernel send buffer per client, bytes: bounds the memory a reader that stopped reading can hold.
SEND_BUFFER_BYTES = 1 << 18
#: Addresses that need no token (besides any 127.x.y.z address).
LOOPBACK_HOSTS = ("127.0.0.1", "::1", "localhost")

# Rejection reasons (keys of JointStreamReceiver.rejections).
INVALID_JSON = "invalid_json"  # not JSON, or not UTF-8
NOT_AN_OBJECT = "not_an_object"
MISSING_FIELD = "missing_field"
WRONG_TYPE = "wrong_type"
WRONG_LENGTH = "wrong_length"
NON_FINITE = "non_finite"  # NaN, infinity, or a float beyond float64 (1e999)
OUT_OF_RANGE = "out_of_range"  # an integer of more than MAX_INT_DIGITS digits, or beyond float64
TOO_DEEP = "too_deep"  # brackets nested deeper than MAX_NESTING_DEPTH
INCONSISTENT = "inconsistent"
PARTIAL_LINE = "partial_line"
LINE_TOO_LONG = "line_too_long"
SERVER_ERROR = "server_error"  # the server explained why it refused or cut us ({"error": "..."})
UNEXPECTED_ERROR = "unexpected_error"  # an exception no check foresaw: counted, never fatal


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
    try:
        a = np.array(v, dtype=np.float64)
    except OverflowError:  # a Python int beyond float64 (only when called without parse_joint_line's limits)
        raise MessageError(OUT_OF_RANGE, f"'{key}' has an integer beyond float64") from None
    if not np.all(np.isfinite(a)):
        raise MessageError(NON_FINITE, f"'{key}' has non-finite values")
    a.setflags(write=False)
    return a


def _server_error(msg: Mapping[str, Any]) -> MessageError | None:
    # A server that refuses or cuts a client says why in one {"error": "..."} line before closing.
    err = msg.get("error")
    if isinstance(err, str):
        return MessageError(SERVER_ERROR, f"the server said: {err[:200]}")
    return None


def validate_joint_message(msg: Any, n_joints: int | None = None) -> JointState:
    """Check one decoded message against the schema and return it as a :class:`JointState`.

    ``n_joints``: the joint count the reader expects (None: whatever ``joint_names`` announces).
    Raises :class:`MessageError` whose ``reason`` says what was wrong; never anything else, whatever
    ``msg`` is.
    """
    if not isinstance(msg, dict):
        raise MessageError(NOT_AN_OBJECT, f"a message is a JSON object, got {type(msg).__name__}")
    missing = [k for k in REQUIRED_FIELDS if k not in msg]
    if missing:
        raise _server_error(msg) or MessageError(MISSING_FIELD, f"missing {missing}")
    t, index, names = msg["t"], msg["index"], msg["joint_names"]
    if not _is_number(t):
        raise MessageError(WRONG_TYPE, "'t' must be a number (seconds)")
    try:
        t_s = float(t)
    except OverflowError:
        raise MessageError(OUT_OF_RANGE, "'t' is an integer beyond float64") from None
    if not math.isfinite(t_s):
        raise MessageError(NON_FINITE, "'t' is not finite")
    if not isinstance(index, int) or isinstance(index, bool) or index < 0:
        raise MessageError(WRONG_TYPE, "'index' must be an integer >= 0")
    if index >= 1 << 63:
        raise MessageError(OUT_OF_RANGE, "'index' must be below 2**63")
    # isprintable() refuses control characters and the lone surrogates a "\ud800" escape decodes to, which
    # would break whoever prints or re-encodes the names later.
    if not isinstance(names, list) or not all(isinstance(n, str) and n and n.isprintable() for n in names):
        raise MessageError(WRONG_TYPE, "'joint_names' must be a list of non-empty printable strings")
    if n_joints is not None and len(names) != n_joints:
        raise MessageError(WRONG_LENGTH, f"{len(names)} joint names announced, expected {n_joints}")
    q = _finite_vector(msg, "q_rad", len(names))
    if msg.get("q_deg") is not None:
        q_deg = _finite_vector(msg, "q_deg", len(names))
        with np.errstate(over="ignore", invalid="ignore"):  # degrees of |q| > 3e306 rad overflow: inconsistent
            diff = np.abs(q_deg - np.degrees(q))
            ok = bool(np.all(diff <= 1e-4 + 1e-9 * np.abs(q_deg)))
        if not ok:
            raise MessageError(INCONSISTENT, "'q_deg' does not match 'q_rad'")
    T = None
    if msg.get("T_cam_base") is not None:
        raw = msg["T_cam_base"]
        if not (isinstance(raw, list) and len(raw) == 4 and all(isinstance(r, list) for r in raw)):
            raise MessageError(WRONG_TYPE, "'T_cam_base' must be a 4x4 nested list or null")
        rows = [_finite_vector({"T_cam_base row": r}, "T_cam_base row", 4) for r in raw]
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
    return JointState(t_s, int(index), q, tuple(names), T, ee, dict(quality), msg)


# ----- parsing one line ---------------------------------------------------------------------------------
def json_nesting_depth(line: bytes) -> int:
    """Deepest nesting of ``[`` and ``{`` in ``line`` (UTF-8 bytes), not counting brackets inside JSON
    strings; 0 for a scalar. Any bytes are accepted (never raises).

    Exact on every prefix that ``json.loads`` would accept (where backslashes occur only inside strings),
    so a line of small depth cannot make it recurse deeply. Vectorised (NumPy, O(len), no recursion): a
    few array passes over the line, so callers run it only when the bracket count is above their limit.
    """
    b = np.frombuffer(line, dtype=np.uint8)
    quote = b == 0x22
    in_string = np.zeros(b.size, dtype=bool)
    if quote.any():
        # A quote is escaped when an odd run of backslashes ends just before it.
        idx = np.arange(b.size, dtype=np.int64)
        last_plain = np.maximum.accumulate(np.where(b == 0x5C, -1, idx))  # last non-backslash at or before i
        run = idx - last_plain  # backslashes ending at i
        escaped = np.zeros(b.size, dtype=bool)
        escaped[1:] = (run[:-1] % 2) == 1
        in_string = (np.cumsum(quote & ~escaped) % 2) == 1
    step = ((b == 0x5B) | (b == 0x7B)).astype(np.int32) - ((b == 0x5D) | (b == 0x7D))
    step[in_string] = 0
    return int(np.cumsum(step).max(initial=0))


def _parse_int(text: str) -> int:
    # Checked before int(): a 400-digit integer later overflows float64, and thousands of digits cost CPU.
    if len(text) - text.startswith("-") > MAX_INT_DIGITS:
        raise MessageError(OUT_OF_RANGE, f"an integer of {len(text)} digits (limit {MAX_INT_DIGITS})")
    return int(text)


def _parse_float(text: str) -> float:
    x = float(text)  # never raises for JSON's number syntax; 1e999 becomes inf
    if not math.isfinite(x):
        raise MessageError(NON_FINITE, f"number {text[:24]}{'…' if len(text) > 24 else ''} is beyond float64")
    return x


def _reject_constant(name: str) -> Any:
    # json.loads accepts NaN / Infinity / -Infinity by default; the schema does not.
    raise MessageError(NON_FINITE, f"non-finite number {name}")


def decode_json_line(line: bytes | str, max_line_bytes: int = MAX_LINE_BYTES) -> Any:
    """Decode one NDJSON line (without or with its newline) within the module's limits.

    Raises :class:`MessageError`: ``LINE_TOO_LONG`` (over ``max_line_bytes`` bytes), ``INVALID_JSON``
    (not UTF-8, or not JSON), ``TOO_DEEP``, ``OUT_OF_RANGE`` (long integers), ``NON_FINITE`` (NaN, infinity,
    ``1e999``). The cheap checks run before ``json.loads``, so no line can make it recurse or overflow.
    """
    try:
        raw = line.encode("utf-8") if isinstance(line, str) else bytes(line)
    except UnicodeEncodeError:  # a str with lone surrogates
        raise MessageError(INVALID_JSON, "text is not encodable as UTF-8") from None
    if len(raw) > max_line_bytes:
        raise MessageError(LINE_TOO_LONG, f"a line of {len(raw)} bytes (limit {max_line_bytes})")
    try:
        text = raw.decode("utf-8")  # strict; json.loads(bytes) would also guess UTF-16/32, the format is UTF-8
    except UnicodeDecodeError as exc:
        raise MessageError(INVALID_JSON, f"not UTF-8: byte {raw[exc.start]:#04x} at offset {exc.start}") from None
    # The depth can be no larger than the bracket count, which bytes.count gives at C speed.
    if raw.count(b"[") + raw.count(b"{") > MAX_NESTING_DEPTH:
        depth = json_nesting_depth(raw)
        if depth > MAX_NESTING_DEPTH:
            raise MessageError(TOO_DEEP, f"brackets nested {depth} deep (limit {MAX_NESTING_DEPTH})")
    try:
        return json.loads(text, parse_int=_parse_int, parse_float=_parse_float, parse_constant=_reject_constant)
    except MessageError:
        raise
    except RecursionError:  # cannot happen after the depth check; kept so that it could never escape
        raise MessageError(TOO_DEEP, "nesting too deep for the JSON decoder") from None
    except ValueError as exc:
        raise MessageError(INVALID_JSON, str(exc)[:200]) from None


def parse_joint_line(line: bytes | str, n_joints: int | None = None,
                     max_line_bytes: int = MAX_LINE_BYTES) -> JointState:
    """Decode (:func:`decode_json_line`) and validate (:func:`validate_joint_message`) one NDJSON line.

    Raises :class:`MessageError` with its ``reason``, and nothing else, for any input.
    """
    return validate_joint_message(decode_json_line(line, max_line_bytes), n_joints)


def _jsonable(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(f"{type(x).__name__} is not JSON serializable")


def encode_message(message: Mapping[str, Any]) -> bytes:
    """One NDJSON line (with its newline). NumPy arrays and scalars become lists and numbers.

    Raises :class:`InputError` for values JSON cannot carry (NaN, infinities, objects, cycles, deep nesting).
    """
    try:
        text = json.dumps(message, default=_jsonable, allow_nan=False, separators=(",", ":"))
    except (TypeError, ValueError, RecursionError) as exc:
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


# ----- tokens -------------------------------------------------------------------------------------------
def is_loopback_host(host: str) -> bool:
    """True for ``localhost``, ``::1`` and any 127.x.y.z address; False for everything else, including
    ``""`` and ``0.0.0.0`` (every interface) and host names (which may resolve anywhere)."""
    if host in LOOPBACK_HOSTS:
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def check_token(token: object) -> str:
    """``token`` if it is a usable shared secret: a printable string of 16 to 256 characters; otherwise
    :class:`InputError` naming the ``token`` parameter."""
    if not isinstance(token, str) or not 16 <= len(token) <= 256 or not token.isprintable():
        raise InputError("token must be a printable string of 16 to 256 characters "
                         "(e.g. secrets.token_urlsafe()); it is shared by the server and its clients")
    return token


def token_line(token: str) -> bytes:
    """The first line a client sends to a server that needs a token: ``{"token": "..."}`` and a newline."""
    return json.dumps({"token": check_token(token)}).encode("utf-8") + b"\n"


def parse_token_line(line: bytes) -> str | None:
    """The token of a ``{"token": "..."}`` line; None for anything else (never raises)."""
    try:
        if len(line) > MAX_TOKEN_LINE_BYTES or line.count(b"[") + line.count(b"{") > 1:
            return None
        msg = decode_json_line(line, MAX_TOKEN_LINE_BYTES)
    except Exception:  # anything at all means: not a token line
        return None
    token = msg.get("token") if isinstance(msg, dict) else None
    return token if isinstance(token, str) else None


def _error_line(reason: str) -> bytes:
    return json.dumps({"error": reason}).encode("utf-8") + b"\n"


def _enable_keepalive(sock: socket.socket) -> None:
    # A peer that vanished without a FIN (cable, crash, NAT) is otherwise never noticed on an idle stream.
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_KEEPALIVE, 1)
        for name, value in (("TCP_KEEPIDLE", 10), ("TCP_KEEPINTVL", 5), ("TCP_KEEPCNT", 3)):
            if hasattr(socket, name):
                sock.setsockopt(socket.IPPROTO_TCP, getattr(socket, name), value)
    except OSError:
        pass


def _tell(sock: socket.socket, reason: str) -> None:
    """Send ``{"error": reason}`` and a FIN, best effort and never blocking (a full socket just misses it),
    so a refused client learns why. Only for sockets no other thread writes to, so the line cannot land
    inside a half-sent message."""
    try:
        sock.setblocking(False)
        sock.send(_error_line(reason))
        sock.shutdown(socket.SHUT_WR)
        # Read what it already sent (a token line): closing with unread data would send a reset, which may
        # reach the client before it has read the error line.
        sock.recv(MAX_TOKEN_LINE_BYTES)
    except OSError:
        pass


def _close_quietly(sock: socket.socket) -> None:
    try:
        sock.close()
    except OSError:
        pass


def _peer(addr: Any) -> str:
    try:
        return f"{addr[0]}:{addr[1]}"
    except (TypeError, IndexError):
        return str(addr)


# ----- decoding a byte stream ---------------------------------------------------------------------------
class JointStreamDecoder:
    """Turns the bytes of a joint stream into :class:`JointState` s; no input makes it raise.

    :meth:`feed` takes bytes as they arrive (any chunking), :meth:`handle_line` one line, and
    :meth:`end_of_stream` marks a connection's end (bytes after the last newline are a ``PARTIAL_LINE``).
    ``latest``: the last valid state (None until one); a bad line never replaces it. ``received``: valid
    lines; ``rejected``: every other non-blank line, by reason in ``rejections`` (a Counter), the last one
    explained in ``last_rejection``; blank lines are keep-alives and neither. A line over
    ``max_line_bytes`` bytes is dropped up to its newline without being held in memory, and counted once.
    ``on_message`` is called with each valid state; its exceptions are counted in ``callback_errors``.
    ``changed`` (a Condition) is notified after every count changes.
    """

    def __init__(
        self,
        n_joints: int | None = None,
        max_line_bytes: int = MAX_LINE_BYTES,
        on_message: Callable[[JointState], None] | None = None,
        changed: threading.Condition | None = None,
    ) -> None:
        if not max_line_bytes > 0:
            raise InputError(f"max_line_bytes must be > 0, got {max_line_bytes}")
        self.n_joints = n_joints
        self.max_line_bytes = int(max_line_bytes)
        self.on_message = on_message
        self.changed = changed if changed is not None else threading.Condition()
        self.latest: JointState | None = None
        self.received = 0
        self.rejected = 0
        self.rejections: collections.Counter[str] = collections.Counter()
        self.last_rejection: str | None = None
        self.callback_errors = 0
        self.last_callback_error = ""
        self._buf = bytearray()  # the current line's bytes so far, at most max_line_bytes
        self._skipping = False  # inside an over-long line (already counted): drop up to its newline

    def reject(self, reason: str, detail: str) -> None:
        """Count one rejected line."""
        with self.changed:
            self.rejected += 1
            self.rejections[reason] += 1
            self.last_rejection = f"{reason}: {detail[:300]}"
            self.changed.notify_all()

    def handle_line(self, line: bytes | str) -> JointState | None:
        """Parse one line (newline optional); returns its state, or None for a blank or rejected line."""
        try:
            if not line.strip():
                return None  # blank lines are keep-alives, not messages
            state = parse_joint_line(line, self.n_joints, self.max_line_bytes)
        except MessageError as exc:
            self.reject(exc.reason, exc.detail)
            return None
        except Exception as exc:  # no check foresaw it (MemoryError, a bug): count it, the reader goes on
            self.reject(UNEXPECTED_ERROR, f"{type(exc).__name__}: {exc}")
            return None
        with self.changed:
            self.latest = state
            self.received += 1
            self.changed.notify_all()
        if self.on_message is not None:
            try:
                self.on_message(state)
            except Exception as exc:  # a user's callback must not end the receiver: count it, keep reading
                self.callback_errors += 1
                self.last_callback_error = f"{type(exc).__name__}: {exc}"
        return state

    def feed(self, data: bytes) -> None:
        """Take the next bytes of the stream; each complete line is handled as it completes."""
        try:
            self._feed(bytes(data))
        except Exception as exc:  # a reader must outlive anything; start the next line afresh
            self._buf.clear()
            self._skipping = True
            self.reject(UNEXPECTED_ERROR, f"{type(exc).__name__}: {exc}")

    def _feed(self, data: bytes) -> None:
        start = 0
        while (nl := data.find(b"\n", start)) >= 0:
            piece = data[start:nl]
            start = nl + 1
            if self._skipping:
                self._skipping = False  # the newline that ends an over-long line: resynchronised
            elif self._buf:
                if len(self._buf) + len(piece) > self.max_line_bytes:
                    self.reject(LINE_TOO_LONG, f"a line longer than {self.max_line_bytes} bytes")
                else:
                    self.handle_line(bytes(self._buf) + piece)
                self._buf.clear()
            else:
                self.handle_line(piece)  # it checks the length itself
        if self._skipping:
            return
        rest = data[start:]
        if len(self._buf) + len(rest) > self.max_line_bytes:
            # Never buffer more than one line's limit: count the line now, drop it up to its newline.
            self.reject(LINE_TOO_LONG, f"a line longer than {self.max_line_bytes} bytes")
            self._buf.clear()
            self._skipping = True
        else:
            self._buf += rest

    def end_of_stream(self) -> None:
        """The connection ended: bytes after the last newline are a ``PARTIAL_LINE``; the next connection
        starts with an empty line buffer."""
        if self._buf.strip() and not self._skipping:
            self.reject(PARTIAL_LINE, f"{len(self._buf)} bytes without a newline when the connection ended")
        self._buf.clear()
        self._skipping = False


# ----- server -------------------------------------------------------------------------------------------
class _Client:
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
        if token is not None:
            token = check_token(token)
        elif not is_loopback_host(host):
            raise InputError(
                f"joint stream: host {host!r} is not a loopback address, so clients must authenticate: "
                "pass token (a shared secret, e.g. secrets.token_urlsafe()) to the server and to each receiver; "
                "binding 127.0.0.1, ::1 or localhost needs none"
            )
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
        self._clients: list[_Client] = []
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
            _enable_keepalive(sock)
        except OSError:
            sock.close()  # the peer is already gone
            return
        client = _Client(sock, addr, self.queue_size, self._token is not None)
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

    def _lagging_client(self) -> _Client | None:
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
            c: _Client = key.data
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
    def _handshake(self, client: _Client) -> str | None:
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

    def _client_loop(self, client: _Client) -> None:
        verb, reason, level = "removed", "left", logging.INFO
        try:
            if client.needs_token:
                why = self._handshake(client)
                if why is not None:
                    verb, reason, level = "refused", why, logging.WARNING
                    with self._lock:
                        self.refused += 1
                    _tell(client.sock, f"token refused: {why}")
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
                             _peer(client.addr))
            verb, reason, level = "cut", "internal error", logging.ERROR
        finally:
            self._remove(client, verb, reason, level)
            _close_quietly(client.sock)  # only this thread closes: another may still be inside a call on it

    def _refuse(self, client: _Client, reason: str) -> None:
        """Turn away a connection that was never registered: count, log, tell it why, close."""
        with self._lock:
            self.refused += 1
        logger.warning("joint stream on %s:%d: refused client %s: %s", self.host, self.port, _peer(client.addr), reason)
        _tell(client.sock, reason)
        _close_quietly(client.sock)

    def _remove(self, client: _Client, verb: str, reason: str, level: int) -> None:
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
                       self.host, self.port, verb, _peer(client.addr), reason)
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
                _close_quietly(c.sock)

    def __enter__(self) -> JointStreamServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ----- receiver -----------------------------------------------------------------------------------------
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
            _enable_keepalive(sock)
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
