"""read_records: typed records of every declared format, read back from files the real writers wrote;
a last line cut off mid-write is dropped and reported, anything else malformed names its line and field."""

from __future__ import annotations

import json
import shutil
import warnings

import numpy as np
import pytest

from robosight.detect import Detections
from robosight.detect.stage import DetectStage
from robosight.errors import FileFormatError, InputError
from robosight.frames import Frame, Result
from robosight.geometry import Transform
from robosight.io import (
    FORMATS,
    POSES,
    JsonlSink,
    RecordReader,
    TruncatedRecordWarning,
    pose_record,
    read_records,
)
from robosight.io.records import (
    ArmEntry,
    ArmTrackHeader,
    ArmTrackRecord,
    BodyEntry,
    DetectionsHeader,
    DetectionsRecord,
    MarkerEntry,
    ObjectEntry,
    PosesHeader,
    PosesRecord,
)
from robosight.io.sinks import detection_record
from robosight.markers import MarkerDetections
from robosight.markers.body_pose import BodyPose
from robosight.markers.pose import MarkerPose
from robosight.pipeline import run_pipeline

MODELS = {"robosight.poses": (PosesHeader, PosesRecord), "robosight.detections": (DetectionsHeader, DetectionsRecord),
          "robosight.arm_track": (ArmTrackHeader, ArmTrackRecord)}


def _lines(path) -> list[dict]:
    return [json.loads(x) for x in path.read_text().splitlines()]


def _read_all(path) -> tuple[RecordReader, list]:
    reader = read_records(path)
    return reader, list(reader)


def _copy(real_record_files, name, tmp_path):
    return shutil.copy(real_record_files[name], tmp_path / f"{name}.jsonl")


def _write(path, lines: list[dict]) -> None:
    path.write_text("".join(json.dumps(x) + "\n" for x in lines))


# ----- round trips through the real writers -------------------------------------------------------------
@pytest.mark.parametrize("name", list(FORMATS))
def test_every_record_of_a_real_file_reads_typed_and_dumps_back_to_the_line_written(real_record_files, name):
    path = real_record_files[name]
    written = _lines(path)
    reader, records = _read_all(path)
    header_model, record_model = MODELS[name]
    assert reader.format is FORMATS[name] and reader.version == FORMATS[name].version
    assert isinstance(reader.header, header_model) and reader.header_fields == written[0]["header"]
    assert reader.count == len(records) == len(written) - 1 > 0
    assert not reader.truncated and reader.truncated_line is None and reader.warnings == []
    for rec, line in zip(records, written[1:]):
        assert type(rec) is record_model
        assert rec.model_dump(mode="json", exclude_unset=True) == line  # nothing lost, nothing added


def test_poses_from_the_demo_are_typed_marker_entries(real_record_files):
    reader, records = _read_all(real_record_files["robosight.poses"])
    assert reader.header.dictionary == "6x6_250" and reader.header.marker_length_m == 0.05
    assert reader.header.camera is not None and reader.header.camera.size == [640, 480]
    assert reader.header.units == dict(POSES.units)
    entry = records[0].markers[0]
    assert isinstance(entry, MarkerEntry) and isinstance(entry.id, int) and entry.track_id is not None
    assert np.allclose(np.array(entry.T_cam_marker)[:3, 3], entry.xyz_m)
    assert [r.index for r in records] == list(range(len(records)))


def _pose_result() -> Result:
    quads = np.array([[[10, 10], [50, 10], [50, 50], [10, 50]], [[300, 200], [340, 200], [340, 240], [300, 240]]],
                     float) + 0.25
    T = Transform.from_rpy(0.1, 0.2, 0.3, (0.1, 0.0, 0.5))
    body = BodyPose("left", Transform(T.matrix, "cam", "left"), (0, 3), (0, 1), (True, False), 0.3,
                    np.diag([1e-6, 2e-6, 3e-6, 1e-8, 2e-8, 4e-8]), False, 8, 0.3)
    return Result(markers=MarkerDetections([0, 3], quads), body_poses=[body],
                  marker_poses=[MarkerPose(0, T, 0.1, False, side_px=40.0, detection_index=0)])


def test_a_body_and_a_marker_without_pose_round_trip_through_the_sink(tmp_path):
    path = tmp_path / "poses.jsonl"
    sink = JsonlSink(path, header={"dictionary": "6x6_250", "marker_length_m": 0.04, "note": "kept"})
    sink.write(Frame(None, 0.5, 3, source="a.png"), _pose_result())
    sink.close()
    reader, (rec,) = _read_all(path)
    assert reader.header.model_extra == {"note": "kept"}  # header fields beyond the declared ones are kept
    with_pose, without = rec.markers
    assert with_pose.xyz_m == pytest.approx([0.1, 0.0, 0.5]) and with_pose.ambiguous is False
    assert without.id == 3 and without.xyz_m is None and without.model_fields_set == {"id", "corners_px"}
    body = rec.bodies["left"]
    assert isinstance(body, BodyEntry) and body.inlier_ids == [0] and body.outlier_ids == [3]
    assert body.sigma_xyz_mm == pytest.approx(1000 * np.sqrt([1e-8, 2e-8, 4e-8]), rel=1e-3)
    assert rec.model_dump(mode="json", exclude_unset=True) == pose_record(Frame(None, 0.5, 3, source="a.png"),
                                                                          _pose_result())


def test_tracked_detections_carry_their_tracker_ids(real_record_files):
    reader, records = _read_all(real_record_files["robosight.detections"])
    assert reader.header.tracker == "bytetrack" and reader.header.class_names == ["red"]
    assert all(isinstance(o, ObjectEntry) for r in records for o in r.objects)
    assert [sorted(o.tracker_id for o in r.objects) for r in records] == [[1, 2]] * len(records)
    assert records[2].source == "frames/002.png"


class _Fixed:
    """A detector that returns the same detections on every image (3-D positions: one without depth)."""

    class_names = ("cup",)

    def __call__(self, image):
        return Detections(xyxy=[[1, 2, 10, 12], [20, 20, 30, 31]], confidence=[0.9, 0.4], class_id=[0, 0],
                          class_names=self.class_names,
                          data={"position_cam": np.array([[0.1, 0.2, 0.9], [np.nan, np.nan, np.nan]])})


def test_untracked_detections_with_positions_keep_null_apart_from_absent(tmp_path, red_square_frames):
    path = tmp_path / "detections.jsonl"
    sink = JsonlSink(path, detection_record, header={"format": "robosight.detections", "model": "fixed"})
    run_pipeline(red_square_frames(2), [DetectStage(_Fixed())], [sink])
    reader, records = _read_all(path)
    assert reader.header.units == dict(FORMATS["robosight.detections"].units)  # the declared units by default
    seen, unseen = records[0].objects
    assert seen.position_cam_m == pytest.approx([0.1, 0.2, 0.9]) and seen.tracker_id is None
    assert unseen.position_cam_m is None and "position_cam_m" in unseen.model_fields_set  # no depth reading
    assert "position_base_m" not in unseen.model_fields_set  # not computed


def test_arm_records_from_the_demo_have_one_item_per_joint(real_record_files):
    reader, records = _read_all(real_record_files["robosight.arm_track"])
    assert reader.header.joint_names == ["q1", "q2", "q3", "q4"] and reader.header.method == "fit"
    for rec in records:
        assert isinstance(rec.arm, ArmEntry)
        assert len(rec.arm.q_deg) == len(rec.arm.held) == len(rec.arm.joint_names) == 4
    arm = records[-1].arm
    assert np.allclose(np.array(arm.T_cam_base)[:3, 3], arm.T_cam_base_xyz_m)


def test_arm_records_from_before_held_joints_read_held_as_not_observable(real_record_files, tmp_path):
    lines = _lines(real_record_files["robosight.arm_track"])
    old = lines[1]["arm"]
    del old["held"], old["rejected_marker_ids"]
    old["observable"] = [True, False, True, True]
    _write(tmp_path / "old.jsonl", lines[:2])
    _, (rec,) = _read_all(tmp_path / "old.jsonl")
    assert rec.arm.held == [False, True, False, False] and rec.arm.rejected_marker_ids == []


def test_a_version_1_poses_file_reads_as_version_2_records(tmp_path):
    path = tmp_path / "old.jsonl"
    marker = {"xyz_m": [0, 0, 1], "distance_m": 1.0, "corners_px": [[0, 0], [9, 0], [9, 9], [0, 9]]}
    _write(path, [{"header": {"format": "robosight.poses", "format_version": 1}},
                  {"t": 0.0, "index": 0, "markers": {"7": marker, "12": marker}}])
    reader, (rec,) = _read_all(path)
    assert reader.version == 1 and reader.format.version == 2
    assert [m.id for m in rec.markers] == [7, 12] and rec.source is None and rec.markers[0].xyz_m == [0.0, 0.0, 1.0]


def test_the_reader_reads_again_from_the_start_each_time(real_record_files):
    reader = read_records(real_record_files["robosight.detections"])
    assert [r.index for r in reader] == [r.index for r in reader] and reader.count == 6


# ----- a crash mid-write ------------------------------------------------------------------------------
@pytest.mark.parametrize("name", list(FORMATS))
def test_a_last_line_cut_off_mid_write_is_dropped_and_reported(real_record_files, tmp_path, name):
    path = _copy(real_record_files, name, tmp_path)
    text = path.read_text()
    n_lines = text.count("\n")
    path.write_text(text[: len(text) - 25])  # the writer died in the middle of the last record
    reader = read_records(path)
    with pytest.warns(TruncatedRecordWarning, match=f"line {n_lines} is cut off"):
        records = list(reader)
    assert reader.truncated and reader.truncated_line == n_lines
    assert len(records) == reader.count == n_lines - 2  # header and the cut line are not records
    assert len(reader.warnings) == 1 and f"line {n_lines}" in reader.warnings[0]
    with pytest.warns(TruncatedRecordWarning):
        assert len(list(reader)) == len(records)  # read again: the same, reported once more, not twice
    assert len(reader.warnings) == 1


def test_header_units_other_than_the_declared_ones_are_a_warning(tmp_path):
    path = tmp_path / "x.jsonl"
    _write(path, [{"header": {"format": "robosight.poses", "format_version": 2, "units": {"xyz_m": "mm"}}},
                  {"t": 0.0, "index": 0, "markers": []}])
    reader, records = _read_all(path)
    assert len(records) == 1 and reader.warnings == [f"{path}: the header gives 'mm' for xyz_m, but "
                                                     "robosight.poses is in 'm'"]


def test_a_complete_but_broken_last_line_is_an_error_not_a_truncation(real_record_files, tmp_path):
    path = _copy(real_record_files, "robosight.poses", tmp_path)
    path.write_text(path.read_text() + '{"t": 1.0, "index"\n')  # ends with a newline: the write finished
    n = path.read_text().count("\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(FileFormatError, match=f"line {n} is not valid JSON"):
            list(read_records(path))


# ----- refused, naming the file, the line and the field ---------------------------------------------------
@pytest.mark.parametrize("name", list(FORMATS))
def test_a_newer_version_is_refused_on_opening(real_record_files, tmp_path, name):
    lines = _lines(real_record_files[name])
    lines[0]["header"]["format_version"] = FORMATS[name].version + 1
    path = tmp_path / "new.jsonl"
    _write(path, lines)
    with pytest.raises(FileFormatError) as info:
        read_records(path)
    assert info.value.field == "format_version" and str(path) in str(info.value)
    assert "line 1" in str(info.value) and "newer" in str(info.value) and "upgrade robosight" in str(info.value)


@pytest.mark.parametrize(
    "header,field,needle",
    [
        ({"format": "robosight.cats", "format_version": 1}, "format", "unknown format 'robosight.cats'"),
        ({"format_version": 1}, "format", "unknown format None"),
        ({"format": "robosight.poses", "format_version": 0}, "format_version", "positive integer"),
        ({"format": "robosight.poses", "format_version": True}, "format_version", "positive integer"),
        ({"format": "robosight.poses", "format_version": 2, "units": {"t": 1}}, "header.units.t", "string"),
        ({"format": "robosight.detections", "format_version": 1, "cmc": "yes"}, "header.cmc", "boolean"),
    ],
)
def test_a_bad_header_is_refused_naming_its_field(tmp_path, header, field, needle):
    path = tmp_path / "x.jsonl"
    _write(path, [{"header": header}, {"t": 0.0, "index": 0, "markers": []}])
    with pytest.raises(FileFormatError) as info:
        read_records(path)
    assert info.value.field == field and needle in str(info.value) and "line 1" in str(info.value)


@pytest.mark.parametrize("content", ["", "\n", '{"t": 0, "index": 0, "markers": []}\n', "not json\n"])
def test_a_file_without_a_header_is_refused(tmp_path, content):
    path = tmp_path / "x.jsonl"
    path.write_text(content)
    with pytest.raises(FileFormatError) as info:
        read_records(path)
    assert info.value.field == "header"


def test_a_missing_file_or_a_folder_is_an_input_error(tmp_path):
    with pytest.raises(InputError, match="not found"):
        read_records(tmp_path / "none.jsonl")
    with pytest.raises(InputError, match="folder"):
        read_records(tmp_path)


def _set(rec, path, value):
    *parents, last = path
    for key in parents:
        rec = rec[key]
    rec[last] = value


def _drop(rec, path):
    *parents, last = path
    for key in parents:
        rec = rec[key]
    del rec[last]


@pytest.mark.parametrize(
    "name,change,field,needle",
    [
        ("robosight.poses", lambda r: _set(r, ["markers", 0, "id"], "3"), "markers[0].id", "valid integer"),
        ("robosight.poses", lambda r: _set(r, ["markers", 1, "ambiguous"], 1), "markers[1].ambiguous", "boolean"),
        ("robosight.poses", lambda r: _drop(r, ["t"]), "t", "missing"),
        ("robosight.poses", lambda r: _set(r, ["markers", 0, "xyz_m"], [1, 2]), "markers[0].xyz_m", "at least 3"),
        ("robosight.poses", lambda r: _set(r, ["markers", 0, "colour"], "red"), "markers[0].colour", "not a field"),
        ("robosight.detections", lambda r: _set(r, ["objects", 0, "confidence"], 1.5), "objects[0].confidence",
         "less than or equal to 1"),
        ("robosight.detections", lambda r: _drop(r, ["objects", 1, "class_name"]), "objects[1].class_name", "missing"),
        ("robosight.detections", lambda r: _set(r, ["index"], 2.0), "index", "valid integer"),
        ("robosight.arm_track", lambda r: _set(r, ["arm", "held"], [True]), "arm", "held has 1 items"),
        ("robosight.arm_track", lambda r: _set(r, ["arm", "method"], "guess"), "arm.method", "'fit'"),
        ("robosight.arm_track", lambda r: _set(r, ["arm", "T_cam_base"], [[1.0] * 4] * 3), "arm.T_cam_base",
         "at least 4"),
    ],
)
def test_an_invalid_record_in_the_middle_names_its_line_and_field(real_record_files, tmp_path, name, change,
                                                                  field, needle):
    lines = _lines(real_record_files[name])
    change(lines[2])  # line 3 of the file; records after it are fine
    path = tmp_path / "x.jsonl"
    _write(path, lines)
    reader = read_records(path)
    with pytest.raises(FileFormatError) as info:
        list(reader)
    assert info.value.field == field and str(path) in str(info.value)
    assert "line 3:" in str(info.value) and needle in str(info.value)
    assert reader.count == 1  # the record before it was read


@pytest.mark.parametrize("broken", ['{"t": 0.1, "index": 1, "mark', "[1, 2]", "\xff\xfe"])
def test_a_malformed_line_in_the_middle_is_an_error_naming_it(real_record_files, tmp_path, broken):
    lines = real_record_files["robosight.poses"].read_text().splitlines()
    lines[2] = broken
    path = tmp_path / "x.jsonl"
    path.write_bytes(("\n".join(lines) + "\n").encode("utf-8", "surrogateescape") if broken[0] != "\xff"
                     else "\n".join(lines[:2]).encode() + b"\n\xff\xfe\n" + "\n".join(lines[3:]).encode() + b"\n")
    with pytest.raises(FileFormatError, match="line 3 is not"):
        list(read_records(path))


def test_a_version_1_detections_file_reads_as_version_2(tmp_path):
    path = tmp_path / "old.jsonl"
    _write(path, [{"header": {"format": "robosight.detections", "format_version": 1, "tracker": "sort"}},
                  {"t": 0.5, "index": 3, "objects": [{"class_id": 0, "class_name": "cup", "confidence": 0.9,
                                                      "xyxy_px": [1, 2, 3, 4], "tracker_id": 7}]}])
    reader = read_records(path)
    (rec,) = list(reader)
    assert reader.version == 1 and rec.objects[0].tracker_id == 7 and rec.objects[0].interpolated is None
