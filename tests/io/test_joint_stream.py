"""The TCP joint stream: loopback only, every wait bounded, each test well under 5 s."""

from __future__ import annotations

import json
import math
import socket
import threading
import time

import numpy as np
import pytest

from robosight.errors import InputError
from robosight.io.joint_stream import (
    INCONSISTENT,
    INVALID_JSON,
    LINE_TOO_LONG,
    MISSING_FIELD,
    NON_FINITE,
    NOT_AN_OBJECT,
    PARTIAL_LINE,
    WRONG_LENGTH,
    WRONG_TYPE,
    JointStreamReceiver,
    JointStreamServer,
    MessageError,
    joint_message,
    parse_joint_line,
)

WAIT_S = 2.0
NAMES = ["q1", "q2", "q3"]


def _msg(index: int, q: list[float] | None = None) -> dict:
    T = np.eye(4)
    T[:3, 3] = [0.1, 0.2, 1.0]
    return joint_message(
        index / 30.0,
        index,
        q if q is not None else [0.01 * index, -0.5, 1.0],
        NAMES,
        T_cam_base=T,
        end_effector_xyz_m=[0.3, 0.0, 0.4],
        quality={"reprojection_rms_px": 0.4, "joints_seen": 3},
    )


def _send_until(server: JointStreamServer, rx: JointStreamReceiver, start: int, received: int) -> int:
    """Send numbered messages until ``rx`` counts ``received`` (bounded); returns the next index."""
    i = start
    deadline = time.monotonic() + WAIT_S
    while rx.received < received and time.monotonic() < deadline:
        server.send(_msg(i))
        i += 1
        rx.wait_for(received, 0.02)
    assert rx.received >= received, f"receiver got {rx.received} of {received} messages"
    return i


@pytest.fixture
def server():
    s = JointStreamServer()
    yield s
    s.close()


def _raw_server() -> tuple[socket.socket, int]:
    """A plain listening socket on loopback, for feeding the receiver hand-written bytes."""
    srv = socket.create_server(("127.0.0.1", 0))
    srv.settimeout(WAIT_S)
    return srv, srv.getsockname()[1]


def _wait_until_served(rx: JointStreamReceiver, server: JointStreamServer) -> None:
    """The receiver is connected and the server has registered it (bounded by WAIT_S)."""
    assert rx.wait_connected(WAIT_S)
    deadline = time.monotonic() + WAIT_S
    while server.clients < 1 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert server.clients >= 1


def test_server_binds_to_loopback_by_default(server: JointStreamServer) -> None:
    assert server.host == "127.0.0.1"
    assert server._sock.getsockname()[0] == "127.0.0.1"
    assert server.port > 0


def test_normal_stream_delivers_every_message_in_order(server: JointStreamServer) -> None:
    got: list[int] = []
    with JointStreamReceiver("127.0.0.1", server.port, on_message=lambda s: got.append(s.index)) as rx:
        _wait_until_served(rx, server)
        for i in range(50):
            server.send(_msg(i))
        assert rx.wait_for(50, WAIT_S)
        assert got == list(range(50))
        state = rx.latest
        assert state is not None and state.index == 49
        np.testing.assert_allclose(state.q_rad, [0.49, -0.5, 1.0])
        np.testing.assert_allclose(state.q_deg, np.degrees([0.49, -0.5, 1.0]))
        assert state.joint_names == tuple(NAMES)
        assert state.T_cam_base is not None and state.T_cam_base[2, 3] == 1.0
        assert state.end_effector_xyz_m is not None and state.quality["joints_seen"] == 3
        assert rx.rejected == 0


def test_late_receiver_gets_the_latest_then_what_follows(server: JointStreamServer) -> None:
    for i in range(20):  # nobody listening yet
        server.send(_msg(i))
    with JointStreamReceiver("127.0.0.1", server.port) as rx:
        assert rx.wait_for(1, WAIT_S)
        assert rx.latest is not None and rx.latest.index == 19  # replayed on connect
        _send_until(server, rx, 20, rx.received + 5)
        assert rx.latest.index >= 24 and rx.rejected == 0


def test_receiver_started_before_the_server_connects_when_it_appears() -> None:
    with socket.create_server(("127.0.0.1", 0)) as probe:
        port = probe.getsockname()[1]  # free port; nothing listens once probe closes
    with JointStreamReceiver("127.0.0.1", port, backoff_s=0.02, max_backoff_s=0.1) as rx:
        time.sleep(0.2)
        assert not rx.connected
        with JointStreamServer(port=port) as srv:
            assert rx.wait_connected(WAIT_S)
            _send_until(srv, rx, 0, 3)


BAD_LINES = [
    (b"garbage\n", INVALID_JSON),
    (b'{"q_rad": [1, "x"]}\n', MISSING_FIELD),
    (b'{"t": 0, "index": 1, "q_rad": [1, "x", 2], "joint_names": ["a", "b", "c"]}\n', WRONG_TYPE),
    (b'{"t": 0, "index": 1, "q_rad": [1, NaN, 2], "joint_names": ["a", "b", "c"]}\n', NON_FINITE),
    (b'{"t": 0, "index": 1, "q_rad": [1, 1e999, 2], "joint_names": ["a", "b", "c"]}\n', NON_FINITE),
    (b'{"t": 0, "index": 1, "q_rad": [1, 2], "joint_names": ["a", "b", "c"]}\n', WRONG_LENGTH),
    (b'{"t": 0, "index": 1, "q_rad": [1, 2, 3], "q_deg": [1, 2, 3], "joint_names": ["a", "b", "c"]}\n', INCONSISTENT),
    (b'{"t": 0, "index": true, "q_rad": [1, 2, 3], "joint_names": ["a", "b", "c"]}\n', WRONG_TYPE),
    (b'{"t": 0, "index": 2, "q_rad": [1, 2, 3], "joint_names": ["a", "b", "c"], "T_cam_base": [[1]]}\n', WRONG_TYPE),
    (b'{"t": 0, "index": 1, "q_rad": [0.1, 0.2, 0.3], "joi\n', INVALID_JSON),  # truncated, then newline
    (b"[1, 2, 3]\n", NOT_AN_OBJECT),
    (b"\xff\xfe\n", INVALID_JSON),
]


@pytest.mark.parametrize(("line", "reason"), BAD_LINES)
def test_parse_rejects_malformed_lines_with_a_reason(line: bytes, reason: str) -> None:
    with pytest.raises(MessageError) as info:
        parse_joint_line(line)
    assert info.value.reason == reason


def test_malformed_lines_never_move_the_model() -> None:
    srv, port = _raw_server()
    good = json.dumps(_msg(7)).encode() + b"\n"
    with srv, JointStreamReceiver("127.0.0.1", port, reconnect=False, max_line_bytes=4096) as rx:
        conn, _ = srv.accept()
        with conn:
            conn.sendall(good)
            assert rx.wait_for(1, WAIT_S)
            for line, _reason in BAD_LINES:
                conn.sendall(line)
            conn.sendall(b"x" * 10_000 + b"\n")  # over max_line_bytes
            conn.sendall(b"\n")  # a blank keep-alive is neither good nor bad
            conn.sendall(b'{"t": 1, "index": 8, "q_rad": [0.1, 0.2')  # partial line, then disconnect
        deadline = time.monotonic() + WAIT_S
        while rx.rejected < len(BAD_LINES) + 2 and time.monotonic() < deadline:
            time.sleep(0.01)
    assert rx.rejected == len(BAD_LINES) + 2, rx.rejections
    assert rx.rejections[PARTIAL_LINE] == 1 and rx.rejections[LINE_TOO_LONG] == 1
    assert rx.rejections[INVALID_JSON] == 3 and rx.rejections[NON_FINITE] == 2
    assert rx.received == 1
    assert rx.latest is not None and rx.latest.index == 7  # the last good message, untouched
    np.testing.assert_allclose(rx.latest.q_rad, [0.07, -0.5, 1.0])
    assert rx.last_rejection is not None and rx.last_rejection.startswith(PARTIAL_LINE)


def test_receiver_with_a_joint_count_refuses_other_counts() -> None:
    with JointStreamServer() as srv, JointStreamReceiver("127.0.0.1", srv.port, n_joints=6) as rx:
        assert rx.wait_connected(WAIT_S)
        deadline = time.monotonic() + WAIT_S
        while rx.rejected < 1 and time.monotonic() < deadline:
            srv.send(_msg(0))
            time.sleep(0.02)
        assert rx.rejections[WRONG_LENGTH] >= 1 and rx.latest is None


def test_server_restart_on_the_same_port_and_the_receiver_continues() -> None:
    first = JointStreamServer()
    port = first.port
    with JointStreamReceiver("127.0.0.1", port, backoff_s=0.02, max_backoff_s=0.1) as rx:
        try:
            assert rx.wait_connected(WAIT_S)
            nxt = _send_until(first, rx, 0, 3)
        finally:
            first.close()
        deadline = time.monotonic() + WAIT_S
        while rx.connected and time.monotonic() < deadline:
            time.sleep(0.01)
        assert not rx.connected
        before = rx.latest
        with JointStreamServer(port=port) as second:
            assert second.port == port
            assert rx.wait_connected(WAIT_S, connections=2)
            _send_until(second, rx, nxt + 100, rx.received + 3)
        assert before is not None and rx.latest is not None and rx.latest.index >= nxt + 100
        assert rx.connections == 2 and rx.rejected == 0


def test_client_that_never_reads_does_not_block_send() -> None:
    big_quality = {"pad": "x" * 20_000}  # ~20 kB per message: fills the socket buffers fast
    with JointStreamServer(queue_size=4, send_timeout_s=1.0) as srv:
        stalled = socket.create_connection(("127.0.0.1", srv.port), timeout=WAIT_S)
        stalled.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        try:
            with JointStreamReceiver("127.0.0.1", srv.port) as rx:
                deadline = time.monotonic() + WAIT_S
                while srv.clients < 2 and time.monotonic() < deadline:
                    time.sleep(0.01)
                assert srv.clients == 2
                def send_all() -> None:
                    for i in range(1000):
                        m = _msg(i)
                        m["quality"] = big_quality
                        srv.send(m)

                # A send() that waited for the stalled client would need its 1 s timeout per message
                # (~1000 s); one that does not finishes long before this bound, however loaded the machine.
                sender = threading.Thread(target=send_all, daemon=True)
                sender.start()
                sender.join(timeout=6 * WAIT_S)
                assert not sender.is_alive(), "send() blocked on a client that never reads"
                # The reading client still gets the newest message; the stalled one's backlog was dropped.
                deadline = time.monotonic() + WAIT_S
                while (rx.latest is None or rx.latest.index != 999) and time.monotonic() < deadline:
                    time.sleep(0.01)
                assert rx.latest is not None and rx.latest.index == 999
                assert srv.dropped > 0
                assert rx.rejected == 0
        finally:
            stalled.close()


def test_send_refuses_what_receivers_would_reject(server: JointStreamServer) -> None:
    with pytest.raises(InputError):
        server.send(_msg(0, q=[0.0, math.nan, 0.0]))  # NaN: not JSON
    with pytest.raises(MessageError, match="missing"):
        server.send({"q_rad": [0.1]})
    assert server.sent == 0


def test_receiver_without_reconnect_stops_after_the_server_goes() -> None:
    srv = JointStreamServer()
    with JointStreamReceiver("127.0.0.1", srv.port, reconnect=False) as rx:
        assert rx.wait_connected(WAIT_S)
        srv.close()
        rx._thread.join(WAIT_S)
        assert not rx._thread.is_alive() and rx.connections == 1


def test_a_failing_callback_is_counted_and_the_receiver_keeps_reading(server: JointStreamServer) -> None:
    def boom(state: object) -> None:
        raise ValueError("user code failed")

    with JointStreamReceiver("127.0.0.1", server.port, on_message=boom) as rx:
        _wait_until_served(rx, server)
        for i in range(5):
            server.send(_msg(i))
        assert rx.wait_for(5, WAIT_S)
        assert rx.callback_errors == 5 and "user code failed" in rx.last_callback_error
        assert rx.latest is not None and rx.latest.index == 4
