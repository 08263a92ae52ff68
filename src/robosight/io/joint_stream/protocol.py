"""The joint stream's message format: limits, rejection reasons, one line's checks, encoding, tokens.

Pure functions and data, no sockets: :func:`parse_joint_line` (with :func:`decode_json_line`'s pre-checks
on length, UTF-8, nesting depth and numbers, then :func:`validate_joint_message`), :func:`encode_message`
and :func:`joint_message` for senders, and the token line a client sends first (:func:`token_line`,
:func:`parse_token_line`, :func:`check_token`, :func:`is_loopback_host`). The format itself is described in
:mod:`robosight.io.joint_stream`.
"""

from __future__ import annotations

import ipaddress
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robosight.errors import InputError, RejectedMessageError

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


class MessageError(RejectedMessageError):
    """A joint message breaks the schema; ``reason`` is one of the module's rejection reasons."""

    what = "joint message"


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


def validate_joint_message(msg: Any, n_joints: int | None = None) -> JointState:  # noqa: C901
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


def server_token(host: str, token: object, server: str, how: str) -> str | None:
    """The token a server on ``host`` uses: ``token`` checked by :func:`check_token` when given, None on a
    loopback host without one. Any other host without a token is an :class:`InputError`: "``server``: host
    ... is not a loopback address, so ``how``; binding 127.0.0.1, ::1 or localhost needs none"."""
    if token is not None:
        return check_token(token)
    if not is_loopback_host(host):
        raise InputError(f"{server}: host {host!r} is not a loopback address, so {how}; "
                         "binding 127.0.0.1, ::1 or localhost needs none")
    return None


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


def error_line(reason: str) -> bytes:
    """The line a server sends a client it refuses or cuts: ``{"error": reason}`` and a newline."""
    return json.dumps({"error": reason}).encode("utf-8") + b"\n"

