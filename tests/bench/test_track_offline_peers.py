"""The offline-post-processing comparison with boxmot (robosight.bench.track_offline_peers): the report, the
row conversions boxmot's GSI reads and writes, the clear error without boxmot, and the overwrite rule.
boxmot is not installed in CI; the one test that runs it is skipped there."""

from __future__ import annotations

import builtins
from pathlib import Path

import numpy as np
import pytest

from robosight.bench import track_offline_peers as top
from robosight.detect.detections import Detections


def _tracks() -> list[Detections]:
    def frame(rows: list[tuple[int, float]]) -> Detections:
        return Detections(xyxy=np.array([[x, 10.0, x + 20.0, 50.0] for _, x in rows], np.float32).reshape(-1, 4),
                          confidence=np.full(len(rows), 0.9, np.float32), class_id=np.zeros(len(rows), np.int32),
                          tracker_id=np.array([i for i, _ in rows], np.int64))

    return [frame([(3, 0.0), (5, 100.0)]), frame([]), frame([(3, 4.5)])]


def test_rows_round_trip_in_boxmots_layout():
    tracks = _tracks()
    rows = top.tracks_to_boxmot_rows(tracks)
    assert rows.shape == (3, 9)
    assert rows[:, 0].tolist() == [1, 1, 3] and rows[:, 1].tolist() == [3, 5, 3]
    assert rows[0, 2:6].tolist() == [0, 10, 20, 40]  # x, y, w, h
    back = top.boxmot_rows_to_tracks(rows, len(tracks))
    assert [len(d) for d in back] == [2, 0, 1]
    for a, b in zip(tracks, back):
        np.testing.assert_allclose(a.xyxy, b.xyxy)
        assert a.tracker_id is not None and b.tracker_id is not None
        assert sorted(a.tracker_id.tolist()) == sorted(b.tracker_id.tolist())
    assert top.tracks_to_boxmot_rows([Detections.empty()]).shape == (0, 9)
    assert [len(d) for d in top.boxmot_rows_to_tracks(np.zeros((0, 9)), 2)] == [0, 0]
    with pytest.raises(top.InputError):
        top.boxmot_rows_to_tracks(rows, 2)  # frame 3 of a 2-frame sequence


def test_the_file_is_written_as_boxmot_writes_it(tmp_path):
    path = tmp_path / "seq.txt"
    top.write_boxmot_file(path, top.tracks_to_boxmot_rows(_tracks()))
    assert path.read_text().splitlines()[0] == "1,3,0,10,20,40,0.89999998,0,-1"


def _result() -> top.OfflinePeersResult:
    def s(h: float, idsw: float) -> dict[str, float]:
        return {"HOTA": h, "IDF1": h + 10, "MOTA": h - 1, "AssA": h + 1, "DetA": h - 2, "IDSW": idsw}

    rows = [top.OfflinePeerRow(k, top.LABELS[k], {"online": s(38.0 - i, 400), "robosight": s(39.5 - i, 300),
                                                   "robosight-link": s(40.0 - i, 280),
                                                   "boxmot-gsi": s(39.25 - i, 310), "boxmot-gsi-float": s(39.4 - i, 305)},
                               1000 * (i + 1), {"robosight": 40.0, "robosight-link": 50.0, "boxmot-gsi": 60.0,
                                                "boxmot-gsi-float": 45.0})
            for i, k in enumerate(top.TRACKERS)]
    return top.OfflinePeersResult("/x/MOT15-train", ["A", "B"], rows, {"interval": 20, "tau": 10}, repeats=3,
                                  seconds=12.0, environment={"boxmot": "25.0.0"})


def test_report_has_one_row_per_tracker_and_the_gains():
    text = top.format_offline_peers_report(_result())
    assert ("| robosight BoT-SORT (default) | 38.00 | 48.00 | 400 | 39.50 | 49.50 | 300 | 40.00 | 50.00 | 280 "
            "| 39.25 | 49.25 | 310 | 40.0 | 50.0 | 60.0 |") in text
    assert "| boxmot ByteTrack | +1.50 / +1.50 / -100 | +2.00 / +2.00 / -120 | +1.25 / +1.25 / -90 | +1.40 / +1.40 / -95 |" in text
    assert "boxmot BoT-SORT (no CMC, no ReID)" in text and "interval 20, tau 10" in text
    assert "best of 3 pass(es)" in text and "boxmot 25.0.0" in text
    assert text.count("\n| ") == 3 + 3 + 3 * len(top.POSTS) + 3  # three tables' heads and rows


def test_without_boxmot_the_error_names_it(monkeypatch, tmp_path):
    real = builtins.__import__

    def no_boxmot(name, *args, **kwargs):
        if name == "boxmot" or name.startswith("boxmot."):
            raise ImportError(f"No module named {name!r}")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_boxmot)
    with pytest.raises(top.BoxmotMissingError, match="needs the package 'boxmot'"):
        top.import_boxmot()
    with pytest.raises(top.BoxmotMissingError):
        top.run_offline_peers(tmp_path)
    with pytest.raises(SystemExit, match="boxmot"):
        top.main(["--mot-dir", str(tmp_path), "--out", str(tmp_path / "r.md")])
    assert not (tmp_path / "r.md").exists()


def test_an_existing_report_is_kept_without_overwrite(tmp_path: Path):
    out = tmp_path / "r.md"
    out.write_text("keep")
    with pytest.raises(SystemExit, match="refusing to overwrite"):
        top.main(["--out", str(out)])  # refused before anything runs (and before boxmot is needed)
    assert out.read_text() == "keep"


def test_bad_arguments_are_refused(tmp_path):
    with pytest.raises(top.InputError, match="unknown"):
        top.run_offline_peers(tmp_path, trackers=["nope"])
    with pytest.raises(top.InputError, match="repeats"):
        top.run_offline_peers(tmp_path, repeats=0)


SEQINFO = "[Sequence]\nname={name}\nimDir=img1\nframeRate=25\nseqLength={n}\nimWidth=320\nimHeight=240\nimExt=.jpg\n"


def test_a_real_run_on_a_tiny_sequence(tmp_path):
    pytest.importorskip("boxmot", reason="boxmot is not installed (CI does not install it)")
    pytest.importorskip("trackeval")
    seq = tmp_path / "Toy-01"
    (seq / "gt").mkdir(parents=True)
    (seq / "det").mkdir()
    n = 30
    (seq / "seqinfo.ini").write_text(SEQINFO.format(name="Toy-01", n=n))
    gt, det = [], []
    for f in range(1, n + 1):
        for k in range(2):
            x, y = 20.0 + 3 * f + 120 * k, 40.0 + 60 * k
            gt.append(f"{f},{k + 1},{x:.1f},{y:.1f},30,60,1,-1,-1,-1")
            if not (k == 0 and 10 <= f <= 13):  # a hole for the offline modes to fill
                det.append(f"{f},-1,{x + 0.5:.1f},{y:.1f},30,60,0.95,-1,-1,-1")
    (seq / "gt" / "gt.txt").write_text("\n".join(gt) + "\n")
    (seq / "det" / "det.txt").write_text("\n".join(det) + "\n")
    res = top.run_offline_peers(tmp_path, repeats=1)
    assert [r.key for r in res.rows] == list(top.TRACKERS)
    for r in res.rows:
        assert set(r.scores) == set(top.POSTS)
        assert r.scores["robosight"]["HOTA"] >= r.scores["online"]["HOTA"] - 1e-9
    assert res.boxmot_gsi == {"interval": 20, "tau": 10}
