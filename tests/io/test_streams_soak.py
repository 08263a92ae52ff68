"""Soak: a sender twice as fast as a deliberately slow consumer for 30 s. Memory stays flat, nothing
crashes, and every frame the sender sent is accounted for (delivered or dropped). No wall-clock assertion."""

from __future__ import annotations

import time

import pytest
from test_streams_support import ListSource, collect

from robosight.io.streams import StreamServer, WebSocketSource

pytest.importorskip("websockets")

SOAK_S = 30.0
SENDER_FPS = 40.0
CONSUMER_FRAME_S = 2.0 / SENDER_FPS  # the consumer takes twice a frame interval per frame


def _rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    raise AssertionError("no VmRSS in /proc/self/status")


@pytest.mark.slow
def test_a_slow_consumer_for_30_s_keeps_memory_flat_and_every_frame_counted():
    n = int(SOAK_S * SENDER_FPS)
    server = StreamServer(ListSource(range(n), fps=SENDER_FPS), quality=80, wait_for_clients=1).start()
    source = WebSocketSource(server.url)
    rss: list[float] = []
    delivered = 0
    try:
        frames = iter(source)
        for frame in frames:
            delivered += 1
            if delivered == 20:
                rss.append(_rss_mb())  # after warm-up: buffers, the JPEG codec, threads
            assert frame.image is not None
            time.sleep(CONSUMER_FRAME_S)
        rss.append(_rss_mb())
        assert server.wait(10.0), "the sender did not finish"
    finally:
        source.close()
        server.stop()
    stats = source.stats
    sent = server.stats["clients"][0]["sent"]
    assert len(rss) == 2 and rss[1] - rss[0] < 50.0, f"RSS grew from {rss[0]:.0f} to {rss[1]:.0f} MB"
    assert server.stats["published"] == n
    # Exact accounting: the stream ended with a close (1000) after the last frame, and was drained.
    assert stats["received"] == sent
    assert stats["delivered"] + stats["dropped"] == sent
    assert stats["delivered"] == delivered and stats["corrupt"] == 0
    assert stats["dropped"] > 0  # the consumer was slower: latest-wins dropped frames instead of queueing
    assert server.stats["sent"] + server.stats["dropped"] == n  # the sender's own drops (slow client) too
    assert collect(source, limit_s=1.0) == []
    print(f"soak: sent {sent}, delivered {stats['delivered']}, dropped {stats['dropped']}, "
          f"RSS {rss[0]:.0f} -> {rss[1]:.0f} MB")
