"""The stream message format and the JPEG checks: pure functions, ground truth from known bytes and images."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robosight.errors import InputError
from robosight.io.streams import (
    BAD_HEADER,
    HEADER_BYTES,
    MAGIC,
    NOT_A_FRAME,
    OVERSIZE,
    TEXT_MESSAGE,
    WireError,
    decode_message,
    encode_frame,
    is_stream_url,
)
from robosight.io.streams.jpeg import CORRUPT_JPEG, JPEG_TOO_LARGE, decode_jpeg, encode_jpeg, jpeg_size
from robosight.io.streams.latest import Backoff, LatestSlot, check_url, redact_url


def _jpeg(width: int = 64, height: int = 48) -> bytes:
    img = np.zeros((height, width, 3), np.uint8)
    img[:, : width // 2] = (10, 200, 30)
    return cv2.imencode(".jpg", img)[1].tobytes()


@pytest.mark.parametrize("sequence,t", [(0, 0.0), (1, 1.7e9 + 0.123456), (2**64 - 1, -5.5)])
def test_framed_message_round_trips_sequence_time_and_jpeg(sequence, t):
    jpeg = _jpeg()
    message = encode_frame(jpeg, sequence, t)
    assert message[:4] == MAGIC and len(message) == HEADER_BYTES + len(jpeg)
    wire = decode_message(message, fallback_sequence=99, receive_time=3.0)
    assert (wire.sequence, wire.t, bytes(wire.jpeg), wire.framed) == (sequence, t, jpeg, True)


def test_bare_jpeg_takes_the_receive_count_and_time():
    jpeg = _jpeg()
    wire = decode_message(jpeg, fallback_sequence=7, receive_time=123.5)
    assert (wire.sequence, wire.t, bytes(wire.jpeg), wire.framed) == (7, 123.5, jpeg, False)


@pytest.mark.parametrize("message,reason", [
    ("a text message", TEXT_MESSAGE),
    (b"", NOT_A_FRAME),
    (b"\x00garbage bytes", NOT_A_FRAME),
    (MAGIC + b"\x01\x00", NOT_A_FRAME),  # a header cut short
    (encode_frame(b"not a jpeg", 1, 0.0), NOT_A_FRAME),
    (encode_frame(_jpeg(), 1, 0.0)[:4] + b"\x02" + encode_frame(_jpeg(), 1, 0.0)[5:], BAD_HEADER),
    (encode_frame(_jpeg(), 1, 0.0)[:16] + np.float64(np.nan).byteswap().tobytes() + _jpeg(), BAD_HEADER),
])
def test_messages_that_are_not_frames_are_rejected_with_their_reason(message, reason):
    with pytest.raises(WireError) as info:
        decode_message(message)
    assert info.value.reason == reason


def test_oversize_is_rejected_by_length_alone():
    message = encode_frame(_jpeg(), 0, 0.0)
    assert decode_message(message, max_bytes=len(message)).sequence == 0
    with pytest.raises(WireError) as info:
        decode_message(message, max_bytes=len(message) - 1)
    assert info.value.reason == OVERSIZE


@pytest.mark.parametrize("sequence,t", [(-1, 0.0), (2**64, 0.0), (0, float("inf")), (0, float("nan"))])
def test_encode_refuses_bad_sequence_or_time(sequence, t):
    with pytest.raises(InputError):
        encode_frame(_jpeg(), sequence, t)


def test_jpeg_size_reads_the_frame_header():
    assert jpeg_size(_jpeg(64, 48)) == (64, 48)
    assert jpeg_size(b"\xff\xd8\xff\xd9") is None


def test_decode_jpeg_returns_the_image_or_a_reason():
    img = np.full((48, 64, 3), (200, 40, 90), np.uint8)
    out, error = decode_jpeg(encode_jpeg(img, quality=95))
    assert error == "" and out.shape == img.shape and np.abs(out.astype(int) - img).max() <= 4
    jpeg = _jpeg()
    assert decode_jpeg(jpeg[: len(jpeg) // 2]) == (None, CORRUPT_JPEG)  # truncated
    assert decode_jpeg(jpeg[:2] + bytes(range(256)) * 4) == (None, CORRUPT_JPEG)
    assert decode_jpeg(jpeg, max_pixels=64 * 48 - 1) == (None, JPEG_TOO_LARGE)


def test_a_header_announcing_a_huge_image_is_refused_before_decoding():
    jpeg = bytearray(_jpeg(64, 48))
    i = bytes(jpeg).find(b"\xff\xc0")
    jpeg[i + 5:i + 9] = (60000).to_bytes(2, "big") + (60000).to_bytes(2, "big")  # 3.6 gigapixels
    assert jpeg_size(bytes(jpeg)) == (60000, 60000)
    assert decode_jpeg(bytes(jpeg)) == (None, JPEG_TOO_LARGE)


def test_encode_jpeg_scales():
    out, _ = decode_jpeg(encode_jpeg(np.zeros((48, 64, 3), np.uint8), scale=0.5))
    assert out.shape == (24, 32, 3)


def test_latest_slot_keeps_the_newest_and_counts_the_rest():
    slot = LatestSlot()
    for i in range(5):
        slot.put(i)
    assert slot.take(0.0) == (True, 4) and slot.dropped == 4
    assert slot.take(0.0) == (False, None) and not slot.finished
    slot.put(5)
    slot.end("done")
    assert slot.take(0.0) == (True, 5) and slot.finished


def test_backoff_doubles_to_its_maximum_and_resets():
    b = Backoff(0.1, 0.5)
    assert [b.next_delay() for _ in range(5)] == [0.1, 0.2, 0.4, 0.5, 0.5]
    b.reset()
    assert b.next_delay() == 0.1


def test_urls_are_checked_and_tokens_never_shown():
    assert redact_url("ws://h:1/p?token=s3cret&x=1") == "ws://h:1/p?token=***&x=1"
    assert redact_url("rtsp://user:pw@cam/stream") == "rtsp://user:***@cam/stream"
    for bad in ("http://h/", "ws:///nohost", "ws://h:99999/", "h:80"):
        with pytest.raises(InputError):
            check_url(bad, ("ws", "wss"))
    assert is_stream_url("WS://h/") and is_stream_url("rtsp://h/") and not is_stream_url("video.mp4")


@settings(max_examples=300)
@given(st.binary(max_size=600), st.sampled_from([b"", b"\xff\xd8", encode_frame(b"\xff\xd8", 3, 1.0)]))
def test_any_bytes_are_a_frame_or_a_counted_rejection_never_a_crash(tail, head):
    message = head + tail
    try:
        wire = decode_message(message, max_bytes=500)
    except WireError as exc:
        assert exc.reason in (TEXT_MESSAGE, OVERSIZE, NOT_A_FRAME, BAD_HEADER)
        return
    image, error = decode_jpeg(wire.jpeg)
    assert (image is None) == bool(error)
