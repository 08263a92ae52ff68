"""The shared file-format reader and writer (robosight.fileformat) against ground truth: poses known by
hand, the version and units rules, and an error naming the dotted field for every kind of bad value."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from robosight.errors import CameraFileError, FileFormatError, InputError
from robosight.fileformat import (
    Fields,
    check_units,
    check_version,
    dump_yaml,
    load_yaml_mapping,
    pose_fields,
    read_text_file,
    tidy,
    write_text_atomic,
)
from robosight.files import OutputExistsError
from robosight.geometry import Transform

P = "f.yaml"


def _raises(call, field: str | None, *words: str) -> FileFormatError:
    with pytest.raises(FileFormatError) as info:
        call()
    assert info.value.field == field, str(info.value)
    assert info.value.path == P
    for word in words:
        assert word in str(info.value), str(info.value)
    if field:
        assert f"field '{field}'" in str(info.value)
    return info.value


# ----- poses ---------------------------------------------------------------------------------------
def test_a_pose_known_by_hand_is_read_from_rpy_and_from_a_quaternion():
    """yaw 90 deg turns x into y; the quaternion of that turn is (0, 0, sin 45, cos 45)."""
    want = np.array([[0.0, -1.0, 0.0, 0.1], [1.0, 0.0, 0.0, 0.2], [0.0, 0.0, 1.0, 0.3], [0, 0, 0, 1]])
    rpy = Fields(P, {"xyz_m": [0.1, 0.2, 0.3], "rpy_deg": [0, 0, 90]}).pose()
    s = math.sqrt(0.5)
    quat = Fields(P, {"T": {"xyz_m": [0.1, 0.2, 0.3], "quat_xyzw": [0, 0, s, s]}}).pose("T")
    np.testing.assert_allclose(rpy.matrix, want, atol=1e-15)
    np.testing.assert_allclose(quat.matrix, want, atol=1e-15)
    matrix = Fields(P, {"T": {"matrix": want.tolist()}}).pose("T", matrix=True)
    np.testing.assert_array_equal(matrix.matrix, want)


ROUND_TRIP = [
    Transform.identity(),
    Transform.from_rpy(0.123456789, -1.2, 2.9, [0.01, -0.02, 0.03]),
    Transform.from_rpy(0.0, math.pi / 2, 0.0, [0.03, 0.0, 0.0]),  # gimbal lock
    Transform.from_rpy(-math.pi / 2, 0.0, 0.3, [1e3, -2.5, 1e-6]),
    *(Transform.from_rpy(*np.random.default_rng(seed).uniform(-3.1, 3.1, 3),
                         np.random.default_rng(seed + 100).normal(size=3)) for seed in range(20)),
]


@pytest.mark.parametrize("rotation", ["rpy_deg", "quat_xyzw"])
@pytest.mark.parametrize("T", ROUND_TRIP, ids=[f"T{i}" for i in range(len(ROUND_TRIP))])
def test_pose_fields_read_back_give_the_same_transform(T, rotation):
    fields = pose_fields(T, rotation)
    assert set(fields) == {"xyz_m", rotation}
    # through YAML text, as in a file
    data = load_yaml_mapping(P, dump_yaml({"T": fields}), "test")
    back = Fields(P, data).pose("T")
    np.testing.assert_allclose(back.matrix, T.matrix, atol=1e-12, rtol=0)


def test_pose_fields_write_tidy_angles_and_refuse_an_unknown_rotation():
    fields = pose_fields(Transform.from_rpy(0.0, math.pi / 2, math.radians(30), [0.1 + 0.2, 0, -0.0]))
    assert fields == {"xyz_m": [0.3, 0.0, 0.0], "rpy_deg": [0.0, 90.0, 30.0]}
    with pytest.raises(InputError, match="rotation must be"):
        pose_fields(Transform.identity(), "matrix")


@pytest.mark.parametrize(
    "pose, field, words",
    [
        ({"rpy_deg": [0, 0, 0]}, "T.xyz_m", ("missing",)),
        ({"xyz_m": [0, 0, 0]}, "T.rpy_deg", ("missing", "quat_xyzw")),
        ({"xyz_m": [0, 0, 0], "rpy_deg": [0, 0, 0], "quat_xyzw": [0, 0, 0, 1]}, "T.quat_xyzw", ("keep only one",)),
        ({"xyz_m": [0, 0], "rpy_deg": [0, 0, 0]}, "T.xyz_m", ("list of 3 numbers",)),
        ({"xyz_m": [0, 0, "x"], "rpy_deg": [0, 0, 0]}, "T.xyz_m[2]", ("finite number",)),
        ({"xyz_m": [0, 0, 0], "rpy_deg": [0, True, 0]}, "T.rpy_deg[1]", ("True",)),
        ({"xyz_m": [0, 0, 0], "quat_xyzw": [0, 0, 0, 0]}, "T.quat_xyzw", ("zero",)),
        ({"xyz_m": [0, 0, 0], "quat_xyzw": [0, math.nan, 0, 1]}, "T.quat_xyzw[1]", ("nan",)),
        ({"xyz_m": [0, 0, 0], "rpy_deg": [0, 0, 0], "scale": 2}, "T.scale", ("unknown field", "xyz_m, rpy_deg")),
        ({"matrix": [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}, "T.matrix", ("not a proper rotation",)),
        ({"matrix": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]]}, "T.matrix", ("4 rows",)),
        ({"matrix": np.eye(4).tolist(), "xyz_m": [1, 0, 0]}, "T.xyz_m", ("disagrees",)),
    ],
)
def test_a_bad_pose_names_its_field(pose, field, words):
    _raises(lambda: Fields(P, {"T": pose}).pose("T", matrix=True), field, *words)


def test_pose_number_checks_apply_to_each_part():
    f = Fields(P, {"T": {"xyz_m": [0, 1e300, 0], "rpy_deg": [0, 0, 0]}})
    f.pose("T")  # no check given: any finite number
    _raises(lambda: f.pose("T", xyz_check="mount_xyz_m"), "T.xyz_m[1]", "<= 100 m")
    q = Fields(P, {"xyz_m": [0, 0, 0], "quat_xyzw": [0, 0, 0, 2]})
    np.testing.assert_array_equal(q.pose().rotation, np.eye(3))  # normalised
    _raises(lambda: q.pose(quat_check="quat_xyzw"), "quat_xyzw[3]", "got 2")
    _raises(lambda: Fields(P, {"T": [1, 2]}).pose("T"), "T", "must be a mapping with xyz_m")


# ----- the version rule ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    "data, required, result",
    [
        ({"format_version": 1}, True, 1),
        ({"format_version": 2}, True, 2),
        ({"format_version": 1.0}, True, 1),  # JSON / OpenCV FileStorage may write a whole number as a real
        ({}, False, None),
    ],
)
def test_accepted_versions(data, required, result):
    assert check_version(P, data, 2, required) == result


@pytest.mark.parametrize(
    "value, words",
    [
        (None, ("missing (this code writes 2)",)),
        (True, ("must be a positive integer, got True",)),
        (0, ("must be a positive integer, got 0",)),
        (-1, ("must be a positive integer",)),
        (1.5, ("must be a positive integer, got 1.5",)),
        ("1", ("must be a positive integer, got '1'",)),
        (3, ("version 3 is newer than this robosight reads (2); upgrade robosight",)),
    ],
)
def test_refused_versions_name_the_field(value, words):
    data = {} if value is None else {"format_version": value}
    _raises(lambda: check_version(P, data, 2), "format_version", *words)


def test_version_under_another_name_inside_an_entry_and_with_a_format_error_class():
    keys = ("robosight_format_version", "format_version")
    assert check_version(P, {"format_version": 1}, 1, keys=keys) == 1
    _raises(lambda: check_version(P, {"robosight_format_version": 1, "format_version": 1}, 1, keys=keys),
            "format_version", "keep only one")
    _raises(lambda: check_version(P, {}, 1, where="bodies[0].inline"), "bodies[0].inline.format_version", "missing")
    with pytest.raises(CameraFileError):
        check_version(P, {"format_version": 9}, 1, error=CameraFileError)


# ----- units ---------------------------------------------------------------------------------------
EXPECTED = {"length": "m", "angle": ("rad", "deg")}


def test_units_default_fill_in_and_compare_without_case():
    assert check_units(P, {}, EXPECTED) == {"length": "m", "angle": "rad"}
    assert check_units(P, {"units": {"angle": " DEG "}}, EXPECTED) == {"length": "m", "angle": "deg"}


@pytest.mark.parametrize(
    "data, required, field, words",
    [
        ({}, ("length",), "units", ("missing",)),
        ({"units": {"angle": "rad"}}, ("length",), "units.length", ("missing", "'m'")),
        ({"units": "metres"}, (), "units", ("must be a mapping like {length: m, angle: rad}",)),
        ({"units": {"length": "mm"}}, (), "units.length", ("must be 'm', got 'mm'",)),
        ({"units": {"angle": "grad"}}, (), "units.angle", ("must be 'rad' or 'deg', got 'grad'",)),
        ({"units": {"angle": 1}}, (), "units.angle", ("got 1",)),
        ({"units": {"lenght": "m"}}, (), "units.lenght", ("unknown field (expected: length, angle)",)),
    ],
)
def test_bad_units_name_the_field(data, required, field, words):
    _raises(lambda: check_units(P, data, EXPECTED, required), field, *words)


# ----- fields --------------------------------------------------------------------------------------
def test_numbers_are_checked_and_bools_refused():
    f = Fields(P, {"a": 0.5, "t": "1e-3", "b": True, "n": [1, 2, False], "i": 3.0, "j": True, "k": 2.5}, "x")
    assert f.num("a") == 0.5 and f.num("t") == 0.001  # numeric text is the number it spells
    assert f.num("missing", default=2.0) == 2.0
    _raises(lambda: f.num("b"), "x.b", "got True")
    _raises(lambda: f.nums("n", 3), "x.n[2]", "got False")
    assert f.integer("i") == 3 and isinstance(f.integer("i"), int)
    _raises(lambda: f.integer("j"), "x.j", "must be an integer, got True")
    _raises(lambda: f.integer("k", 0, 9, "a marker id"), "x.k", "must be a marker id (0..9), got 2.5")
    _raises(lambda: f.integer("i", 0, 2), "x.i", "(0..2), got 3.0")
    _raises(lambda: Fields(P, {"d": -1.0}).positive("d"), "d", "> 0")
    _raises(lambda: Fields(P, {"d": 1e300}).num("d", "dh_d_m"), "d", ">= -100 m and <= 100 m, got 1e+300 m")


@pytest.mark.parametrize(
    "call, field, words",
    [
        (lambda f: f.need("nope"), "e.nope", ("missing",)),
        (lambda f: f.check_keys(("a", "name", "blank")), "e.extra", ("unknown field (expected: a, name, blank)",)),
        (lambda f: f.text("a"), "e.a", ("must be a non-empty string, got 1",)),
        (lambda f: f.text("blank"), "e.blank", ("non-empty string",)),
        (lambda f: f.choice("name", ("x", "y", "z")), "e.name", ("must be one of 'x', 'y', 'z', got 'n'",)),
        (lambda f: f.pick(("a", "name")), "e.name", ("given together with 'a'; keep only one",)),
        (lambda f: f.pick(("p", "q")), "e.p", ("missing (also accepted: q)",)),
        (lambda f: f.sub("a", "a mapping of links"), "e.a", ("must be a mapping of links, got 1",)),
        (lambda f: f.nums("list", 2), "e.list", ("must be a list of 2 numbers, got [1, 2, 3]",)),
        (lambda f: f.mapping_entries("a", "rows", ("k",)), "e.a", ("must be a list of rows, got 1",)),
        (lambda f: f.mapping_entries("list", "rows", ("k",)), "e.list[0]", ("must be a mapping with k, got 1",)),
        (lambda f: f.mapping_entries("rows", "rows", ("k",)), "e.rows[1].j", ("unknown field (expected: k)",)),
        (lambda f: f.mapping_entries("empty", "rows", ("k",), nonempty=True), "e.empty", ("non-empty list of rows",)),
        (lambda f: f.mapping_entries("nope", "rows", ("k",), nonempty=True), "e.nope", ("missing",)),
    ],
)
def test_each_reader_names_the_dotted_field(call, field, words):
    f = Fields(P, {"a": 1, "name": "n", "blank": " ", "extra": 0, "list": [1, 2, 3], "empty": [],
                   "rows": [{"k": 1}, {"j": 2}]}, "e")
    _raises(lambda: call(f), field, *words)


def test_entries_carry_their_path_and_errors_their_class():
    f = Fields(P, {"rows": [{"k": 1}, {"k": "x"}]}, error=CameraFileError)
    rows = f.mapping_entries("rows", "rows", ("k",))
    assert [r.where for r in rows] == ["rows[0]", "rows[1]"] and rows[0].num("k") == 1
    with pytest.raises(CameraFileError) as info:
        rows[1].num("k")
    assert info.value.field == "rows[1].k"
    assert Fields(P, {}).mapping_entries("rows", "rows", ("k",)) == []
    assert Fields(P, {"rows": None}).mapping_entries("rows", "rows", ("k",)) == []


def test_a_huge_value_gives_a_short_message():
    error = _raises(lambda: Fields(P, {"t": [0] * 100_000}).text("t"), "t", "[0, 0, 0, 0, 0, 0, ...]")
    assert len(str(error)) < 200


# ----- writing -------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "value, written",
    [
        (0.1 + 0.2, 0.3),
        (90.00000000000001, 90.0),
        (-0.0, 0.0),
        (1 / 3, 1 / 3),  # rounding to 12 decimals would change it by 3e-13: kept exact
        (math.pi / 2, 1.5707963267948966),
        (123456.789, 123456.789),
        (1e-17, 0.0),  # below 1e-15 (the bound is relative to max(1, |v|)): noise around zero
        (-1e-17, 0.0),  # and never -0.0
        (-2.5e-13, -2.5e-13),
    ],
)
def test_tidy_rounds_only_what_is_float_noise(value, written):
    out = tidy(value)
    assert out == written and math.copysign(1.0, out) == math.copysign(1.0, written)
    assert abs(out - value) <= 1e-15 * max(1.0, abs(value))


def test_dump_yaml_writes_lists_of_numbers_inline_after_the_header(tmp_path: Path):
    data = {"name": "x", "xyz_m": [0.0, 0.5, 1.0], "names": ["a", "b"], "nested": {"q": [0, 0, 0, 1]}}
    text = dump_yaml(data, "first line\nsecond line")
    assert text.startswith("# first line\n# second line\nname: x\n")
    assert "xyz_m: [0.0, 0.5, 1.0]\n" in text and "q: [0, 0, 0, 1]" in text and "- a\n" in text
    assert yaml.safe_load(text) == data
    p = write_text_atomic(tmp_path / "x.yaml", text, "test file")
    assert p.read_text() == text
    with pytest.raises(OutputExistsError):
        write_text_atomic(p, "other", "test file")
    write_text_atomic(p, "other", "test file", overwrite=True)
    assert p.read_text() == "other"
    with pytest.raises(InputError, match="does not exist"):
        write_text_atomic(tmp_path / "no" / "x.yaml", text, "test file")


def test_reading_text_and_yaml(tmp_path: Path):
    p = tmp_path / "a.yaml"
    p.write_bytes(b"\xef\xbb\xbfx: 1e-05\n")
    path, text = read_text_file(p, "test file")
    assert path == p and load_yaml_mapping(p, text, "test") == {"x": 1e-05}  # BOM dropped, YAML 1.2 float
    with pytest.raises(InputError, match="test file not found"):
        read_text_file(tmp_path / "none.yaml", "test file")
    with pytest.raises(FileFormatError, match="not valid YAML: line 2, column 1"):
        load_yaml_mapping(p, "x: [1\n", "test")
    with pytest.raises(CameraFileError, match="expected a mapping of test fields at the top level, got list"):
        load_yaml_mapping(p, "- 1\n", "test", CameraFileError)


# ----- duplicate keys: always an editing mistake in a file of ours ------------------------------------
def test_a_duplicate_key_is_refused_with_its_line_and_a_merge_override_is_not_one():
    with pytest.raises(FileFormatError, match=r"line 3, column 1: found duplicate key 'x' \(first on line 1\)"):
        load_yaml_mapping(P, "x: 1\ny: 2\nx: 3\n", "test")
    with pytest.raises(FileFormatError, match="line 2, column 12: found duplicate key 'a'"):
        load_yaml_mapping(P, "m:\n  - {a: 1, a: 2}\n", "test")
    with pytest.raises(FileFormatError, match="duplicate key 1"):  # not the text: the key YAML reads
        load_yaml_mapping(P, "1: a\n0x1: b\n", "test")
    data = load_yaml_mapping(P, "base: &b {a: 1, b: 2}\nother: {<<: *b, b: 3}\nlist: [{a: 1}, {a: 2}]\n", "test")
    assert data["other"] == {"a": 1, "b": 3} and data["list"] == [{"a": 1}, {"a": 2}]


def test_camera_and_arm_files_refuse_a_duplicate_key(tmp_path: Path):
    from robosight.camera import CameraModel, load_camera, save_camera
    from robosight.robot import data_path, load_arm

    cam = tmp_path / "cam.yaml"
    save_camera(CameraModel.from_intrinsics(500.0, 500.0, 320.0, 240.0, 640, 480), cam, "ros")
    text = cam.read_text()
    line = text.splitlines().index(next(t for t in text.splitlines() if t.startswith("image_height"))) + 1
    cam.write_text(text.replace("image_height: 480", "image_height: 480\nimage_height: 240"))
    with pytest.raises(CameraFileError, match=rf"line {line + 1}, .*duplicate key 'image_height'"):
        load_camera(cam)
    arm = tmp_path / "arm.yaml"
    arm.write_text(Path(data_path("desktop_4dof")).read_text().replace("  d: 0.1\n", "  d: 0.1\n  d: 0.2\n", 1))
    with pytest.raises(FileFormatError, match="duplicate key 'd'"):
        load_arm(arm)


def test_an_opencv_camera_file_where_a_robosight_yaml_is_expected_is_named_as_such(tmp_path):
    """A real OpenCV camera file (written by OpenCV's FileStorage) passed as a body or pose file."""
    import cv2
    import numpy as np

    from robosight.markers import load_body

    path = tmp_path / "cam.yaml"
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("camera_matrix", np.eye(3))
    fs.release()
    with pytest.raises(FileFormatError, match="OpenCV FileStorage file") as exc:
        load_body(path)
    assert str(path) in str(exc.value) and "\n" not in str(exc.value)


def test_a_charuco_board_with_a_marker_not_smaller_than_its_square_says_metres():
    from robosight.errors import InputError
    from robosight.markers.charuco import CharucoBoard

    with pytest.raises(InputError, match=r"marker_length_m \(0.04 m\) must be smaller than square_length_m \(0.02 m\)"):
        CharucoBoard(5, 7, 0.02, 0.04, "6x6_250")
