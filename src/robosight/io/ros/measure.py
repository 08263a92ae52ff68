"""Reading speed of :class:`~robosight.io.ros.bag_source.BagSource` against rosbags' bare ``AnyReader``
loop (deserialize + decode the same messages), measured in the same run; the base of a future
``robosight bench bag``."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from robosight.io.ros.bag_source import BagSource
from robosight.io.ros.messages import COMPRESSED_TYPE, array_to_compressed, array_to_image, ros_typestore


def write_test_bag(path: str | Path, n: int = 300, width: int = 640, height: int = 480, compressed: bool = False,
                   fps: float = 30.0, seed: int = 0) -> Path:
    """A ROS 2 mcap bag at ``path`` with ``n`` synthetic ``bgr8`` Images (or JPEG CompressedImages) on
    ``/camera/image_raw`` (``/camera/image_raw/compressed``), stamped ``i / fps`` s."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    store = ros_typestore()
    rng = np.random.default_rng(seed)
    base = rng.integers(0, 256, (height, width, 3), dtype=np.uint8)
    msgtype = COMPRESSED_TYPE if compressed else "sensor_msgs/msg/Image"
    topic = "/camera/image_raw/compressed" if compressed else "/camera/image_raw"
    with Writer(Path(path), version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection(topic, msgtype, typestore=store)
        for i in range(n):
            image = np.roll(base, i, axis=1)
            t = i / fps
            msg = array_to_compressed(image, t, "camera", store=store) if compressed else \
                array_to_image(image, "bgr8", t, "camera", store)
            writer.write(conn, int(round(t * 1e9)), store.serialize_cdr(msg, msgtype))
    return Path(path)


@dataclass(frozen=True)
class BagReadSpeed:
    """Images per second of :class:`BagSource` (``ours``) and of the bare rosbags loop (``baseline``)
    over ``n_images`` images, best of ``repeat`` runs each; ``ratio`` = ours / baseline."""

    n_images: int
    ours_images_per_s: float
    baseline_images_per_s: float

    @property
    def ratio(self) -> float:
        return self.ours_images_per_s / self.baseline_images_per_s


def _time_ours(path: Path) -> tuple[int, float]:
    t0 = time.perf_counter()
    source = BagSource(path)
    n = 0
    try:
        for frame in source:
            n += frame.image is not None
    finally:
        source.close()
    return n, time.perf_counter() - t0


def _time_baseline(path: Path) -> tuple[int, float]:
    """rosbags' own loop: open, filter the image connection, deserialize, decode to a BGR array
    (``cv2.imdecode``; a raw bgr8 image reshaped, as the bag stores it unpadded)."""
    import cv2
    from rosbags.highlevel import AnyReader

    t0 = time.perf_counter()
    n = 0
    with AnyReader([path], default_typestore=ros_typestore()) as reader:
        conns = [c for c in reader.connections if c.msgtype in (COMPRESSED_TYPE, "sensor_msgs/msg/Image")]
        for conn, _, raw in reader.messages(connections=conns):
            msg: Any = reader.deserialize(raw, conn.msgtype)
            if conn.msgtype == COMPRESSED_TYPE:
                image = cv2.imdecode(msg.data, cv2.IMREAD_COLOR)
            else:
                image = msg.data.reshape(msg.height, msg.width, 3)
            n += image is not None
    return n, time.perf_counter() - t0


def measure_bag_read(path: str | Path, repeat: int = 3) -> BagReadSpeed:
    """Read every image of the bag at ``path`` (one image topic) with both readers, alternating, ``repeat``
    times each; the best time of each counts (the least disturbed by other load)."""
    p = Path(path)
    best_ours = best_base = float("inf")
    n = 0
    for _ in range(repeat):
        n_base, t_base = _time_baseline(p)
        n, t_ours = _time_ours(p)
        if n != n_base:
            raise RuntimeError(f"BagSource read {n} images, the baseline {n_base}")
        best_ours, best_base = min(best_ours, t_ours), min(best_base, t_base)
    return BagReadSpeed(n, n / best_ours, n / best_base)
