"""Joint stream: the time :meth:`~robosight.io.joint_stream.JointStreamServer.send` takes per message
with N stalled clients (connected, never reading) against none, measured in the same run.

Two loopback servers run side by side, each with one reading
:class:`~robosight.io.joint_stream.JointStreamReceiver`; one of them also has the stalled clients (4 KiB
receive buffers, so their sockets fill after a few messages). Messages go to both servers alternately,
one ``send()`` timed at a time (the order swapped every message), so machine load hits both alike. The
stalled clients' ``send_timeout_s`` is long, so they stay connected and stalled throughout: what is
measured is whether a publisher pays for readers that stopped. The bench asserts nothing about times;
it reports them (:func:`format_joint_stream_report`).
"""

from __future__ import annotations

import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from robosight.environment import environment, environment_line
from robosight.errors import InputError, RobosightError
from robosight.io.joint_stream import (
    JointStreamReceiver,
    JointStreamServer,
    encode_message,
    joint_message,
)
from robosight.tables import finite_percentile, format_cell

_WAIT_S = 10.0  # bound on every setup and drain wait


@dataclass
class SendTiming:
    """``send()`` times (microseconds, one per message) on one server, and what its clients saw."""

    label: str
    stalled_clients: int
    us_per_send: list[float]
    dropped: int = 0  # messages dropped from clients' queues
    reader_received: int = 0  # messages the reading receiver got
    stalled_connected_at_end: int = 0

    @property
    def median_us(self) -> float:
        return finite_percentile(self.us_per_send, 50)

    @property
    def p99_us(self) -> float:
        return finite_percentile(self.us_per_send, 99)

    @property
    def max_us(self) -> float:
        return max(self.us_per_send, default=float("nan"))


@dataclass
class JointStreamBenchReport:
    n_messages: int
    message_bytes: int
    queue_size: int
    baseline: SendTiming
    stalled: SendTiming
    environment: dict[str, str] = field(default_factory=dict)


def _message(index: int, pad: str) -> dict[str, Any]:
    return joint_message(index / 30.0, index, [0.001 * index, -0.5, 1.0, 0.25, 0.0, 0.1],
                         T_cam_base=np.eye(4), end_effector_xyz_m=[0.3, 0.0, 0.4], quality={"pad": pad})


def _stalled_client(port: int) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # before connect: the window stays small
    s.settimeout(_WAIT_S)
    s.connect(("127.0.0.1", port))
    return s


def _wait(predicate: Callable[[], bool], what: str) -> None:
    deadline = time.monotonic() + _WAIT_S
    while not predicate():
        if time.monotonic() > deadline:
            raise RobosightError(f"joint stream bench: {what} within {_WAIT_S:g} s")
        time.sleep(0.01)


def _drain(rx: JointStreamReceiver, n_messages: int) -> None:
    # The reader may fall behind too (its oldest messages are dropped): wait until it has everything or has
    # stopped advancing, bounded.
    deadline = time.monotonic() + _WAIT_S
    last = -1
    while rx.received != last and rx.received < n_messages and time.monotonic() < deadline:
        last = rx.received
        rx.wait_for(n_messages, 0.3)


def run_joint_stream_bench(n_messages: int = 2000, n_stalled: int = 8, payload_bytes: int = 20_000,
                           queue_size: int = 64) -> JointStreamBenchReport:
    """Time ``n_messages`` sends (each message padded to about ``payload_bytes`` bytes) on a server with
    ``n_stalled`` stalled clients and on one with none, alternately, in one run (see the module docstring).
    :class:`InputError` for counts out of range; :class:`RobosightError` if the loopback setup fails."""
    if n_messages < 10 or not 1 <= n_stalled < 64 or not 0 <= payload_bytes <= 500_000:
        raise InputError("n_messages must be >= 10, n_stalled in 1..63, payload_bytes in 0..500000")
    pad = "x" * payload_bytes
    message_bytes = len(encode_message(_message(n_messages - 1, pad)))
    servers = {
        "baseline": JointStreamServer(queue_size=queue_size, max_clients=n_stalled + 1),
        "stalled": JointStreamServer(queue_size=queue_size, max_clients=n_stalled + 1, send_timeout_s=3600.0),
    }
    readers: dict[str, JointStreamReceiver] = {}
    stalled: list[socket.socket] = []
    times: dict[str, list[float]] = {k: [] for k in servers}
    try:
        for k, srv in servers.items():
            readers[k] = JointStreamReceiver("127.0.0.1", srv.port)
        stalled = [_stalled_client(servers["stalled"].port) for _ in range(n_stalled)]
        _wait(lambda: servers["baseline"].clients == 1 and servers["stalled"].clients == n_stalled + 1,
              "clients did not connect")
        order = list(servers)
        for i in range(n_messages):
            msg = _message(i, pad)
            for k in order if i % 2 == 0 else order[::-1]:
                a = time.perf_counter()
                servers[k].send(msg)
                times[k].append(1e6 * (time.perf_counter() - a))
        for rx in readers.values():
            _drain(rx, n_messages)
        timings = {
            k: SendTiming(
                "no stalled clients" if k == "baseline" else f"{n_stalled} stalled clients",
                0 if k == "baseline" else n_stalled, times[k], servers[k].dropped, readers[k].received,
                0 if k == "baseline" else servers[k].clients - 1,
            )
            for k in servers
        }
    finally:
        for rx in readers.values():
            rx.close()
        for s in stalled:
            s.close()
        for srv in servers.values():
            srv.close()
    return JointStreamBenchReport(n_messages, message_bytes, queue_size, timings["baseline"], timings["stalled"],
                                  environment())


def format_joint_stream_report(rep: JointStreamBenchReport) -> str:
    """Markdown: per-message ``send()`` time with the stalled clients and without, their ratio, what the
    readers got, and the machine."""
    b, s = rep.baseline, rep.stalled

    def ratio(x: float, y: float) -> str:
        return format_cell(y / x, 2) + "x" if np.isfinite(x) and np.isfinite(y) and x > 0 else "–"

    lines = [
        f"# Joint stream: send() time per message, {s.stalled_clients} stalled clients vs none",
        "",
        (f"{rep.n_messages} messages of {rep.message_bytes} bytes, alternated between two loopback servers "
         f"(queue_size {rep.queue_size}), each with one reading receiver; one server also has "
         f"{s.stalled_clients} clients that never read (4 KiB receive buffers). Same run, same messages."),
        "",
        "| server | clients | median µs/send | p99 µs/send | max µs/send | dropped | reader received |",
        "|---|---|---|---|---|---|---|",
    ]
    for t in (b, s):
        clients = "1 reader" + (f" + {t.stalled_clients} never reading" if t.stalled_clients else "")
        lines.append(f"| {t.label} | {clients} | {format_cell(t.median_us, 1)} | {format_cell(t.p99_us, 1)} | "
                     f"{format_cell(t.max_us, 1)} | {t.dropped} | {t.reader_received} of {rep.n_messages} |")
    lines += [
        (f"| ratio stalled / none | | {ratio(b.median_us, s.median_us)} | {ratio(b.p99_us, s.p99_us)} | "
         f"{ratio(b.max_us, s.max_us)} | | |"),
        "",
        (f"- stalled clients still connected (and stalled) at the end: {s.stalled_connected_at_end} of "
         f"{s.stalled_clients}"),
        "- send() validates and encodes the message, then queues it per client; it never writes to a socket",
        environment_line(rep.environment),
        "",
    ]
    return "\n".join(lines)
