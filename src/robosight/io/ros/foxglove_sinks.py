"""Sinks that speak Foxglove: :class:`FoxgloveMcapSink` (an MCAP file with Foxglove's protobuf schemas) and
:class:`FoxgloveLiveSink` (foxglove-sdk's WebSocket server, for Foxglove's app to connect to).

Both send, per frame, the messages of :func:`~robosight.io.ros.foxglove_scene.scene_messages` on the topics
of :class:`~robosight.io.ros.foxglove_scene.FoxgloveTopics` (camera calibration, transforms, image
annotations, 3-D scene, joint states, then the JPEG image), each sink on its own ``foxglove.Context`` so
that two sinks never see each other's channels.

Message order (live): the small messages go first, before the JPEG is even encoded, and the image last.
foxglove-sdk 0.30's server does not set ``TCP_NODELAY``, so a small message written right after a large
image waits for the client's delayed ACK under Nagle's rule. Measured on loopback (issue 17): a client in
another process, 1280x720 frames (152 KiB JPEG) at 30 Hz, 4 markers, time from ``write()`` to arrival of
the transforms, on a loaded 2-core machine: image first p50 11-40 ms, p90 15-44 ms; small messages first
but after encoding p50 7-10 ms (no stall, but they wait for the JPEG); this order p50 2.7-9 ms, p90
10-12 ms. Also setting ``TCP_NODELAY`` on the server's sockets gained nothing clear beyond that.
"""

from __future__ import annotations

import socket
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from robosight.errors import InputError
from robosight.files import check_writable, publish, temp_sibling
from robosight.frames import Frame, Result
from robosight.io.joint_stream.protocol import is_loopback_host
from robosight.io.ros.foxglove_scene import (
    FoxgloveTopics,
    SceneMessages,
    SceneOptions,
    foxglove_module,
    frame_image,
    scene_messages,
)

#: Longest :meth:`FoxgloveLiveSink.close` waits for the server's port to close, seconds.
SHUTDOWN_TIMEOUT_S = 2.0

Annotate = Callable[[Frame, Result], NDArray[np.uint8]]

#: The foxglove-sdk channel class of each message kind (``foxglove.channels.<name>``).
CHANNEL_CLASSES = {
    "calibration": "CameraCalibrationChannel",
    "transforms": "FrameTransformsChannel",
    "annotations": "ImageAnnotationsChannel",
    "scene": "SceneUpdateChannel",
    "joints": "JointStatesChannel",
    "image": "CompressedImageChannel",
}


class FoxgloveChannels:
    """One foxglove-sdk channel per message kind, on ``context``, with the topics of ``topics``."""

    def __init__(self, context: Any, topics: FoxgloveTopics | None = None) -> None:
        fox = foxglove_module()
        self.context = context  # held: when the context is collected, its channels close
        self.topics = topics or FoxgloveTopics()
        self._channels = {kind: getattr(fox.channels, cls)(getattr(self.topics, kind), context=context)
                          for kind, cls in CHANNEL_CLASSES.items()}

    def has_sinks(self) -> bool:
        """Whether anything (a file, a subscribed client) receives at least one of the channels."""
        return any(ch.has_sinks() for ch in self._channels.values())

    def topics_with_sinks(self) -> frozenset[str]:
        """The topics something receives."""
        return frozenset(ch.topic() for ch in self._channels.values() if ch.has_sinks())

    def log(self, messages: SceneMessages, log_time_ns: int) -> int:
        """Log every message of ``messages`` (small ones first, see the module docstring); returns how many."""
        items = messages.in_order()
        for kind, message in items:
            self.log_message(kind, message, log_time_ns)
        return len(items)

    def log_message(self, kind: str, message: Any, log_time_ns: int) -> None:
        """Log one message on the channel of ``kind`` (a key of :data:`CHANNEL_CLASSES`)."""
        self._channels[kind].log(message, log_time=log_time_ns)

    def close(self) -> None:
        for ch in self._channels.values():
            ch.close()


class FoxgloveMcapSink:
    """An MCAP file with Foxglove's schemas (protobuf), written by foxglove-sdk's MCAP writer.

    Every message of a frame has log time and header timestamp ``frame.t`` (nanoseconds; negative times
    become 0). The file is written into a hidden temporary sibling and moved onto ``path`` on
    :meth:`close`; a sink that received no frame leaves no file. ``path`` is checked here: an existing
    file is refused (:class:`~robosight.files.OutputExistsError`) unless ``overwrite``. ``annotate``: the
    image sent is ``annotate(frame, result)`` instead of the raw one. Without foxglove-sdk:
    :class:`~robosight.errors.MissingDependencyError`."""

    def __init__(self, path: str | Path, annotate: Annotate | None = None, overwrite: bool = False, *,
                 options: SceneOptions | None = None, topics: FoxgloveTopics | None = None) -> None:
        self._fox = foxglove_module()
        self.path = check_writable(path, overwrite, make_parents=True)
        self.overwrite = overwrite
        self.options = options or SceneOptions()
        self.topics = topics or FoxgloveTopics()
        self._annotate = annotate
        self._writer: Any = None
        self._channels: FoxgloveChannels | None = None
        self._tmp: Path | None = None
        self.count = 0
        self.written: list[Path] = []

    def _open(self) -> FoxgloveChannels:
        context = self._fox.Context()
        self._tmp = temp_sibling(self.path, self.overwrite)
        # The writer creates its file: the empty placeholder is ours, so it may be replaced.
        self._writer = self._fox.open_mcap(str(self._tmp), allow_overwrite=True, context=context)
        self._channels = FoxgloveChannels(context, self.topics)
        return self._channels

    def write(self, frame: Frame, result: Result) -> None:
        """Add the frame's messages (the file is opened at the first frame)."""
        messages = scene_messages(frame, result, self.options, self._annotate)
        channels = self._channels or self._open()
        channels.log(messages, messages.stamp_ns)
        self.count += 1

    def _finish_writer(self) -> Path | None:
        writer, channels, tmp = self._writer, self._channels, self._tmp
        self._writer = self._channels = self._tmp = None
        try:
            if writer is not None:
                writer.close()
        finally:
            if channels is not None:
                channels.close()
        return tmp

    def close(self) -> None:
        """Finish the file (summary, indexes) and move it onto ``path``; nothing if no frame came."""
        tmp = self._tmp
        try:
            self._finish_writer()
        except BaseException:
            if tmp is not None:
                tmp.unlink(missing_ok=True)
            raise
        if tmp is not None:
            publish(tmp, self.path, self.overwrite)
            self.written.append(self.path)

    def discard(self) -> None:
        """Drop what was written; ``path`` is left as it was."""
        tmp = self._tmp
        try:
            self._finish_writer()
        finally:
            if tmp is not None:
                tmp.unlink(missing_ok=True)


class FoxgloveLiveSink:
    """foxglove-sdk's WebSocket server (subprotocol ``foxglove.sdk.v1``): Foxglove's app connects to
    :attr:`url` and sees every frame's messages live.

    Binds ``host`` (default ``127.0.0.1``) and ``port`` (0: a free one; see :attr:`port`). Foxglove's
    protocol has no authentication, so any other address is refused (:class:`InputError`) unless
    ``allow_remote=True`` says that everyone who can reach it may watch. Messages are stamped with the
    wall clock at :meth:`write` (nanoseconds since the epoch, header timestamps and log times alike: a
    live viewer's clock), and nothing is encoded while no client is subscribed. ``message_backlog_size``:
    messages queued per client before the oldest is dropped (the SDK's default 1024 when None).
    :meth:`close` stops the server."""

    def __init__(self, host: str = "127.0.0.1", port: int = 0, *, allow_remote: bool = False,
                 annotate: Annotate | None = None, options: SceneOptions | None = None,
                 topics: FoxgloveTopics | None = None, name: str = "robosight",
                 message_backlog_size: int | None = None) -> None:
        if not is_loopback_host(host) and not allow_remote:
            raise InputError(f"the Foxglove server would listen on {host!r}, beyond this machine, and Foxglove's "
                             "protocol has no token: pass allow_remote=True to allow it, or bind 127.0.0.1")
        if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
            raise InputError(f"port must be an integer in 0..65535, got {port!r}")
        fox = foxglove_module()
        self.options = options or SceneOptions()
        self._annotate = annotate
        context = fox.Context()
        self._channels: FoxgloveChannels | None = FoxgloveChannels(context, topics)
        self.topics = self._channels.topics
        try:
            self._server: Any = fox.start_server(name=name, host=host, port=port, context=context,
                                                 message_backlog_size=message_backlog_size)
        except RuntimeError as exc:
            self._channels.close()
            raise InputError(f"cannot start the Foxglove server on {host}:{port}: {exc}") from None
        self.host = host
        self.port: int = self._server.port
        self.count = 0
        self.sent = 0

    @property
    def has_subscribers(self) -> bool:
        """Whether a client is subscribed to at least one channel (False once closed)."""
        return self._channels is not None and self._channels.has_sinks()

    @property
    def subscribed_topics(self) -> frozenset[str]:
        """The topics at least one client is subscribed to (empty once closed)."""
        return frozenset() if self._channels is None else self._channels.topics_with_sinks()

    @property
    def url(self) -> str:
        """``ws://host:port`` for Foxglove's "open connection" dialog."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.port}"

    def write(self, frame: Frame, result: Result) -> None:
        """Send the frame's messages to the subscribed clients (none subscribed: nothing is encoded)."""
        self.count += 1
        channels = self._channels
        if channels is None or not channels.has_sinks():  # closed, or nobody listening: skip the JPEG
            return
        now = time.time_ns()
        # The small messages leave before the JPEG is encoded (a few ms at 720p), then the image.
        channels.log(scene_messages(frame, result, self.options, stamp_ns=now, with_image=False), now)
        image = frame_image(frame, result, self.options, self._annotate, stamp_ns=now)
        if image is not None:
            channels.log_message("image", image, now)
        self.sent += 1

    def close(self) -> None:
        """Stop the server (clients are disconnected) and close the channels; returns once the port
        refuses connections (at most :data:`SHUTDOWN_TIMEOUT_S`: the SDK's ``stop()`` returns before its
        listener is closed). Idempotent."""
        server, channels = self._server, self._channels
        self._server = self._channels = None
        try:
            if server is not None:
                server.stop()
                wait_until_refused(self.host, self.port, SHUTDOWN_TIMEOUT_S)
        finally:
            if channels is not None:
                channels.close()


def wait_until_refused(host: str, port: int, timeout_s: float) -> bool:
    """Wait until nothing accepts TCP connections on ``host:port`` (a wildcard host is probed on
    loopback); True if so within ``timeout_s``, False if something still listened then."""
    probe = {"": "127.0.0.1", "0.0.0.0": "127.0.0.1", "::": "::1"}.get(host, host.strip("[]"))
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            with socket.create_connection((probe, port), timeout=min(0.2, timeout_s)):
                pass
        except OSError:
            return True
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.005)
