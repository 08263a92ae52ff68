"""Helpers for the ROS tests: bags written by rosbags' own Writer with its own ROS 2 Humble types (the
ground truth the readers are checked against), and where the real bags of ../shared live."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip("rosbags", reason="the ros extra (rosbags) is not installed")

from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

#: rosbags' own ROS 2 Humble typestore (not robosight's): messages built from it are ground truth.
STORE = get_typestore(Stores.ROS2_HUMBLE)
REAL_BAGS = Path(__file__).resolve().parents[3] / ".." / "shared" / "data" / "ros" / "ubiquity_fiducials"
needs_real_bags = pytest.mark.skipif(not REAL_BAGS.is_dir(), reason="../shared/data/ros/ubiquity_fiducials is absent")


def stamp(t_ns: int):
    return STORE.types["builtin_interfaces/msg/Time"](sec=t_ns // 10**9, nanosec=t_ns % 10**9)


def hdr(t_ns: int, frame_id: str = "camera"):
    return STORE.types["std_msgs/msg/Header"](stamp=stamp(t_ns), frame_id=frame_id)


def write_bag(path: Path, messages: list[tuple[str, str, int, object]], storage: str = "mcap") -> Path:
    """A ROS 2 bag at ``path`` of ``(topic, msgtype, log_time_ns, message)``, written by rosbags."""
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    conns: dict[str, object] = {}
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        for topic, msgtype, t_ns, msg in messages:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=STORE)
            writer.write(conns[topic], t_ns, STORE.serialize_cdr(msg, msgtype))
    return path
