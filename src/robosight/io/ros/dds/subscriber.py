"""Reading live ROS 2 topics over Cyclone DDS (no rclpy): any message type (:class:`Ros2Subscriber`),
or images as a robosight source (:class:`DdsImageSource`)."""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

from robosight.errors import FrameError, InputError, require_float, require_int
from robosight.frames import Frame
from robosight.io.ros.dds.participant import (
    cyclonedds,
    open_topic,
    require_message_type,
    ros2_default_qos,
    wait_for_matches,
)

if TYPE_CHECKING:
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.qos import Qos

    from robosight.camera import CameraModel

__all__ = ["DdsImageSource", "Ros2Subscriber", "Sample"]

#: How long one wait for data lasts, so that :meth:`DdsImageSource.close` and Ctrl-C are seen promptly.
_WAIT_SLICE_S = 0.1


class Sample:
    """One taken sample: ``msg`` (None when its CDR did not decode) and ``error`` (why not)."""

    __slots__ = ("error", "msg")

    def __init__(self, msg: Any, error: str = "") -> None:
        self.msg = msg
        self.error = error


class Ros2Subscriber:
    """A reader of one ROS 2 topic (``/a/b`` is DDS topic ``rt/a/b``) carrying ``msg_type`` (a class of
    :mod:`robosight.io.ros.dds.idl`). ``participant``, ``qos`` and ``loopback`` as for
    :class:`~robosight.io.ros.dds.publisher.Ros2Publisher` (default ROS 2 QoS with keep-last ``depth``).

    :meth:`take` never raises on what a writer sent: a sample whose bytes do not decode is returned
    with ``msg=None`` and an ``error``; dispose/unregister notices (a writer leaving) are dropped."""

    def __init__(self, topic: str, msg_type: type, *, domain_id: int = 0, participant: DomainParticipant | None = None,
                 qos: Qos | None = None, loopback: bool = True, depth: int = 10) -> None:
        dds = cyclonedds()
        require_message_type(msg_type)
        self.topic = topic
        self.msg_type = msg_type
        qos = qos if qos is not None else ros2_default_qos(depth)
        self._participant, self._topic = open_topic(topic, msg_type, qos, participant, domain_id, loopback)
        self._reader: Any = dds.sub.DataReader(self._participant, self._topic, qos=qos)
        self._waitset: Any = dds.core.WaitSet(self._participant)
        self._waitset.attach(dds.core.ReadCondition(
            self._reader, dds.core.SampleState.Any | dds.core.ViewState.Any | dds.core.InstanceState.Any))

    @property
    def closed(self) -> bool:
        return self._reader is None

    def take(self, max_samples: int = 1) -> list[Sample]:
        """Up to ``max_samples`` samples waiting now, oldest first, without blocking."""
        if self._reader is None:
            raise InputError(f"subscriber of {self.topic} is closed")
        dds = cyclonedds()
        out: list[Sample] = []
        for _ in range(require_int("max_samples", max_samples, 1)):
            try:
                samples = self._reader.take(N=1)  # one at a time: a bad sample spoils only itself
            except dds.core.DDSException:
                raise
            except Exception as exc:  # noqa: BLE001 - any bytes a writer sends must not end the stream
                out.append(Sample(None, f"malformed CDR ({type(exc).__name__})"))
                continue
            if not samples:
                break
            if isinstance(samples[0], self.msg_type):
                out.append(Sample(samples[0]))
        return out

    def wait(self, timeout_s: float) -> bool:
        """Block up to ``timeout_s`` until a sample may be waiting; whether one may."""
        if self._reader is None:
            return False
        dds = cyclonedds()
        return self._waitset.wait(dds.util.duration(seconds=require_float("timeout_s", timeout_s, 0.0))) > 0

    def receive(self, timeout_s: float = 5.0) -> Any:
        """The next decodable message, waiting at most ``timeout_s``; None on timeout."""
        deadline = time.monotonic() + require_float("timeout_s", timeout_s, 0.0)
        while True:
            for sample in self.take():
                if sample.msg is not None:
                    return sample.msg
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            self.wait(min(left, _WAIT_SLICE_S))

    @property
    def publisher_count(self) -> int:
        """How many DDS writers currently match this reader."""
        if self._reader is None:
            return 0
        return int(self._reader.get_subscription_matched_status().current_count)

    def wait_for_publishers(self, count: int = 1, timeout_s: float = 5.0) -> bool:
        """Wait (at most ``timeout_s``) until ``count`` writers match; whether they did."""
        return wait_for_matches(lambda: self.publisher_count, count, timeout_s)

    def matched_writers(self) -> list[tuple[str, str]]:
        """(DDS topic name, DDS type name) of every writer matched now, as that writer announced them."""
        if self._reader is None:
            return []
        found = []
        for handle in self._reader.get_matched_publications():
            data = self._reader.get_matched_publication_data(handle)
            if data is not None:
                found.append((str(data.topic_name), str(data.type_name)))
        return found

    def close(self) -> None:
        """Release the reader (and the participant if this subscriber opened it); safe to call twice."""
        self._waitset = self._reader = self._topic = self._participant = None


class DdsImageSource:
    """Frames from a ROS 2 topic of sensor_msgs/Image (or CompressedImage with ``compressed=True``).

    Each message becomes a :class:`~robosight.frames.Frame`: ``image`` BGR ``uint8`` (see
    :func:`~robosight.io.ros.dds.convert.image_from_msg` for the encodings), ``t`` = the header stamp in
    seconds, ``index`` counting received messages, ``source`` = ``dds:<topic>``. A message that cannot
    be decoded (unsupported encoding, too little data, malformed CDR, undecodable JPEG) is yielded with
    ``image=None`` and ``error`` saying why, and counted in :attr:`bad_frames` (by reason in
    :attr:`bad_reasons`).

    The stream ends after ``max_frames`` messages, after ``idle_timeout_s`` seconds without a message
    (``None``: wait forever; the first wait counts too), or at :meth:`close`. ``depth``: the reader's
    keep-last queue (ROS 2 default 10); ``qos`` replaces the whole profile. ``fps`` is 0 (unknown).
    """

    def __init__(self, topic: str, *, compressed: bool = False, domain_id: int = 0, loopback: bool = True,
                 camera: CameraModel | None = None, idle_timeout_s: float | None = 5.0,
                 max_frames: int | None = None, depth: int = 10, qos: Qos | None = None,
                 participant: DomainParticipant | None = None) -> None:
        from robosight.io.ros.dds import idl

        self.topic = topic
        self.name = f"dds:{topic}"
        self.camera = camera
        self.fps = 0.0
        self.compressed = bool(compressed)
        self.idle_timeout_s = None if idle_timeout_s is None else require_float("idle_timeout_s", idle_timeout_s, 0.0)
        self.max_frames = None if max_frames is None else require_int("max_frames", max_frames, 1)
        self.received = 0
        self.bad_frames = 0
        self.bad_reasons: Counter[str] = Counter()
        self._interrupted = False
        self.subscriber = Ros2Subscriber(topic, idl.CompressedImage if self.compressed else idl.Image,
                                         domain_id=domain_id, participant=participant, qos=qos,
                                         loopback=loopback, depth=depth)

    def _frame(self, sample: Sample, index: int) -> Frame:
        from robosight.io.ros.dds import convert

        image, t, error, msg = None, 0.0, sample.error, sample.msg
        if msg is not None:
            t = convert.seconds(msg.header.stamp)
            try:
                image = convert.image_from_compressed(msg) if self.compressed else convert.image_from_msg(msg)
            except FrameError as exc:
                error = str(exc)
        if image is None:
            self.bad_frames += 1
            self.bad_reasons[error] += 1
        return Frame(image, t, index, self.camera, source=self.name, error=error)

    def interrupt(self) -> None:
        """End iteration within a wait slice, even while no sample comes; safe in a signal handler (it only
        sets a flag). :meth:`close` still has to be called."""
        self._interrupted = True

    def _more(self) -> bool:
        return (not self.subscriber.closed and not self._interrupted
                and (self.max_frames is None or self.received < self.max_frames))

    def __iter__(self) -> Iterator[Frame]:
        last = time.monotonic()
        while self._more():
            samples = self.subscriber.take()
            if samples:
                last = time.monotonic()
                self.received += 1
                yield self._frame(samples[0], self.received - 1)
                continue
            idle = time.monotonic() - last
            if self.idle_timeout_s is not None and idle >= self.idle_timeout_s:
                return
            left = _WAIT_SLICE_S if self.idle_timeout_s is None else min(_WAIT_SLICE_S, self.idle_timeout_s - idle)
            self.subscriber.wait(left)

    def close(self) -> None:
        """Stop the stream and release the reader (and the participant if this source opened it)."""
        self.subscriber.close()
