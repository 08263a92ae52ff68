"""Sinks follow the file rules: outputs checked before the run, never replaced unasked, written into a
temporary file that becomes the target only when complete, no file when no frame came."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from robosight.errors import InputError
from robosight.files import OutputExistsError, atomic_write, check_writable, regular_file
from robosight.frames import Frame, Result
from robosight.io.sinks import ImageFolderSink, JsonlSink, VideoSink, output_names


def _frame(i: int, source: str | None = None) -> Frame:
    img = np.full((48, 64, 3), 40 * (i % 5), np.uint8)
    return Frame(img, i / 10.0, i, None, source=source)


def _record(frame, result):
    return {"index": frame.index}


def test_jsonl_appears_only_when_closed_and_replaces_only_when_asked(tmp_path):
    target = tmp_path / "r.jsonl"
    target.write_text("previous good run\n")
    with pytest.raises(OutputExistsError):
        JsonlSink(target, _record)
    sink = JsonlSink(target, _record, header={"format": "robosight.test"}, overwrite=True)
    for i in range(3):
        sink.write(_frame(i), Result())
    assert target.read_text() == "previous good run\n"  # still the old file while the run goes on
    sink.close()
    lines = [json.loads(x) for x in target.read_text().splitlines()]
    assert lines[0]["header"]["format"] == "robosight.test" and [r["index"] for r in lines[1:]] == [0, 1, 2]
    assert sink.written == [target]
    assert not list(tmp_path.glob(".*")), "the temporary file is gone"


def test_a_sink_that_got_no_frame_writes_no_file(tmp_path):
    target = tmp_path / "old.jsonl"
    target.write_text("keep me\n")
    sink = JsonlSink(target, _record, overwrite=True)
    sink.close()
    video = VideoSink(tmp_path / "v.mp4", 10.0)
    video.close()
    assert target.read_text() == "keep me\n" and not (tmp_path / "v.mp4").exists()
    assert sink.written == [] and video.written == []


def test_discard_leaves_the_old_file(tmp_path):
    target = tmp_path / "r.jsonl"
    target.write_text("old\n")
    sink = JsonlSink(target, _record, overwrite=True)
    sink.write(_frame(0), Result())
    sink.discard()
    assert target.read_text() == "old\n" and not list(tmp_path.glob(".*"))


def test_video_is_finalised_on_close_and_plays(tmp_path):
    target = tmp_path / "v.mp4"
    sink = VideoSink(target, 10.0)
    for i in range(4):
        sink.write(_frame(i), Result())
    assert not target.exists()
    sink.close()
    cap = cv2.VideoCapture(str(target))
    n = 0
    while cap.read()[0]:
        n += 1
    assert n == 4


def test_output_names_are_unique_per_input():
    names = output_names([Path("a/shot.jpg"), Path("a/shot.png"), Path("a/other.png"), Path("b/shot.jpg")], "_m.png")
    assert names["a/shot.jpg"] != names["a/shot.png"] != names["b/shot.jpg"]
    assert len(set(names.values())) == 4 and names["a/other.png"] == "other_m.png"


def test_image_sink_checks_every_target_before_the_run(tmp_path):
    inputs = [tmp_path / "shot.jpg", tmp_path / "shot.png"]
    out = tmp_path / "out"
    out.mkdir()
    (out / "shot_png_m.png").write_bytes(b"previous")
    with pytest.raises(OutputExistsError):
        ImageFolderSink(out, None, "_m.png", inputs)
    sink = ImageFolderSink(tmp_path / "fresh", None, "_m.png", inputs)
    for i, p in enumerate(inputs):
        sink.write(_frame(i, str(p)), Result())
    assert sorted(p.name for p in (tmp_path / "fresh").iterdir()) == ["shot_jpg_m.png", "shot_png_m.png"]


def test_atomic_write_refuses_folders_missing_parents_and_existing_files(tmp_path):
    with pytest.raises(InputError, match="is a folder"):
        atomic_write(tmp_path, "x")
    with pytest.raises(InputError, match="does not exist"):
        atomic_write(tmp_path / "no" / "x.txt", "x")
    atomic_write(tmp_path / "x.txt", "one")
    with pytest.raises(OutputExistsError):
        atomic_write(tmp_path / "x.txt", "two")
    atomic_write(tmp_path / "x.txt", b"two", overwrite=True)
    assert (tmp_path / "x.txt").read_bytes() == b"two"
    assert check_writable(tmp_path / "sub" / "y.txt", make_parents=True).parent.is_dir()


def test_regular_file_refuses_fifos_and_folders(tmp_path):
    import os

    os.mkfifo(tmp_path / "b.jpg")
    with pytest.raises(InputError, match="FIFO"):
        regular_file(tmp_path / "b.jpg", "image")
    with pytest.raises(InputError, match="folder"):
        regular_file(tmp_path, "image")
    with pytest.raises(InputError, match="does not exist"):
        regular_file(tmp_path / "none.png", "image")
