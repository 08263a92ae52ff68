"""The stream's message format: one binary WebSocket message per frame. Pure functions, no network.

A framed message is a fixed 24-byte header followed by the JPEG bytes::

    offset  size  field
    0       4     magic b"RSJF" (robosight JPEG frame)
    4       1     version (FORMAT_VERSION = 1)
    5       3     zero padding
    8       8     sequence number, uint64, big-endian (the sender's frame counter, +1 per frame it publishes)
    16      8     capture time, float64, big-endian: seconds on the sender's clock, time.time() epoch
    24      ...   the JPEG (starts with the SOI marker FF D8)

A bare JPEG binary message (no header, starts with FF D8) is accepted too, so that third-party senders (a
phone page, a webcam script that pushes plain JPEGs) work: its sequence number is the receiver's count of
accepted messages and its time the receive time.

:func:`decode_message` never decodes pixels and never raises anything but :class:`WireError`, whose
``reason`` is one of :data:`TEXT_MESSAGE`, :data:`OVERSIZE`, :data:`NOT_A_FRAME`, :data:`BAD_HEADER`. A message
longer than ``max_bytes`` is rejected by its length alone, before any of it is parsed.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from robosight.errors import InputError, RejectedMessageError

MAGIC = b"RSJF"
FORMAT_VERSION = 1
HEADER = struct.Struct("!4sB3xQd")
HEADER_BYTES = HEADER.size  # 24
#: Largest message accepted by default, bytes: a 4K frame at JPEG quality 95 is about 3 MB.
MAX_MESSAGE_BYTES = 8 << 20
JPEG_SOI = b"\xff\xd8"

# Rejection reasons (keys of a source's ``rejected`` counts).
TEXT_MESSAGE = "text_message"  # a text (not binary) WebSocket message
OVERSIZE = "oversize"  # longer than max_bytes
NOT_A_FRAME = "not_a_frame"  # neither a framed message nor a bare JPEG, or a header without a JPEG
BAD_HEADER = "bad_header"  # our magic but an unknown version or a non-finite time


class WireError(RejectedMessageError):
    """A message that is not a frame; ``reason`` is one of the module's rejection reasons."""

    what = "stream message"


@dataclass(frozen=True)
class WireFrame:
    """One accepted message. ``sequence``: the sender's frame number (or the receive count for a bare
    JPEG); ``t``: capture time, seconds, time.time() epoch (receive time for a bare JPEG); ``jpeg``: the
    JPEG bytes (a view into the message, not a copy); ``framed``: False for a bare JPEG."""

    sequence: int
    t: float
    jpeg: memoryview
    framed: bool


def encode_frame(jpeg: bytes, sequence: int, t: float) -> bytes:
    """The framed message for ``jpeg`` with ``sequence`` (0 <= sequence < 2**64) and capture time ``t``
    (seconds, time.time() epoch); :class:`InputError` for a bad sequence or a non-finite time.

    >>> message = encode_frame(JPEG_SOI + b"rest of the jpeg", sequence=42, t=1.5)
    >>> len(message) - HEADER_BYTES, message[:4], HEADER.unpack_from(message)
    (18, b'RSJF', (b'RSJF', 1, 42, 1.5))
    """
    if not 0 <= int(sequence) < 1 << 64:
        raise InputError(f"sequence must be in [0, 2**64), got {sequence}")
    if not math.isfinite(t):
        raise InputError(f"capture time must be finite, got {t}")
    return HEADER.pack(MAGIC, FORMAT_VERSION, int(sequence), float(t)) + bytes(jpeg)


def decode_message(
    data: bytes | bytearray | memoryview | str,
    *,
    max_bytes: int = MAX_MESSAGE_BYTES,
    fallback_sequence: int = 0,
    receive_time: float = 0.0,
) -> WireFrame:
    """Split one WebSocket message into a :class:`WireFrame`. ``fallback_sequence`` and ``receive_time``
    (seconds, time.time() epoch) stand in for a bare JPEG's missing header. :class:`WireError` for a text
    message, one over ``max_bytes``, or one that is neither format.

    >>> frame = decode_message(encode_frame(JPEG_SOI + b"jpeg", sequence=42, t=1.5))
    >>> frame.sequence, frame.t, bytes(frame.jpeg[2:]), frame.framed
    (42, 1.5, b'jpeg', True)
    >>> bare = decode_message(JPEG_SOI + b"jpeg", fallback_sequence=3, receive_time=2.0)  # no header
    >>> bare.sequence, bare.t, bare.framed
    (3, 2.0, False)
    >>> decode_message("a text message")
    Traceback (most recent call last):
    ...
    robosight.io.streams.wire.WireError: stream message rejected (text_message): a text message of 14 characters
    """
    if isinstance(data, str):
        raise WireError(TEXT_MESSAGE, f"a text message of {len(data)} characters")
    if len(data) > max_bytes:
        raise WireError(OVERSIZE, f"{len(data)} bytes, more than the limit of {max_bytes}")
    view = memoryview(data)
    if view[:4] == MAGIC:
        if len(view) < HEADER_BYTES:
            raise WireError(NOT_A_FRAME, f"a header cut short at {len(view)} bytes")
        _, version, sequence, t = HEADER.unpack_from(view)
        if version != FORMAT_VERSION:
            raise WireError(BAD_HEADER, f"format version {version}, this reader knows {FORMAT_VERSION}")
        if not math.isfinite(t):
            raise WireError(BAD_HEADER, "a non-finite capture time")
        jpeg = view[HEADER_BYTES:]
        if jpeg[:2] != JPEG_SOI:
            raise WireError(NOT_A_FRAME, "a header not followed by a JPEG")
        return WireFrame(int(sequence), float(t), jpeg, True)
    if view[:2] == JPEG_SOI:
        return WireFrame(int(fallback_sequence), float(receive_time), view, False)
    raise WireError(NOT_A_FRAME, f"{len(view)} bytes that start with neither {MAGIC!r} nor a JPEG")
