"""rclpy.node stand-in: a :class:`Node` with the calls the robosight node makes (and ``set_parameters``,
which ``ros2 param set`` ends in)."""

from __future__ import annotations

from typing import Any

from rcl_interfaces.msg import SetParametersResult

import rclpy
from rclpy.parameter import Parameter


class _Logger:
    def __init__(self) -> None:
        self.lines: list[tuple[str, str]] = []

    def _log(self, level: str, msg: str, **kwargs: Any) -> None:
        self.lines.append((level, str(msg)))

    def debug(self, msg: str, **kw: Any) -> None:
        self._log("debug", msg, **kw)

    def info(self, msg: str, **kw: Any) -> None:
        self._log("info", msg, **kw)

    def warning(self, msg: str, **kw: Any) -> None:
        self._log("warning", msg, **kw)

    def error(self, msg: str, **kw: Any) -> None:
        self._log("error", msg, **kw)


class _Subscription:
    def __init__(self, msg_type: type, topic: str, callback: Any) -> None:
        self.msg_type, self.topic, self.callback = msg_type, topic, callback
        self.queue: list[Any] = []


class _Publisher:
    def __init__(self, msg_type: type, topic: str) -> None:
        self.msg_type, self.topic = msg_type, topic

    def publish(self, msg: Any) -> None:
        if not isinstance(msg, self.msg_type):
            raise TypeError(f"Expected {self.msg_type.__name__}, got {type(msg).__name__}")
        rclpy.BUS.publish(self.topic, msg)


class Node:
    def __init__(self, node_name: str, *, parameter_overrides: list[Parameter] | None = None, **kwargs: Any) -> None:
        if not rclpy.ok():
            raise RuntimeError("rclpy.init() has not been called")
        self._name = node_name
        self._parameters: dict[str, Parameter] = {}
        self._overrides = {p.name: p for p in parameter_overrides or []}
        self._callbacks: list[Any] = []
        self._subscriptions: list[_Subscription] = []
        self._publishers: list[_Publisher] = []
        self._logger = _Logger()

    def get_name(self) -> str:
        return self._name

    def get_logger(self) -> _Logger:
        return self._logger

    def create_subscription(self, msg_type: type, topic: str, callback: Any, qos_profile: Any, **kw: Any) -> _Subscription:
        sub = _Subscription(msg_type, topic, callback)
        self._subscriptions.append(sub)
        rclpy.BUS.subscriptions.append(sub)
        return sub

    def create_publisher(self, msg_type: type, topic: str, qos_profile: Any, **kw: Any) -> _Publisher:
        pub = _Publisher(msg_type, topic)
        self._publishers.append(pub)
        return pub

    def declare_parameter(self, name: str, value: Any = None, descriptor: Any = None,
                          ignore_override: bool = False) -> Parameter:
        if name in self._parameters:
            raise RuntimeError(f"parameter '{name}' has already been declared")
        param = self._overrides.get(name) if not ignore_override else None
        param = Parameter(name, value=value) if param is None else param
        self._parameters[name] = param
        return param

    def get_parameter(self, name: str) -> Parameter:
        if name not in self._parameters:
            raise RuntimeError(f"parameter '{name}' is not declared")
        return self._parameters[name]

    def has_parameter(self, name: str) -> bool:
        return name in self._parameters

    def add_on_set_parameters_callback(self, callback: Any) -> None:
        self._callbacks.insert(0, callback)

    def set_parameters(self, parameters: list[Parameter]) -> list[SetParametersResult]:
        """Each parameter set on its own, as rclpy's ``set_parameters`` does: every callback must accept it."""
        results = []
        for p in parameters:
            result = SetParametersResult(successful=p.name in self._parameters,
                                         reason="" if p.name in self._parameters else "parameter not declared")
            for cb in self._callbacks:
                if result.successful:
                    result = cb([p])
            if result.successful:
                self._parameters[p.name] = p
            results.append(result)
        return results

    def destroy_node(self) -> None:
        for sub in self._subscriptions:
            if sub in rclpy.BUS.subscriptions:
                rclpy.BUS.subscriptions.remove(sub)
        self._subscriptions.clear()
