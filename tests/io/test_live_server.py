"""The live view's server over real loopback sockets: latest frame wins per client, a client that stops
reading never blocks the pipeline nor starves another client, tokens guard a non-loopback bind, close()
returns with clients connected, and frames are encoded only when someone will get them.

Every wait is bounded (a deadline loop or a join with a timeout); nothing asserts a duration.
"""

from __future__ import annotations

import base64
import http.client
import json
import os
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable

import numpy as np
import pytest

pytest.importorskip("aiohttp", reason="aiohttp not installed (pip install 'robosight[stream]')")
pytest.importorskip("websockets", reason="websockets not installed (pip install 'robosight[stream]')")

from websockets.exceptions import InvalidStatus  # noqa: E402
from websockets.sync.client import connect  # noqa: E402

from robosight.errors import InputError, MissingDependencyError, RobosightError  # noqa: E402
from robosight.frames import Frame, Result  # noqa: E402
from robosight.io.live import LiveServer, LiveSink, basic_record  # noqa: E402

TOKEN = "correct-horse-battery-staple-42"


def wait_for(condition: Callable[[], bool], timeout_s: float = 20.0, step_s: float = 0.02) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(step_s)
    return condition()


def ws_url(server: LiveServer) -> str:
    base = f"ws://127.0.0.1:{server.port}/ws"
    return base + (f"?token={TOKEN}" if server.requires_token else "")


def noise_frames(n: int = 6, seed: int = 0) -> list[np.ndarray]:
    """640x480 random pictures: JPEG cannot shrink them, so a few fill any socket buffer."""
    rng = np.random.default_rng(seed)
    return [rng.integers(0, 256, (480, 640, 3), dtype=np.uint8) for _ in range(n)]


class StalledClient:
    """A WebSocket client that completes the handshake and then never reads (tiny receive buffer)."""

    def __init__(self, port: int, path: str = "/ws") -> None:
        self.sock = socket.socket()
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        self.sock.settimeout(5.0)
        self.sock.connect(("127.0.0.1", port))
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall((f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
                           f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n"
                           ).encode())
        head = b""
        while b"\r\n\r\n" not in head:
            chunk = self.sock.recv(1)  # byte by byte: nothing of the stream itself is read
            assert chunk, "server closed during the handshake"
            head += chunk
        assert head.startswith(b"HTTP/1.1 101"), head[:80]

    def close(self) -> None:
        self.sock.close()


class ReadingClient:
    """A WebSocket client that reads everything in a thread, counting JPEGs and keeping the last stats."""

    def __init__(self, url: str) -> None:
        self.jpegs = 0
        self.stats: dict = {}
        self.records: list[dict] = []
        self._stop = threading.Event()
        self._conn = connect(url, open_timeout=5, close_timeout=2, max_size=1 << 23).__enter__()
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self._conn.recv(timeout=0.5)
            except TimeoutError:
                continue
            except Exception:  # closed by the server
                return
            if isinstance(msg, bytes):
                self.jpegs += 1
            else:
                data = json.loads(msg)
                if data["type"] == "stats":
                    self.stats = data
                else:
                    self.records.append(data)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5.0)
        self._conn.close()


def write_all(sink: LiveSink, frames: list[np.ndarray], n: int) -> threading.Thread:
    """Write ``n`` items as fast as possible in a thread (the pipeline's side)."""
    def run() -> None:
        for i in range(n):
            sink.write(Frame(frames[i % len(frames)], i / 30.0, i), Result())

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread


def test_a_client_that_stops_reading_blocks_no_write_and_starves_no_other_client():
    frames = noise_frames()
    sink = LiveSink(LiveServer(send_timeout_s=120.0), basic_record, None, jpeg_quality=95)
    server = sink.server
    stalled = StalledClient(server.port)
    reader = ReadingClient(ws_url(server))
    try:
        assert wait_for(lambda: server.clients == 2)
        n = 300
        burst = write_all(sink, frames, n)
        burst.join(30.0)
        assert not burst.is_alive() and sink.count == n  # every write returned

        def stalled_stats() -> dict:
            return min(server.client_stats(), key=lambda c: c["client"])  # the stalled one connected first

        # Keep writing (as a pipeline would) until the stalled client is stuck inside one send.
        def stuck() -> bool:
            sink.write(Frame(frames[sink.count % len(frames)], sink.count / 30.0, sink.count), Result())
            return (stalled_stats()["sending_for_s"] or 0.0) > 0.5

        assert wait_for(stuck, timeout_s=30.0, step_s=0.01), server.stats()
        sent_before, got_before = stalled_stats()["sent"], reader.jpegs
        assert wait_for(lambda: (sink.write(Frame(frames[0], 0.0, sink.count), Result()), reader.jpegs)[1]
                        >= got_before + 10, timeout_s=30.0, step_s=0.01), server.stats()
        after = stalled_stats()
        assert after["sent"] == sent_before  # still stuck: it got nothing while the reader got 10 more
        assert after["dropped"] > 0 and after["dropped"] + after["sent"] <= server.written
        assert reader.jpegs > after["sent"]
        assert server.cut == 0
    finally:
        reader.close()
        stalled.close()
        sink.close()


def test_a_stalled_client_is_cut_after_the_send_timeout():
    frames = noise_frames(3)
    sink = LiveSink(LiveServer(send_timeout_s=0.5), basic_record, None, jpeg_quality=95)
    stalled = StalledClient(sink.server.port)
    try:
        assert wait_for(lambda: sink.server.clients == 1)
        assert wait_for(lambda: (sink.write(Frame(frames[sink.count % 3], 0.0, sink.count), Result()),
                                 sink.server.cut)[1] == 1, timeout_s=30.0, step_s=0.01)
        assert wait_for(lambda: sink.server.clients == 0)
        assert sink.server.stats()["gone"]["clients"] == 1
    finally:
        stalled.close()
        sink.close()


def test_the_reader_gets_the_newest_frame_and_its_record_and_counts_drops():
    level = {"n": 0}

    def annotate(frame, result):
        level["n"] += 1
        return frame.image

    sink = LiveSink(None, basic_record, annotate, jpeg_quality=90)
    server = sink.server
    assert server.url == f"http://127.0.0.1:{server.port}/"
    image = np.zeros((480, 640, 3), np.uint8)
    for i in range(50):  # no client yet: nothing is drawn or encoded
        sink.write(Frame(image, i / 10, i), Result())
    assert level["n"] == 0
    reader = ReadingClient(ws_url(server))
    try:
        # The newest item (index 49) is what a client that connects late gets first.
        assert wait_for(lambda: len(reader.records) >= 1)
        assert reader.records[0]["index"] == 49 and reader.records[0]["record"] == {"t": 4.9, "index": 49}
        burst = write_all(sink, [image], 2000)
        burst.join(30.0)
        assert not burst.is_alive()
        assert wait_for(lambda: bool(reader.records) and reader.records[-1]["index"] == 1999)
        assert wait_for(lambda: reader.stats.get("written") == 2050 and reader.stats.get("sent") == reader.jpegs)
        stats = reader.stats
        # Each item this client got was encoded once; items it never got were never drawn.
        assert level["n"] == stats["sent"] == len(reader.records)
        assert stats["dropped"] == 2050 - 49 - stats["sent"]  # all it did not get since it connected
        assert stats["latency_ms"] is not None and stats["capture_latency_ms"] is None  # t is no epoch time
    finally:
        reader.close()
        sink.close()


def test_capture_latency_is_reported_for_epoch_stamped_frames():
    sink = LiveSink(None, basic_record, None)
    reader = ReadingClient(ws_url(sink.server))
    try:
        assert wait_for(lambda: sink.server.clients == 1)
        t_capture = time.time() - 0.25  # a sender stamped it 250 ms ago
        sink.write(Frame(np.zeros((48, 64, 3), np.uint8), t_capture, 0), Result())
        assert wait_for(lambda: reader.stats.get("sent") == 1)
        assert reader.stats["capture_latency_ms"] >= 250.0
    finally:
        reader.close()
        sink.close()


def test_a_non_loopback_host_needs_a_token():
    with pytest.raises(InputError, match="token"):
        LiveServer(host="0.0.0.0")
    with pytest.raises(InputError, match="token"):
        LiveServer(host="0.0.0.0", token="short")
    with pytest.raises(InputError):
        LiveServer(port=70000)


def _get(port: int, path: str, host: str | None = None) -> tuple[int, bytes]:
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=5.0)
    try:
        conn.request("GET", path, headers={"Host": host} if host else {})
        resp = conn.getresponse()
        return resp.status, resp.read()
    finally:
        conn.close()


def test_with_a_token_the_page_and_the_socket_need_it():
    with LiveServer(host="0.0.0.0", token=TOKEN) as server:
        assert server.url == f"http://127.0.0.1:{server.port}/?token={TOKEN}"
        assert _get(server.port, "/")[0] == 403
        assert _get(server.port, "/?token=wrong-token-of-good-length")[0] == 403
        status, body = _get(server.port, f"/?token={TOKEN}")
        assert status == 200 and b'id="video"' in body
        with pytest.raises(InvalidStatus) as refused:
            connect(f"ws://127.0.0.1:{server.port}/ws", open_timeout=5)
        assert refused.value.response.status_code == 403
        with connect(ws_url(server), open_timeout=5, close_timeout=2) as ws:
            assert json.loads(ws.recv(timeout=5))["type"] == "stats"  # idle server: stats still come
        assert server.refused == 3


def test_without_a_token_only_loopback_names_and_same_origin_sockets_are_served():
    with LiveServer() as server:
        assert _get(server.port, "/", host=f"localhost:{server.port}")[0] == 200
        assert _get(server.port, "/", host=f"evil.example:{server.port}")[0] == 403  # DNS rebinding
        with pytest.raises(InvalidStatus):
            connect(f"ws://127.0.0.1:{server.port}/ws", origin="http://evil.example", open_timeout=5)
        with connect(f"ws://127.0.0.1:{server.port}/ws", origin=f"http://127.0.0.1:{server.port}",
                     open_timeout=5, close_timeout=2) as ws:
            assert json.loads(ws.recv(timeout=5))["type"] == "stats"


def test_close_returns_with_clients_connected_and_frees_the_port():
    frames = noise_frames(3)
    sink = LiveSink(LiveServer(send_timeout_s=60.0, stop_timeout_s=5.0), basic_record, None, jpeg_quality=95)
    port = sink.server.port
    stalled = StalledClient(port)
    reader = ReadingClient(ws_url(sink.server))
    try:
        assert wait_for(lambda: sink.server.clients == 2)
        write_all(sink, frames, 100).join(30.0)
        assert wait_for(lambda: reader.jpegs > 0)
        closer = threading.Thread(target=sink.close, daemon=True)
        closer.start()
        closer.join(15.0)  # bounded: a hang fails here instead of hanging the suite
        assert not closer.is_alive()
        assert not sink.server.running
        with pytest.raises(OSError):
            socket.create_connection(("127.0.0.1", port), timeout=2.0).close()
        sink.write(Frame(frames[0], 0.0, 0), Result())  # after close: still returns at once, no error
    finally:
        reader.close()
        stalled.close()


def test_a_taken_port_is_one_clear_error():
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        server = LiveServer(port=taken.getsockname()[1])
        with pytest.raises(RobosightError, match="cannot listen"):
            server.start()
    assert not server.running
    with pytest.raises(InputError, match="make a new one"):
        server.start()


def test_unknown_server_parameters_are_input_errors():
    with pytest.raises(InputError, match="colour"):
        LiveSink({"colour": "red"}, basic_record)


def test_without_aiohttp_the_live_server_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "aiohttp", None)
    with pytest.raises(MissingDependencyError, match=r"robosight\[stream\]"):
        LiveServer()


def test_robosight_io_imports_without_the_stream_packages():
    code = ("import sys; sys.modules['aiohttp'] = None; sys.modules['websockets'] = None\n"
            "import robosight.io, robosight.io.live\n"
            "from robosight.errors import MissingDependencyError\n"
            "try:\n    robosight.io.live.LiveServer()\nexcept MissingDependencyError as e:\n    print('ok', e)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("ok") and "robosight[stream]" in out.stdout


@pytest.mark.parametrize("junk", [b"\xff" * 64, b"\x82\x7f" + (1 << 40).to_bytes(8, "big"), os.urandom(4096)])
def test_junk_from_a_client_closes_only_that_client(junk):
    with LiveServer() as server:
        bad = StalledClient(server.port)
        try:
            assert wait_for(lambda: server.clients == 1)
            bad.sock.sendall(junk)
            assert wait_for(lambda: server.clients == 0)
        finally:
            bad.close()
        with connect(ws_url(server), open_timeout=5, close_timeout=2) as ws:  # still serving
            assert json.loads(ws.recv(timeout=5))["type"] == "stats"
