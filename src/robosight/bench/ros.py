"""`robosight bench bag` and `robosight bench dds`: ROS I/O speed against the bare libraries, same run.

- Bag reading: :class:`~robosight.io.ros.bag_source.BagSource` against rosbags' own ``AnyReader`` loop
  (deserialize + decode the same messages), on synthetic 640x480 bags written here (raw ``bgr8`` and
  JPEG), alternating, best of ``repeat`` (:func:`robosight.io.ros.measure.measure_bag_read`). Goal:
  within 10 %.
- DDS: 640x480 ``sensor_msgs/Image`` from a child process to this one over Cyclone DDS on loopback,
  paced (ROS 2 default QoS; latency percentiles and losses) and unpaced (reliable keep-all; messages
  per second) (:mod:`robosight.io.ros.dds.measure`). Goals: 30 Hz with p99 <= 10 ms and 0 losses;
  >= 500 messages/s.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from robosight.environment import environment, environment_line
from robosight.errors import require_int
from robosight.tables import format_cell

ROS_PACKAGES = ("rosbags", "mcap", "cyclonedds", "foxglove-sdk")


@dataclass(frozen=True)
class BagBenchReport:
    """Per bag kind (``raw``, ``jpeg``): the :class:`~robosight.io.ros.measure.BagReadSpeed`."""

    n_images: int
    width: int
    height: int
    speeds: dict[str, Any]
    environment: dict[str, str] = field(default_factory=dict)


def run_bag_bench(n_images: int = 300, width: int = 640, height: int = 480, repeat: int = 3) -> BagBenchReport:
    """Write a raw and a JPEG bag of ``n_images`` synthetic images in a temporary folder and read each
    with both readers (see the module docstring)."""
    from robosight.io.ros.measure import measure_bag_read, write_test_bag

    n = require_int("n_images", n_images, 10)
    speeds = {}
    with tempfile.TemporaryDirectory(prefix="robosight-bench-bag-") as tmp:
        for kind in ("raw", "jpeg"):
            path = write_test_bag(Path(tmp) / kind, n, width, height, compressed=kind == "jpeg")
            speeds[kind] = measure_bag_read(path, repeat=require_int("repeat", repeat, 1))
    return BagBenchReport(n, width, height, speeds, environment(ROS_PACKAGES))


def format_bag_report(rep: BagBenchReport) -> str:
    """Markdown: images/s of both readers per bag kind and their ratio."""
    lines = [
        "# ROS bag reading: BagSource vs rosbags' bare AnyReader loop",
        "",
        (f"{rep.n_images} synthetic {rep.width}x{rep.height} images per ROS 2 mcap bag, read to BGR arrays "
         "by both, alternating, best run of each. Goal: ratio >= 0.90."),
        "",
        "| bag | BagSource images/s | rosbags loop images/s | ratio |",
        "|---|---|---|---|",
    ]
    labels = {"raw": "sensor_msgs/Image bgr8", "jpeg": "sensor_msgs/CompressedImage jpeg"}
    for kind, s in rep.speeds.items():
        lines.append(f"| {labels[kind]} | {format_cell(s.ours_images_per_s, 0)} | "
                     f"{format_cell(s.baseline_images_per_s, 0)} | {format_cell(s.ratio, 3)} |")
    lines += ["", environment_line(rep.environment), ""]
    return "\n".join(lines)


@dataclass(frozen=True)
class DdsBenchReport:
    """The paced and the unpaced DDS runs."""

    latency: Any
    throughput: Any
    environment: dict[str, str] = field(default_factory=dict)


def run_dds_bench(rate_hz: float = 30.0, duration_s: float = 10.0, count: int = 1000, width: int = 640,
                  height: int = 480, domain_id: int = 0) -> DdsBenchReport:
    """The paced latency run, then the unpaced throughput run (each with its own child publisher)."""
    from robosight.io.ros.dds.measure import measure_latency, measure_throughput

    latency = measure_latency(rate_hz, duration_s, width, height, domain_id)
    throughput = measure_throughput(count, width, height, domain_id)
    return DdsBenchReport(latency, throughput, environment(ROS_PACKAGES))


def format_dds_report(rep: DdsBenchReport) -> str:
    """Markdown: latency percentiles and losses at the paced rate; the unpaced rate."""
    lat, thr = rep.latency, rep.throughput
    lines = [
        f"# ROS 2 Image over DDS (Cyclone, loopback, two processes): {lat.width}x{lat.height} bgr8",
        "",
        "| run | sent | received | lost | p50 ms | p99 ms | max ms | messages/s | MB/s |",
        "|---|---|---|---|---|---|---|---|---|",
        (f"| {format_cell(lat.rate_hz, 0)} Hz, ROS 2 default QoS (reliable, keep last 10) | {lat.sent} | "
         f"{lat.received} | {lat.lost} | {format_cell(lat.p50_ms, 2)} | {format_cell(lat.p99_ms, 2)} | "
         f"{format_cell(lat.max_ms, 2)} | | |"),
        (f"| unpaced, reliable keep-all | {thr.sent} | {thr.received} | {thr.lost} | | | | "
         f"{format_cell(thr.messages_per_s, 0)} | {format_cell(thr.megabytes_per_s, 0)} |"),
        "",
        "Goals: paced p99 <= 10 ms with 0 lost; unpaced >= 500 messages/s. Latency = arrival (decoded) - the "
        "stamp set just before write, on one clock.",
        "",
        environment_line(rep.environment),
        "",
    ]
    return "\n".join(lines)
