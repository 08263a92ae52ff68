"""http:// MJPEG through OpenCV's FFmpeg against a loopback server that serves known solid colours as
multipart/x-mixed-replace parts (as network cameras do); rtsp:// only refused (no RTSP server here)."""

from __future__ import annotations

import http.server
import threading
import time

import cv2
import numpy as np
import pytest
from test_streams_support import WAIT_S, closed_port, collect

from robosight.errors import InputError
from robosight.io.streams import UrlCaptureSource, open_stream_source

COLOURS = [(255, 0, 0), (0, 255, 0), (0, 0, 255), (255, 255, 0), (0, 255, 255), (255, 0, 255), (128, 128, 128),
           (20, 200, 90), (200, 60, 10), (90, 90, 240)]
BOUNDARY = b"robosightframe"


def _cut_scan(jpeg: bytes) -> bytes:
    """``jpeg`` with its headers whole and half its scan data (a camera's part cut short)."""
    sos = jpeg.index(b"\xff\xda")
    return jpeg[:sos + (len(jpeg) - sos) // 2]


def _mjpeg_server(sessions: int, interval_s: float = 0.03, cut: frozenset[int] = frozenset(),
                  content_length: bool = True):
    """An HTTP server: each of the first ``sessions`` GETs gets every colour once (then the connection
    closes); later ones get 404. The parts whose index is in ``cut`` are cut short inside their scan data
    (the boundary follows at once); ``content_length``: each part says its length (of what is sent)."""
    served = {"n": 0}

    class Handler(http.server.BaseHTTPRequestHandler):
        def do_GET(self) -> None:
            if served["n"] >= sessions:
                self.send_error(404)
                return
            served["n"] += 1
            self.send_response(200)
            self.send_header("Content-Type", f"multipart/x-mixed-replace; boundary={BOUNDARY.decode()}")
            self.end_headers()
            try:
                for k, colour in enumerate(COLOURS):
                    jpeg = cv2.imencode(".jpg", np.full((96, 128, 3), colour, np.uint8))[1].tobytes()
                    jpeg = _cut_scan(jpeg) if k in cut else jpeg
                    length = b"Content-Length: %d\r\n" % len(jpeg) if content_length else b""
                    self.wfile.write(b"--" + BOUNDARY + b"\r\nContent-Type: image/jpeg\r\n" + length + b"\r\n"
                                     + jpeg + b"\r\n")
                    self.wfile.flush()
                    time.sleep(interval_s)
            except OSError:
                pass

        def log_message(self, *args) -> None:
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    server.daemon_threads = True
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server


def _colour_index(image: np.ndarray) -> int:
    """The served colour closest to the frame's mean BGR (JPEG shifts solid colours by a few levels)."""
    mean = image.reshape(-1, 3).mean(axis=0)
    distances = [np.abs(mean - np.array(c)).max() for c in COLOURS]
    assert min(distances) < 8, f"a colour that was not served: {mean}"
    return int(np.argmin(distances))


def test_mjpeg_over_http_frames_match_what_was_served_in_order():
    server = _mjpeg_server(sessions=1)
    try:
        source = UrlCaptureSource(f"http://127.0.0.1:{server.server_address[1]}/video.mjpg", reconnect=False)
        frames = collect(source)
    finally:
        server.shutdown()
    order = [_colour_index(f.image) for f in frames]
    assert order and order == sorted(set(order))  # in served order, never repeated (latest wins may skip)
    assert order[-1] == len(COLOURS) - 1  # the last part is never dropped
    stats = source.stats
    assert stats["received"] == stats["delivered"] + stats["dropped"] == len(frames) + stats["dropped"]
    assert [f.index for f in frames] == sorted(set(f.index for f in frames))
    assert source.end_reason.endswith("(reconnect is off)")


@pytest.mark.parametrize("content_length", [True, False], ids=["with-content-length", "boundary-only"])
def test_a_part_cut_short_is_a_corrupt_frame_not_an_image_with_made_up_rows(content_length):
    """FFmpeg's decoder conceals a cut JPEG (the rows it lacks come from the previous frame); the source
    checks each part's bytes as the WebSocket source does: image None, error "corrupt JPEG", counted."""
    cut = frozenset({3, 6})
    server = _mjpeg_server(sessions=1, interval_s=0.06, cut=cut, content_length=content_length)
    try:
        source = UrlCaptureSource(f"http://127.0.0.1:{server.server_address[1]}/video.mjpg", reconnect=False)
        frames = collect(source)
    finally:
        server.shutdown()
    images = [f for f in frames if f.image is not None]
    assert images and all(f.error == "" for f in images)
    served = {_colour_index(f.image) for f in images}  # a concealed frame would not be one solid colour
    assert not served & cut
    assert all(f.error == "corrupt JPEG" for f in frames if f.image is None)
    assert source.stats["corrupt"] == len(cut)


def test_mjpeg_server_that_closes_is_reconnected_and_then_given_up():
    server = _mjpeg_server(sessions=2)
    try:
        source = open_stream_source(f"http://127.0.0.1:{server.server_address[1]}/video.mjpg",
                                    backoff=(0.05, 0.1), give_up_after_s=0.5)
        frames = collect(source)
    finally:
        server.shutdown()
    order = [_colour_index(f.image) for f in frames]
    # Two sessions: the colours run through twice, so the order restarts exactly once.
    restarts = sum(b <= a for a, b in zip(order, order[1:]))
    assert restarts == 1 and source.stats["reconnects"] == 1
    assert "gave up after 0.5 s" in source.end_reason


def test_refused_rtsp_ends_with_one_clear_error_after_the_give_up_time():
    source = UrlCaptureSource(f"rtsp://127.0.0.1:{closed_port()}/stream", open_timeout_s=2.0, read_timeout_s=2.0,
                              backoff=(0.05, 0.1), give_up_after_s=0.5)
    with pytest.raises(InputError, match=r"cannot read rtsp://127\.0\.0\.1:\d+/stream: .*gave up after 0\.5 s"):
        collect(source, limit_s=WAIT_S)


def test_url_sources_refuse_other_schemes():
    with pytest.raises(InputError):
        UrlCaptureSource("ws://127.0.0.1/")
    with pytest.raises(InputError):
        open_stream_source("video.mp4")
