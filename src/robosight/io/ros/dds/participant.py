"""A Cyclone DDS participant the way ROS 2 sees one: topic names, default QoS, loopback discovery.

- Topic names: a ROS 2 topic ``/camera/image_raw`` is the DDS topic ``rt/camera/image_raw``
  (:func:`dds_topic_name`), as rmw_cyclonedds names it.
- QoS: ROS 2's default for publishers and subscriptions (:func:`ros2_default_qos`): reliable, keep
  last 10, volatile.
- Discovery: by default a participant talks on the loopback interface only (127.0.0.1, no multicast,
  unicast peer 127.0.0.1): nothing leaves the machine unless ``loopback=False``, which uses Cyclone's
  own configuration (``CYCLONEDDS_URI`` or its defaults). The configuration is given to the domain
  (:class:`cyclonedds.domain.Domain`), not through a process-wide environment variable.

Cyclone accepts one configuration per domain id per process, so the first participant of a domain id
fixes it: asking for a loopback participant on a domain id already opened with another configuration
in this process is an :class:`InputError`.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from robosight.errors import InputError, MissingDependencyError, require_float, require_int

if TYPE_CHECKING:
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.qos import Qos

__all__ = ["LOOPBACK_CONFIG", "dds_topic_name", "loopback_config", "open_participant", "ros2_default_qos",
           "open_topic", "require_message_type", "wait_for_matches"]

#: Cyclone DDS configuration (11.x schema) confining discovery and data to 127.0.0.1.
LOOPBACK_CONFIG = (
    '<CycloneDDS><Domain id="any">'
    "<General><Interfaces><NetworkInterface address=\"127.0.0.1\"/></Interfaces>"
    "<AllowMulticast>false</AllowMulticast></General>"
    "<Discovery><ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>{max_index}</MaxAutoParticipantIndex>"
    '<Peers><Peer address="127.0.0.1"/></Peers></Discovery>'
    # A 640x480 bgr8 image is 0.9 MB: ask for room for a few in the receive socket (the kernel caps
    # it at net.core.rmem_max; "min" of 0 accepts whatever it grants).
    # A writer stops for acknowledgements once this much is unacknowledged (Cyclone's default, 500 kB,
    # is less than one such image, which makes every unpaced write wait a round trip).
    '<Internal><SocketReceiveBufferSize min="0B" max="{receive_buffer}"/>'
    "<Watermarks><WhcHigh>{receive_buffer}</WhcHigh><WhcHighInit>{receive_buffer}</WhcHighInit></Watermarks></Internal>"
    "</Domain></CycloneDDS>"
)

_lock = threading.Lock()
# Domains this process created, by id, and whether they are loopback-only: kept for the life of the
# process because deleting a Domain deletes every participant in it.
_domains: dict[int, tuple[Any, bool]] = {}


def cyclonedds() -> Any:
    """The ``cyclonedds`` package, or :class:`MissingDependencyError` naming the ``dds`` extra."""
    try:
        import cyclonedds
        import cyclonedds.domain  # noqa: F401 - load the submodules used through the package
        import cyclonedds.pub  # noqa: F401
        import cyclonedds.qos  # noqa: F401
        import cyclonedds.sub  # noqa: F401
        import cyclonedds.topic  # noqa: F401
        import cyclonedds.util  # noqa: F401
    except ImportError:
        raise MissingDependencyError("cyclonedds", "dds", "ROS 2 topics over DDS") from None
    return cyclonedds


def loopback_config(max_participants: int = 32, receive_buffer: str = "4MiB") -> str:
    """:data:`LOOPBACK_CONFIG` allowing ``max_participants`` participants per domain on this host.

    Without multicast each participant takes a port from a participant index, and peers are found by
    probing the ports of indices ``0 .. max_participants - 1`` on 127.0.0.1. ``receive_buffer``: the
    socket receive buffer Cyclone asks for (a Cyclone size such as ``4MiB``)."""
    n = require_int("max_participants", max_participants, 1)
    return LOOPBACK_CONFIG.format(max_index=n - 1, receive_buffer=receive_buffer)


def dds_topic_name(ros_topic: str) -> str:
    """The DDS topic of a ROS 2 topic: ``/camera/image_raw`` (or ``camera/image_raw``) ->
    ``rt/camera/image_raw``. :class:`InputError` on an empty name, whitespace or ``//``."""
    name = str(ros_topic).strip("/")
    if not name or any(c.isspace() for c in name) or "//" in name or "~" in name:
        raise InputError(f"not a ROS 2 topic name: {ros_topic!r} (like /camera/image_raw)")
    return f"rt/{name}"


def ros2_default_qos(depth: int = 10, keep_all: bool = False, max_blocking_s: float = 0.1) -> Qos:
    """ROS 2's default QoS profile: reliable (writes block up to ``max_blocking_s`` when a reader's
    queue is full), keep last ``depth`` (or keep all), volatile."""
    dds = cyclonedds()
    Policy = dds.qos.Policy
    history = Policy.History.KeepAll if keep_all else Policy.History.KeepLast(require_int("depth", depth, 1))
    blocking = dds.util.duration(seconds=float(max_blocking_s))
    return dds.qos.Qos(Policy.Reliability.Reliable(max_blocking_time=blocking), history,
                       Policy.Durability.Volatile)


def _ensure_domain(dds: Any, domain_id: int, loopback: bool) -> None:
    with _lock:
        known = _domains.get(domain_id)
        if known is not None:
            if known[1] != loopback:
                raise InputError(f"DDS domain {domain_id} is already open in this process "
                                 f"{'with' if known[1] else 'without'} loopback-only discovery")
            return
        config = loopback_config() if loopback else None
        _domains[domain_id] = (dds.domain.Domain(domain_id, config), loopback)


def open_participant(domain_id: int = 0, loopback: bool = True) -> DomainParticipant:
    """A participant in ROS 2 domain ``domain_id`` (``ROS_DOMAIN_ID``, 0..232); loopback-only unless
    ``loopback=False`` (see the module). Dropping every reference to it deletes it."""
    domain_id = require_int("domain_id", domain_id, 0)
    if domain_id > 232:
        raise InputError(f"domain_id must be in 0..232, got {domain_id}")
    dds = cyclonedds()
    _ensure_domain(dds, domain_id, bool(loopback))
    return dds.domain.DomainParticipant(domain_id)


def wait_for_matches(matched: Callable[[], int], count: int, timeout_s: float) -> bool:
    """Poll ``matched()`` (a reader's or writer's matched count) every 10 ms until it reaches ``count``,
    for at most ``timeout_s``; whether it did."""
    deadline = time.monotonic() + require_float("timeout_s", timeout_s, 0.0)
    while matched() < count:
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.01)
    return True


def require_message_type(msg_type: type) -> None:
    """:class:`InputError` unless ``msg_type`` is a DDS message class (one of :mod:`robosight.io.ros.dds.idl`)."""
    if not hasattr(msg_type, "__idl_typename__"):
        raise InputError(f"{msg_type!r} is not a DDS message type (use robosight.io.ros.dds.idl)")


def open_topic(topic: str, msg_type: type, qos: Qos, participant: DomainParticipant | None, domain_id: int,
               loopback: bool) -> tuple[Any, Any]:
    """``(participant, DDS topic)`` of ROS 2 topic ``topic`` carrying ``msg_type``: on ``participant``, or on
    a new one of ``domain_id`` (see :func:`open_participant`) when it is None."""
    dds = cyclonedds()
    p = participant if participant is not None else open_participant(domain_id, loopback)
    return p, dds.topic.Topic(p, dds_topic_name(topic), msg_type, qos=qos)
