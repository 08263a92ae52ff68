"""Arm descriptions: marker-mount queries, the shipped arm files, YAML round trips, and a clear error naming
the field for every kind of bad file."""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from robosight.errors import FileFormatError, InputError
from robosight.geometry import Transform
from robosight.markers import MarkerBody, marker_object_points
from robosight.robot import (
    ArmDescription,
    BodyMount,
    MarkerMount,
    data_path,
    desktop_4dof,
    load_arm,
    puma560,
    save_arm,
    ur5e,
)
from robosight.robot.arm import arm_to_fields
from robosight.robot.library import ARM_NAMES


def assert_arms_close(a: ArmDescription, b: ArmDescription, atol: float = 1e-12) -> None:
    assert a.chain.name == b.chain.name and a.chain.convention == b.chain.convention
    assert a.dictionary == b.dictionary
    for la, lb in zip(a.chain.links, b.chain.links, strict=True):
        assert la.name == lb.name and la.joint_type == lb.joint_type
        np.testing.assert_allclose([la.a, la.alpha, la.d, la.theta_offset, la.q_min, la.q_max],
                                   [lb.a, lb.alpha, lb.d, lb.theta_offset, lb.q_min, lb.q_max], atol=atol)
    np.testing.assert_array_equal(a.marker_ids, b.marker_ids)
    for mid in a.marker_ids:
        assert a.link_of(mid) == b.link_of(mid)
        assert a.marker_length_m(mid) == pytest.approx(b.marker_length_m(mid), abs=atol)
        np.testing.assert_allclose(a.T_link_marker(mid).matrix, b.T_link_marker(mid).matrix, atol=atol)
    np.testing.assert_allclose(a.joint_zero_offsets, b.joint_zero_offsets, atol=atol)
    np.testing.assert_allclose(a.chain.T_last_end.matrix, b.chain.T_last_end.matrix, atol=atol)
    np.testing.assert_allclose(a.chain.T_world_base.matrix, b.chain.T_world_base.matrix, atol=atol)
    assert a.allow_unmarked == b.allow_unmarked
    assert [type(m) for m in a.mounts] == [type(m) for m in b.mounts]


# ----- queries ---------------------------------------------------------------------------------------
def test_marker_queries_follow_the_marker_convention():
    arm = desktop_4dof()
    assert arm.markers_on("base") == (0, 1, 2, 3)
    assert arm.markers_on("hand") == (13, 14, 15)
    assert arm.link_of(8) == "upper_arm"
    np.testing.assert_array_equal(arm.marker_ids, np.arange(16))
    # Corners: T_link_marker applied to TL (-h, +h), TR (+h, +h), BR (+h, -h), BL (-h, -h) in the marker frame.
    c = arm.marker_corners_in_link(5)
    T = arm.T_link_marker(5)
    np.testing.assert_allclose(c, T.apply(marker_object_points(0.05)), atol=1e-15)
    np.testing.assert_allclose(T.apply([-0.025, 0.025, 0.0]), c[0])
    assert (T.to_frame, T.from_frame) == ("turret", "marker_5")
    with pytest.raises(InputError):
        arm.link_of(99)


def test_marker_corners_in_base_follow_the_kinematics():
    arm = desktop_4dof().replace(joint_zero_offsets=np.radians([1.0, -2.0, 3.0, 0.5]))
    q = np.radians([10.0, 20.0, -30.0, 40.0])
    P = arm.marker_corners_in_base(q)
    assert P.shape == (16, 4, 3)
    T = arm.chain.fk(q + arm.joint_zero_offsets)[arm.chain.link_index("forearm")]
    np.testing.assert_allclose(P[11], Transform(T).apply(arm.marker_corners_in_link(11)), atol=1e-14)
    assert arm.marker_corners_in_base(np.stack([q, q]), ids=[3, 11]).shape == (2, 2, 4, 3)


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda a: a.replace(mounts=a.mounts + (a.mounts[0],)), "twice"),
        (lambda a: a.replace(mounts=(MarkerMount("elbow", 1, 0.05, Transform.identity()),)), "elbow"),
        (lambda a: a.replace(mounts=(MarkerMount("base", 400, 0.05, Transform.identity()),)), "400"),
        (lambda a: a.replace(joint_zero_offsets=np.zeros(3)), "joint_zero_offsets"),
    ],
)
def test_bad_descriptions_raise_input_error(change, message):
    with pytest.raises(InputError, match=message):
        change(desktop_4dof())


# ----- shipped files ---------------------------------------------------------------------------------
@pytest.mark.parametrize("name, build", [("desktop_4dof", desktop_4dof), ("ur5e", ur5e), ("puma560", puma560)])
def test_shipped_arm_files_match_the_library(name, build):
    assert name in ARM_NAMES
    assert_arms_close(load_arm(data_path(name)), build(), atol=1e-12)


def test_unknown_shipped_arm_is_an_input_error():
    with pytest.raises(InputError, match="desktop_4dof"):
        data_path("ur10")


# ----- round trips ------------------------------------------------------------------------------------
def _cube(dictionary: str = "6x6_250") -> MarkerBody:
    markers = {
        40: (Transform.from_rpy(0, 0, 0, [0, 0, 0.02]), 0.03),
        41: (Transform.from_rpy(0, math.pi / 2, 0, [0.02, 0, 0]), 0.03),
        42: (Transform.from_rpy(-math.pi / 2, 0, 0.3, [0, 0.02, 0]), 0.03),
    }
    return MarkerBody("cube", dictionary, markers)


def test_round_trip_keeps_everything(tmp_path: Path):
    base = desktop_4dof()
    T_wb = Transform.from_rpy(0.1, -0.2, 0.3, [1.0, 2.0, 0.5], "world", "base")
    chain = type(base.chain)(base.chain.name, base.chain.links, "standard", T_world_base=T_wb,
                             T_last_end=Transform.from_rpy(0, 0, math.pi / 4, [0.02, 0, 0]))
    odd = Transform.from_rpy(0.123456789, -1.2, 2.9, [0.01, -0.02, 0.03], "hand", "marker_20")
    mounts = base.mounts + (
        MarkerMount("hand", 20, 0.04, odd),
        BodyMount("forearm", _cube(), Transform.from_rpy(0.2, 0.1, 0, [0.0, 0.05, 0.0], "forearm", "cube")),
    )
    arm = ArmDescription(chain, "DICT_6X6_250", mounts, np.radians([1.5, -0.5, 0.25, 2.0]))
    path = save_arm(arm, tmp_path / "arm.yaml")
    back = load_arm(path)
    assert_arms_close(back, arm, atol=1e-12)
    assert isinstance(back.mounts[-1], BodyMount) and back.mounts[-1].body.name == "cube"
    # Saving the loaded arm again gives the same file.
    assert save_arm(back, tmp_path / "again.yaml").read_text() == path.read_text()


def test_hand_written_degrees_file_equals_the_radian_file(tmp_path: Path):
    data = arm_to_fields(desktop_4dof())
    data["units"]["angle"] = "deg"
    for link in data["links"]:
        link["alpha"] = math.degrees(link["alpha"])
        link["theta_offset"] = math.degrees(link["theta_offset"])
        link["limits"] = [math.degrees(v) for v in link["limits"]]
    data["joint_zero_offsets"] = [1.0, 2.0, 0.0, -1.0]
    p = tmp_path / "deg.yaml"
    p.write_text(yaml.safe_dump(data))
    arm = load_arm(p)
    expected = desktop_4dof().replace(joint_zero_offsets=np.radians([1.0, 2.0, 0.0, -1.0]))
    assert_arms_close(arm, expected, atol=1e-12)


def test_body_from_a_file_next_to_the_arm_file(tmp_path: Path):
    from robosight.markers import save_body

    save_body(_cube(), tmp_path / "cube.yaml")
    data = arm_to_fields(desktop_4dof())
    data["bodies"] = [{"file": "cube.yaml", "link": "hand", "T_link_body": {"xyz_m": [0, 0, 0.04], "rpy_deg": [0, 0, 0]}}]
    (tmp_path / "arm.yaml").write_text(yaml.safe_dump(data))
    arm = load_arm(tmp_path / "arm.yaml")
    assert arm.markers_on("hand") == (13, 14, 15, 40, 41, 42)
    expected = Transform.from_rt(np.eye(3), [0, 0, 0.04]) @ _cube().T_body_marker(41)
    np.testing.assert_allclose(arm.T_link_marker(41).matrix, expected.matrix, atol=1e-12)


# ----- bad files --------------------------------------------------------------------------------------
def _drop(path: str):
    def edit(d):
        *head, last = path.split(".")
        for key in head:
            d = d[int(key)] if key.isdigit() else d[key]
        del d[int(last) if last.isdigit() else last]
    return edit


def _set(path: str, value):
    def edit(d):
        *head, last = path.split(".")
        for key in head:
            d = d[int(key)] if key.isdigit() else d[key]
        d[int(last) if last.isdigit() else last] = value
    return edit


def _unmark_hand(d):
    d["markers"] = [m for m in d["markers"] if m["link"] != "hand"]


def _dup_body(d):
    d["bodies"] = [{"inline": {"name": "cube", "markers": [{"id": 5, "length_m": 0.03, "xyz_m": [0, 0, 0],
                                                           "rpy_deg": [0, 0, 0]}]},
                    "link": "hand", "T_link_body": {"xyz_m": [0, 0, 0], "rpy_deg": [0, 0, 0]}}]


BAD = [
    ("missing format", _drop("format"), "format"),
    ("wrong format", _set("format", "robosight.body"), "format"),
    ("newer version", _set("format_version", 2), "format_version"),
    ("unknown top field", _set("linkz", []), "linkz"),
    ("missing convention", _drop("convention"), "convention"),
    ("bad convention", _set("convention", "craig"), "convention"),
    ("missing units", _drop("units"), "units"),
    ("bad angle unit", _set("units.angle", "grad"), "units.angle"),
    ("bad length unit", _set("units.length", "mm"), "units.length"),
    ("unknown dictionary", _set("dictionary", "7x7_9"), "dictionary"),
    ("missing links", _drop("links"), "links"),
    ("missing alpha", _drop("links.1.alpha"), "links[1].alpha"),
    ("text a", _set("links.2.a", "long"), "links[2].a"),
    ("inverted limits", _set("links.0.limits", [1.0, -1.0]), "links[0].limits"),
    ("bad joint type", _set("links.0.type", "ball"), "links[0].type"),
    ("duplicate link", _set("links.1.name", "turret"), "links[1].name"),
    ("marker on unknown link", _set("markers.2.link", "elbow"), "markers[2].link"),
    ("duplicate marker id", _set("markers.3.id", 1), "markers[3].id"),
    ("id outside dictionary", _set("markers.0.id", 999), "markers[0].id"),
    ("missing length", _drop("markers.4.length_m"), "markers[4].length_m"),
    ("zero length", _set("markers.4.length_m", 0.0), "markers[4].length_m"),
    ("missing mount pose", _drop("markers.5.T_link_marker"), "markers[5].T_link_marker"),
    ("short rpy", _set("markers.0.T_link_marker.rpy_deg", [0, 0]), "markers[0].T_link_marker.rpy_deg"),
    ("missing xyz", _drop("markers.0.T_link_marker.xyz_m"), "markers[0].T_link_marker.xyz_m"),
    ("zero quaternion", _set("markers.0.T_link_marker", {"xyz_m": [0, 0, 0], "quat_xyzw": [0, 0, 0, 0]}),
     "markers[0].T_link_marker.quat_xyzw"),
    ("non-rigid matrix", _set("markers.0.T_link_marker", {"matrix": [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}),
     "markers[0].T_link_marker.matrix"),
    ("joint without markers", _unmark_hand, "links[3]"),
    ("offsets of wrong length", _set("joint_zero_offsets", [0.0, 0.0]), "joint_zero_offsets"),
    ("unknown unmarked link", _set("allow_unmarked", ["elbow"]), "allow_unmarked[0]"),
    ("body id reused", _dup_body, "bodies[0]"),
    # numbers: refused when the file is loaded (robosight.checks.NUMBERS), the field named (issue 12)
    ("d of 1e300", _set("links.1.d", 1e300), "links[1].d"),
    ("infinite a", _set("links.0.a", math.inf), "links[0].a"),
    ("NaN alpha", _set("links.2.alpha", math.nan), "links[2].alpha"),
    ("absurd theta_offset", _set("links.3.theta_offset", 1e6), "links[3].theta_offset"),
    ("absurd limit", _set("links.0.limits", [-1e9, 1.0]), "links[0].limits[0]"),
    ("text limit", _set("links.0.limits", [-1.0, "far"]), "links[0].limits[1]"),
    ("prismatic limit of 1e300 m", lambda d: d["links"][0].update(type="prismatic", limits=[0.0, 1e300]),
     "links[0].limits[1]"),
    ("marker 100 km wide", _set("markers.4.length_m", 1e5), "markers[4].length_m"),
    ("marker far away", _set("markers.0.T_link_marker.xyz_m", [1e300, 0, 0]), "markers[0].T_link_marker.xyz_m[0]"),
    ("absurd rpy", _set("markers.0.T_link_marker.rpy_deg", [0, 1e300, 0]), "markers[0].T_link_marker.rpy_deg[1]"),
    ("NaN quaternion", _set("markers.0.T_link_marker", {"xyz_m": [0, 0, 0], "quat_xyzw": [math.nan, 0, 0, 1]}),
     "markers[0].T_link_marker.quat_xyzw[0]"),
    ("overflowing quaternion", _set("markers.0.T_link_marker", {"xyz_m": [0, 0, 0], "quat_xyzw": [1e300, 0, 0, 1]}),
     "markers[0].T_link_marker.quat_xyzw[0]"),
    ("matrix far away", _set("markers.0.T_link_marker", {"matrix": [[1, 0, 0, 1e9], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}),
     "markers[0].T_link_marker.matrix[0][3]"),
    ("NaN in a matrix", _set("markers.0.T_link_marker", {"matrix": [[1, 0, 0, 0], [0, math.nan, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}),
     "markers[0].T_link_marker.matrix[1][1]"),
    ("tool far away", _set("T_last_end", {"xyz_m": [0, 0, 1e300], "rpy_deg": [0, 0, 0]}), "T_last_end.xyz_m[2]"),
    ("base beyond the world", _set("T_world_base", {"xyz_m": [math.inf, 0, 0], "rpy_deg": [0, 0, 0]}),
     "T_world_base.xyz_m[0]"),
    ("absurd zero offset", _set("joint_zero_offsets", [0.0, 1e300, 0.0, 0.0]), "joint_zero_offsets[1]"),
    ("body far away", lambda d: d.update(bodies=[{"inline": {"name": "cube", "markers": [
        {"id": 40, "length_m": 0.03, "xyz_m": [0, 0, 0], "rpy_deg": [0, 0, 0]}]}, "link": "hand",
        "T_link_body": {"xyz_m": [0, 1e300, 0], "rpy_deg": [0, 0, 0]}}]), "bodies[0].T_link_body.xyz_m[1]"),
]


@pytest.mark.parametrize("label, edit, field", BAD, ids=[b[0] for b in BAD])
def test_bad_arm_file_names_the_field(tmp_path: Path, label, edit, field):
    data = copy.deepcopy(arm_to_fields(desktop_4dof()))
    edit(data)
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(data, sort_keys=False))
    with pytest.raises(FileFormatError) as info:
        load_arm(p)
    assert info.value.field == field, str(info.value)
    assert field in str(info.value) and str(p) in str(info.value)


def test_an_absurd_number_is_refused_with_its_valid_range(tmp_path: Path):
    data = arm_to_fields(desktop_4dof())
    data["links"][1]["d"] = 1e300
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(FileFormatError, match=r"links\[1\]\.d.*>= -100 m and <= 100 m, got 1e\+300 m"):
        load_arm(p)


def test_degrees_files_are_checked_in_degrees(tmp_path: Path):
    data = arm_to_fields(desktop_4dof())
    data["units"]["angle"] = "deg"
    for link in data["links"]:
        link["alpha"], link["theta_offset"] = math.degrees(link["alpha"]), math.degrees(link["theta_offset"])
        link["limits"] = [math.degrees(v) for v in link["limits"]]
    data["links"][0]["alpha"] = 1e6
    p = tmp_path / "deg.yaml"
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(FileFormatError, match="deg") as info:
        load_arm(p)
    assert info.value.field == "links[0].alpha"


def test_numbers_yaml_reads_as_text_are_numbers(tmp_path: Path):
    """``6e-2`` (no dot; YAML 1.1 would read it as text) is the number it looks like."""
    text = data_path("desktop_4dof").read_text().replace("  a: 0.06\n", "  a: 6e-2\n", 1)
    assert "a: 6e-2" in text
    p = tmp_path / "arm.yaml"
    p.write_text(text)
    assert load_arm(p).chain.links[3].a == 0.06


def test_api_refuses_absurd_mounts_and_offsets():
    from robosight.errors import ParameterError

    with pytest.raises(ParameterError, match="marker_length_m") as info:
        MarkerMount("hand", 1, 1e5, Transform.identity())
    assert info.value.field == "marker_length_m"
    with pytest.raises(ParameterError) as info:
        desktop_4dof().replace(joint_zero_offsets=np.array([0.0, 1e300, 0.0, 0.0]))
    assert info.value.field == "joint_zero_offsets[1]"


def test_unmarked_links_are_fine_when_allowed_or_not_required(tmp_path: Path):
    data = arm_to_fields(desktop_4dof())
    _unmark_hand(data)
    p = tmp_path / "arm.yaml"
    p.write_text(yaml.safe_dump(data))
    assert load_arm(p, require_markers=False).markers_on("hand") == ()
    data["allow_unmarked"] = ["hand"]
    p.write_text(yaml.safe_dump(data))
    assert load_arm(p).allow_unmarked == ("hand",)


def test_missing_file_and_invalid_yaml(tmp_path: Path):
    with pytest.raises(InputError, match="not found"):
        load_arm(tmp_path / "nope.yaml")
    p = tmp_path / "broken.yaml"
    p.write_text("format: [unclosed\n")
    with pytest.raises(FileFormatError, match="not valid YAML"):
        load_arm(p)
