"""The TCP joint stream: loopback only, every wait bounded, no wall-clock assertion (timings are in
robosight.bench.joint_stream)."""

from __future__ import annotations

import collections
import json
import logging
import math
import random
import socket
import threading
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robosight.errors import InputError
from robosight.io.joint_stream import (
    INCONSISTENT,
    INVALID_JSON,
    LINE_TOO_LONG,
    MAX_NESTING_DEPTH,
    MISSING_FIELD,
    NON_FINITE,
    NOT_AN_OBJECT,
    OUT_OF_RANGE,
    PARTIAL_LINE,
    SERVER_ERROR,
    TOO_DEEP,
    UNEXPECTED_ERROR,
    WRONG_LENGTH,
    WRONG_TYPE,
    JointStreamDecoder,
    JointStreamReceiver,
    JointStreamServer,
    MessageError,
    encode_message,
    is_loopback_host,
    joint_message,
    json_nesting_depth,
    parse_joint_line,
    token_line,
)

WAIT_S = 10.0  # an upper bound for waits on a loaded 2-core CI machine, never a measured time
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
    assert server.address == ("127.0.0.1", server.port)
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


_ABC = b'"joint_names": ["a", "b", "c"]'
# Lines that used to end the receiver (OverflowError, RecursionError) or slipped through, and their reasons.
HOSTILE_LINES = [
    (b'{"t": 0, "index": 1, "q_rad": [1' + b"9" * 400 + b", 2, 3], " + _ABC + b"}\n", OUT_OF_RANGE),
    (b'{"t": 1' + b"9" * 400 + b', "index": 1, "q_rad": [1, 2, 3], ' + _ABC + b"}\n", OUT_OF_RANGE),
    (b'{"t": 0, "index": 1' + b"0" * 30 + b', "q_rad": [1, 2, 3], ' + _ABC + b"}\n", OUT_OF_RANGE),
    # Beyond Python's own 4300-digit limit too, in a field the schema does not read.
    (b'{"t": 0, "index": 1, "q_rad": [1, 2, 3], ' + _ABC + b', "quality": {"n": -' + b"7" * 5000 + b"}}\n",
     OUT_OF_RANGE),
    (b"[" * 100_000 + b"\n", TOO_DEEP),
    (b'{"a":' * 20_000 + b"1" + b"}" * 20_000 + b"\n", TOO_DEEP),
    (b'{"t": 1e999, "index": 1, "q_rad": [1, 2, 3], ' + _ABC + b"}\n", NON_FINITE),
    (b'{"t": 0, "index": 1, "q_rad": [1, -Infinity, 3], ' + _ABC + b"}\n", NON_FINITE),
    (b'{"t": 0, "index": 1, "q_rad": [1, 2, 3], "joint_names": ["a", "\\ud800", "c"]}\n', WRONG_TYPE),
    (b'{"t": 0, "index": 1, "q_rad": [1, 2, 3], "joint_names": ["a", "\xc3", "c"]}\n', INVALID_JSON),
    (b'\xef\xbb\xbf{"t": 0, "index": 1, "q_rad": [1, 2, 3], ' + _ABC + b"}\n", INVALID_JSON),  # a BOM
    (b'{"t": "0", "index": 1, "q_rad": [1, 2, 3], ' + _ABC + b"}\n", WRONG_TYPE),
    (b'{"t": 0, "index": 1.5, "q_rad": [1, 2, 3], ' + _ABC + b"}\n", WRONG_TYPE),
    (b'{"t": 0, "index": -1, "q_rad": [1, 2, 3], ' + _ABC + b"}\n", WRONG_TYPE),
    (b'{"t": 0, "index": 1, "q_rad": {"a": 1}, ' + _ABC + b"}\n", WRONG_TYPE),
    (b'{"t": 0, "index": 1, "q_rad": [1, 2, 3], ' + _ABC + b', "end_effector_xyz_m": [1, 2]}\n', WRONG_LENGTH),
    (b'{"error": "server full"}\n', SERVER_ERROR),
    (b'"just a string"\n', NOT_AN_OBJECT),
    (b"\x00\x01\x02\n", INVALID_JSON),
]


@pytest.mark.parametrize(("line", "reason"), BAD_LINES + HOSTILE_LINES)
def test_parse_rejects_malformed_lines_with_a_reason(line: bytes, reason: str) -> None:
    with pytest.raises(MessageError) as info:
        parse_joint_line(line)
    assert info.value.reason == reason


def test_parse_refuses_a_line_over_its_limit_before_decoding_it() -> None:
    line = encode_message(_msg(1))
    assert parse_joint_line(line, max_line_bytes=len(line)).index == 1
    with pytest.raises(MessageError) as info:
        parse_joint_line(line, max_line_bytes=len(line) - 2)
    assert info.value.reason == LINE_TOO_LONG


@pytest.mark.parametrize(
    ("text", "depth"),
    [
        (b"1", 0),
        (b"[]", 1),
        (b'{"a": [[1], {"b": []}]}', 4),
        (b'["[[[[", "\\\\", "\\"]]"]', 1),  # brackets and escaped quotes inside strings do not count
        (b'[["\\\\"], [["]]]"]]]', 3),
        (b"[" * 1000, 1000),
    ],
)
def test_nesting_depth_ignores_brackets_inside_strings(text: bytes, depth: int) -> None:
    assert json_nesting_depth(text) == depth


def test_malformed_lines_never_move_the_model() -> None:
    srv, port = _raw_server()
    good = json.dumps(_msg(7)).encode() + b"\n"
    limit = 4096
    with srv, JointStreamReceiver("127.0.0.1", port, reconnect=False, max_line_bytes=limit) as rx:
        conn, _ = srv.accept()
        with conn:
            conn.sendall(good)
            assert rx.wait_for(1, WAIT_S)
            for line, _reason in BAD_LINES + HOSTILE_LINES:
                conn.sendall(line)
            conn.sendall(b"x" * 10_000 + b"\n")  # over max_line_bytes
            conn.sendall(b"\n")  # a blank keep-alive is neither good nor bad
            conn.sendall(b'{"t": 1, "index": 8, "q_rad": [0.1, 0.2')  # partial line, then disconnect
        expected = collections.Counter(
            reason if len(line) - 1 <= limit else LINE_TOO_LONG for line, reason in BAD_LINES + HOSTILE_LINES
        )
        expected.update([LINE_TOO_LONG, PARTIAL_LINE])
        deadline = time.monotonic() + WAIT_S
        while rx.rejected < expected.total() and time.monotonic() < deadline:
            time.sleep(0.01)
    assert rx.rejections == expected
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
                assert srv.sent == 1000  # every send() returned, none refused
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
        assert rx.join(WAIT_S) and not rx.reading and rx.connections == 1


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


# ----- the decoder: any bytes in, counts out ------------------------------------------------------------
def test_decoder_assembles_lines_split_across_chunks() -> None:
    dec = JointStreamDecoder()
    stream = encode_message(_msg(1)) + b"\n" + encode_message(_msg(2))
    for i in range(0, len(stream), 7):  # 7-byte chunks: every line arrives in pieces
        dec.feed(stream[i : i + 7])
    assert dec.received == 2 and dec.rejected == 0 and dec.latest is not None and dec.latest.index == 2


def test_an_over_long_line_is_dropped_without_buffering_it_and_the_reader_resynchronises() -> None:
    limit = 4096
    dec = JointStreamDecoder(max_line_bytes=limit)
    dec.feed(encode_message(_msg(1)))
    for _ in range(100):  # 100 kB without a newline, in 1 kB chunks
        dec.feed(b"y" * 1000)
        assert dec.pending_bytes <= limit  # memory per line stays bounded
    dec.feed(b"y" * 10 + b"\n" + encode_message(_msg(2)))
    assert dec.rejections == {LINE_TOO_LONG: 1}  # counted once, however many chunks it took
    assert dec.received == 2 and dec.latest is not None and dec.latest.index == 2


def test_end_of_stream_counts_the_partial_line_and_starts_afresh() -> None:
    dec = JointStreamDecoder()
    dec.feed(b'{"t": 1, "index"')
    dec.end_of_stream()
    dec.feed(encode_message(_msg(3)))
    assert dec.rejections == {PARTIAL_LINE: 1} and dec.received == 1


def _valid_line(q: list[float]) -> bytes:
    return encode_message(joint_message(0.5, 3, q, [f"j{i}" for i in range(len(q))]))


_json_leaf = st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8)
_json = st.recursive(
    _json_leaf, lambda c: st.lists(c, max_size=4) | st.dictionaries(st.text(max_size=6), c, max_size=4), max_leaves=6
)
_json_shallow = _json_leaf | st.lists(_json_leaf, max_size=5)  # cheap to draw: type and length confusion
_q = st.lists(st.floats(-10.0, 10.0), min_size=1, max_size=7)
_field = st.sampled_from(["t", "index", "q_rad", "quality"])
_SCHEMA_KEYS = ["t", "index", "q_rad", "q_deg", "joint_names", "T_cam_base", "end_effector_xyz_m", "quality"]

# (kind, line); kinds in MUST_REJECT are bad by construction, the others may happen to be valid.
MUST_REJECT = {"huge_int", "deep", "bad_utf8", "non_finite", "wrong_length", "too_long"}
FUZZ_LIMIT = 4096  # the fuzzed decoder's max_line_bytes, so that over-long lines are cheap to make


@st.composite
def _fuzz_line(draw: st.DrawFn) -> tuple[str, bytes]:
    kind = draw(st.sampled_from(["bytes", "json", "schema_json", "mutated", "valid", *sorted(MUST_REJECT)]))
    if kind == "bytes":
        return kind, draw(st.binary(max_size=120))
    if kind == "json":
        return kind, json.dumps(draw(_json)).encode()
    if kind == "schema_json":  # the required keys with values of any type: reaches the deeper checks
        return kind, json.dumps(draw(st.fixed_dictionaries({k: _json_shallow for k in _SCHEMA_KEYS}))).encode()
    line = _valid_line(draw(_q))[:-1]
    if kind == "valid":
        return kind, line
    if kind == "mutated":
        return kind, _mutant(draw(st.randoms(use_true_random=False)), line)
    msg = json.loads(line)
    if kind == "huge_int":
        digits = ("-" if draw(st.booleans()) else "") + "7" * draw(st.integers(21, 3000))
        f = draw(_field)
        text = json.dumps({**msg, f: "@@"} if f != "q_rad" else {**msg, "q_deg": None, f: [*msg[f][:-1], "@@"]})
        return kind, text.replace('"@@"', digits).encode()
    if kind == "deep":  # deeper than Python's recursion limit where the line limit allows
        opener, closer, most = draw(st.sampled_from([("[", "]", 4000), ('{"a":', "}", 800)]))
        depth = draw(st.integers(MAX_NESTING_DEPTH + 1, most))
        return kind, (opener * depth + "1" + (closer * depth if draw(st.booleans()) else "")).encode()
    if kind == "bad_utf8":
        i = draw(st.integers(0, len(line)))
        return kind, line[:i] + draw(st.sampled_from([b"\xff", b"\xc0\xaf", b"\xed\xa0\x80", b"\xe2\x82"])) + line[i:]
    if kind == "non_finite":
        token = draw(st.sampled_from(["NaN", "Infinity", "-Infinity", "1e999", "-2e400"]))
        f = draw(st.sampled_from(["t", "q_rad", "end_effector_xyz_m"]))
        value = "@@" if f == "t" else [0.0, 0.0, "@@"] if f == "end_effector_xyz_m" else [*msg["q_rad"][:-1], "@@"]
        return kind, json.dumps({**msg, "q_deg": None, f: value}).replace('"@@"', token).encode()
    if kind == "wrong_length":
        return kind, json.dumps({**msg, "q_deg": None, "q_rad": msg["q_rad"] + [0.0]}).encode()
    assert kind == "too_long"
    return kind, json.dumps({**msg, "quality": {"pad": "p" * FUZZ_LIMIT}}).encode()


def _mutant(rnd: random.Random, line: bytes) -> bytes:
    """``line`` with 1 to 3 byte edits (delete, insert, replace, truncate): it may or may not stay valid."""
    b = bytearray(line)
    for _ in range(rnd.randint(1, 3)):
        i = rnd.randint(0, len(b))
        op = rnd.randrange(4)
        if op == 0:
            del b[i : i + 1]
        elif op == 1:
            b.insert(i, rnd.randrange(256))
        elif op == 2:
            b[i : i + 1] = bytes([rnd.randrange(256)])
        else:
            del b[i:]
    return bytes(b)


def test_fuzzed_lines_never_raise_every_one_is_counted_and_the_last_good_state_stays() -> None:
    dec = JointStreamDecoder(max_line_bytes=FUZZ_LIMIT)
    fed = collections.Counter()

    # Each example: 12 lines drawn by hypothesis and 3 byte-level mutants of each (cheap to make), so the
    # bulk of the 10,000+ lines costs little to generate.
    @settings(max_examples=220, deadline=None, derandomize=True, database=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
    @given(st.lists(_fuzz_line(), min_size=12, max_size=12), st.randoms(use_true_random=False), st.integers(8, 2048))
    def feed_one_batch(drawn: list[tuple[str, bytes]], rnd: random.Random, chunk: int) -> None:
        lines = drawn + [("mutated", _mutant(rnd, line)) for _, line in drawn for _ in range(3)]
        for kind, line in lines:
            before = (dec.received, dec.rejected, dec.latest)
            state = dec.handle_line(line)  # must not raise, whatever the line
            fed[kind] += 1
            if not line.strip():
                assert (dec.received, dec.rejected, dec.latest) == before  # a keep-alive
                continue
            assert dec.received + dec.rejected == before[0] + before[1] + 1  # counted exactly once
            if state is None:
                assert dec.latest is before[2] and dec.rejected == before[1] + 1
            else:
                assert dec.latest is state
            if kind in MUST_REJECT:
                assert state is None, (kind, line[:80])
        # The same lines as one byte stream, in chunks of any size, give the same counts.
        stream_dec = JointStreamDecoder(max_line_bytes=FUZZ_LIMIT)
        per_line = JointStreamDecoder(max_line_bytes=FUZZ_LIMIT)
        stream = b"".join(line.replace(b"\n", b"") + b"\n" for _, line in lines)
        for i in range(0, len(stream), chunk):
            stream_dec.feed(stream[i : i + chunk])
        for _, line in lines:
            per_line.handle_line(line.replace(b"\n", b""))
        assert stream_dec.rejections == per_line.rejections and stream_dec.received == per_line.received

    feed_one_batch()
    assert fed.total() >= 10_000 and set(fed) >= MUST_REJECT | {"bytes", "json", "mutated"}, fed
    assert dec.rejections[UNEXPECTED_ERROR] == 0, dec.last_rejection  # every bad line had a named reason
    assert dec.rejections[TOO_DEEP] > 0 and dec.rejections[OUT_OF_RANGE] > 0 and dec.received > 0
    last_good = dec.latest
    dec.handle_line(b"\xff garbage after the fuzz")
    assert dec.latest is last_good  # a bad line never replaces the last good state
    state = dec.handle_line(_valid_line([0.25, -0.5]))
    assert state is not None and dec.latest is state and state.joint_names == ("j0", "j1")


def test_hostile_bytes_over_a_socket_never_end_the_receiver_and_it_reconnects() -> None:
    srv, port = _raw_server()
    rng = np.random.default_rng(12)
    with srv, JointStreamReceiver("127.0.0.1", port, backoff_s=0.02, max_backoff_s=0.1) as rx:
        conn, _ = srv.accept()
        with conn:
            conn.sendall(encode_message(_msg(5)))
            for line, _reason in HOSTILE_LINES:
                conn.sendall(line)
            conn.sendall(rng.integers(0, 256, 200_000, dtype=np.uint8).tobytes())  # random bytes, then a reset
            conn.sendall(b"\n" + encode_message(_msg(6)))
            assert rx.wait_for(2, WAIT_S)
        conn, _ = srv.accept()  # the receiver came back by itself
        with conn:
            conn.sendall(encode_message(_msg(99)))
            assert rx.wait_for(3, WAIT_S)
        assert rx.reading and rx.connections == 2 and rx.errors == 0
    assert rx.latest is not None and rx.latest.index == 99
    assert rx.rejected >= len(HOSTILE_LINES) and rx.rejections[UNEXPECTED_ERROR] == 0


def test_an_unforeseen_error_in_the_reader_is_counted_and_it_reconnects(server: JointStreamServer) -> None:
    with JointStreamReceiver("127.0.0.1", server.port, backoff_s=0.02, max_backoff_s=0.1) as rx:
        _wait_until_served(rx, server)
        real_feed = rx.decoder.feed
        calls = []

        def feed_failing_once(data: bytes) -> None:
            calls.append(len(data))
            if len(calls) == 1:
                raise RuntimeError("a bug in the reader")
            real_feed(data)

        rx.decoder.feed = feed_failing_once  # type: ignore[method-assign]
        server.send(_msg(0))
        assert rx.wait_connected(WAIT_S, connections=2)  # the supervisor caught it and reconnected
        _send_until(server, rx, 1, 1)
        assert rx.errors == 1 and "a bug in the reader" in rx.last_error and rx.reading


# ----- the server: reaping, cutting and refusing, each logged -------------------------------------------
LOGGER = "robosight.io.joint_stream"


def _wait_for(predicate, what: str) -> None:
    deadline = time.monotonic() + WAIT_S
    while not predicate() and time.monotonic() < deadline:
        time.sleep(0.01)
    assert predicate(), what


def _stalled_socket(port: int) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # before connect: a small window
    s.settimeout(WAIT_S)
    s.connect(("127.0.0.1", port))
    return s


def _big(i: int) -> dict:
    m = _msg(i)
    m["quality"] = {"pad": "x" * 20_000}
    return m


def test_clients_that_closed_are_reaped_and_free_their_slots(caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.INFO, logger=LOGGER)
    with JointStreamServer(max_clients=16) as srv:
        dead = [socket.create_connection(("127.0.0.1", srv.port), timeout=WAIT_S) for _ in range(16)]
        _wait_for(lambda: srv.clients == 16, "16 clients registered")
        for s in dead:
            s.close()  # no message is sent: only the reaper can notice
        _wait_for(lambda: srv.clients == 0, "closed clients reaped")
        # The count drops before the log line is written (another thread): wait for the lines too.
        _wait_for(lambda: sum("closed the connection" in r.getMessage() for r in caplog.records) >= 16,
                  "16 closes logged")
        assert sum("closed the connection" in r.getMessage() for r in caplog.records) == 16
        with JointStreamReceiver("127.0.0.1", srv.port) as rx:
            _wait_until_served(rx, srv)
            _send_until(srv, rx, 0, 3)
        assert srv.refused == 0 and srv.cut == 0


def test_a_full_server_refuses_with_a_log_line_and_tells_the_client(caplog: pytest.LogCaptureFixture) -> None:
    with JointStreamServer(max_clients=1) as srv:
        first = socket.create_connection(("127.0.0.1", srv.port), timeout=WAIT_S)
        _wait_for(lambda: srv.clients == 1, "first client registered")
        with first, socket.create_connection(("127.0.0.1", srv.port), timeout=WAIT_S) as second:
            reply = second.recv(4096)
            assert second.recv(4096) == b""  # then closed
            _wait_for(lambda: srv.refused == 1, "refusal counted")
        assert json.loads(reply)["error"].startswith("server full")
    refusals = [r for r in caplog.records if r.name == LOGGER and "refused" in r.getMessage()]
    assert len(refusals) == 1 and refusals[0].levelno == logging.WARNING and "max_clients" in refusals[0].getMessage()


def test_a_client_that_never_reads_is_cut_with_a_log_line(caplog: pytest.LogCaptureFixture) -> None:
    with JointStreamServer(queue_size=64, send_timeout_s=0.2) as srv:
        with _stalled_socket(srv.port):
            _wait_for(lambda: srv.clients == 1, "the stalled client registered")
            # About 1.2 MB, all kept in its queue: more than its socket buffers hold, so the server's write to
            # it blocks; nothing is sent after, so only the write deadline can end that write.
            for i in range(60):
                srv.send(_big(i))
            _wait_for(lambda: srv.cut == 1, "the stalled client cut")
            assert srv.clients == 0 and srv.sent == 60
        with JointStreamReceiver("127.0.0.1", srv.port) as rx:  # the server serves on
            _wait_until_served(rx, srv)
            _send_until(srv, rx, 60, 2)
    cuts = [r.getMessage() for r in caplog.records if r.name == LOGGER and r.levelno == logging.WARNING]
    assert len(cuts) == 1 and "did not read" in cuts[0] and "send_timeout_s" in cuts[0]


def test_stalled_clients_holding_every_slot_make_room_for_a_reader(caplog: pytest.LogCaptureFixture) -> None:
    with JointStreamServer(queue_size=4, send_timeout_s=600.0, max_clients=2) as srv:
        stalled = [_stalled_socket(srv.port) for _ in range(2)]
        try:
            _wait_for(lambda: srv.clients == 2, "two stalled clients registered")
            i = 0
            deadline = time.monotonic() + WAIT_S
            while srv.dropped < 20 and time.monotonic() < deadline:  # both fall a whole queue behind
                srv.send(_big(i))
                i += 1
                time.sleep(0.001)
            assert srv.dropped >= 20
            with JointStreamReceiver("127.0.0.1", srv.port) as rx:
                assert rx.wait_connected(WAIT_S)
                _send_until(srv, rx, i, 2)
                assert srv.cut == 1 and srv.refused == 0 and srv.clients == 2
        finally:
            for s in stalled:
                s.close()
    assert any("fell behind" in r.getMessage() and "max_clients" in r.getMessage() for r in caplog.records)


# ----- tokens -------------------------------------------------------------------------------------------
TOKEN = "s3cret-token-0123456789"


@pytest.mark.parametrize(
    ("host", "loopback"),
    [("127.0.0.1", True), ("127.4.5.6", True), ("::1", True), ("[::1]", True), ("localhost", True),
     ("0.0.0.0", False), ("", False), ("::", False), ("192.168.1.20", False), ("robot.example.org", False)],
)
def test_only_loopback_addresses_need_no_token(host: str, loopback: bool) -> None:
    assert is_loopback_host(host) is loopback


@pytest.mark.parametrize("host", ["0.0.0.0", "", "192.168.1.20", "::"])
def test_binding_beyond_loopback_without_a_token_names_the_parameter(host: str) -> None:
    with pytest.raises(InputError, match="token") as info:
        JointStreamServer(host)  # raises before binding anything
    assert "--" not in str(info.value)  # a parameter name, not a CLI flag


def test_a_non_loopback_host_is_bound_when_a_token_is_given(monkeypatch: pytest.MonkeyPatch) -> None:
    bound = []
    real_create_server = socket.create_server

    def loopback_instead(address, **kwargs):  # records the request, listens on loopback only
        bound.append(address)
        return real_create_server(("127.0.0.1", 0))

    monkeypatch.setattr(socket, "create_server", loopback_instead)
    with JointStreamServer("0.0.0.0", token=TOKEN) as srv:
        assert bound == [("0.0.0.0", 0)] and srv.requires_token


def test_a_weak_token_is_refused() -> None:
    with pytest.raises(InputError, match="token"):
        JointStreamServer(token="short")
    with pytest.raises(InputError, match="token"):
        JointStreamReceiver("127.0.0.1", 9, token="line\nbreak-0123456789")


def test_a_server_with_a_token_streams_only_to_clients_that_send_it(caplog: pytest.LogCaptureFixture) -> None:
    # handshake_timeout_s: long enough that a receiver starved of CPU still sends its line in time.
    with JointStreamServer(token=TOKEN, handshake_timeout_s=4.0) as srv:
        assert srv.requires_token
        srv.send(_msg(0))
        with JointStreamReceiver("127.0.0.1", srv.port, token=TOKEN) as good, \
                JointStreamReceiver("127.0.0.1", srv.port, token="not-the-token-0123456789", backoff_s=0.05) as wrong, \
                socket.create_connection(("127.0.0.1", srv.port), timeout=WAIT_S) as silent:
            assert good.wait_for(1, WAIT_S) and good.latest is not None and good.latest.index == 0  # replayed
            _send_until(srv, good, 1, 3)
            assert silent.recv(4096).startswith(b'{"error": "token refused: sent no token line')
            _wait_for(lambda: wrong.rejections[SERVER_ERROR] >= 1, "the wrong token's refusal reached it")
            assert wrong.received == 0 and wrong.latest is None
            assert "token refused" in (wrong.last_rejection or "")
        assert srv.refused >= 2
    messages = [r.getMessage() for r in caplog.records if r.name == LOGGER and "refused" in r.getMessage()]
    assert any("wrong token" in m for m in messages) and any("no token line" in m for m in messages)
    assert TOKEN not in caplog.text and "not-the-token" not in caplog.text  # secrets stay out of logs


@pytest.mark.parametrize(
    "first_line",
    [b"x" * 10_000, b'{"token": ' + b"[" * 1000 + b"\n", b'{"token": 12345}\n', b"\xff\xfe\n",
     b'{"token": "' + TOKEN.encode() + b'x"}\n'],
)
def test_a_bad_token_line_is_refused(first_line: bytes) -> None:
    with JointStreamServer(token=TOKEN) as srv, \
            socket.create_connection(("127.0.0.1", srv.port), timeout=WAIT_S) as c:
        srv.send(_msg(0))
        c.sendall(first_line)
        reply = b""
        try:
            while data := c.recv(4096):  # bounded: the server closes after its one error line
                reply += data
        except ConnectionResetError:  # it had unread bytes of ours when it closed: fine once we have the line
            pass
        assert reply.startswith(b'{"error": "token refused') and b'"index"' not in reply
        _wait_for(lambda: srv.refused == 1 and srv.clients == 0, "refused and removed")


def test_a_receiver_with_a_token_also_reads_a_server_without_one(server: JointStreamServer) -> None:
    with JointStreamReceiver("127.0.0.1", server.port, token=TOKEN) as rx:
        _wait_until_served(rx, server)
        _send_until(server, rx, 0, 2)  # the token line is read and discarded
        assert rx.rejected == 0


def test_token_line_is_one_json_object() -> None:
    assert json.loads(token_line(TOKEN)) == {"token": TOKEN}
