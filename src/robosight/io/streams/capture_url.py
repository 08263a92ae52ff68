"""``http://`` (MJPEG, ``multipart/x-mixed-replace``) and ``rtsp://`` cameras through OpenCV's FFmpeg backend,
read by a background thread, latest frame wins, reconnecting with backoff.

This OpenCV build's FFmpeg (avformat 63) has the ``http``/``https`` and ``tcp``/``udp``/``rtp`` protocols
and the ``mpjpeg`` (multipart JPEG over HTTP), ``mjpeg`` and ``rtsp`` demuxers; MJPEG over HTTP is tested
against a loopback server, RTSP only for a refused connection (no RTSP server here).

An ``http(s)://`` stream whose codec is MJPEG is read in OpenCV's raw mode (``CAP_PROP_FORMAT = -1``:
each read gives one demuxed part's JPEG bytes, FFmpeg does not decode) and decoded by
:func:`~robosight.io.streams.jpeg.decode_jpeg`, because FFmpeg's decoder conceals a JPEG cut short (the
rows it lacks are copied from the previous frame) and would deliver it as a sound image.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

import cv2

from robosight.checks import as_bgr
from robosight.cvlog import opencv_quiet
from robosight.errors import InputError
from robosight.frames import Frame
from robosight.io.streams.jpeg import decode_jpeg
from robosight.io.streams.latest import ReconnectingSource, check_url

if TYPE_CHECKING:
    from robosight.camera import CameraModel


URL_SCHEMES = ("http", "https", "rtsp")
_MJPEG_FOURCC = int.from_bytes(b"MJPG", "little")


class UrlCaptureSource(ReconnectingSource):
    """Frames of a network camera at ``url`` (``http(s)://`` MJPEG or ``rtsp://``), via
    ``cv2.VideoCapture(url, cv2.CAP_FFMPEG)`` with ``open_timeout_s`` and ``read_timeout_s`` (seconds).

    A background thread reads continuously and keeps only the latest frame (frames replaced before the
    consumer took them are counted in ``dropped``), so the consumer always gets a fresh image and
    FFmpeg's buffers never fill. ``t``: time.time() when the frame was read (seconds, epoch: such cameras
    send no capture time we can read); ``index``: frames read so far, across reconnects (strictly
    increasing, gaps = dropped frames). An MJPEG part over HTTP whose JPEG is cut short, lacks its header
    or does not decode is a frame with ``image=None`` and ``error="corrupt JPEG"`` (``"JPEG too large"``
    beyond :data:`~robosight.io.streams.jpeg.MAX_PIXELS`), counted in ``stats["corrupt"]``, as the
    WebSocket source does; the runner skips it.

    A failed read ends the connection: with ``reconnect`` it is opened again after ``backoff`` delays
    (seconds, doubling from the first to the second), and after ``give_up_after_s`` seconds without a
    frame the stream ends, with the reason logged (logger ``robosight.io.streams``) and in
    ``end_reason``; if no connection ever delivered a frame, iterating raises :class:`InputError`. A
    camera has no "end of stream": a server that closes is a drop.
    """

    def __init__(
        self,
        url: str,
        camera: CameraModel | None = None,
        *,
        open_timeout_s: float = 5.0,
        read_timeout_s: float = 5.0,
        reconnect: bool = True,
        backoff: tuple[float, float] = (0.1, 2.0),
        give_up_after_s: float = 10.0,
    ) -> None:
        check_url(url, URL_SCHEMES)
        if not (open_timeout_s > 0 and read_timeout_s > 0 and give_up_after_s > 0):
            raise InputError("open_timeout_s, read_timeout_s and give_up_after_s must be > 0")
        super().__init__(url, camera, reconnect=reconnect, backoff=backoff, give_up_after_s=give_up_after_s)
        self.open_timeout_s = float(open_timeout_s)
        self.read_timeout_s = float(read_timeout_s)
        self._thread = threading.Thread(target=self._read_loop, name="url-capture", daemon=True)
        self._thread.start()

    def __iter__(self) -> Iterator[Frame]:
        for image, index, t, error in self._slot.items(self._stop):
            with self._lock:
                self.delivered += 1
            yield Frame(image, t, index, self.camera, source=self.name, error=error)

    @property
    def stats(self) -> dict[str, Any]:
        """``received`` (frames read) = ``delivered`` + ``dropped`` + at most one waiting; ``corrupt`` (of
        the received: MJPEG parts that did not decode), ``reconnects``, ``receive_fps`` (frames read per
        second, recent)."""
        with self._lock:
            return {"received": self.received, "delivered": self.delivered, "dropped": self._slot.dropped,
                    "corrupt": self.corrupt, "reconnects": max(0, self.connections - 1),
                    "receive_fps": self._meter.rate}

    def close(self) -> None:
        """Stop the reading thread (joined within the read timeout + 1 s) and end iteration."""
        self._stop.set()
        if self._thread is not threading.current_thread():
            self._thread.join(self.read_timeout_s + 1.0)
        self._slot.end("closed")

    # ----- the reading thread --------------------------------------------------------------------------
    def _open(self) -> tuple[cv2.VideoCapture, bool] | None:
        """(capture, raw): the opened capture, or None; ``raw`` when it gives JPEG bytes, not images
        (:meth:`_raw_jpeg`)."""
        params = [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, int(self.open_timeout_s * 1000),
                  cv2.CAP_PROP_READ_TIMEOUT_MSEC, int(self.read_timeout_s * 1000)]
        with opencv_quiet():  # "backend ... can't be used to capture by name" on every failed try: we report it
            cap = cv2.VideoCapture(self.url, cv2.CAP_FFMPEG, params)
        if cap.isOpened():
            return cap, self._raw_jpeg(cap)
        cap.release()
        return None

    def _raw_jpeg(self, cap: cv2.VideoCapture) -> bool:
        """Switch an HTTP MJPEG capture to raw packets (each read: one part's JPEG bytes, decoded and
        checked here); True if it now gives them. Other streams (RTSP, other codecs) stay decoded by FFmpeg."""
        if not self.url.lower().startswith(("http://", "https://")):
            return False
        if int(cap.get(cv2.CAP_PROP_FOURCC)) != _MJPEG_FOURCC:
            return False
        return bool(cap.set(cv2.CAP_PROP_FORMAT, -1))

    def _image(self, data: Any, raw: bool) -> tuple[Any, str]:
        """(BGR image, "") or (None, why) of what one read gave: JPEG bytes when ``raw``, else an image."""
        if not raw:
            return as_bgr(data, "a stream frame"), ""  # grey / BGRA streams as BGR
        image, error = decode_jpeg(memoryview(data.reshape(-1)))
        if error:
            with self._lock:
                self.corrupt += 1
        return image, error

    def _read_frames(self, cap: cv2.VideoCapture, raw: bool) -> bool:
        """Read until a read fails or close(); True if at least one frame (sound or corrupt) came."""
        got = False
        while not self._stop.is_set():
            ok, data = cap.read()
            if not ok or data is None:
                break
            image, error = self._image(data, raw)
            with self._lock:
                index = self.received
                self.received += 1
            if not got:
                got = True
                with self._lock:
                    self.connections += 1
                self._backoff.reset()
            self._meter.tick()
            self._slot.put((image, index, time.time(), error))
        return got

    def _read_loop(self) -> None:
        lost_at = time.monotonic()
        try:
            while not self._stop.is_set():
                opened = self._open()
                reason = "OpenCV's FFmpeg backend could not open it"
                if opened is not None:
                    cap, raw = opened
                    try:
                        if self._read_frames(cap, raw):
                            lost_at = time.monotonic()
                        reason = "no frame could be read (closed by the server, or a read timeout)"
                    finally:
                        cap.release()
                if self._stop.is_set():
                    break
                if not self._retry(reason, lost_at):
                    return
                self._stop.wait(self._backoff.next_delay())
        except Exception as exc:  # nothing may end the thread silently
            self._end(f"reading failed: {type(exc).__name__}: {exc}")
        finally:
            self._slot.end("closed")

    def _give_up(self, reason: str, why: str) -> None:
        """End the stream; an :class:`InputError` for the consumer if no frame ever came."""
        error = InputError(f"cannot read {self.name}: {reason} ({why})") if self.connections == 0 else None
        self._end(f"stream ended: {reason} ({why})", error)
