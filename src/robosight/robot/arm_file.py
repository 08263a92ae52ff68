"""The arm file format (YAML): :func:`load_arm` / :func:`save_arm` for an
:class:`~robosight.robot.arm.ArmDescription` (frames and joint values as in :mod:`robosight.robot.arm`).

Arm files (YAML)::

    format: robosight.arm
    format_version: 1
    name: desktop_4dof
    convention: standard            # or modified (Craig)
    units: {length: m, angle: rad}  # angle: deg allowed for hand-written files
    dictionary: 6x6_250
    links:                          # joint i drives link i; a, d metres; alpha, theta_offset in `angle`
      - {name: turret, a: 0.0, alpha: 1.5707963, d: 0.10, theta_offset: 0.0, type: revolute,
         limits: [-3.14159, 3.14159]}
    markers:                        # T_link_marker: xyz_m + one of rpy_deg (Z-Y-X) / quat_xyzw / matrix
      - {id: 0, link: base, length_m: 0.05, T_link_marker: {xyz_m: [0.1, 0, 0], rpy_deg: [0, 0, 0]}}
    bodies:                         # optional: a marker body file (relative to this file) or inline
      - {file: cube.yaml, link: wrist, T_link_body: {xyz_m: [0, 0, 0.03], rpy_deg: [0, 0, 0]}}
    joint_zero_offsets: [0, 0, 0, 0]   # optional, in `angle` (revolute) / metres (prismatic)
    allow_unmarked: [turret]           # optional: links that may carry no marker
    T_world_base: {xyz_m: [...], rpy_deg: [...]}   # optional
    T_last_end: {xyz_m: [...], rpy_deg: [...]}     # optional tool / flange frame on the last link

``rpy_deg`` is always degrees, whatever ``units.angle`` says (its name says so).

Every number is checked when the file is loaded against one entry of :data:`robosight.checks.NUMBERS`
(``a`` ``dh_a_m``, ``d`` ``dh_d_m``, angles ``angle_rad`` / ``angle_deg`` in the file's unit, prismatic
limits and offsets ``dh_d_m``, ``length_m`` ``marker_length_m``, pose translations ``mount_xyz_m`` (on a
link) or ``world_xyz_m`` (``T_world_base``), ``quat_xyzw``, ``matrix`` entries ``transform_entry``): NaN,
infinities, text and absurd values (a ``d`` of 1e300) are refused with a
:class:`~robosight.errors.FileFormatError` naming the field, before anything is computed from them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np

from robosight import fileformat as ff
from robosight.errors import FileFormatError, InputError, ParameterError
from robosight.geometry import Transform
from robosight.markers.body import body_from_fields, load_body
from robosight.markers.dictionary import canonical_name, dictionary_size
from robosight.robot.arm import ArmDescription, BodyMount, MarkerMount, Mount
from robosight.robot.dh import (
    BASE_LINK,
    CONVENTIONS,
    DH_NUMBER_CHECKS,
    JOINT_TYPES,
    LIMIT_CHECKS,
    Convention,
    DHChain,
    DHLink,
    JointType,
)

FORMAT = "robosight.arm"
FORMAT_VERSION = 1

_TOP = ("format", "format_version", "name", "convention", "units", "dictionary", "links", "markers", "bodies",
        "joint_zero_offsets", "allow_unmarked", "T_world_base", "T_last_end", "description")
_LINK = ("name", "a", "alpha", "d", "theta_offset", "type", "limits")
_MARKER = ("id", "link", "length_m", "T_link_marker")
_BODY = ("file", "inline", "link", "T_link_body")
_UNITS: dict[str, str | tuple[str, ...]] = {"length": "m", "angle": ("rad", "deg")}


def load_arm(path: str | Path, require_markers: bool = True) -> ArmDescription:
    """Read an arm file (format in the module docstring).

    With ``require_markers`` (default) every moving link must carry a marker or a body unless it is
    listed under ``allow_unmarked``. Raises :class:`InputError` if the file is missing or unreadable and
    :class:`~robosight.errors.FileFormatError` naming the field (``markers[2].link``, ``links[1].alpha``)
    for invalid YAML, a missing / unknown / mistyped field, a wrong ``format``, a newer
    ``format_version``, unknown units, a link or marker referenced that does not exist, duplicate ids,
    ids outside the dictionary, or an unmarked link.
    """
    p, text = ff.read_text_file(path, "arm file")
    data = ff.load_yaml_mapping(p, text, "arm")
    arm = _arm_from_fields(p, data)
    if require_markers:
        missing = arm.unmarked_links()
        if missing:
            i = arm.link_names.index(missing[0]) - 1
            raise FileFormatError(
                p, f"links[{i}]",
                f"link '{missing[0]}' (moved by joint {i + 1}) has no marker: its joint cannot be tracked; "
                f"mount a marker on it or list it under allow_unmarked",
            )
    return arm


@dataclass(frozen=True)
class _Angles:
    """The file's angle unit: the check its numbers pass (in that unit) and the conversion to radians."""

    check: str
    to_rad: Callable[[float], float]

    @classmethod
    def of(cls, unit: str) -> _Angles:
        return cls("angle_deg", math.radians) if unit == "deg" else cls("angle_rad", float)


def _pose(f: ff.Fields, key: str, xyz_check: str = "mount_xyz_m") -> Transform:
    """A pose field (``xyz_m`` + ``rpy_deg`` / ``quat_xyzw`` / ``matrix``); its translation is checked
    against ``xyz_check`` (``mount_xyz_m`` on a link, ``world_xyz_m`` for the base in the world)."""
    return f.pose(key, xyz_check=xyz_check, angle_check="angle_deg", quat_check="quat_xyzw", matrix=True)


def _arm_from_fields(path: Path, data: dict[str, Any]) -> ArmDescription:
    f = ff.Fields(path, data)
    f.check_keys(_TOP)
    f.choice("format", (FORMAT,))
    ff.check_version(path, data, FORMAT_VERSION)
    name = f.text("name")
    convention = cast(Convention, f.choice("convention", CONVENTIONS))
    angles = _Angles.of(ff.check_units(path, data, _UNITS, required=("length", "angle"))["angle"])
    dictionary = _dictionary(f)
    links = _links(f, angles)
    extra: dict[str, Transform] = {}
    if "T_world_base" in f:
        extra["T_world_base"] = Transform(_pose(f, "T_world_base", "world_xyz_m").matrix, "world", BASE_LINK)
    if "T_last_end" in f:
        extra["T_last_end"] = _pose(f, "T_last_end")
    chain = DHChain(name, tuple(links), convention, **extra)
    seen: dict[int, str] = {}
    mounts = _marker_mounts(f, chain.link_names, dictionary, seen) + _body_mounts(f, chain.link_names, dictionary, seen)
    offsets = np.zeros(chain.n_joints)
    if "joint_zero_offsets" in f:
        checks = [LIMIT_CHECKS["prismatic"] if k.joint_type == "prismatic" else angles.check for k in links]
        raw = f.nums("joint_zero_offsets", len(links), checks)
        offsets = np.array([v if k.joint_type == "prismatic" else angles.to_rad(v) for v, k in zip(raw, links)])
    allow = f.get("allow_unmarked") or []
    if not isinstance(allow, list):
        f.fail("allow_unmarked", f"must be a list of link names, got {allow!r}")
    for i, lk in enumerate(allow):
        _known_link(f, f"allow_unmarked[{i}]", lk, chain.link_names)
    try:
        return ArmDescription(chain, dictionary, tuple(mounts), offsets, tuple(str(x) for x in allow))
    except InputError as exc:  # anything the field checks above did not name
        raise FileFormatError(path, None, str(exc)) from None


def _dictionary(f: ff.Fields) -> str:
    try:
        return canonical_name(str(f.need("dictionary")))
    except InputError as exc:
        f.fail("dictionary", str(exc))


def _known_link(f: ff.Fields, key: str, link: Any, names: tuple[str, ...]) -> str:
    if link not in names:
        f.fail(key, f"unknown link {link!r} (links: {', '.join(names)})")
    return str(link)


def _links(f: ff.Fields, angles: _Angles) -> list[DHLink]:
    links: list[DHLink] = []
    for e in f.mapping_entries("links", "DH rows", _LINK, nonempty=True):
        lname = e.need("name")
        if not isinstance(lname, str) or not lname.strip() or lname == BASE_LINK:
            e.fail("name", f"must be a non-empty string other than '{BASE_LINK}', got {lname!r}")
        if lname in [k.name for k in links]:
            e.fail("name", f"duplicate link name '{lname}'")
        links.append(_link(e, lname, angles))
    return links


def _link(e: ff.Fields, name: str, angles: _Angles) -> DHLink:
    jtype = cast(JointType, e.choice("type", JOINT_TYPES, default="revolute"))
    a = e.num("a", DH_NUMBER_CHECKS["a"])
    alpha = angles.to_rad(e.num("alpha", angles.check))
    d = e.num("d", DH_NUMBER_CHECKS["d"])
    off = angles.to_rad(e.num("theta_offset", angles.check, default=0.0))
    if "limits" in e:
        prismatic = jtype == "prismatic"
        lim = e.nums("limits", 2, LIMIT_CHECKS[jtype] if prismatic else angles.check)
        lo, hi = (float(lim[0]), float(lim[1])) if prismatic else (angles.to_rad(lim[0]), angles.to_rad(lim[1]))
        if not lo < hi:
            e.fail("limits", f"min must be below max, got {e.data['limits']!r}")
    elif jtype == "prismatic":
        e.fail("limits", "missing: a prismatic joint needs [min, max] in metres")
    else:
        lo, hi = -math.pi, math.pi
    try:
        return DHLink(name, a, alpha, d, off, jtype, lo, hi)
    except ParameterError as exc:  # the range in radians, after a degrees file's conversion
        e.fail({"q_min": "limits[0]", "q_max": "limits[1]"}.get(exc.field, exc.field), exc.problem)


def _marker_mounts(f: ff.Fields, names: tuple[str, ...], dictionary: str, seen: dict[int, str]) -> list[Mount]:
    mounts: list[Mount] = []
    size = dictionary_size(dictionary)
    for e in f.mapping_entries("markers", "markers", _MARKER):
        mid = e.integer("id", 0, size - 1, f"an id of dictionary {dictionary}")
        if mid in seen:
            e.fail("id", f"duplicate marker id {mid} (also {seen[mid]})")
        seen[mid] = e.where
        lk = _known_link(e, "link", e.need("link"), names)
        length = e.num("length_m", "marker_length_m")
        T = _pose(e, "T_link_marker")
        mounts.append(MarkerMount(lk, mid, length, Transform(T.matrix, lk, f"marker_{mid}")))
    return mounts


def _body_mounts(f: ff.Fields, names: tuple[str, ...], dictionary: str, seen: dict[int, str]) -> list[Mount]:
    mounts: list[Mount] = []
    for e in f.mapping_entries("bodies", "body mounts", _BODY):
        if ("file" in e) == ("inline" in e):
            e.fail("file", "give exactly one of 'file' (a body file) or 'inline' (its fields)")
        if "file" in e:
            name = e.data["file"]
            if not isinstance(name, str):
                e.fail("file", f"must be a file name, got {name!r}")
            try:
                body = load_body(Path(name) if Path(name).is_absolute() else Path(e.path).parent / name)
            except InputError as exc:
                e.fail("file", str(exc))
        else:
            inline = e.sub("inline", "a mapping of body fields")
            try:
                body = body_from_fields(Path(e.path), {"format_version": 1, "dictionary": dictionary, **inline.data},
                                        inline.where)
            except InputError as exc:
                inline.fail(None, str(exc))
        if body.dictionary != dictionary:
            e.fail(None, f"body '{body.name}' uses dictionary {body.dictionary}, the arm {dictionary}")
        for mid in body.markers:
            if mid in seen:
                e.fail(None, f"body '{body.name}' marker id {mid} is also {seen[mid]}")
            seen[mid] = f"{e.where} (body '{body.name}')"
        lk = _known_link(e, "link", e.need("link"), names)
        T = _pose(e, "T_link_body")
        mounts.append(BodyMount(lk, body, Transform(T.matrix, lk, body.name)))
    return mounts


# ----- writing -------------------------------------------------------------------------------------
_HEADER = ("robosight arm: DH chain (a, d metres; alpha, theta_offset, limits radians) and marker mounts\n"
           "(T_link_marker: xyz_m metres, rpy_deg intrinsic Z-Y-X degrees; marker frame x right, y up, z out).")


def arm_to_fields(arm: ArmDescription) -> dict[str, Any]:
    """The arm file's content as a plain mapping (angles in radians); :func:`save_arm` writes it."""
    chain = arm.chain
    data: dict[str, Any] = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "name": chain.name,
        "convention": chain.convention,
        "units": {"length": "m", "angle": "rad"},
        "dictionary": arm.dictionary,
        "links": [
            {"name": k.name, "a": ff.tidy(k.a), "alpha": ff.tidy(k.alpha), "d": ff.tidy(k.d),
             "theta_offset": ff.tidy(k.theta_offset), "type": k.joint_type,
             "limits": [ff.tidy(k.q_min), ff.tidy(k.q_max)]}
            for k in chain.links
        ],
    }
    markers, bodies = [], []
    for m in arm.mounts:
        if isinstance(m, MarkerMount):
            markers.append({"id": m.marker_id, "link": m.link, "length_m": ff.tidy(m.marker_length_m),
                            "T_link_marker": ff.pose_fields(m.T_link_marker)})
        else:
            inline = {
                "name": m.body.name,
                "markers": [{"id": int(mid), "length_m": ff.tidy(L), **ff.pose_fields(T)} for mid, (T, L) in m.body.markers.items()],
            }
            bodies.append({"inline": inline, "link": m.link, "T_link_body": ff.pose_fields(m.T_link_body)})
    data["markers"] = markers
    if bodies:
        data["bodies"] = bodies
    if np.any(arm.joint_zero_offsets != 0):
        data["joint_zero_offsets"] = [ff.tidy(v) for v in arm.joint_zero_offsets]
    if arm.allow_unmarked:
        data["allow_unmarked"] = list(arm.allow_unmarked)
    if not np.array_equal(chain.T_world_base.matrix, np.eye(4)):
        data["T_world_base"] = ff.pose_fields(chain.T_world_base)
    if not np.array_equal(chain.T_last_end.matrix, np.eye(4)):
        data["T_last_end"] = ff.pose_fields(chain.T_last_end)
    return data


def save_arm(arm: ArmDescription, path: str | Path, header: str = "", overwrite: bool = False) -> Path:
    """Write ``arm`` as an arm file (angles in radians, inline bodies; atomically, an existing file only
    with ``overwrite``); return the path.

    Raises :class:`InputError` when ``arm`` is not an :class:`ArmDescription`, the directory does not
    exist or the write fails.
    """
    if not isinstance(arm, ArmDescription):
        raise InputError(f"save_arm needs an ArmDescription, got {type(arm).__name__}")
    text = ff.dump_yaml(arm_to_fields(arm), "\n".join(h for h in (header, _HEADER) if h), width=120)
    return ff.write_text_atomic(path, text, "arm file", overwrite)
