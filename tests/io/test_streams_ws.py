"""WebSocket stream: StreamServer -> WebSocketSource on loopback, a hand-written hostile sender, tokens,
reconnects. Every wait is bounded; no wall-clock assertion."""

from __future__ import annotations

import asyncio
import secrets
import threading

import cv2
import numpy as np
import pytest
from test_streams_support import (
    WAIT_S,
    EndlessSource,
    ListSource,
    closed_port,
    collect,
    pattern,
    psnr,
    wait_until,
)

from robosight.errors import InputError
from robosight.io.streams import NOT_A_FRAME, OVERSIZE, TEXT_MESSAGE, StreamServer, WebSocketSource, encode_frame

websockets = pytest.importorskip("websockets")


def test_round_trip_images_match_and_times_are_the_senders():
    source = ListSource(range(12), fps=20)
    with StreamServer(source, quality=90, wait_for_clients=1) as server:
        ws = WebSocketSource(server.url)
        frames = collect(ws)
        stats = ws.stats
    assert frames, "no frame came through"
    indices = [f.index for f in frames]
    assert indices == sorted(set(indices)) and set(indices) <= set(range(12))
    assert frames[-1].index == 11  # the last frame is never replaced, so never dropped
    for f in frames:
        assert f.error == "" and f.image.shape == (96, 128, 3)
        assert psnr(f.image, pattern(f.index)) > 30
        # The sender stamps a frame when its source hands it over: after that yield, before the next one.
        times = source.yield_times
        assert times[f.index] <= f.t <= (times[f.index + 1] if f.index + 1 < len(times) else np.inf)
    assert ws.end_reason.startswith("the sender ended the stream")
    sent = server.stats["clients"][0]["sent"]
    assert stats["received"] == sent == stats["delivered"] + stats["dropped"]
    assert stats["reconnects"] == 0 and stats["corrupt"] == 0 and source.closed


def test_sender_restarted_on_the_same_port_is_reconnected_once():
    first = StreamServer(EndlessSource(fps=30, offset=0), quality=90).start()
    port = first.port
    ws = WebSocketSource(first.url, backoff=(0.05, 0.2), give_up_after_s=WAIT_S)
    second = None
    try:
        before = collect(ws, n=3)
        first.stop()  # closes with 1001: a drop, not an end of stream
        second = StreamServer(ListSource(range(10), fps=30, offset=100), port=port, quality=90,
                              wait_for_clients=1).start()
        after = collect(ws)
    finally:
        first.stop()
        if second is not None:
            second.stop()
        ws.close()
    assert len(before) == 3 and after
    assert ws.stats["reconnects"] == 1
    # Frames after the restart are the second sender's, matched by content; indices keep increasing.
    # The second sender's last frame (its sequence 9, never dropped) ends the stream, so its sequence s
    # maps to index s + after[-1].index - 9, and its image is pattern(100 + s).
    offset = after[-1].index - 9
    from_second = [f for f in after if psnr(f.image, pattern(100 + f.index - offset)) > 30]
    assert from_second and from_second[-1] is after[-1]
    indices = [f.index for f in before + after]
    assert indices == sorted(set(indices))


class _HandWrittenSender:
    """A websockets server that sends given messages (per connection) and then closes with a code."""

    def __init__(self, connections: list[tuple[list, int]]) -> None:
        self.connections = list(connections)
        self.url = ""
        self._ready = threading.Event()
        self._loop = None
        self._server = None
        self._thread = threading.Thread(target=lambda: asyncio.run(self._serve()), daemon=True)

    async def _handler(self, ws) -> None:
        messages, code = self.connections.pop(0) if self.connections else ([], 1000)
        for m in messages:
            await ws.send(m)
        await ws.close(code)

    async def _serve(self) -> None:
        from websockets.asyncio.server import serve

        self._loop = asyncio.get_running_loop()
        self._server = await serve(self._handler, "127.0.0.1", 0, compression=None, max_size=None)
        self.url = f"ws://127.0.0.1:{self._server.sockets[0].getsockname()[1]}/"
        self._ready.set()
        await self._server.wait_closed()

    def __enter__(self):
        self._thread.start()
        assert self._ready.wait(WAIT_S)
        return self

    def __exit__(self, *exc) -> None:
        self._loop.call_soon_threadsafe(self._server.close)
        self._thread.join(WAIT_S)


def _jpeg_of(i: int) -> bytes:
    return cv2.imencode(".jpg", pattern(i), [cv2.IMWRITE_JPEG_QUALITY, 95])[1].tobytes()


def test_garbage_and_oversize_messages_are_counted_and_the_stream_goes_on():
    rng = np.random.default_rng(0)
    good = encode_frame(_jpeg_of(1), 1, 1000.0)
    messages = [
        "a text message",
        b"\x00" + rng.integers(0, 256, 5000, dtype=np.uint8).tobytes(),  # random bytes
        good[: len(good) // 2],  # truncated JPEG, header intact
        encode_frame(b"\xff\xd8" + bytes(60_000), 2, 1001.0),  # over max_message_bytes (not 4x over)
        good,
        _jpeg_of(3),  # a bare JPEG, as a phone page sends
    ]
    with _HandWrittenSender([(messages, 1000)]) as sender:
        ws = WebSocketSource(sender.url, max_message_bytes=50_000)
        frames = collect(ws)
    stats = ws.stats
    assert stats["rejected"] == {TEXT_MESSAGE: 1, NOT_A_FRAME: 1, OVERSIZE: 1} and stats["oversize"] == 1
    assert stats["received"] == 3 and stats["corrupt"] == 1
    assert stats["delivered"] + stats["dropped"] == 3
    last = frames[-1]  # the last message is never dropped
    assert last.error == "" and psnr(last.image, pattern(3)) > 30
    assert all(f.error == "corrupt JPEG" for f in frames if f.image is None)


def test_frames_replaced_before_the_consumer_took_them_are_never_decoded(monkeypatch):
    """40 frames arrive while nobody iterates: only the one the consumer takes is decoded (by the
    consumer); once the consumer waits, a frame arrives decoded by the receive thread."""
    import robosight.io.streams.ws_source as ws_module

    decoded_in: list[str] = []
    real_decode = ws_module.decode_jpeg

    def counting_decode(data, max_pixels):
        decoded_in.append(threading.current_thread().name)
        return real_decode(data, max_pixels)

    monkeypatch.setattr(ws_module, "decode_jpeg", counting_decode)
    gate = threading.Event()
    burst = [encode_frame(_jpeg_of(i), i, 100.0 + i) for i in range(40)]

    class _GatedSender(_HandWrittenSender):
        async def _handler(self, ws) -> None:
            for m in burst:
                await ws.send(m)
            for _ in range(int(WAIT_S / 0.01)):  # the consumer takes the burst's last frame, then waits
                if gate.is_set() and waiting():
                    break
                await asyncio.sleep(0.01)
            await ws.send(encode_frame(_jpeg_of(40), 40, 140.0))
            await ws.close(1000)

    source: list[WebSocketSource] = []

    def waiting() -> bool:
        return bool(source) and source[0]._slot.waiting  # the consumer is blocked waiting for a frame

    with _GatedSender([]) as sender:
        ws = WebSocketSource(sender.url)
        source.append(ws)
        assert wait_until(lambda: ws.stats["received"] == 40)
        it = iter(ws)
        first = next(it)
        gate.set()
        rest = list(it)
    assert first.index == 39 and psnr(first.image, pattern(39)) > 30
    assert ws.stats["dropped"] == 39 and ws.stats["corrupt"] == 0
    assert decoded_in[0] == threading.current_thread().name  # the consumer decoded the burst's survivor
    assert [f.index for f in rest] == [40] and psnr(rest[0].image, pattern(40)) > 30
    assert decoded_in[1:] == ["ws-source"]  # the last one, while the consumer waited: the receive thread


def test_a_message_beyond_the_websocket_limit_costs_one_reconnect():
    huge = encode_frame(b"\xff\xd8" + bytes(300_000), 0, 0.0)  # > 4 x 50 kB: refused by the WebSocket layer
    with _HandWrittenSender([([huge], 1000), ([encode_frame(_jpeg_of(5), 0, 7.0)], 1000)]) as sender:
        ws = WebSocketSource(sender.url, max_message_bytes=50_000, backoff=(0.05, 0.1))
        frames = collect(ws)
    assert ws.stats["oversize"] == 1 and ws.stats["reconnects"] == 1
    assert len(frames) == 1 and frames[0].t == 7.0 and psnr(frames[0].image, pattern(5)) > 30


def test_binding_every_interface_needs_a_token():
    with pytest.raises(InputError, match="token"):
        StreamServer(ListSource([0]), host="0.0.0.0")


def test_with_a_token_clients_without_it_are_refused_and_clients_with_it_served():
    token = secrets.token_urlsafe(24)
    with StreamServer(EndlessSource(fps=30), host="0.0.0.0", token=token) as server:
        base = f"ws://127.0.0.1:{server.port}/"
        for url, kwargs in ((base, {}), (base + "?token=wrong-token-of-16-chars", {})):
            ws = WebSocketSource(url, **kwargs)
            with pytest.raises(InputError, match="401"):
                collect(ws)
        for url, kwargs in ((f"{base}?token={token}", {}), (base, {"token": token})):
            ws = WebSocketSource(url, **kwargs)
            frames = collect(ws, n=2)
            ws.close()
            assert len(frames) == 2 and psnr(frames[0].image, pattern(frames[0].index)) > 30
            assert token not in ws.name
        assert server.stats["refused"] == 2


def test_no_server_ends_with_one_clear_error_after_the_give_up_time():
    ws = WebSocketSource(f"ws://127.0.0.1:{closed_port()}/", backoff=(0.05, 0.1), give_up_after_s=0.5)
    with pytest.raises(InputError, match="cannot connect to ws://127.0.0.1"):
        collect(ws)


def test_a_peer_that_accepts_but_never_sends_a_frame_is_given_up_on():
    # Every connection is accepted, sends garbage and closes with 1011: the give-up clock must run from the
    # last frame, not restart at each handshake (which kept a run reconnecting forever with 0 frames).
    with _HandWrittenSender([(["text", b"\x00garbage"], 1011)] * 100_000) as sender:
        ws = WebSocketSource(sender.url, backoff=(0.01, 0.02), give_up_after_s=0.5)
        with pytest.raises(InputError, match="no frame came .*gave up after 0.5 s"):
            collect(ws)
    assert ws.connections > 1 and ws.received == 0 and ws.rejected[TEXT_MESSAGE] > 0


def test_frames_then_a_peer_that_only_reconnects_ends_the_stream_after_the_give_up_time():
    good = [encode_frame(_jpeg_of(i), i, 1000.0 + i) for i in range(3)]
    with _HandWrittenSender([(good, 1011)] + [([], 1011)] * 100_000) as sender:
        ws = WebSocketSource(sender.url, backoff=(0.01, 0.02), give_up_after_s=0.5)
        frames = collect(ws)
    assert frames and all(f.error == "" for f in frames)
    assert "gave up after 0.5 s" in ws.end_reason and ws.connections > 2


def test_close_stops_the_receive_thread_and_iteration():
    with StreamServer(EndlessSource(fps=50)) as server:
        ws = WebSocketSource(server.url)
        assert len(collect(ws, n=2)) == 2
        ws.close()
        assert collect(ws, limit_s=2.0) == []
        assert wait_until(lambda: threading.active_count() < 10)


def test_bad_urls_and_options_are_refused():
    for url in ("http://127.0.0.1/", "ws://", "ws://h:70000/"):
        with pytest.raises(InputError):
            WebSocketSource(url)
    for kwargs in ({"quality": 0}, {"scale": 1.5}, {"fps": -1}, {"port": 70000}, {"token": "short"}):
        with pytest.raises(InputError):
            StreamServer(ListSource([0]), **kwargs)


def test_without_websockets_the_package_imports_and_the_error_names_the_extra(monkeypatch):
    import subprocess
    import sys

    from robosight.errors import MissingDependencyError

    code = ("import sys; sys.modules['websockets'] = None; import robosight.io, robosight.io.streams; "
            "from robosight.io.streams import UrlCaptureSource; print('ok')")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=WAIT_S)
    assert done.stdout.strip() == "ok", done.stderr
    monkeypatch.setitem(sys.modules, "websockets", None)
    with pytest.raises(MissingDependencyError, match=r"robosight\[stream\]"):
        WebSocketSource("ws://127.0.0.1:9/")
    with pytest.raises(MissingDependencyError, match=r"robosight\[stream\]"):
        StreamServer(ListSource([0]))
