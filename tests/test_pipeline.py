"""The runner: bad frames are skipped and counted, Ctrl-C leaves complete files, sinks always close."""

from __future__ import annotations

import json
import os
import signal

import cv2
import numpy as np
import pytest

from robosight.errors import FrameError
from robosight.frames import Frame
from robosight.io import JsonlSink, VideoSink
from robosight.pipeline import run_pipeline


class Frames:
    """A source of n small frames; ``bad`` maps index -> what to yield instead of a good image."""

    def __init__(self, n, bad=None, raise_at=None):
        self.n, self.bad, self.raise_at = n, bad or {}, raise_at
        self.camera, self.fps, self.closed = None, 10.0, False

    def __len__(self):
        return self.n

    def __iter__(self):
        for i in range(self.n):
            if i == self.raise_at:
                raise KeyboardInterrupt
            img = np.full((48, 64, 3), i * 10 % 256, np.uint8)
            yield Frame(self.bad.get(i, img), i / self.fps, i)

    def close(self):
        self.closed = True


class Tag:
    """A stage that records the frame's mean grey level; can fail or send SIGINT at given frames."""

    name = "tag"
    slots = ("level",)

    def __init__(self, fail_at=(), sigint_at=None, crash_at=None):
        self.fail_at, self.sigint_at, self.crash_at = set(fail_at), sigint_at, crash_at

    def __call__(self, frame, result):
        if frame.index in self.fail_at:
            raise FrameError("corrupt")
        if frame.index == self.crash_at:
            raise RuntimeError("bug")
        if frame.index == self.sigint_at:
            os.kill(os.getpid(), signal.SIGINT)
        result.slots["level"] = float(frame.image.mean())


def _record(frame, result):
    return {"index": frame.index, "t": frame.t, "level": result.slots["level"]}


def _video_frames(path):
    cap = cv2.VideoCapture(str(path))
    n = 0
    while cap.read()[0]:
        n += 1
    cap.release()
    return n


def _jsonl(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_bad_frames_are_skipped_counted_and_not_fatal(tmp_path):
    bad = {1: None, 3: np.zeros((48, 64), np.float32), 4: np.zeros((48, 64, 4), np.uint8)}
    sink = JsonlSink(tmp_path / "out.jsonl", record=_record)
    stats = run_pipeline(Frames(8, bad), [Tag(fail_at={6})], [sink])
    assert stats.frames_read == 8
    assert stats.frames_processed == 4
    assert stats.frames_skipped == 4
    assert stats.skip_reasons["unreadable image"] == 1
    assert stats.skip_reasons["not an HxWx3 uint8 image"] == 2
    assert stats.skip_reasons["tag: corrupt"] == 1
    assert [r["index"] for r in _jsonl(sink.path)] == [0, 2, 5, 7]
    assert not stats.interrupted


def test_ctrl_c_finishes_the_frame_and_leaves_complete_files(tmp_path):
    src = Frames(50)
    jsonl = JsonlSink(tmp_path / "out.jsonl", record=_record)
    video = VideoSink(tmp_path / "out.mp4", fps=10)
    stats = run_pipeline(src, [Tag(sigint_at=6)], [jsonl, video])
    assert stats.interrupted
    assert stats.frames_processed == 7  # frames 0..6: the interrupted frame is completed
    records = _jsonl(jsonl.path)
    assert [r["index"] for r in records] == list(range(7))
    assert records[6]["level"] == pytest.approx(60.0)
    assert _video_frames(video.path) == 7  # the MP4 was finalised (readable, every frame there)
    assert src.closed
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # handler restored


def test_keyboard_interrupt_inside_the_source_still_closes_sinks(tmp_path):
    src = Frames(50, raise_at=5)
    jsonl = JsonlSink(tmp_path / "out.jsonl", record=_record)
    video = VideoSink(tmp_path / "out.mp4", fps=10)
    stats = run_pipeline(src, [Tag()], [jsonl, video])
    assert stats.interrupted and stats.frames_processed == 5
    assert len(_jsonl(jsonl.path)) == 5
    assert _video_frames(video.path) == 5


def test_an_unexpected_error_propagates_after_closing_everything(tmp_path):
    src = Frames(10)
    jsonl = JsonlSink(tmp_path / "out.jsonl", record=_record)
    with pytest.raises(RuntimeError):
        run_pipeline(src, [Tag(crash_at=3)], [jsonl])
    assert src.closed and jsonl.written == [jsonl.path]  # closed: the frames before the crash are kept
    assert len(_jsonl(jsonl.path)) == 3


def test_max_frames_and_stage_timing(tmp_path):
    stats = run_pipeline(Frames(20), [Tag()], [], max_frames=5)
    assert stats.frames_read == 5 and stats.frames_processed == 5
    assert set(stats.stage_time_s) == {"tag"} and stats.stage_time_s["tag"] > 0
    assert stats.pipeline_fps > 0


def test_reading_a_result_slot_no_stage_declared_is_an_error_not_none(tmp_path):
    from robosight.frames import UndeclaredSlotError

    seen = []

    class Reader:
        def write(self, frame, result):
            seen.append(result.slots.get("level"))  # declared by Tag: fine
            result.slots.get("levle")  # a typo: must not read back as None

    with pytest.raises(UndeclaredSlotError, match="levle"):
        run_pipeline(Frames(3), [Tag()], [Reader()])
    assert len(seen) == 1 and seen[0] is not None
