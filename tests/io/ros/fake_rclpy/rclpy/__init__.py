"""A stand-in for rclpy with only what :mod:`robosight.io.ros.node` uses: ``init``, ``ok``, ``shutdown``,
``spin_once``, :class:`rclpy.node.Node` (subscriptions, publishers, parameters and the set-parameters
callback), :mod:`rclpy.parameter` and :mod:`rclpy.qos`. No executor, no middleware, no QoS: a publish
goes into :data:`BUS`, which hands it to every subscription of that topic on the next ``spin_once`` of
the subscribing node. ``BUS`` is this stand-in's test hook, not rclpy API."""

from __future__ import annotations

from collections import defaultdict
from typing import Any


class Bus:
    """Every topic's published messages (``published[topic]``), and what each subscription still has to
    receive."""

    def __init__(self) -> None:
        self.published: dict[str, list[Any]] = defaultdict(list)
        self.subscriptions: list[Any] = []
        self.init_args: list[str] | None = None  # what the last rclpy.init() was given

    def publish(self, topic: str, msg: Any) -> None:
        self.published[topic].append(msg)
        for sub in self.subscriptions:
            if sub.topic == topic:
                if not isinstance(msg, sub.msg_type):
                    raise TypeError(f"{topic}: a {type(msg).__name__} published to a {sub.msg_type.__name__} subscription")
                sub.queue.append(msg)


BUS = Bus()
_context = {"ok": False}


def init(*, args: list[str] | None = None, context: Any = None) -> None:
    if _context["ok"]:
        raise RuntimeError("rclpy.init() has already been called")
    _context["ok"] = True
    BUS.init_args = None if args is None else list(args)


def ok(*, context: Any = None) -> bool:
    return bool(_context["ok"])


def shutdown(*, context: Any = None) -> None:
    if not _context["ok"]:
        raise RuntimeError("rclpy.shutdown() called before rclpy.init()")
    _context["ok"] = False


def spin_once(node: Any, *, executor: Any = None, timeout_sec: float | None = None) -> None:
    """Run the callback of one waiting message of ``node``'s subscriptions, if any."""
    for sub in node._subscriptions:
        if sub.queue:
            sub.callback(sub.queue.pop(0))
            return
