"""MOTChallenge file reading/writing and TrackEval scoring, on a made-up sequence and on TUD-Campus."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from robosight.detect import Detections
from robosight.errors import FileFormatError, InputError, MissingDependencyError
from robosight.track import BoTSORT
from robosight.track.mot import list_sequences, read_mot_file, read_sequence, write_mot_file

MOT15 = Path("/work/shared/data/mot/MOT15-train")

SEQINFO = """[Sequence]
name={name}
imDir=img1
frameRate=25
seqLength={length}
imWidth=640
imHeight=480
imExt=.jpg
"""


def make_sequence(root: Path, name="Toy-01", length=20, n=3):
    """Three people walking right; gt ids 1..n, det rows = gt boxes with score 0.9, frames 1-based."""
    seq = root / name
    (seq / "gt").mkdir(parents=True)
    (seq / "det").mkdir()
    (seq / "seqinfo.ini").write_text(SEQINFO.format(name=name, length=length))
    gt, det = [], []
    for f in range(1, length + 1):
        for i in range(n):
            left, top = 50 + 150 * i + 3 * f, 100 + 20 * i
            gt.append(f"{f},{i + 1},{left},{top},40,100,1,1,1")
            det.append(f"{f},-1,{left + 0.5},{top},40,100,0.9,-1,-1,-1")
    (seq / "gt" / "gt.txt").write_text("\n".join(gt) + "\n")
    (seq / "det" / "det.txt").write_text("\n".join(det) + "\n")
    return seq


def test_reading_frames_boxes_and_ids(tmp_path):
    seq = read_sequence(make_sequence(tmp_path))
    assert (seq.name, seq.length, seq.frame_rate, seq.image_size) == ("Toy-01", 20, 25.0, (640, 480))
    dets = seq.detections()
    assert len(dets) == 20 and all(len(d) == 3 for d in dets)
    np.testing.assert_allclose(dets[0].xyxy[0], [53.5, 100, 93.5, 200])  # frame 1: left = 50 + 3
    assert dets[0].tracker_id is None
    gt = seq.ground_truth()
    assert gt[4].tracker_id.tolist() == [1, 2, 3] and gt[4].class_id.tolist() == [1, 1, 1]
    assert [s.name for s in list_sequences(tmp_path)] == ["Toy-01"]
    assert len(seq.detections(min_confidence=0.95)[0]) == 0


def test_write_then_read_round_trip(tmp_path):
    frames = [
        Detections(
            xyxy=np.array([[10.25, 20.5, 50.0, 120.0]], np.float32),
            confidence=np.array([0.5], np.float32),
            class_id=np.zeros(1, np.int32),
            tracker_id=np.array([7]),
        ),
        Detections.empty().with_fields(tracker_id=np.zeros(0, np.int64)),
        Detections(
            xyxy=np.array([[1, 2, 3, 4], [5, 6, 7, 8]], np.float32),
            confidence=np.array([1.0, 0.25], np.float32),
            class_id=np.zeros(2, np.int32),
            tracker_id=np.array([7, 9]),
        ),
    ]
    path = tmp_path / "out" / "seq.txt"
    write_mot_file(path, frames)
    back = read_mot_file(path, length=4)
    assert [len(b) for b in back] == [1, 0, 2, 0]
    for a, b in zip(frames, back):
        np.testing.assert_allclose(a.xyxy, b.xyxy, atol=1e-3)
        assert (a.tracker_id.tolist() if len(a) else []) == (b.tracker_id.tolist() if len(b) else [])
    with pytest.raises(InputError):
        write_mot_file(tmp_path / "x.txt", [Detections.empty().with_fields(xyxy=np.ones((1, 4)), confidence=[1], class_id=[0])])


def test_bad_files_are_reported(tmp_path):
    with pytest.raises(InputError):
        read_sequence(tmp_path)
    bad = tmp_path / "bad.txt"
    bad.write_text("0,1,1,1,1,1,1\n")
    with pytest.raises(FileFormatError):
        read_mot_file(bad)
    bad.write_text("3,1,1,1,1,1,1\n")
    with pytest.raises(FileFormatError):
        read_mot_file(bad, length=2)
    bad.write_text("1,1,1,1,-1,1,1\n")
    with pytest.raises(FileFormatError):
        read_mot_file(bad)
    with pytest.raises(InputError):
        list_sequences(tmp_path, ["missing"])


def test_missing_trackeval_names_the_extra(tmp_path, monkeypatch):
    from robosight.track import evaluate

    monkeypatch.setitem(sys.modules, "trackeval", None)
    make_sequence(tmp_path)
    with pytest.raises(MissingDependencyError, match=r"robosight\[eval\]"):
        evaluate.evaluate_mot(tmp_path, BoTSORT)


def test_ground_truth_as_tracks_scores_perfectly(tmp_path):
    pytest.importorskip("trackeval")
    from robosight.track.evaluate import score_mot

    seqs = [read_sequence(make_sequence(tmp_path))]
    scores = score_mot(seqs, {"Toy-01": seqs[0].ground_truth()})
    for key in ("HOTA", "MOTA", "IDF1"):
        assert scores.combined[key] == pytest.approx(100.0)
    assert scores.combined["IDSW"] == 0


def test_tracker_on_a_toy_sequence(tmp_path):
    pytest.importorskip("trackeval")
    from robosight.track.evaluate import evaluate_mot

    make_sequence(tmp_path)
    scores = evaluate_mot(tmp_path, BoTSORT)
    # Tracks are output from their first frame (the first min_hits frames confirm at once): only the
    # 0.5 px box offset costs anything.
    assert scores.combined["IDSW"] == 0 and scores.combined["MOTA"] == pytest.approx(100.0)
    assert scores.combined["HOTA"] > 95 and scores.frames == 20 and scores.fps > 0
    assert "COMBINED" in scores.table()


@pytest.mark.skipif(not (MOT15 / "TUD-Campus").is_dir(), reason="shared MOT15 data not present")
def test_tud_campus_end_to_end():
    pytest.importorskip("trackeval", reason="trackeval (robosight[eval]) not installed")
    from robosight.track.evaluate import evaluate_mot

    scores = evaluate_mot(MOT15, BoTSORT, sequences=["TUD-Campus"])
    row = scores.per_sequence["TUD-Campus"]
    assert row == scores.combined
    # Pinned from this implementation (HOTA 54.7, MOTA 64.9, IDF1 76.8, IDSW 4 when written); our SORT gets
    # HOTA 47.2 here.
    assert 52.0 <= row["HOTA"] <= 57.5
    assert 60.0 <= row["MOTA"] <= 70.0
    assert 70.0 <= row["IDF1"] <= 82.0
    assert row["IDSW"] <= 8
