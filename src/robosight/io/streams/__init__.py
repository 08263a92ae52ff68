"""Network stream sources and the sending side.

* :class:`WebSocketSource` — JPEG frames from ``ws://``/``wss://`` (our framed messages or bare JPEGs).
* :class:`UrlCaptureSource` — ``http(s)://`` MJPEG and ``rtsp://`` cameras through OpenCV's FFmpeg.
* :class:`StreamServer` — publishes any robosight source as framed JPEG messages over WebSocket
  (``robosight stream serve``).
* :mod:`~robosight.io.streams.wire` — the message format (a 24-byte header + JPEG), pure functions.
* :mod:`~robosight.io.streams.measure` — receive rate and latency against a bare ``websockets`` loop.

Every source keeps only the latest frame (a slow pipeline never builds a queue; what it missed is counted
in ``stats["dropped"]``), reconnects with backoff, and gives up after a set time without a connection.
Servers bind 127.0.0.1 by default; another address needs a token (``?token=`` or ``Authorization:
Bearer``). The WebSocket parts need the ``stream`` extra (``websockets``), imported only when used.
"""

# Modules, each with one job: wire (message format), jpeg (encode/decode with checks), latest (latest-wins
# slot, backoff, URL helpers), ws_source, capture_url, sender, urls (URL -> source), measure (rates, latency).
from robosight.io.streams.capture_url import UrlCaptureSource
from robosight.io.streams.sender import ClientStats, StreamServer
from robosight.io.streams.urls import STREAM_SCHEMES, is_stream_url, open_stream_source
from robosight.io.streams.wire import (
    BAD_HEADER,
    FORMAT_VERSION,
    HEADER_BYTES,
    MAGIC,
    MAX_MESSAGE_BYTES,
    NOT_A_FRAME,
    OVERSIZE,
    TEXT_MESSAGE,
    WireError,
    WireFrame,
    decode_message,
    encode_frame,
)
from robosight.io.streams.ws_source import NORMAL_CLOSURE, WebSocketSource

__all__ = [
    "BAD_HEADER",
    "FORMAT_VERSION",
    "HEADER_BYTES",
    "MAGIC",
    "MAX_MESSAGE_BYTES",
    "NORMAL_CLOSURE",
    "NOT_A_FRAME",
    "OVERSIZE",
    "STREAM_SCHEMES",
    "TEXT_MESSAGE",
    "ClientStats",
    "StreamServer",
    "UrlCaptureSource",
    "WebSocketSource",
    "WireError",
    "WireFrame",
    "decode_message",
    "encode_frame",
    "is_stream_url",
    "open_stream_source",
]
