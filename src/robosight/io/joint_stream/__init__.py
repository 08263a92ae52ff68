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

# The package's modules, each with one job: protocol (the message format, limits, reasons, one line's checks,
# tokens), decoder (bytes -> counted states, no I/O), sockets (small socket helpers), server, receiver.
from robosight.io.joint_stream.decoder import JointStreamDecoder
from robosight.io.joint_stream.protocol import (
    FORMAT_VERSION,
    INCONSISTENT,
    INVALID_JSON,
    LINE_TOO_LONG,
    LOOPBACK_HOSTS,
    MAX_CLIENT_BYTES,
    MAX_INT_DIGITS,
    MAX_LINE_BYTES,
    MAX_NESTING_DEPTH,
    MAX_TOKEN_LINE_BYTES,
    MISSING_FIELD,
    NON_FINITE,
    NOT_AN_OBJECT,
    OUT_OF_RANGE,
    PARTIAL_LINE,
    REQUIRED_FIELDS,
    SEND_BUFFER_BYTES,
    SERVER_ERROR,
    TOO_DEEP,
    UNEXPECTED_ERROR,
    WRONG_LENGTH,
    WRONG_TYPE,
    JointState,
    MessageError,
    check_token,
    decode_json_line,
    encode_message,
    is_loopback_host,
    joint_message,
    json_nesting_depth,
    parse_joint_line,
    parse_token_line,
    server_token,
    token_line,
    validate_joint_message,
)
from robosight.io.joint_stream.receiver import JointStreamReceiver
from robosight.io.joint_stream.server import JointStreamServer, logger

__all__ = [
    "FORMAT_VERSION",
    "INCONSISTENT",
    "INVALID_JSON",
    "LINE_TOO_LONG",
    "LOOPBACK_HOSTS",
    "MAX_CLIENT_BYTES",
    "MAX_INT_DIGITS",
    "MAX_LINE_BYTES",
    "MAX_NESTING_DEPTH",
    "MAX_TOKEN_LINE_BYTES",
    "MISSING_FIELD",
    "NON_FINITE",
    "NOT_AN_OBJECT",
    "OUT_OF_RANGE",
    "PARTIAL_LINE",
    "REQUIRED_FIELDS",
    "SEND_BUFFER_BYTES",
    "SERVER_ERROR",
    "TOO_DEEP",
    "UNEXPECTED_ERROR",
    "WRONG_LENGTH",
    "WRONG_TYPE",
    "JointState",
    "JointStreamDecoder",
    "JointStreamReceiver",
    "JointStreamServer",
    "MessageError",
    "check_token",
    "decode_json_line",
    "encode_message",
    "is_loopback_host",
    "joint_message",
    "json_nesting_depth",
    "logger",
    "parse_joint_line",
    "parse_token_line",
    "server_token",
    "token_line",
    "validate_joint_message",
]
