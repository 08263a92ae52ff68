"""Hostile MOTChallenge folders: ``track eval`` and ``track run`` either score with the right protocol or
refuse with one line and exit 2, never a traceback, a silently partial score, or exit 0 on nonsense.
Each test builds its own tiny MOT folder in tmp_path and compares against its ground truth."""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
import pytest

from robosight.cli import main
from robosight.errors import FileFormatError, InputError
from robosight.track import SORT, BoTSORT
from robosight.track.evaluate import evaluate_mot, score_mot
from robosight.track.mot import list_sequences, read_mot_rows, read_sequence

SEQINFO = "[Sequence]\nname={name}\nimDir=img1\nframeRate=25\nseqLength={length}\nimWidth=640\nimHeight=480\nimExt=.jpg\n"


def gt_rows(length: int, n: int = 3) -> list[str]:
    """``n`` people walking right in every frame, MOT15 layout (10 columns, world coordinates -1)."""
    return [f"{f},{i + 1},{50 + 150 * i + 3 * f},{100 + 20 * i},40,100,1,-1,-1,-1"
            for f in range(1, length + 1) for i in range(n)]


def det_rows(length: int, n: int = 3, score: str = "0.9") -> list[str]:
    return [f"{f},-1,{50.5 + 150 * i + 3 * f},{100 + 20 * i},40,100,{score},-1,-1,-1"
            for f in range(1, length + 1) for i in range(n)]


def make_sequence(root: Path, name: str = "Toy-01", length: int = 12, gt: list[str] | None = None,
                  det: list[str] | None = None) -> Path:
    seq = root / name
    (seq / "gt").mkdir(parents=True)
    (seq / "det").mkdir()
    (seq / "seqinfo.ini").write_text(SEQINFO.format(name=name, length=length))
    (seq / "gt" / "gt.txt").write_text("".join(r + "\n" for r in (gt_rows(length) if gt is None else gt)))
    (seq / "det" / "det.txt").write_text("".join(r + "\n" for r in (det_rows(length) if det is None else det)))
    return seq


def one_line(exc: pytest.ExceptionInfo) -> str:
    text = str(exc.value)
    assert "\n" not in text, text
    return text


def cli_error(capsys, argv: list[str]) -> str:
    """The one stderr line of a command that must exit 2."""
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("robosight: error:"), err
    return err


@pytest.fixture
def trackeval():
    return pytest.importorskip("trackeval")


# --- sequence names TrackEval uses itself ------------------------------------------------------------------


@pytest.mark.parametrize("name", ["COMBINED_SEQ", "COMBINED_SEQ-2", "pedestrian"])
def test_a_sequence_named_like_trackevals_own_keys_is_scored(tmp_path, trackeval, name):
    # TrackEval keeps its combined result under "COMBINED_SEQ": a sequence of that name once crashed it
    seqs = [read_sequence(make_sequence(tmp_path, name)), read_sequence(make_sequence(tmp_path, "Toy-02"))]
    gt = seqs[0].ground_truth()
    half = [d if f % 2 else d[np.zeros(len(d), bool)] for f, d in enumerate(gt)]  # every other frame missed
    scores = score_mot(seqs, {name: half, "Toy-02": seqs[1].ground_truth()})
    assert list(scores.per_sequence) == [name, "Toy-02"]
    assert scores.per_sequence[name]["FN"] == 3 * 6 and scores.per_sequence[name]["FP"] == 0
    assert scores.per_sequence["Toy-02"]["MOTA"] == pytest.approx(100.0)
    assert scores.combined["FN"] == 3 * 6 and scores.combined["MOTA"] == pytest.approx(100.0 * (72 - 18) / 72)
    assert set(scores.extra["trackeval"]) == {name, "Toy-02"}


def test_track_eval_scores_a_sequence_named_combined_seq(tmp_path, capsys, trackeval):
    make_sequence(tmp_path, "COMBINED_SEQ")
    assert main(["track", "eval", "--data", str(tmp_path), "--tracker", "sort"]) == 0
    rows = [line.split() for line in capsys.readouterr().out.splitlines()]
    assert [r[0] for r in rows if r and r[0].startswith("COMBINED")] == ["COMBINED_SEQ", "COMBINED"]


# --- folders that would silently be left out ---------------------------------------------------------------


@pytest.mark.parametrize("broken", ["missing", "a folder"])
def test_a_sequence_without_a_seqinfo_file_beside_others_is_refused_not_skipped(tmp_path, capsys, broken):
    make_sequence(tmp_path, "Toy-01")
    bad = make_sequence(tmp_path, "Toy-02")
    (bad / "seqinfo.ini").unlink()
    if broken == "a folder":
        (bad / "seqinfo.ini").mkdir()
    with pytest.raises(InputError) as exc:
        list_sequences(tmp_path)
    text = one_line(exc)
    assert f"{bad} has gt/ or det/ but no seqinfo.ini file" in text and "left out" in text
    assert [s.name for s in list_sequences(tmp_path, ["Toy-01"])] == ["Toy-01"]  # named: the others don't matter
    assert "Toy-02 has gt/ or det/ but no seqinfo.ini" in cli_error(capsys, ["track", "eval", "--data", str(tmp_path)])


def test_folders_without_gt_or_det_beside_sequences_are_ignored(tmp_path):
    make_sequence(tmp_path, "Toy-01")
    (tmp_path / "notes").mkdir()
    (tmp_path / "seqmap.txt").write_text("name\nToy-01\n")
    (tmp_path / "loop").symlink_to("loop")
    assert [s.name for s in list_sequences(tmp_path)] == ["Toy-01"]


def test_a_sequence_without_ground_truth_says_it_cannot_be_scored(tmp_path, capsys, trackeval):
    seq = make_sequence(tmp_path / "test", "Toy-01")
    (seq / "gt" / "gt.txt").unlink()
    err = cli_error(capsys, ["track", "eval", "--data", str(tmp_path)])
    assert "sequence Toy-01 has no ground truth" in err and "test split has none" in err


@pytest.mark.parametrize("kind, words", [("folder", "is a folder, not a text file"),
                                         ("loop", "is a symbolic link to nothing (broken, or a loop)"),
                                         ("dangling", "is a symbolic link to nothing (broken, or a loop)")])
def test_a_mot_file_that_is_not_a_file_says_what_it_is(tmp_path, capsys, trackeval, kind, words):
    seq = make_sequence(tmp_path, "Toy-01")
    gt = seq / "gt" / "gt.txt"
    gt.unlink()
    if kind == "folder":
        gt.mkdir()
    else:
        gt.symlink_to("gt.txt" if kind == "loop" else tmp_path / "nowhere.txt")
    with pytest.raises(InputError, match=re.escape(words)):
        read_mot_rows(gt)
    assert f"MOT file {gt} {words}" in cli_error(capsys, ["track", "eval", "--data", str(tmp_path)])


@pytest.mark.skipif(getattr(os, "geteuid", lambda: 1)() == 0, reason="root reads files whatever their mode")
def test_an_unreadable_ground_truth_is_one_line(tmp_path, capsys, trackeval):
    gt = make_sequence(tmp_path, "Toy-01") / "gt" / "gt.txt"
    gt.chmod(0)
    try:
        assert "Permission denied" in cli_error(capsys, ["track", "eval", "--data", str(tmp_path)])
    finally:
        gt.chmod(0o644)


# --- ground truth no track can match ---------------------------------------------------------------------


def _flat(rows: list[str], which: set[int]) -> list[str]:
    """``rows`` with the width of the rows at the indices ``which`` set to 0."""
    out = []
    for k, r in enumerate(rows):
        c = r.split(",")
        if k in which:
            c[4] = "0"
        out.append(",".join(c))
    return out


def test_ground_truth_of_boxes_without_area_is_refused(tmp_path, trackeval):
    rows = gt_rows(12)
    make_sequence(tmp_path, gt=_flat(rows, set(range(len(rows)))))
    with pytest.raises(FileFormatError, match="every scored box has zero width or height") as exc:
        evaluate_mot(tmp_path, SORT)
    assert "gt.txt" in one_line(exc)


def test_a_few_boxes_without_area_are_scored_as_misses_with_a_warning(tmp_path, trackeval):
    rows = gt_rows(12)
    good = read_sequence(make_sequence(tmp_path / "good", gt=rows))
    seq = read_sequence(make_sequence(tmp_path / "flat", gt=_flat(rows, {4, 9})))
    scores = score_mot([seq], {"Toy-01": good.ground_truth()})  # a perfect tracker of the real boxes
    assert scores.combined["FN"] == 2 and scores.combined["FP"] == 2  # the flat boxes can match nothing
    (warning,) = scores.warnings
    assert "2 scored ground-truth box(es) have zero width or height (first on line 5 of gt.txt)" in warning


# --- detections the tracker cannot use -----------------------------------------------------------------------


@pytest.mark.parametrize("score", ["-1", "0", "-4.5"])
def test_a_tracker_that_outputs_no_track_anywhere_is_refused(tmp_path, capsys, trackeval, score):
    # BoT-SORT keeps detections by score: none of these starts a track, and every figure would be 0
    make_sequence(tmp_path, det=det_rows(12, score=score))
    with pytest.raises(InputError) as exc:
        evaluate_mot(tmp_path, BoTSORT)
    text = one_line(exc)
    assert f"no tracks on any sequence from 36 detections scoring {score} to {score}" in text
    assert "the tracker output no tracks" in cli_error(capsys, ["track", "eval", "--data", str(tmp_path)])


def test_sort_ignores_scores_so_detections_without_scores_are_tracked(tmp_path, trackeval):
    make_sequence(tmp_path, det=det_rows(12, score="-1"))
    scores = evaluate_mot(tmp_path, SORT)
    assert scores.combined["IDF1"] > 90 and scores.combined["IDSW"] == 0
    assert any("scores (column 7) run from -1 to -1, outside 0 to 1" in w for w in scores.warnings)


def test_one_sequence_without_tracks_is_scored_with_a_warning(tmp_path, trackeval):
    make_sequence(tmp_path, "Toy-01")
    make_sequence(tmp_path, "Toy-02", det=det_rows(12, score="-1"))
    scores = evaluate_mot(tmp_path, BoTSORT)
    assert scores.per_sequence["Toy-02"]["FN"] == 36 and scores.per_sequence["Toy-01"]["MOTA"] > 90
    assert "Toy-02: the tracker output no tracks" in scores.warnings


def test_detection_scores_outside_0_to_1_are_scored_with_a_warning(tmp_path, trackeval):
    make_sequence(tmp_path, det=det_rows(12, score="90"))
    scores = evaluate_mot(tmp_path, BoTSORT)
    assert scores.combined["MOTA"] > 90
    assert scores.warnings == ("Toy-01: det.txt scores (column 7) run from 90 to 90, outside 0 to 1, the range "
                               "the trackers' score thresholds assume",)


def test_detection_scores_in_0_to_1_give_no_warning(tmp_path, trackeval):
    make_sequence(tmp_path, det=det_rows(12, score="1"))
    assert evaluate_mot(tmp_path, BoTSORT).warnings == ()


# --- spellings of the same file score the same ---------------------------------------------------------------


def _variants(text: str) -> dict[str, bytes]:
    lines = text.splitlines()
    return {
        "bom": b"\xef\xbb\xbf" + text.encode(),
        "crlf": text.replace("\n", "\r\n").encode(),
        "cr": text.replace("\n", "\r").encode(),
        "blank lines": ("\n \n" + "\n\n".join(lines) + "\n\n\t\n").encode(),
        "trailing commas": "".join(line + ",\n" for line in lines).encode(),
        "spaces": text.replace(",", " , ").encode(),
        "float frames": "".join(line.replace(",", ".0,", 1) + "\n" for line in lines).encode(),
        "reversed": "".join(line + "\n" for line in lines[::-1]).encode(),
    }


@pytest.mark.parametrize("variant", list(_variants("1,2\n")))
@pytest.mark.parametrize("which", ["gt", "det"])
def test_spellings_of_the_same_rows_give_the_same_scores(tmp_path, trackeval, which, variant):
    clean = make_sequence(tmp_path / "clean")
    ref = evaluate_mot(tmp_path / "clean", BoTSORT)
    seq = make_sequence(tmp_path / "odd")
    path = seq / which / f"{which}.txt"
    path.write_bytes(_variants((clean / which / f"{which}.txt").read_text())[variant])
    got = evaluate_mot(tmp_path / "odd", BoTSORT)
    assert got.combined == ref.combined and got.warnings == ref.warnings


# --- track run on MOT data -------------------------------------------------------------------------------


def test_track_run_on_a_det_txt_points_to_track_eval(tmp_path, capsys):
    seq = make_sequence(tmp_path)
    err = cli_error(capsys, ["track", "run", str(seq / "det" / "det.txt"), "--model", "color:red",
                             "--out", str(tmp_path / "out")])
    assert "is a text file, not a video or images" in err and "robosight track eval --data" in err
    assert not (tmp_path / "out").exists()


def test_track_run_on_a_sequence_folder_points_to_its_images(tmp_path, capsys):
    seq = make_sequence(tmp_path)
    err = cli_error(capsys, ["track", "run", str(seq), "--model", "color:red", "--out", str(tmp_path / "out")])
    assert "is a MOTChallenge sequence folder" in err and str(seq / "img1") in err
