"""What a ROS bag holds: topics, message types, counts, time span, and image sizes where cheap (read from
the first message of each image and CameraInfo topic)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from robosight.errors import InputError
from robosight.io.ros.bag_source import open_bag
from robosight.io.ros.messages import CAMERA_INFO_TYPE, COMPRESSED_TYPE, IMAGE_TYPE, compressed_to_array

_SIZED = (IMAGE_TYPE, COMPRESSED_TYPE, CAMERA_INFO_TYPE)


@dataclass(frozen=True)
class TopicInfo:
    """One topic: ``name``, ``msgtype`` (ROS 2 spelling, ``sensor_msgs/msg/Image``), ``count`` messages;
    for image and CameraInfo topics the first message's ``width`` x ``height`` in pixels and its
    ``encoding`` (raw images; compressed: the ``format`` string; CameraInfo: the distortion model)."""

    name: str
    msgtype: str
    count: int
    width: int | None = None
    height: int | None = None
    encoding: str = ""

    @property
    def size(self) -> str:
        return f"{self.width}x{self.height}" if self.width is not None else ""


@dataclass(frozen=True)
class BagInfo:
    """A bag's ``path``, ``storage`` (``ros1``, ``mcap``, ``sqlite3``), ``message_count``, ``start_s`` /
    ``end_s`` (bag receive times, seconds since the epoch), ``duration_s`` and ``topics`` (by name)."""

    path: Path
    storage: str
    message_count: int
    start_s: float
    end_s: float
    duration_s: float
    topics: tuple[TopicInfo, ...]

    def topic(self, name: str) -> TopicInfo:
        """The topic called ``name``; :class:`InputError` listing the topics if there is none."""
        for t in self.topics:
            if t.name == name:
                return t
        raise InputError(f"no topic {name!r} in {self.path} (topics: {', '.join(t.name for t in self.topics)})")


def _storage(path: Path) -> str:
    if path.suffix == ".bag":
        return "ros1"
    if path.is_file():
        return {".mcap": "mcap", ".db3": "sqlite3"}.get(path.suffix, path.suffix.lstrip("."))
    kinds = {q.suffix for q in path.iterdir()}
    return "mcap" if ".mcap" in kinds else "sqlite3" if ".db3" in kinds else "rosbag2"


def _first_size(reader: Any, conns: list[Any]) -> tuple[int | None, int | None, str]:
    """Width, height and encoding of the first message on ``conns`` (None, None, "" if unreadable)."""
    for conn, _, raw in reader.messages(connections=conns):
        try:
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.msgtype == COMPRESSED_TYPE:
                h, w = compressed_to_array(msg).shape[:2]
                return w, h, str(msg.format)
            if conn.msgtype == CAMERA_INFO_TYPE:
                return int(msg.width), int(msg.height), str(msg.distortion_model)
            return int(msg.width), int(msg.height), str(msg.encoding)
        except Exception:  # a corrupt first message: the size stays unknown
            return None, None, ""
    return None, None, ""


def bag_info(path: str | Path) -> BagInfo:
    """Summarize the bag at ``path`` (ROS 1 ``.bag``, ROS 2 folder, ``.mcap`` or ``.db3``);
    :class:`InputError` when it is missing or unreadable, or when its index, mcap summary or metadata.yaml
    claims an impossible message count (see :func:`~robosight.io.ros.bag_source.check_message_counts`).
    A first image or CameraInfo message that does not decode leaves that topic's size unknown."""
    p = Path(path)
    reader = open_bag(p)
    try:
        topics = []
        for name, info in sorted(reader.topics.items()):
            w = h = None
            enc = ""
            if info.msgtype in _SIZED and info.msgcount:
                w, h, enc = _first_size(reader, [c for c in reader.connections if c.topic == name])
            topics.append(TopicInfo(name, str(info.msgtype), int(info.msgcount), w, h, enc))
        count = int(reader.message_count)
        start = reader.start_time * 1e-9 if count else 0.0
        end = reader.end_time * 1e-9 if count else 0.0
        duration = reader.duration * 1e-9 if count else 0.0
        return BagInfo(p, _storage(p), count, start, end, duration, tuple(topics))
    finally:
        reader.close()
