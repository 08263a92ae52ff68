"""Latency and throughput of sensor_msgs/Image between two processes over Cyclone DDS on loopback.

A child process (``python -m robosight.io.ros.dds.measure``) publishes ``bgr8`` images, each stamped
with the wall clock just before ``write`` and numbered in ``header.frame_id``; this process subscribes.
Latency = receive time (after decoding) - stamp, on the same host clock; a loss is a number never
received. :func:`measure_latency` paces the child at ``rate_hz`` with ROS 2's default QoS (keep last
10); :func:`measure_throughput` lets it write as fast as reliable keep-all allows and reports
messages per second between the first and the last arrival. Meant to grow into a bench table.
"""

from __future__ import annotations

import subprocess
import sys
import time
import uuid
from dataclasses import dataclass

import numpy as np

from robosight.errors import InputError, require_float, require_int

__all__ = ["LatencyReport", "ThroughputReport", "measure_latency", "measure_throughput"]


@dataclass(frozen=True)
class LatencyReport:
    """Paced run: per-message latency percentiles (ms) and how many of ``sent`` never arrived."""

    width: int
    height: int
    rate_hz: float
    sent: int
    received: int
    lost: int
    p50_ms: float
    p99_ms: float
    max_ms: float


@dataclass(frozen=True)
class ThroughputReport:
    """Unpaced reliable keep-all run: arrival rate between the first and the last message."""

    width: int
    height: int
    sent: int
    received: int
    lost: int
    messages_per_s: float
    megabytes_per_s: float


def _spawn(topic: str, domain_id: int, count: int, rate_hz: float, width: int, height: int,
           keep_all: bool) -> subprocess.Popen:
    args = [sys.executable, "-m", "robosight.io.ros.dds.measure", topic, str(domain_id), str(count),
            repr(rate_hz), str(width), str(height), "1" if keep_all else "0"]
    return subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _receive(topic: str, domain_id: int, count: int, rate_hz: float, width: int, height: int,
             keep_all: bool, idle_s: float) -> tuple[dict[int, float], list[float]]:
    """Run the child and collect {number: latency s} and arrival times until all came or ``idle_s``."""
    from robosight.io.ros.dds import convert, idl
    from robosight.io.ros.dds.participant import ros2_default_qos
    from robosight.io.ros.dds.subscriber import Ros2Subscriber

    qos = ros2_default_qos(keep_all=keep_all, max_blocking_s=10.0 if keep_all else 0.1)
    sub = Ros2Subscriber(topic, idl.Image, domain_id=domain_id, qos=qos)
    child = _spawn(topic, domain_id, count, rate_hz, width, height, keep_all)
    latency: dict[int, float] = {}
    arrivals: list[float] = []
    try:
        last = time.monotonic() + 30.0  # allow the child to start and match
        while len(latency) < count and time.monotonic() - last < idle_s:
            if not sub.wait(0.05):
                continue
            for sample in sub.take(64):
                now = time.time()
                if sample.msg is not None:
                    latency[int(sample.msg.header.frame_id)] = now - convert.seconds(sample.msg.header.stamp)
                    arrivals.append(now)
                    last = time.monotonic()
    finally:
        sub.close()
        _, err = child.communicate(timeout=60)
    if child.returncode != 0:
        raise InputError(f"measurement publisher failed ({child.returncode}): {err.strip()[-500:]}")
    return latency, arrivals


def measure_latency(rate_hz: float = 30.0, duration_s: float = 10.0, width: int = 640, height: int = 480,
                    domain_id: int = 0) -> LatencyReport:
    """Publish ``rate_hz`` x ``duration_s`` images from a child process; latency percentiles and losses."""
    rate = require_float("rate_hz", rate_hz, above=0.0)
    count = max(1, round(rate * require_float("duration_s", duration_s, above=0.0)))
    w, h = require_int("width", width, 1), require_int("height", height, 1)
    latency, _ = _receive(f"/robosight_measure/{uuid.uuid4().hex[:8]}", domain_id, count, rate, w, h,
                          keep_all=False, idle_s=3.0)
    ms = np.array(sorted(latency.values())) * 1e3 if latency else np.array([np.nan])
    return LatencyReport(w, h, rate, count, len(latency), count - len(latency), float(np.percentile(ms, 50)),
                         float(np.percentile(ms, 99)), float(ms.max()))


def measure_throughput(count: int = 1000, width: int = 640, height: int = 480, domain_id: int = 0) -> ThroughputReport:
    """Publish ``count`` images unpaced (reliable, keep all) from a child process; arrivals per second."""
    n = require_int("count", count, 2)
    w, h = require_int("width", width, 1), require_int("height", height, 1)
    latency, arrivals = _receive(f"/robosight_measure/{uuid.uuid4().hex[:8]}", domain_id, n, 0.0, w, h,
                                 keep_all=True, idle_s=5.0)
    span = arrivals[-1] - arrivals[0] if len(arrivals) > 1 else 0.0
    rate = (len(arrivals) - 1) / span if span > 0 else 0.0
    return ThroughputReport(w, h, n, len(latency), n - len(latency), rate, rate * w * h * 3 / 1e6)


def _publish(topic: str, domain_id: int, count: int, rate_hz: float, width: int, height: int, keep_all: bool) -> int:
    """The child: wait for the reader, publish ``count`` numbered images (paced when ``rate_hz`` > 0)."""
    from robosight.io.ros.dds import convert, idl
    from robosight.io.ros.dds.participant import ros2_default_qos
    from robosight.io.ros.dds.publisher import Ros2Publisher

    qos = ros2_default_qos(keep_all=keep_all, max_blocking_s=10.0 if keep_all else 0.1)
    pub = Ros2Publisher(topic, idl.Image, domain_id=domain_id, qos=qos)
    if not pub.wait_for_subscribers(1, 30.0):
        return 3
    time.sleep(0.2)  # let the reader's side of discovery settle too
    msg = convert.image_msg(np.random.default_rng(0).integers(0, 256, (height, width, 3), np.uint8), 0.0)
    t0 = time.monotonic()
    for i in range(count):
        if rate_hz > 0:
            time.sleep(max(0.0, t0 + i / rate_hz - time.monotonic()))
        msg.header = idl.Header(convert.time_msg(time.time()), str(i))
        pub.publish(msg)
    pub.wait_for_acks(30.0)
    pub.close()
    return 0


if __name__ == "__main__":
    topic_, domain_, count_, rate_, w_, h_, keep_all_ = sys.argv[1:8]
    sys.exit(_publish(topic_, int(domain_), int(count_), float(rate_), int(w_), int(h_), keep_all_ == "1"))
