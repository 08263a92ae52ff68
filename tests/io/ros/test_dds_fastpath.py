"""The fast byte path of Image and CompressedImage stays valid: its bytes equal cyclonedds' own generic
encoding of the same message, and cyclonedds' DataWriter/DataReader still go through it. If cyclonedds
changes either, these fail loudly (rather than topics silently carrying wrong bytes or lists)."""

from __future__ import annotations

import dataclasses
import os

import numpy as np
import pytest

idl = pytest.importorskip("robosight.io.ros.dds.idl")
from cyclonedds.idl import IdlStruct  # noqa: E402

from robosight.io.ros.dds.publisher import Ros2Publisher  # noqa: E402
from robosight.io.ros.dds.subscriber import Ros2Subscriber  # noqa: E402

DOMAIN = 100 + os.getpid() % 100  # apart from other test runs on this host


def _generic(msg) -> bytes:
    """cyclonedds' generic machinery on the same message with ``data`` as a list of ints."""
    return IdlStruct.serialize(dataclasses.replace(msg, data=list(bytes(msg.data))))


@pytest.mark.parametrize("n", [0, 1, 2, 3, 4, 5, 4097])
def test_image_fast_bytes_equal_cyclonedds_generic_encoding(n):
    rng = np.random.default_rng(n)
    msg = idl.Image(idl.Header(idl.Time(1, 2), "frame_ü"[: n % 8]), 1, n, "mono8", n % 2, n,
                    rng.integers(0, 256, n, dtype=np.uint8).tobytes())
    assert msg.serialize() == _generic(msg)


@pytest.mark.parametrize("n", [0, 3, 1000])
def test_compressed_fast_bytes_equal_cyclonedds_generic_encoding(n):
    msg = idl.CompressedImage(idl.Header(idl.Time(3, 4), "x" * (n % 5)), "png" if n % 2 else "jpeg", bytes(range(256)) * 4)
    msg.data = msg.data[:n]
    assert msg.serialize() == _generic(msg)


def test_fast_path_decodes_what_cyclonedds_generic_encodes():
    msg = idl.Image(idl.Header(idl.Time(5, 6), "cam"), 2, 3, "rgb8", 0, 9, bytes(range(18)))
    back = idl.Image.deserialize(_generic(msg))
    assert back == msg and type(back.data) is bytes


_TWELVE = bytes(range(12))


@pytest.mark.parametrize(("data", "expected"), [
    (_TWELVE, _TWELVE), (bytearray(_TWELVE), _TWELVE), (memoryview(_TWELVE), _TWELVE),
    (np.arange(12, dtype=np.uint8).reshape(2, 2, 3), _TWELVE), (list(_TWELVE), _TWELVE),
    (np.arange(24, dtype=np.uint8).reshape(2, 12)[:, ::2], bytes(range(0, 24, 2))),  # not contiguous
], ids=["bytes", "bytearray", "memoryview", "ndarray", "list", "strided"])
def test_any_byte_buffer_serializes_as_its_bytes(data, expected):
    msg = idl.Image(idl.Header(), 2, 2, "bgr8", 0, 6, data)
    assert msg.serialize() == _generic(dataclasses.replace(msg, data=expected))


def test_writer_and_reader_route_through_the_fast_path(monkeypatch):
    calls = []
    fast = idl.Image.serialize

    def spy(self, *args, **kwargs):
        calls.append(1)
        return fast(self, *args, **kwargs)

    monkeypatch.setattr(idl.Image, "serialize", spy)
    sub = Ros2Subscriber("/fastpath/check", idl.Image, domain_id=DOMAIN)
    pub = Ros2Publisher("/fastpath/check", idl.Image, domain_id=DOMAIN)
    try:
        assert pub.wait_for_subscribers(1, timeout_s=10.0)
        sent = idl.Image(idl.Header(idl.Time(1, 2), "c"), 1, 3, "mono8", 0, 3, b"\x01\x02\x03")
        pub.publish(sent)
        got = sub.receive(timeout_s=10.0)
    finally:
        pub.close()
        sub.close()
    assert calls == [1]  # DataWriter.write called Image.serialize
    assert got == sent
    assert type(got.data) is bytes  # DataReader.take called Image.deserialize (generic gives a list)
