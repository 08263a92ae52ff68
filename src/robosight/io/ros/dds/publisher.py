"""Publishing ROS 2 topics over Cyclone DDS: one topic (:class:`Ros2Publisher`) or a pipeline's frames
and detections (:class:`DdsSink`).

A ROS 2 node on the same domain (``ROS_DOMAIN_ID``) with rmw_cyclonedds sees these as ordinary topics
(``ros2 topic echo /robosight/image``), provided its Cyclone configuration also reaches 127.0.0.1: the
default participant here is loopback-only (see :mod:`robosight.io.ros.dds.participant`).
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

from robosight.errors import InputError, require_float
from robosight.frames import Frame, Result
from robosight.io.ros.dds.participant import (
    cyclonedds,
    open_participant,
    open_topic,
    require_message_type,
    ros2_default_qos,
    wait_for_matches,
)

if TYPE_CHECKING:
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.qos import Qos

__all__ = ["DdsSink", "Ros2Publisher"]


class Ros2Publisher:
    """A writer of one ROS 2 topic (``/camera/image_raw`` is DDS topic ``rt/camera/image_raw``) carrying
    ``msg_type``, a class of :mod:`robosight.io.ros.dds.idl`.

    ``participant``: share one (see :func:`~robosight.io.ros.dds.participant.open_participant`); by
    default a loopback-only participant of ``domain_id`` is opened. ``qos``: ROS 2's default (reliable,
    keep last 10, volatile) unless given. :meth:`close` releases the writer (a reader sees it leave)."""

    def __init__(self, topic: str, msg_type: type, *, domain_id: int = 0, participant: DomainParticipant | None = None,
                 qos: Qos | None = None, loopback: bool = True) -> None:
        dds = cyclonedds()
        require_message_type(msg_type)
        self.topic = topic
        self.msg_type = msg_type
        self.count = 0
        qos = qos if qos is not None else ros2_default_qos()
        self._participant, self._topic = open_topic(topic, msg_type, qos, participant, domain_id, loopback)
        self._writer: Any = dds.pub.DataWriter(self._participant, self._topic, qos=qos)

    def publish(self, msg: Any) -> None:
        """Write one message (blocks while a reliable reader's queue is full, up to the QoS' blocking time)."""
        if not isinstance(msg, self.msg_type):
            raise InputError(f"topic {self.topic} carries {self.msg_type.__name__}, got {type(msg).__name__}")
        if self._writer is None:
            raise InputError(f"publisher of {self.topic} is closed")
        self._writer.write(msg)
        self.count += 1

    @property
    def subscriber_count(self) -> int:
        """How many DDS readers currently match this writer (0 after :meth:`close`)."""
        if self._writer is None:
            return 0
        return int(self._writer.get_publication_matched_status().current_count)

    def wait_for_subscribers(self, count: int = 1, timeout_s: float = 5.0) -> bool:
        """Wait (at most ``timeout_s``) until ``count`` readers match; whether they did."""
        return wait_for_matches(lambda: self.subscriber_count, count, timeout_s)

    def wait_for_acks(self, timeout_s: float = 1.0) -> bool:
        """Wait (at most ``timeout_s``) until every matched reliable reader acknowledged what was written."""
        if self._writer is None:
            return True
        dds = cyclonedds()
        return bool(self._writer.wait_for_acks(dds.util.duration(seconds=require_float("timeout_s", timeout_s, 0.0))))

    def close(self) -> None:
        """Release the writer and topic (and the participant if this publisher opened it)."""
        self._writer = self._topic = self._participant = None


class DdsSink:
    """A pipeline sink publishing every frame as sensor_msgs/Image (``bgr8``; or CompressedImage when
    ``compressed`` is ``"jpeg"`` or ``"png"``) on ``image_topic`` and, when a stage filled
    ``result.detections``, a vision_msgs/Detection2DArray on ``detections_topic`` (see
    :mod:`robosight.io.ros.dds.convert` for the box convention). Either topic may be ``None`` (not
    published). Frames without an image are skipped and counted (:attr:`skipped`).

    ``stamp``: ``"frame"`` stamps messages with the frame's ``t`` (the source's clock), ``"wall"`` with
    the time of publishing (what ROS nodes syncing with TF expect from a live camera). ``class_names``
    are taken from the detections. :meth:`close` releases everything (the runner calls it always).
    """

    def __init__(self, image_topic: str | None = "/robosight/image",
                 detections_topic: str | None = "/robosight/detections", *, frame_id: str = "camera",
                 domain_id: int = 0, loopback: bool = True, compressed: str | None = None,
                 stamp: str = "frame", qos: Qos | None = None) -> None:
        if image_topic is None and detections_topic is None:
            raise InputError("DdsSink needs an image topic, a detections topic or both")
        if compressed not in (None, "jpeg", "png"):
            raise InputError(f"compressed must be None, 'jpeg' or 'png', got {compressed!r}")
        if stamp not in ("frame", "wall"):
            raise InputError(f"stamp must be 'frame' or 'wall', got {stamp!r}")
        from robosight.io.ros.dds import idl

        self.frame_id = frame_id
        self.compressed = compressed
        self.stamp = stamp
        self.count = 0
        self.skipped = 0
        participant = open_participant(domain_id, loopback)
        image_type = idl.CompressedImage if compressed else idl.Image
        self.image: Ros2Publisher | None = None if image_topic is None else Ros2Publisher(
            image_topic, image_type, participant=participant, qos=qos)
        self.detections: Ros2Publisher | None = None if detections_topic is None else Ros2Publisher(
            detections_topic, idl.Detection2DArray, participant=participant, qos=qos)

    def write(self, frame: Frame, result: Result) -> None:
        """Publish ``frame``'s image and ``result.detections`` (see the class)."""
        from robosight.io.ros.dds import convert

        if frame.image is None:
            self.skipped += 1
            return
        t = time.time() if self.stamp == "wall" else float(frame.t)
        if self.image is not None:
            msg = (convert.compressed_msg(frame.image, t, self.frame_id, self.compressed) if self.compressed
                   else convert.image_msg(frame.image, t, self.frame_id))
            self.image.publish(msg)
        if self.detections is not None and result.detections is not None:
            self.detections.publish(convert.detections_msg(result.detections, t, self.frame_id))
        self.count += 1

    def close(self) -> None:
        """Release the writers (safe to call twice)."""
        for pub in (self.image, self.detections):
            if pub is not None:
                pub.close()
        self.image = self.detections = None
