"""Frames from a ROS bag: ROS 1 ``.bag``, a ROS 2 bag folder (sqlite3 or mcap storage), or a bare
``.mcap`` / ``.db3`` file, read with rosbags' ``AnyReader`` (no ROS installation).

:class:`BagSource` yields one :class:`~robosight.frames.Frame` per message of its image topic
(``sensor_msgs/Image`` in ``bgr8``/``rgb8``/``mono8``, or ``sensor_msgs/CompressedImage`` jpeg/png) in the
bag's order. ``Frame.t`` is the message's header stamp in seconds (the bag's receive time where a driver
left the stamp at 0). The camera model comes from the first ``CameraInfo`` on the camera topic.

Depth: a :class:`~robosight.frames.Frame` has no depth field; as with files
(:class:`robosight.io.depth.DepthLookup`), the depth image paired with a frame is looked up by a callable,
:meth:`BagSource.depth_for` (``frame -> (H, W) float32 metres | None``), which is what
:class:`robosight.detect.stage.DepthLocateStage` takes. Colour and depth are paired by approximate time:
each colour frame takes the unused depth image whose stamp is nearest to its own, if within ``slop_s``;
colour frames and depth images left without a partner are counted (:attr:`BagSource.unpaired_colour`,
:attr:`BagSource.unpaired_depth`).
"""

from __future__ import annotations

from collections import OrderedDict, deque
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from robosight.camera import CameraModel
from robosight.errors import FrameError, InputError, MissingDependencyError, require_float
from robosight.frames import Frame
from robosight.io.ros.messages import (
    CAMERA_INFO_TYPE,
    COMPRESSED_TYPE,
    IMAGE_TYPE,
    camera_info_to_model,
    compressed_to_array,
    image_msg_to_depth,
    image_to_bgr,
    ros_typestore,
    stamp_to_seconds,
)

IMAGE_TYPES = (IMAGE_TYPE, COMPRESSED_TYPE)

#: Depth images of this many recent frames stay available to :meth:`BagSource.depth_for`.
DEPTH_KEPT = 16
#: Colour frames waiting for a depth partner beyond this many are released unpaired (bounded memory
#: when the depth topic stops).
MAX_WAITING = 256
#: A bag claiming more messages than this (about 10^12) in all or on one topic has a damaged index, mcap
#: summary or metadata.yaml: no recording holds that many, and the claim would size progress and rates.
MAX_BAG_MESSAGES = 2**40


def open_bag(path: str | Path) -> Any:
    """An opened rosbags ``AnyReader`` for ``path`` whose message counts were checked
    (:func:`check_message_counts`); :class:`InputError` (one line) for a missing or unreadable bag and for
    one whose metadata claims an impossible count. A refused bag is closed."""
    try:
        from rosbags.highlevel import AnyReader
    except ImportError:
        raise MissingDependencyError("rosbags", "ros", "reading ROS bags") from None
    p = Path(path)
    if not p.exists():
        raise InputError(f"bag not found: {p}")
    if p.is_dir() and not (p / "metadata.yaml").is_file():
        raise InputError(f"{p} is a folder without metadata.yaml: not a ROS 2 bag")
    try:
        reader = AnyReader([p], default_typestore=ros_typestore())
        reader.open()
    except Exception as exc:  # rosbags raises its own errors, OSError, and KeyError on odd metadata
        profile = _mcap_profile(p) if "Profile is not ros2" in str(exc) else None
        if profile is not None:
            raise InputError(f"{p} is an MCAP file but not a ROS bag (its profile is {profile!r}, not 'ros1' or "
                             "'ros2'; robosight's mcap sink writes such files): open it in Foxglove") from None
        raise InputError(f"cannot read bag {p}: {' '.join(str(exc).split())}") from None  # YAML errors span lines
    try:
        check_message_counts(reader, p)
    except BaseException:
        reader.close()
        raise
    return reader


def _mcap_profile(path: Path) -> str | None:
    """The profile in the header of the MCAP file at ``path`` (``ros2``, ``""`` for Foxglove's own...);
    None when it cannot be read."""
    try:
        from mcap.reader import make_reader

        with open(path, "rb") as f:
            return str(make_reader(f).get_header().profile)
    except Exception:  # not readable as MCAP, or mcap not installed: no better message than rosbags'
        return None


def _plausible_count(count: Any) -> bool:
    return isinstance(count, int) and not isinstance(count, bool) and 0 <= count <= MAX_BAG_MESSAGES


def _refuse_count(path: Path, count: Any, topic: str | None = None) -> None:
    where = "" if topic is None else f" on topic {topic}"
    raise InputError(f"bag {path}: metadata claims {count!r} messages{where} (a damaged index, mcap summary "
                     f"or metadata.yaml; at most {MAX_BAG_MESSAGES} are believed)")


def check_message_counts(reader: Any, path: Path) -> None:
    """:class:`InputError` naming the claim unless every count the open rosbags ``reader`` took from the
    bag's index, mcap summary or metadata.yaml (each connection's, each topic's sum, each bag's total) is
    an integer in ``0 ..`` :data:`MAX_BAG_MESSAGES`. rosbags passes metadata.yaml's values on unchecked
    (negative, a string, null), and sums them lazily, so this runs before anything else reads them."""
    for conn in reader.connections:
        if not _plausible_count(conn.msgcount):
            _refuse_count(path, conn.msgcount, conn.topic)
    for name, info in reader.topics.items():
        if not _plausible_count(info.msgcount):
            _refuse_count(path, info.msgcount, name)
    for bag in reader.readers:
        if not _plausible_count(bag.message_count):
            _refuse_count(path, bag.message_count)
    if not _plausible_count(reader.message_count):
        _refuse_count(path, reader.message_count)


def topics_of_type(reader: Any, msgtypes: tuple[str, ...]) -> list[str]:
    """Topics of the open ``reader`` whose message type is one of ``msgtypes``, sorted."""
    return sorted(name for name, info in reader.topics.items() if info.msgtype in msgtypes)


def _named_camera_topic(image_topic: str, info_topics: list[str]) -> str | None:
    parts = image_topic.strip("/").split("/")
    for k in range(len(parts) - 1, -1, -1):
        candidate = "/" + "/".join([*parts[:k], "camera_info"])
        if candidate in info_topics:
            return candidate
    return None


def camera_topic_for(image_topic: str, info_topics: list[str], other_images: Sequence[str] = ()) -> str | None:
    """The ``camera_info`` topic of ``image_topic`` by ROS' naming (``/ns/image_raw[/compressed]`` ->
    ``/ns/camera_info``, looked for in each parent namespace); else the only CameraInfo topic, unless by
    that naming it belongs to one of ``other_images``; else None."""
    named = _named_camera_topic(image_topic, info_topics)
    if named is not None or len(info_topics) != 1:
        return named
    taken = {_named_camera_topic(t, info_topics) for t in other_images}
    return None if info_topics[0] in taken else info_topics[0]


class BagSource:
    """Frames of one image topic of a ROS bag (see the module docstring).

    ``topic``: the image topic (default: the only image topic, not counting ``depth_topic``; several are
    an :class:`InputError` listing them). ``camera_topic``: its CameraInfo topic (default: by ROS' naming,
    see :func:`camera_topic_for`); ``camera`` overrides the bag's camera. ``depth_topic``: a ``16UC1`` (mm)
    or ``32FC1`` (m) ``sensor_msgs/Image`` topic paired with the colour frames within ``slop_s`` seconds.

    Raises :class:`InputError` for a missing or unreadable bag, a topic that does not exist or is not an
    image topic (the message lists the image topics), and, while iterating, for an image encoding that is
    not a colour image. A message whose bytes do not decode becomes a frame with ``image=None`` and
    ``error`` saying why.
    """

    def __init__(
        self,
        path: str | Path,
        topic: str | None = None,
        camera_topic: str | None = None,
        depth_topic: str | None = None,
        slop_s: float = 0.02,
        camera: CameraModel | None = None,
    ) -> None:
        self.slop_s = require_float("slop_s", slop_s, minimum=0.0)
        self.path = Path(path)
        self._reader = open_bag(self.path)
        try:
            images = topics_of_type(self._reader, IMAGE_TYPES)
            self.depth_topic = self._check_depth_topic(depth_topic, images)
            self.topic = self._pick_topic(topic, [t for t in images if t != self.depth_topic])
            self.camera_topic = self._pick_camera_topic(camera_topic, [t for t in images if t != self.topic])
            self.camera = camera if camera is not None else self._read_camera()
        except BaseException:
            self.close()
            raise
        info = self._reader.topics[self.topic]
        self.frame_count = int(info.msgcount)  # checked by open_bag: a damaged index's claim is refused there
        self.msgtype = info.msgtype
        self.name = f"{self.path}:{self.topic}"
        self.fps = self._rate(info)
        self.unpaired_colour = 0
        self._pairer: _Pairer | None = None
        self._depth: OrderedDict[int, NDArray[np.float32] | None] = OrderedDict()

    # ----- set-up ------------------------------------------------------------------------------------
    def _pick_topic(self, topic: str | None, images: list[str]) -> str:
        listed = ", ".join(images) or "none"
        if topic is None:
            if len(images) != 1:
                what = "has no image topic" if not images else f"has {len(images)} image topics; choose one"
                raise InputError(f"bag {self.path} {what} (image topics: {listed})")
            return images[0]
        if topic not in images:
            known = self._reader.topics.get(topic)
            why = "does not exist" if known is None else f"is a {known.msgtype} topic, not an image topic"
            raise InputError(f"topic {topic!r} {why} in bag {self.path} (image topics: {listed})")
        return topic

    def _check_depth_topic(self, depth_topic: str | None, images: list[str]) -> str | None:
        if depth_topic is None:
            return None
        raw = [t for t in images if self._reader.topics[t].msgtype == IMAGE_TYPE]
        if depth_topic not in raw:
            raise InputError(f"depth topic {depth_topic!r} is not a sensor_msgs/Image topic of bag {self.path} "
                             f"(raw image topics: {', '.join(raw) or 'none'})")
        return depth_topic

    def _pick_camera_topic(self, camera_topic: str | None, other_images: list[str]) -> str | None:
        infos = topics_of_type(self._reader, (CAMERA_INFO_TYPE,))
        if camera_topic is None:
            return camera_topic_for(self.topic, infos, other_images)
        if camera_topic not in infos:
            raise InputError(f"camera topic {camera_topic!r} is not a CameraInfo topic of bag {self.path} "
                             f"(CameraInfo topics: {', '.join(infos) or 'none'})")
        return camera_topic

    def _read_camera(self) -> CameraModel | None:
        """The camera of the first CameraInfo message on the camera topic (None if there is none)."""
        if self.camera_topic is None:
            return None
        conns = [c for c in self._reader.connections if c.topic == self.camera_topic]
        try:
            for conn, _, raw in self._reader.messages(connections=conns):
                return camera_info_to_model(self._reader.deserialize(raw, conn.msgtype))
        except InputError:
            raise
        except Exception as exc:  # rosbags' AnyReaderError, struct errors: a corrupt CameraInfo message
            raise InputError(f"bag {self.path}: the CameraInfo on {self.camera_topic} cannot be read: "
                             f"{' '.join(str(exc).split())}") from None
        return None

    def _rate(self, info: Any) -> float:
        """Mean message rate of the image topic over the bag (Hz); 0.0 with fewer than two messages."""
        n, span_ns = int(info.msgcount), int(self._reader.duration)
        return (n - 1) / (span_ns * 1e-9) if n > 1 and span_ns > 0 else 0.0

    # ----- reading -----------------------------------------------------------------------------------
    def __len__(self) -> int:
        return self.frame_count

    def _stamp(self, msg: Any, log_ns: int) -> float:
        t = stamp_to_seconds(msg.header.stamp)
        return t if t > 0 else log_ns * 1e-9

    def _decode(self, msg: Any) -> tuple[NDArray[np.uint8] | None, str]:
        try:
            if self.msgtype == COMPRESSED_TYPE:
                return compressed_to_array(msg), ""
            return image_to_bgr(msg), ""
        except FrameError as exc:
            return None, str(exc)

    def _messages(self) -> Iterator[tuple[str, float, Any]]:
        """(topic, stamp s, message) of the image and depth topics in the bag's order."""
        wanted = {self.topic, self.depth_topic} - {None}
        conns = [c for c in self._reader.connections if c.topic in wanted]
        deserialize = self._reader.deserialize
        for conn, log_ns, raw in self._reader.messages(connections=conns):
            try:
                msg = deserialize(raw, conn.msgtype)
            except Exception as exc:  # a corrupt message: a bad frame on the image topic, else dropped
                if conn.topic == self.topic:
                    yield conn.topic, log_ns * 1e-9, exc
                continue
            yield conn.topic, self._stamp(msg, log_ns), msg

    def __iter__(self) -> Iterator[Frame]:
        self.unpaired_colour = 0
        self._pairer = None
        self._depth.clear()
        index = 0
        if self.depth_topic is None:
            for _, t, msg in self._messages():
                yield self._frame(index, t, msg)
                index += 1
            return
        pairer = self._pairer = _Pairer(self.slop_s)
        for topic, t, msg in self._messages():
            if topic == self.depth_topic:
                pairer.add_depth(t, msg)
            else:
                pairer.add_colour(t, msg)
            for ct, cmsg, dmsg in pairer.ready():
                yield self._paired_frame(index, ct, cmsg, dmsg)
                index += 1
        for ct, cmsg, dmsg in pairer.finish():
            yield self._paired_frame(index, ct, cmsg, dmsg)
            index += 1

    def _frame(self, index: int, t: float, msg: Any) -> Frame:
        if isinstance(msg, Exception):
            image, error = None, f"message does not deserialize: {msg}"
        else:
            image, error = self._decode(msg)
        return Frame(image, t, index, self.camera, source=self.name, error=error)

    def _paired_frame(self, index: int, t: float, msg: Any, depth_msg: Any | None) -> Frame:
        depth = None
        if depth_msg is None:
            self.unpaired_colour += 1
        else:
            try:
                depth = image_msg_to_depth(depth_msg)
            except FrameError:
                depth = None
        self._depth[index] = depth
        while len(self._depth) > DEPTH_KEPT:
            self._depth.popitem(last=False)
        return self._frame(index, t, msg)

    @property
    def unpaired_depth(self) -> int:
        """Depth images of the last iteration that no colour frame took (so far)."""
        return self._pairer.unpaired_depth if self._pairer is not None else 0

    def depth_for(self, frame: Frame) -> NDArray[np.float32] | None:
        """The depth image (H, W) float32 metres paired with ``frame`` (one of the last
        :data:`DEPTH_KEPT` frames of this source), or None when it has none."""
        return self._depth.get(frame.index)

    def close(self) -> None:
        reader, self._reader = getattr(self, "_reader", None), None
        if reader is not None:
            reader.close()


class _Pairer:
    """Approximate-time pairing of colour and depth messages that arrive roughly in stamp order: a colour
    message waits until a depth message later than its stamp + slop arrived (or the stream ended), then
    takes the unused depth message nearest in time within the slop."""

    def __init__(self, slop_s: float) -> None:
        self.slop_s = slop_s
        self.colour: deque[tuple[float, Any]] = deque()
        self.depth: deque[tuple[float, Any, bool]] = deque()  # (t, msg, used)
        self.latest_depth = -np.inf
        self.unpaired_depth = 0

    def add_colour(self, t: float, msg: Any) -> None:
        self.colour.append((t, msg))

    def add_depth(self, t: float, msg: Any) -> None:
        self.depth.append((t, msg, False))
        self.latest_depth = max(self.latest_depth, t)

    def _match(self, t: float) -> Any | None:
        best, best_dt = -1, np.inf
        for k, (td, _, used) in enumerate(self.depth):
            dt = abs(td - t)
            if not used and dt <= self.slop_s and dt < best_dt:
                best, best_dt = k, dt
        if best < 0:
            return None
        td, msg, _ = self.depth[best]
        self.depth[best] = (td, msg, True)
        return msg

    def _drop_old_depth(self, before: float) -> None:
        while self.depth and self.depth[0][0] < before - self.slop_s:
            if not self.depth[0][2]:
                self.unpaired_depth += 1
            self.depth.popleft()

    def ready(self) -> Iterator[tuple[float, Any, Any | None]]:
        while self.colour and (self.latest_depth > self.colour[0][0] + self.slop_s or len(self.colour) > MAX_WAITING):
            t, msg = self.colour.popleft()
            yield t, msg, self._match(t)
            self._drop_old_depth(t)

    def finish(self) -> Iterator[tuple[float, Any, Any | None]]:
        while self.colour:
            t, msg = self.colour.popleft()
            yield t, msg, self._match(t)
        self.unpaired_depth += sum(1 for _, _, used in self.depth if not used)
        self.depth.clear()
