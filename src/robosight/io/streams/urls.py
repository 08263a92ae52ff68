"""Which stream source a URL needs: :func:`open_stream_source` (``ws://``/``wss://`` → WebSocket,
``http(s)://``/``rtsp://`` → OpenCV's FFmpeg) and :func:`is_stream_url`."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from robosight.errors import InputError
from robosight.io.streams.latest import redact_url

if TYPE_CHECKING:
    from robosight.camera import CameraModel
    from robosight.io.streams.capture_url import UrlCaptureSource
    from robosight.io.streams.ws_source import WebSocketSource

STREAM_SCHEMES = ("ws", "wss", "http", "https", "rtsp")


def is_stream_url(text: str) -> bool:
    """True if ``text`` starts with one of :data:`STREAM_SCHEMES` and ``://`` (case-insensitive)."""
    scheme, sep, _ = text.partition("://")
    return bool(sep) and scheme.lower() in STREAM_SCHEMES


def open_stream_source(url: str, camera: CameraModel | None = None, **options: Any) -> WebSocketSource | UrlCaptureSource:
    """The source for a stream URL; ``options`` go to its constructor (reconnect, give_up_after_s, ...).
    :class:`InputError` for another scheme."""
    if not is_stream_url(url):
        raise InputError(f"not a stream URL: {redact_url(url)} (expected one of "
                         f"{', '.join(s + '://' for s in STREAM_SCHEMES)})")
    if url.lower().startswith(("ws://", "wss://")):
        from robosight.io.streams.ws_source import WebSocketSource

        return WebSocketSource(url, camera, **options)
    from robosight.io.streams.capture_url import UrlCaptureSource

    return UrlCaptureSource(url, camera, **options)
