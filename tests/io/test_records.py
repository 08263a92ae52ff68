"""The ``robosight.poses`` JSONL format: declared once, written by ``pose_record``, read back (v1 and v2)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from robosight.errors import FileFormatError
from robosight.frames import Frame, Result
from robosight.geometry import Transform
from robosight.io import POSES, JsonlSink, pose_record, read_pose_records
from robosight.markers import MarkerDetections
from robosight.markers.pose import MarkerPose

QUADS = np.array([[[10, 10], [50, 10], [50, 50], [10, 50]],
                  [[300, 200], [340, 200], [340, 240], [300, 240]],
                  [[100, 300], [130, 300], [130, 330], [100, 330]]], float) + 0.25


def _result(track_ids=None) -> Result:
    """Two copies of id 0 (each with its own pose) and an id 3 without a pose."""
    dets = MarkerDetections([0, 0, 3], QUADS, track_ids=track_ids)
    T_a = Transform.from_rpy(0.1, 0.2, 0.3, (0.1, 0.0, 0.5))
    T_b = Transform.from_rpy(-0.1, 0.0, 0.2, (-0.2, 0.1, 0.8))
    poses = [MarkerPose(0, T_b, 0.2, True, side_px=40.0, detection_index=1),  # order need not be row order
             MarkerPose(0, T_a, 0.1, False, side_px=40.0, detection_index=0)]
    return Result(markers=dets, marker_poses=poses)


def test_v2_round_trip_keeps_two_markers_of_one_id_apart(tmp_path):
    path = tmp_path / "poses.jsonl"
    sink = JsonlSink(path, header={"dictionary": "6x6_250", "marker_length_m": 0.05})
    sink.write(Frame(None, 0.5, 3, source="img/a.png"), _result())
    sink.write(Frame(None, 1.0, 4, source="img/b.png"), Result(markers=MarkerDetections.empty()))
    sink.close()
    header, records = read_pose_records(path)
    assert header.version == 2 == POSES.version and not header.truncated and header.warnings == ()
    assert header.fields["marker_length_m"] == 0.05 and header.fields["units"]["xyz_m"] == "m"
    assert [r["source"] for r in records] == ["img/a.png", "img/b.png"]
    assert records[1]["markers"] == []
    first, second, third = records[0]["markers"]
    assert [first["id"], second["id"], third["id"]] == [0, 0, 3]
    assert np.allclose(first["corners_px"], QUADS[0]) and np.allclose(second["corners_px"], QUADS[1])
    assert np.allclose(first["xyz_m"], [0.1, 0.0, 0.5]) and not first["ambiguous"]
    assert np.allclose(second["xyz_m"], [-0.2, 0.1, 0.8]) and second["ambiguous"]
    assert set(third) == {"id", "corners_px"}  # detected, no pose
    for entry in records[0]["markers"]:
        assert set(entry) <= set(POSES.fields["marker"])
    assert set(records[0]) <= set(POSES.fields["frame"])


def test_video_mode_records_carry_track_ids():
    rec = pose_record(Frame(None, 0.0, 0, source="run.mp4"), _result(track_ids=[11, 12, 13]))
    assert [m["track_id"] for m in rec["markers"]] == [11, 12, 13]
    assert rec["source"] == "run.mp4"


def test_a_version_1_file_reads_back_as_version_2_entries(tmp_path):
    path = tmp_path / "old.jsonl"
    v1_marker = {"T_cam_marker": np.eye(4).tolist(), "xyz_m": [0, 0, 1], "quat_xyzw": [0, 0, 0, 1],
                 "rpy_deg": [0, 0, 0], "distance_m": 1.0, "reprojection_error_px": 0.1, "side_px": 30.0,
                 "view_angle_deg": 0.0, "ambiguous": False, "corners_px": QUADS[0].tolist()}
    lines = [{"header": {"format": "robosight.poses", "format_version": 1,
                         "units": {"t": "s", "xyz_m": "m", "rpy_deg": "deg", "corners_px": "px"}}},
             {"t": 0.0, "index": 0, "markers": {"7": v1_marker, "12": dict(v1_marker, xyz_m=[0, 0, 2])}},
             {"t": 0.1, "index": 1, "markers": {}}]
    path.write_text("".join(json.dumps(x) + "\n" for x in lines))
    header, records = read_pose_records(path)
    assert header.version == 1 and header.format is POSES
    assert [[m["id"] for m in r["markers"]] for r in records] == [[7, 12], []]
    assert records[0]["markers"][1]["xyz_m"] == [0, 0, 2]
    assert records[0]["source"] is None
    assert records[0]["markers"][0] == {"id": 7, **v1_marker}


def test_a_last_line_cut_off_mid_write_is_dropped_and_reported(tmp_path):
    path = tmp_path / "poses.jsonl"
    sink = JsonlSink(path, header={})
    for i in range(3):
        sink.write(Frame(None, i / 10, i, source="x.png"), _result())
    sink.close()
    text = path.read_text()
    path.write_text(text[: len(text) - 40])  # a crash in the middle of the last record
    header, records = read_pose_records(path)
    assert header.truncated and len(header.warnings) == 1 and "line 4" in header.warnings[0]
    assert [r["index"] for r in records] == [0, 1]


@pytest.mark.parametrize(
    "first_line,field,needle",
    [
        ({"header": {"format": "robosight.poses", "format_version": 3}}, "format_version", "newer"),
        ({"header": {"format": "robosight.poses", "format_version": "2"}}, "format_version", "positive integer"),
        ({"header": {"format": "robosight.detections", "format_version": 1}}, "format", "robosight.detections"),
        ({"t": 0.0, "index": 0, "markers": []}, "header", "not a header"),
    ],
)
def test_newer_versions_and_other_files_are_refused_naming_file_and_field(tmp_path, first_line, field, needle):
    path = tmp_path / "x.jsonl"
    path.write_text(json.dumps(first_line) + "\n" + json.dumps({"t": 0, "index": 0, "markers": []}) + "\n")
    with pytest.raises(FileFormatError) as info:
        read_pose_records(path)
    assert info.value.field == field and str(path) in str(info.value) and needle in str(info.value)


def test_a_broken_line_before_the_last_is_an_error_not_a_truncation(tmp_path):
    path = tmp_path / "x.jsonl"
    path.write_text(json.dumps({"header": {"format": "robosight.poses", "format_version": 2}}) + "\n"
                    + '{"t": 0, "index": 0, "mark\n' + json.dumps({"t": 1, "index": 1, "markers": []}) + "\n")
    with pytest.raises(FileFormatError, match="line 2"):
        read_pose_records(path)
    path.write_text(json.dumps({"header": {"format": "robosight.poses", "format_version": 2}}) + "\n"
                    + json.dumps({"t": 0, "index": 0, "markers": [{"corners_px": []}]}) + "\n")
    with pytest.raises(FileFormatError) as info:
        read_pose_records(path)
    assert info.value.field == "markers[0].id"


def test_other_formats_written_by_the_sink_keep_their_own_name_and_version(tmp_path):
    path = tmp_path / "d.jsonl"
    sink = JsonlSink(path, record=lambda f, r: {}, header={"format": "robosight.detections", "units": {"t": "s"}})
    sink.write(Frame(None, 0.0, 0), Result())  # a sink that got no frame writes no file
    sink.close()
    meta = json.loads(path.read_text().splitlines()[0])["header"]
    from robosight.io.records import DETECTIONS

    assert DETECTIONS.version == 2  # v2 added the optional `interpolated` (offline tracking)
    assert meta == {"format": "robosight.detections", "format_version": 2, "units": {"t": "s"}}


def test_non_finite_numbers_are_written_as_null_and_the_file_reads_back(tmp_path):
    """The sink writes standard JSON (no NaN / Infinity, which the reader refuses): a record field that is
    not finite becomes null."""
    from robosight import jsontext
    from robosight.frames import Frame, Result
    from robosight.io.records.reader import read_records
    from robosight.io.sinks import JsonlSink

    path = tmp_path / "p.jsonl"
    sink = JsonlSink(path, record=lambda frame, result: {"t": float("nan"), "index": frame.index, "markers": []},
                     header={"format": "robosight.poses"})
    sink.write(Frame(index=0, t=0.0, image=None), Result())
    sink.close()
    text = path.read_text()
    assert "NaN" not in text and '"t": null' in text
    assert [jsontext.loads(line)["index"] for line in text.splitlines()[1:]] == [0]  # standard JSON
    # The reader takes the header and line; it refuses the record only for its schema (t must be a number).
    with pytest.raises(FileFormatError, match="field 't': line 2"):
        list(read_records(path))

