"""MOT data is validated before TrackEval sees it: bad rows name the file, line and column; bad seqinfo.ini
names the key; bad parameters name the parameter; results that would be silently meaningless are refused
or warned about. Every test builds its own tiny MOT folder in tmp_path."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from robosight.detect import Detections
from robosight.errors import FileFormatError, InputError, ParameterError
from robosight.track import BoTSORT
from robosight.track.evaluate import (
    BENCHMARKS,
    check_benchmark,
    choose_protocol,
    evaluate_mot,
    score_mot,
)
from robosight.track.mot import (
    find_sequence_root,
    list_sequences,
    read_mot_file,
    read_mot_rows,
    read_sequence,
)

SEQINFO = "[Sequence]\nname={name}\nimDir=img1\nframeRate=25\nseqLength={length}\nimWidth=640\nimHeight=480\nimExt=.jpg\n"


def gt_rows(length: int, n: int = 3, layout: str = "MOT17") -> list[str]:
    """``n`` people walking right in every frame: MOT17 layout (9 columns, class 1, visibility 1) or MOT15
    layout (10 columns, world coordinates -1)."""
    tail = "1,1,1" if layout == "MOT17" else "1,-1,-1,-1"
    return [f"{f},{i + 1},{50 + 150 * i + 3 * f},{100 + 20 * i},40,100,{tail}"
            for f in range(1, length + 1) for i in range(n)]


def det_rows(length: int, n: int = 3) -> list[str]:
    return [f"{f},-1,{50.5 + 150 * i + 3 * f},{100 + 20 * i},40,100,0.9,-1,-1,-1"
            for f in range(1, length + 1) for i in range(n)]


def make_sequence(root: Path, name: str = "Toy-01", length: int = 12, gt: list[str] | None = None,
                  det: list[str] | None = None, seqinfo: str | None = None, layout: str = "MOT17") -> Path:
    seq = root / name
    (seq / "gt").mkdir(parents=True)
    (seq / "det").mkdir()
    (seq / "seqinfo.ini").write_text(seqinfo if seqinfo is not None else SEQINFO.format(name=name, length=length))
    gt = gt_rows(length, layout=layout) if gt is None else gt
    det = det_rows(length) if det is None else det
    (seq / "gt" / "gt.txt").write_text("".join(r + "\n" for r in gt))
    (seq / "det" / "det.txt").write_text("".join(r + "\n" for r in det))
    return seq


class NeverCalled:
    """A tracker factory that fails the test if a tracker is made: validation must come first."""

    def __call__(self):
        raise AssertionError("a tracker ran before the inputs were validated")


def one_line(exc: pytest.ExceptionInfo) -> str:
    text = str(exc.value)
    assert "\n" not in text, text
    return text


# --- rows of gt.txt / det.txt / result files ---------------------------------------------------------------

GOOD = "1,1,10,20,30,40,1,-1,-1,-1"


@pytest.mark.parametrize(
    "bad_row, field, column, words",
    [
        ("2,1,abc,20,30,40,1,-1,-1,-1", "left", 3, "not a number: 'abc'"),
        ("2,1,10,20,nan,40,1,-1,-1,-1", "width", 5, "not a finite number"),
        ("2,1,10,20,30,inf,1,-1,-1,-1", "height", 6, "not a finite number"),
        ("2,1,10,20,30,40,-inf,-1,-1,-1", "conf", 7, "not a finite number"),
        ("2,1,10,,30,40,1,-1,-1,-1", "top", 4, "empty"),
        ("0,1,10,20,30,40,1,-1,-1,-1", "frame", 1, "from 1"),
        ("-3,1,10,20,30,40,1,-1,-1,-1", "frame", 1, "from 1"),
        ("1.5,1,10,20,30,40,1,-1,-1,-1", "frame", 1, "whole numbers"),
        ("2,1.5,10,20,30,40,1,-1,-1,-1", "id", 2, "whole numbers"),
        ("2,1,10,20,-30,40,1,-1,-1,-1", "width", 5, "negative width"),
        ("2,1,10,20,30,-4,1,-1,-1,-1", "height", 6, "negative height"),
        ("2,1,1e12,20,30,40,1,-1,-1,-1", "left", 3, "beyond"),
        ("2,1,10,20,30,40,1,-1,-1,1e39", "z", 10, "not a finite number"),
    ],
)
def test_a_bad_cell_names_file_field_line_and_column(tmp_path, bad_row, field, column, words):
    path = tmp_path / "res.txt"
    path.write_text(f"{GOOD}\n\n{bad_row}\n")  # the blank line counts: the bad row is line 3
    with pytest.raises(FileFormatError) as exc:
        read_mot_file(path)
    text = one_line(exc)
    assert exc.value.field == field and str(path) in text
    assert f"line 3, column {column}" in text and words in text


@pytest.mark.parametrize(
    "text, words",
    [
        (f"{GOOD}\n{GOOD[:-3]}\n", "line 2: 9 columns, but line 1 has 10"),
        (f"{GOOD},5\n", "line 1: 11 column(s)"),
        ("1,1,10,20,30,40\n", "line 1: 6 column(s)"),
        ("1 1 10 20 30 40 1\n", "comma-separated"),
    ],
)
def test_ragged_or_wrongly_sized_rows_are_refused(tmp_path, text, words):
    path = tmp_path / "res.txt"
    path.write_text(text)
    with pytest.raises(FileFormatError, match="columns|column") as exc:
        read_mot_file(path)
    assert words in one_line(exc)


def test_duplicate_frame_and_id_is_refused_with_both_lines(tmp_path):
    path = tmp_path / "res.txt"
    path.write_text("1,1,10,20,30,40,1,-1,-1,-1\n1,2,10,20,30,40,1,-1,-1,-1\n2,1,1,2,3,4,1,-1,-1,-1\n"
                    "1,1,50,60,30,40,1,-1,-1,-1\n")
    with pytest.raises(FileFormatError) as exc:
        read_mot_file(path)
    text = one_line(exc)
    assert "line 4" in text and "line 1" in text and "frame 1 has id 1 twice" in text
    # ground truth too
    with pytest.raises(FileFormatError, match="twice"):
        read_mot_file(path, ground_truth=True)


def test_detections_may_repeat_id_minus_one_but_not_mix_with_tracks(tmp_path):
    path = tmp_path / "det.txt"
    path.write_text("1,-1,10,20,30,40,0.9,-1,-1,-1\n1,-1,50,20,30,40,0.8,-1,-1,-1\n")
    frames = read_mot_file(path)
    assert len(frames[0]) == 2 and frames[0].tracker_id is None
    path.write_text("1,-1,10,20,30,40,0.9,-1,-1,-1\n1,4,50,20,30,40,0.8,-1,-1,-1\n")
    with pytest.raises(FileFormatError, match="either detections") as exc:
        read_mot_file(path)
    assert "line 1, column 2" in one_line(exc)


@pytest.mark.parametrize(
    "row, field, words",
    [
        ("1,1,10,20,30,40,0.5,1,1", "conf", "with 1 and one to ignore with 0"),
        ("1,1,10,20,30,40,1,0,1", "class", "classes are whole numbers 1 to 13"),
        ("1,1,10,20,30,40,1,14,1", "class", "1 to 13"),
        ("1,1,10,20,30,40,1,1,1.5", "visibility", "[0, 1]"),
        ("1,-2,10,20,30,40,1,1,1", "id", ">= 0"),
    ],
)
def test_ground_truth_columns_are_checked(tmp_path, row, field, words):
    path = tmp_path / "gt.txt"
    path.write_text(row + "\n")
    with pytest.raises(FileFormatError) as exc:
        read_mot_file(path, ground_truth=True)
    assert exc.value.field == field and words in one_line(exc) and "line 1" in str(exc.value)


def test_eight_column_ground_truth_is_neither_layout(tmp_path):
    path = tmp_path / "gt.txt"
    path.write_text("1,1,10,20,30,40,1,1\n")
    with pytest.raises(FileFormatError, match="MOT15 layout.*MOT16/17/20 layout"):
        read_mot_file(path, ground_truth=True)


def test_frames_beyond_the_length_name_the_line(tmp_path):
    path = tmp_path / "res.txt"
    path.write_text(f"{GOOD}\n5,1,10,20,30,40,1,-1,-1,-1\n")
    with pytest.raises(FileFormatError, match=r"line 2, column 1: frame 5 is beyond the sequence length 4"):
        read_mot_file(path, length=4)


def test_blank_lines_and_a_trailing_comma_are_fine_and_binary_files_are_refused(tmp_path):
    path = tmp_path / "res.txt"
    path.write_text(f"\n{GOOD},\n\n2,3,1,2,3,4,0.5,-1,-1,-1,\n")
    rows = read_mot_rows(path)
    assert rows.line.tolist() == [2, 4] and rows.values.shape == (2, 10)
    path.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(FileFormatError, match="not a text file"):
        read_mot_file(path)


@pytest.mark.parametrize("value", [float("nan"), float("inf"), "abc", True])
def test_min_confidence_must_be_a_finite_number(tmp_path, value):
    path = tmp_path / "det.txt"
    path.write_text("1,-1,10,20,30,40,0.9,-1,-1,-1\n")
    with pytest.raises(ParameterError, match="min_confidence") as exc:
        read_mot_file(path, min_confidence=value)
    assert "--" not in one_line(exc)  # a parameter name, not a CLI flag
    with pytest.raises(ParameterError, match="min_confidence"):
        evaluate_mot(tmp_path / "not-even-there", NeverCalled(), min_confidence=value)


def test_min_confidence_may_be_any_finite_score():
    # DPM's scores in MOT16/17 det files are not in [0, 1]: a negative threshold is legitimate
    from robosight.checks import NUMBERS, check_number

    assert check_number("min_confidence", -0.5, NUMBERS["mot_min_confidence"]) == -0.5


# --- seqinfo.ini -----------------------------------------------------------------------------------------


def _ini(**changes: str | None) -> str:
    keys = {"name": "Toy-01", "imDir": "img1", "frameRate": "25", "seqLength": "12", "imWidth": "640",
            "imHeight": "480", "imExt": ".jpg"}
    keys.update(changes)
    return "[Sequence]\n" + "".join(f"{k}={v}\n" for k, v in keys.items() if v is not None)


@pytest.mark.parametrize("key", ["seqLength", "imWidth", "imHeight", "frameRate"])
def test_a_missing_seqinfo_key_is_named(tmp_path, key):
    make_sequence(tmp_path, seqinfo=_ini(**{key: None}))
    with pytest.raises(FileFormatError) as exc:
        read_sequence(tmp_path / "Toy-01")
    assert exc.value.field == key and "missing" in one_line(exc) and "seqinfo.ini" in str(exc.value)


@pytest.mark.parametrize(
    "key, value",
    [("seqLength", "abc"), ("seqLength", "0"), ("seqLength", "-5"), ("seqLength", "12.5"), ("seqLength", "nan"),
     ("seqLength", "1e9"), ("imWidth", "0"), ("imWidth", "wide"), ("imHeight", "-480"), ("imHeight", ""),
     ("frameRate", "0"), ("frameRate", "-25"), ("frameRate", "inf"), ("frameRate", "fast")],
)
def test_a_bad_seqinfo_number_is_named(tmp_path, key, value):
    make_sequence(tmp_path, seqinfo=_ini(**{key: value}))
    with pytest.raises(FileFormatError) as exc:
        read_sequence(tmp_path / "Toy-01")
    assert exc.value.field == key and "must be" in one_line(exc)


@pytest.mark.parametrize(
    "text, field, words",
    [
        ("[Seq]\nseqLength=12\n", "Sequence", "sections found: [Seq]"),
        ("seqLength=12\n", None, "not an ini file"),
        ("[Sequence]\nseqLength=12\nseqLength=13\n", None, "not an ini file"),
    ],
)
def test_a_bad_seqinfo_file_is_refused(tmp_path, text, field, words):
    make_sequence(tmp_path, seqinfo=text)
    with pytest.raises(FileFormatError) as exc:
        read_sequence(tmp_path / "Toy-01")
    assert exc.value.field == field and words in one_line(exc)


def test_seqinfo_name_must_match_the_folder(tmp_path):
    make_sequence(tmp_path, seqinfo=_ini(name="Other-02"))
    with pytest.raises(FileFormatError, match="'Other-02' but the sequence folder is named 'Toy-01'") as exc:
        read_sequence(tmp_path / "Toy-01")
    assert exc.value.field == "name"


def test_a_percent_sign_in_seqinfo_is_text(tmp_path):
    make_sequence(tmp_path, seqinfo=_ini(imExt="%.jpg"))
    assert read_sequence(tmp_path / "Toy-01").length == 12


# --- where the sequences are ----------------------------------------------------------------------------


def test_sequences_one_folder_down_are_found(tmp_path):
    make_sequence(tmp_path / "train", "Toy-01")
    make_sequence(tmp_path / "train", "Toy-02")
    assert find_sequence_root(tmp_path) == tmp_path / "train"
    assert [s.name for s in list_sequences(tmp_path)] == ["Toy-01", "Toy-02"]
    assert [s.name for s in list_sequences(tmp_path, ["Toy-02"])] == ["Toy-02"]


def test_two_folders_of_sequences_must_be_chosen_between(tmp_path):
    make_sequence(tmp_path / "train", "Toy-01")
    make_sequence(tmp_path / "test", "Toy-02")
    with pytest.raises(InputError, match="several subfolders") as exc:
        list_sequences(tmp_path)
    assert "train" in one_line(exc) and "test" in str(exc.value)


def test_no_sequences_says_where_it_looked(tmp_path):
    (tmp_path / "Toy-01" / "gt").mkdir(parents=True)
    with pytest.raises(InputError) as exc:
        list_sequences(tmp_path)
    text = one_line(exc)
    assert f"{tmp_path}/*/seqinfo.ini" in text and f"{tmp_path}/*/*/seqinfo.ini" in text
    assert "Toy-01 has gt/ or det/ but no seqinfo.ini" in text


def test_a_sequence_folder_given_as_the_data_folder_says_to_pass_its_parent(tmp_path):
    make_sequence(tmp_path, "Toy-01")
    with pytest.raises(InputError, match=r"is itself a sequence folder: pass its parent .* 'Toy-01'"):
        list_sequences(tmp_path / "Toy-01")


def test_an_unknown_sequence_name_lists_the_known_ones(tmp_path):
    make_sequence(tmp_path, "Toy-01")
    with pytest.raises(InputError, match="its sequences are: Toy-01"):
        list_sequences(tmp_path, ["Toy-9"])


@pytest.mark.parametrize("names, words", [("Toy-01", "a list"), ([], "empty"), (["Toy-01", "Toy-01"], "twice")])
def test_bad_sequence_lists_are_refused(tmp_path, names, words):
    make_sequence(tmp_path, "Toy-01")
    with pytest.raises(InputError, match=words):
        list_sequences(tmp_path, names)


# --- benchmark and protocol -----------------------------------------------------------------------------


@pytest.mark.parametrize("text, key", [("mot15", "MOT15"), (" Mot17 ", "MOT17"), ("MOT20", "MOT20"),
                                       ("mot16", "MOT16"), (None, None), ("auto", None)])
def test_benchmark_is_case_insensitive(text, key):
    assert check_benchmark(text) == key


@pytest.mark.parametrize("text", ["MOT18", "kitti", "MOT17-train", 17])
def test_an_unknown_benchmark_lists_the_accepted_ones(text):
    with pytest.raises(InputError) as exc:
        check_benchmark(text)
    msg = one_line(exc)
    assert msg.startswith("benchmark must be one of") and all(b in msg for b in BENCHMARKS)
    assert "--" not in msg


def test_a_bad_benchmark_is_refused_before_anything_else(tmp_path):
    with pytest.raises(InputError, match="benchmark must be one of"):
        evaluate_mot(tmp_path / "nowhere", NeverCalled(), benchmark="MOT99")


def test_the_protocol_follows_the_ground_truth_layout():
    assert choose_protocol(None, {"A": "MOT15"})[0] == "MOT15"
    bench, why = choose_protocol(None, {"MOT17-02": "MOT16"})
    assert bench == "MOT17" and "class and visibility" in why
    assert choose_protocol(None, {"MOT20-01": "MOT16", "MOT20-02": "MOT16"})[0] == "MOT20"
    assert choose_protocol("MOT16", {"A": "MOT16"})[0] == "MOT16"
    with pytest.raises(InputError, match="ignore its class and visibility columns"):
        choose_protocol("MOT15", {"A": "MOT16"})
    with pytest.raises(InputError, match="use benchmark='MOT15'"):
        choose_protocol("MOT17", {"A": "MOT15"})
    with pytest.raises(InputError, match="mixes layouts"):
        choose_protocol(None, {"A": "MOT15", "B": "MOT16"})


@pytest.fixture
def trackeval():
    return pytest.importorskip("trackeval")


@pytest.mark.parametrize("benchmark", ["mot15", "Mot15", " MOT15"])
def test_lower_case_mot15_is_scored(tmp_path, trackeval, benchmark):
    make_sequence(tmp_path, layout="MOT15")
    seqs = list_sequences(tmp_path)
    scores = score_mot(seqs, {"Toy-01": seqs[0].ground_truth()}, benchmark=benchmark)
    assert scores.benchmark == "MOT15" and scores.combined["MOTA"] == pytest.approx(100.0)


def test_mot17_ground_truth_is_scored_with_the_mot17_protocol(tmp_path, trackeval):
    # frame-by-frame: 3 pedestrians, a static person (class 7, a distractor) and a car (class 3), all conf 1
    length = 10
    rows = gt_rows(length)
    rows += [f"{f},10,400,300,40,100,1,7,1" for f in range(1, length + 1)]
    rows += [f"{f},11,500,100,80,50,1,3,1" for f in range(1, length + 1)]
    make_sequence(tmp_path, length=length, gt=rows)
    seq = read_sequence(tmp_path / "Toy-01")
    gt = seq.ground_truth()
    people_and_distractor = [d[d.class_id != 3] for d in gt]  # a tracker following the static person too
    scores = score_mot([seq], {"Toy-01": people_and_distractor})
    assert scores.benchmark == "MOT17" and "MOT17" in scores.protocol and "class and visibility" in scores.protocol
    # the distractor's track is removed and the car is not scored: perfect
    assert scores.combined["MOTA"] == pytest.approx(100.0) and scores.combined["FP"] == 0
    assert scores.combined["FN"] == 0
    assert "protocol: MOT17" in scores.table()
    with pytest.raises(InputError, match="benchmark='MOT15' does not fit"):
        score_mot([seq], {"Toy-01": people_and_distractor}, benchmark="MOT15")


def test_mot15_ground_truth_refuses_a_class_based_protocol(tmp_path, trackeval):
    make_sequence(tmp_path, layout="MOT15")
    with pytest.raises(InputError, match="MOT15 layout"):
        evaluate_mot(tmp_path, NeverCalled(), benchmark="MOT17")


# --- the scorer's inputs ---------------------------------------------------------------------------------


def test_bad_ground_truth_is_reported_before_any_tracker_runs(tmp_path, trackeval):
    rows = gt_rows(12)
    rows[7] = rows[7].replace(",40,", ",x,", 1)
    make_sequence(tmp_path, gt=rows)
    with pytest.raises(FileFormatError) as exc:
        evaluate_mot(tmp_path, NeverCalled())
    text = one_line(exc)
    assert str(tmp_path / "Toy-01" / "gt" / "gt.txt") in text and "line 8, column 5" in text


def test_bad_detections_are_reported_before_any_tracker_runs(tmp_path, trackeval):
    make_sequence(tmp_path, "Toy-01")
    det = det_rows(12)
    det[2] = det[2].replace("0.9", "nan")
    make_sequence(tmp_path, "Toy-02", det=det)
    with pytest.raises(FileFormatError, match=r"det\.txt: field 'conf': line 3, column 7"):
        evaluate_mot(tmp_path, NeverCalled())


def test_empty_ground_truth_is_refused(tmp_path, trackeval):
    make_sequence(tmp_path, gt=[])
    with pytest.raises(FileFormatError, match="empty: no ground-truth boxes") as exc:
        evaluate_mot(tmp_path, NeverCalled())
    assert "gt.txt" in one_line(exc)


def test_an_empty_ground_truth_beside_other_layouts_is_reported_as_empty(tmp_path, trackeval):
    make_sequence(tmp_path, "Toy-01")  # MOT17 layout
    make_sequence(tmp_path, "Toy-02", gt=[])
    with pytest.raises(FileFormatError, match=r"Toy-02/gt/gt\.txt: empty"):
        evaluate_mot(tmp_path, NeverCalled())


def test_ground_truth_with_nothing_to_score_is_refused(tmp_path, trackeval):
    make_sequence(tmp_path, gt=[r.replace(",1,1,1", ",0,1,1") for r in gt_rows(12)])
    with pytest.raises(FileFormatError, match="nothing to score"):
        evaluate_mot(tmp_path, NeverCalled())
    make_sequence(tmp_path, "Cars-01", gt=[r.replace(",1,1,1", ",1,3,1") for r in gt_rows(12)])
    with pytest.raises(FileFormatError, match="no pedestrian box"):
        evaluate_mot(tmp_path, NeverCalled(), sequences=["Cars-01"])


def test_sparse_ground_truth_is_scored_with_a_warning(tmp_path, trackeval):
    make_sequence(tmp_path, length=12, gt=gt_rows(12)[: 3 * 2])  # only frames 1 and 2 of 12
    scores = evaluate_mot(tmp_path, BoTSORT)
    (warning,) = scores.warnings
    assert "Toy-01" in warning and "2 of 12 frames" in warning and "false positives" in warning
    assert f"warning: {warning}" in scores.table()


def test_empty_or_filtered_out_detections_are_refused(tmp_path, trackeval):
    make_sequence(tmp_path, det=[])
    with pytest.raises(FileFormatError, match=r"det\.txt: empty"):
        evaluate_mot(tmp_path, NeverCalled())
    make_sequence(tmp_path, "Toy-02")
    with pytest.raises(InputError, match="min_confidence=50 drops every detection of sequence Toy-02 "
                                         r"\(its scores are 0.9 to 0.9\)"):
        evaluate_mot(tmp_path, BoTSORT, sequences=["Toy-02"], min_confidence=50)


def test_sequences_from_two_folders_are_scored_if_their_names_differ(tmp_path, trackeval):
    a = read_sequence(make_sequence(tmp_path / "one", "Toy-01"))
    b = read_sequence(make_sequence(tmp_path / "two", "Toy-02"))
    scores = score_mot([a, b], {"Toy-01": a.ground_truth(), "Toy-02": b.ground_truth()})
    assert set(scores.per_sequence) == {"Toy-01", "Toy-02"} and scores.combined["HOTA"] == pytest.approx(100.0)
    c = read_sequence(make_sequence(tmp_path / "three", "Toy-01"))
    with pytest.raises(InputError, match="two sequences are named 'Toy-01'") as exc:
        score_mot([a, c], {"Toy-01": a.ground_truth()})
    assert "score_mot" not in one_line(exc)


def _tracks(n: int, ids=(1, 2)) -> list[Detections]:
    one = Detections(xyxy=np.array([[0, 0, 10, 10], [20, 0, 30, 10]][: len(ids)], np.float32),
                     confidence=np.ones(len(ids), np.float32), class_id=np.zeros(len(ids), np.int32),
                     tracker_id=np.array(ids))
    return [one] * n


@pytest.mark.parametrize(
    "tracks, words",
    [
        ({"Toy-01": _tracks(11)}, "has 11 frames, but sequence Toy-01 has 12"),
        ({}, "no entry for sequence(s) Toy-01"),
        ({"Toy-01": _tracks(12), "Toy-9": _tracks(12)}, "Toy-9 that are not among"),
        ({"Toy-01": _tracks(12, ids=(3, 3))}, "frame 1: tracker id 3 appears twice"),
        ({"Toy-01": _tracks(12, ids=(-1, 2))}, "tracker id -1 < 0"),
        ({"Toy-01": [Detections.empty()] * 11 + [_tracks(1)[0].with_fields(tracker_id=None)]},
         "frame 12: Detections without tracker_id"),
        ({"Toy-01": _tracks(1)[0]}, "must be a list of Detections"),
    ],
)
def test_bad_tracks_are_refused(tmp_path, trackeval, tracks, words):
    seq = read_sequence(make_sequence(tmp_path))
    with pytest.raises(InputError) as exc:
        score_mot([seq], tracks)
    assert words in one_line(exc)


@pytest.mark.parametrize("name", ["../escape", "a/b", "", "."])
def test_the_tracker_name_must_be_a_plain_name(tmp_path, trackeval, name):
    seq = read_sequence(make_sequence(tmp_path))
    with pytest.raises(InputError, match="name must be a plain name"):
        score_mot([seq], {"Toy-01": seq.ground_truth()}, name=name)


def test_tracks_must_be_a_mapping(tmp_path, trackeval):
    seq = read_sequence(make_sequence(tmp_path))
    with pytest.raises(InputError, match="tracks must map sequence names"):
        score_mot([seq], [seq.ground_truth()])  # type: ignore[arg-type]


def test_no_sequences_is_refused(trackeval):
    with pytest.raises(InputError, match="no sequences to score"):
        score_mot([], {})


def test_large_ids_are_renumbered_for_trackeval(tmp_path, trackeval):
    # TrackEval sizes an array by the largest id: ids near 2**40 must not reach it as they are
    rows = [r.split(",") for r in gt_rows(12)]
    for r in rows:
        r[1] = str(int(r[1]) + 2**40)
    make_sequence(tmp_path, gt=[",".join(r) for r in rows])
    seq = read_sequence(tmp_path / "Toy-01")
    tracks = [d.with_fields(tracker_id=d.tracker_id + 2**41) for d in seq.ground_truth()]
    assert score_mot([seq], {"Toy-01": tracks}).combined["IDF1"] == pytest.approx(100.0)


# --- through the command line ---------------------------------------------------------------------------


def test_track_eval_reports_a_bad_row_on_one_line_and_exits_2(tmp_path, capsys, trackeval):
    from robosight.cli import main

    rows = gt_rows(12, layout="MOT15")
    rows[4] = rows[4] + ",7"  # ragged
    make_sequence(tmp_path / "train", gt=rows, layout="MOT15")
    assert main(["track", "eval", "--data", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "gt.txt" in err and "line 5: 11 columns, but line 1 has 10" in err


def test_track_eval_scores_lower_case_mot15_and_prints_the_protocol(tmp_path, capsys, trackeval):
    from robosight.cli import main

    make_sequence(tmp_path / "train", layout="MOT15")  # one folder down, as MOT15/train
    assert main(["track", "eval", "--data", str(tmp_path), "--benchmark", "mot15"]) == 0
    out = capsys.readouterr().out
    assert "Toy-01" in out and "protocol: MOT15" in out
