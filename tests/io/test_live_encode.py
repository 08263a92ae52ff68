"""The live view's pieces without a network: what the encoder makes of a frame (JPEG size and content,
strict JSON, errors shown instead of raised), capture latency, per-client drop accounting, the page."""

from __future__ import annotations

import json
import math
import re
import time

import cv2
import numpy as np
import pytest

from robosight.errors import InputError
from robosight.frames import Frame, Result
from robosight.io.live.clients import ClientCounters, RateMeter
from robosight.io.live.encode import FrameEncoder, Published, capture_age_s, to_json
from robosight.io.live.page import PAGE_HEADERS, PAGE_HTML


def _item(image, t=1.5, index=7, seq=3):
    return Published(seq, Frame(image, t, index), Result(), time.perf_counter())


def _decode(jpeg: bytes) -> np.ndarray:
    img = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
    assert img is not None
    return img


def test_the_jpeg_is_the_annotated_picture_scaled_to_max_width():
    image = np.zeros((480, 640, 3), np.uint8)
    image[:, 320:] = (0, 0, 255)  # right half red

    def annotate(frame, result):
        out = frame.image.copy()
        out[:240, :320] = (255, 0, 0)  # top-left quarter blue
        return out

    enc = FrameEncoder(annotate=annotate, jpeg_quality=90, max_width=320)
    got = _decode(enc(_item(image)).jpeg)
    assert got.shape == (240, 320, 3)
    assert np.abs(got[20:100, 20:140].astype(int) - (255, 0, 0)).max() < 30  # the drawn blue
    assert np.abs(got[140:220, 200:300].astype(int) - (0, 0, 255)).max() < 30  # the frame's red
    assert np.abs(got[140:220, 20:140].astype(int)).max() < 30  # the frame's black


def test_the_record_message_is_strict_json_with_nan_as_null():
    enc = FrameEncoder(record=lambda f, r: {"t": f.t, "index": f.index, "q": [1.0, math.nan, math.inf],
                                            "arr": np.array([0.5, np.nan])})
    item = enc(_item(np.zeros((8, 8, 3), np.uint8), t=2.25, index=11))
    msg = json.loads(item.text)  # json.loads accepts NaN; the check is that the text has none
    assert "NaN" not in item.text and "Infinity" not in item.text
    assert msg["type"] == "record" and msg["index"] == 11 and msg["t"] == 2.25
    assert msg["record"] == {"t": 2.25, "index": 11, "q": [1.0, None, None], "arr": [0.5, None]}


def test_a_failing_annotator_or_record_is_shown_not_raised():
    image = np.full((48, 64, 3), 200, np.uint8)

    def broken(frame, result):
        raise ValueError("no markers slot")

    enc = FrameEncoder(record=broken, annotate=broken)
    item = enc(_item(image))
    msg = json.loads(item.text)
    assert msg["record"] is None
    assert "annotate: ValueError: no markers slot" in msg["error"] and "record: ValueError" in msg["error"]
    assert abs(float(_decode(item.jpeg).mean()) - 200) < 3  # the plain frame went out instead
    assert enc.errors == 2


def test_a_frame_without_image_sends_only_its_record():
    item = FrameEncoder()(_item(None, index=4))
    assert item.jpeg is None and json.loads(item.text)["record"]["index"] == 4


@pytest.mark.parametrize("kwargs", [{"jpeg_quality": 0}, {"jpeg_quality": 101}, {"max_width": 4},
                                    {"record": "pose"}, {"annotate": 3}])
def test_bad_encoder_settings_are_input_errors(kwargs):
    with pytest.raises(InputError):
        FrameEncoder(**kwargs)


def test_capture_latency_only_for_epoch_stamps():
    now = 1_700_000_000.0
    assert capture_age_s(now - 0.04, now) == pytest.approx(0.04)
    assert capture_age_s(12.5, now) is None  # a video file's clock
    assert capture_age_s(math.nan, now) is None
    assert capture_age_s(now - 3 * 86400, now) is None  # a stale or foreign clock


def test_drop_accounting_counts_every_item_a_client_never_takes():
    c = ClientCounters(1, "peer", first_seq=5)  # connected when item 5 was the newest
    c.take(5)
    assert c.dropped(latest_seq=9) == 3  # 6, 7, 8 are gone; 9 may still be sent
    c.take(9)
    c.take(10)
    assert c.dropped(latest_seq=10) == 3
    c.take(14)
    assert c.dropped(latest_seq=14) == 6


def test_rate_meter_follows_a_known_rate_and_falls_to_zero():
    meter = RateMeter(window_s=2.0)
    for k in range(41):  # 20 items per second for 2 s
        rate = meter.rate(count=k, now=100.0 + k * 0.05)
    assert rate == pytest.approx(20.0, rel=0.1)
    assert meter.rate(count=40, now=110.0) == pytest.approx(0.0, abs=0.5)


def test_to_json_keeps_unknown_objects_as_text():
    assert json.loads(to_json({"p": object.__new__(object)}))["p"].startswith("<object")


def test_the_page_loads_nothing_from_elsewhere():
    assert not re.search(r"(https?:)?//[a-z0-9]", PAGE_HTML.replace("${scheme}//", ""), re.I)
    assert "<link" not in PAGE_HTML and "@import" not in PAGE_HTML and "url(" not in PAGE_HTML
    assert "default-src 'none'" in PAGE_HEADERS["Content-Security-Policy"]
    assert "revokeObjectURL" in PAGE_HTML
