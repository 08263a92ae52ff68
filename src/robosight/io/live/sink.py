"""The ``live`` sink: :class:`LiveSink` hands each processed frame to a :class:`LiveServer` so that any
browser can watch the pipeline run."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from robosight.errors import InputError
from robosight.frames import Frame, Result
from robosight.io.live.encode import Annotate, FrameEncoder, Record
from robosight.io.live.server import LiveServer

#: The keys a parameter mapping may hold (those of :class:`LiveServer`).
SERVER_PARAMS = ("host", "port", "token", "send_timeout_s", "stop_timeout_s", "max_clients")


def make_server(params: Mapping[str, Any] | None) -> LiveServer:
    """A :class:`LiveServer` from a mapping of its parameters (:data:`SERVER_PARAMS`); unknown keys are
    an :class:`InputError` naming them."""
    params = dict(params or {})
    unknown = sorted(set(params) - set(SERVER_PARAMS))
    if unknown:
        raise InputError(f"live view: unknown parameter(s) {', '.join(unknown)} (known: {', '.join(SERVER_PARAMS)})")
    return LiveServer(**params)


class LiveSink:
    """Shows the pipeline in a browser: :meth:`write` makes (frame, result) the newest item of the
    server and returns at once (no drawing, no encoding, no waiting: that happens in the server's
    thread, only for frames a browser will get).

    ``server``: a :class:`LiveServer` (started here if it is not yet) or a mapping of its parameters
    (``host``, ``port``, ``token``, ...; None = defaults: 127.0.0.1, a free port). ``record(frame,
    result) -> dict``: the record shown beside the video (e.g. ``pose_record``, ``detection_record``,
    ``arm_record``). ``annotate(frame, result) -> image``: the picture shown (None: the frame itself;
    give the live sink its own instance of a stateful annotator). ``jpeg_quality`` 1-100; ``max_width``:
    pictures wider than this are scaled down (pixels; None keeps the size). :meth:`close` stops the
    server unless ``keep_serving`` (then the caller stops :attr:`server` later)."""

    def __init__(
        self,
        server: LiveServer | Mapping[str, Any] | None = None,
        record: Record | None = None,
        annotate: Annotate | None = None,
        jpeg_quality: int = 80,
        max_width: int | None = None,
        *,
        keep_serving: bool = False,
    ) -> None:
        encoder = FrameEncoder(record, annotate, jpeg_quality, max_width)
        if server is not None and not isinstance(server, (LiveServer, Mapping)):
            raise InputError(f"live view: server must be a LiveServer or a mapping of its parameters, got {server!r}")
        self.server = server if isinstance(server, LiveServer) else make_server(server)
        self.server.encoder = encoder
        self.server.start()
        self.keep_serving = keep_serving
        self.count = 0

    @property
    def url(self) -> str:
        """Where to watch (with ``?token=`` when the server has one: treat it as a secret)."""
        return self.server.url

    def write(self, frame: Frame, result: Result) -> None:
        self.server.publish(frame, result)
        self.count += 1

    def close(self) -> None:
        """Stop the server (bounded: its ``stop_timeout_s``), unless ``keep_serving``."""
        if not self.keep_serving:
            self.server.stop()

    def discard(self) -> None:
        """Nothing to discard (no files): the same as :meth:`close`."""
        self.close()
