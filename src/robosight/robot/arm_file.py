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
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray

from robosight.checks import check_number
from robosight.errors import FileFormatError, InputError, ParameterError
from robosight.files import atomic_write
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
    DHChain,
    DHLink,
)
from robosight.yamlio import FlowListDumper, load_yaml_mapping, read_text_file

FORMAT = "robosight.arm"
FORMAT_VERSION = 1

_TOP = ("format", "format_version", "name", "convention", "units", "dictionary", "links", "markers", "bodies",
        "joint_zero_offsets", "allow_unmarked", "T_world_base", "T_last_end", "description")
_LINK = ("name", "a", "alpha", "d", "theta_offset", "type", "limits")
_MARKER = ("id", "link", "length_m", "T_link_marker")
_BODY = ("file", "inline", "link", "T_link_body")
_POSE = ("xyz_m", "rpy_deg", "quat_xyzw", "matrix")


def load_arm(path: str | Path, require_markers: bool = True) -> ArmDescription:
    """Read an arm file (format in the module docstring).

    With ``require_markers`` (default) every moving link must carry a marker or a body unless it is
    listed under ``allow_unmarked``. Raises :class:`InputError` if the file is missing or unreadable and
    :class:`~robosight.errors.FileFormatError` naming the field (``markers[2].link``, ``links[1].alpha``)
    for invalid YAML, a missing / unknown / mistyped field, a wrong ``format``, a newer
    ``format_version``, unknown units, a link or marker referenced that does not exist, duplicate ids,
    ids outside the dictionary, or an unmarked link.
    """
    p, text = read_text_file(path, "arm file")
    data = load_yaml_mapping(p, text, "arm")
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


def _need(path: Path, data: dict[str, Any], key: str, where: str) -> Any:
    if key not in data:
        raise FileFormatError(path, f"{where}{key}", "missing")
    return data[key]


def _check_keys(path: Path, data: dict[str, Any], allowed: tuple[str, ...], where: str) -> None:
    for key in data:
        if key not in allowed:
            raise FileFormatError(path, f"{where}{key}", f"unknown field (expected: {', '.join(allowed)})")


def _mapping_entries(
    path: Path, key: str, entries: Any, what: str, allowed: tuple[str, ...]
) -> Iterator[tuple[str, dict[str, Any]]]:
    """The items of the list field ``key`` (a list of ``what``) as (their field name, the mapping), each
    checked to be a mapping with only ``allowed`` keys."""
    if not isinstance(entries, list):
        raise FileFormatError(path, key, f"must be a list of {what}, got {entries!r}")
    for i, e in enumerate(entries):
        w = f"{key}[{i}]"
        if not isinstance(e, dict):
            raise FileFormatError(path, w, f"must be a mapping with {', '.join(allowed)}, got {e!r}")
        _check_keys(path, e, allowed, f"{w}.")
        yield w, e


def _num(path: Path, where: str, value: Any, check: str) -> float:
    """``value`` of field ``where`` if it passes ``robosight.checks.NUMBERS[check]``, else a
    :class:`FileFormatError` naming the file and the field."""
    try:
        return float(check_number(check, value))
    except ParameterError as exc:
        raise FileFormatError(path, where, exc.problem) from None


def _nums(path: Path, where: str, value: Any, n: int, check: str) -> NDArray[np.float64]:
    """A list field of ``n`` numbers, each checked as :func:`_num` (``where[k]`` names a bad one)."""
    if not isinstance(value, list) or len(value) != n:
        raise FileFormatError(path, where, f"must be a list of {n} numbers, got {value!r}")
    return np.array([_num(path, f"{where}[{k}]", v, check) for k, v in enumerate(value)])


def _pose(path: Path, where: str, value: Any, xyz_check: str = "mount_xyz_m") -> Transform:
    """A pose field (``xyz_m`` + ``rpy_deg`` / ``quat_xyzw`` / ``matrix``); its translation is checked
    against ``xyz_check`` (``mount_xyz_m`` on a link, ``world_xyz_m`` for the base in the world)."""
    if not isinstance(value, dict):
        raise FileFormatError(path, where, f"must be a mapping with xyz_m and rpy_deg / quat_xyzw / matrix, got {value!r}")
    _check_keys(path, value, _POSE, f"{where}.")
    rot = [k for k in ("rpy_deg", "quat_xyzw", "matrix") if k in value]
    if len(rot) > 1:
        raise FileFormatError(path, f"{where}.{rot[1]}", f"given together with {rot[0]}; keep only one")
    try:
        if rot == ["matrix"]:
            m = value["matrix"]
            if not isinstance(m, list) or len(m) != 4:
                raise FileFormatError(path, f"{where}.matrix", "must be 4 rows of 4 numbers")
            mat = np.array([_nums(path, f"{where}.matrix[{r}]", row, 4, "transform_entry") for r, row in enumerate(m)])
            for r in range(3):
                _num(path, f"{where}.matrix[{r}][3]", mat[r, 3], xyz_check)
            if "xyz_m" in value and np.abs(_nums(path, f"{where}.xyz_m", value["xyz_m"], 3, xyz_check) - mat[:3, 3]).max() > 1e-12:
                raise FileFormatError(path, f"{where}.xyz_m", "disagrees with the matrix's translation; give one")
            return Transform(mat)
        xyz = _nums(path, f"{where}.xyz_m", _need(path, value, "xyz_m", f"{where}."), 3, xyz_check)
        if not rot:
            raise FileFormatError(path, f"{where}.rpy_deg", "missing: give rpy_deg, quat_xyzw or matrix")
        if rot == ["rpy_deg"]:
            r, p_, y = np.radians(_nums(path, f"{where}.rpy_deg", value["rpy_deg"], 3, "angle_deg"))
            return Transform.from_rpy(r, p_, y, xyz)
        q = _nums(path, f"{where}.quat_xyzw", value["quat_xyzw"], 4, "quat_xyzw")
        return Transform.from_quaternion(q, xyz)
    except InputError as exc:
        raise FileFormatError(path, f"{where}.{rot[0] if rot else 'xyz_m'}", str(exc)) from None


def _arm_from_fields(path: Path, data: dict[str, Any]) -> ArmDescription:  # noqa: C901
    _check_keys(path, data, _TOP, "")
    fmt = _need(path, data, "format", "")
    if fmt != FORMAT:
        raise FileFormatError(path, "format", f"must be '{FORMAT}', got {fmt!r}")
    version = _need(path, data, "format_version", "")
    if isinstance(version, bool) or not isinstance(version, int) or version < 1:
        raise FileFormatError(path, "format_version", f"must be a positive integer, got {version!r}")
    if version > FORMAT_VERSION:
        raise FileFormatError(path, "format_version", f"version {version} is newer than this robosight reads ({FORMAT_VERSION}); upgrade robosight")
    name = _need(path, data, "name", "")
    if not isinstance(name, str) or not name.strip():
        raise FileFormatError(path, "name", f"must be a non-empty string, got {name!r}")
    convention = _need(path, data, "convention", "")
    if convention not in CONVENTIONS:
        raise FileFormatError(path, "convention", f"must be 'standard' or 'modified', got {convention!r}")
    units = _need(path, data, "units", "")
    if not isinstance(units, dict):
        raise FileFormatError(path, "units", f"must be a mapping like {{length: m, angle: rad}}, got {units!r}")
    _check_keys(path, units, ("length", "angle"), "units.")
    if _need(path, units, "length", "units.") != "m":
        raise FileFormatError(path, "units.length", f"must be 'm', got {units['length']!r}")
    angle_unit = _need(path, units, "angle", "units.")
    if angle_unit not in ("rad", "deg"):
        raise FileFormatError(path, "units.angle", f"must be 'rad' or 'deg', got {angle_unit!r}")
    ang = math.radians if angle_unit == "deg" else float
    angle_check = "angle_deg" if angle_unit == "deg" else "angle_rad"  # checked in the unit the file uses
    dictionary = _need(path, data, "dictionary", "")
    try:
        dictionary = canonical_name(str(dictionary))
        size = dictionary_size(dictionary)
    except InputError as exc:
        raise FileFormatError(path, "dictionary", str(exc)) from None

    entries = _need(path, data, "links", "")
    if not isinstance(entries, list) or not entries:
        raise FileFormatError(path, "links", f"must be a non-empty list of DH rows, got {entries!r}")
    links: list[DHLink] = []
    for w, e in _mapping_entries(path, "links", entries, "DH rows", _LINK):
        lname = _need(path, e, "name", f"{w}.")
        if not isinstance(lname, str) or not lname.strip() or lname == BASE_LINK:
            raise FileFormatError(path, f"{w}.name", f"must be a non-empty string other than '{BASE_LINK}', got {lname!r}")
        if lname in [k.name for k in links]:
            raise FileFormatError(path, f"{w}.name", f"duplicate link name '{lname}'")
        jtype = e.get("type", "revolute")
        if jtype not in JOINT_TYPES:
            raise FileFormatError(path, f"{w}.type", f"must be 'revolute' or 'prismatic', got {jtype!r}")
        a = _num(path, f"{w}.a", _need(path, e, "a", f"{w}."), DH_NUMBER_CHECKS["a"])
        alpha = ang(_num(path, f"{w}.alpha", _need(path, e, "alpha", f"{w}."), angle_check))
        d = _num(path, f"{w}.d", _need(path, e, "d", f"{w}."), DH_NUMBER_CHECKS["d"])
        off = ang(_num(path, f"{w}.theta_offset", e.get("theta_offset", 0.0), angle_check))
        qconv = float if jtype == "prismatic" else ang
        if "limits" in e:
            lim = _nums(path, f"{w}.limits", e["limits"], 2, LIMIT_CHECKS[jtype] if jtype == "prismatic" else angle_check)
            lo, hi = qconv(lim[0]), qconv(lim[1])
            if not lo < hi:
                raise FileFormatError(path, f"{w}.limits", f"min must be below max, got {e['limits']!r}")
        elif jtype == "prismatic":
            raise FileFormatError(path, f"{w}.limits", "missing: a prismatic joint needs [min, max] in metres")
        else:
            lo, hi = -math.pi, math.pi
        try:
            links.append(DHLink(lname, a, alpha, d, off, jtype, lo, hi))
        except ParameterError as exc:  # the range in radians, after a degrees file's conversion
            key = {"q_min": "limits[0]", "q_max": "limits[1]"}.get(exc.field, exc.field)
            raise FileFormatError(path, f"{w}.{key}", exc.problem) from None
    extra: dict[str, Transform] = {}
    for key, frames, xyz_check in (("T_world_base", ("world", BASE_LINK), "world_xyz_m"),
                                   ("T_last_end", (None, None), "mount_xyz_m")):
        if key in data:
            T = _pose(path, key, data[key], xyz_check)
            extra[key] = Transform(T.matrix, frames[0], frames[1])
    chain = DHChain(name, tuple(links), convention, **extra)
    names = chain.link_names

    mounts: list[Mount] = []
    seen: dict[int, str] = {}

    def link_field(e: dict[str, Any], w: str) -> str:
        lk = _need(path, e, "link", f"{w}.")
        if lk not in names:
            raise FileFormatError(path, f"{w}.link", f"unknown link {lk!r} (links: {', '.join(names)})")
        return str(lk)

    markers = data.get("markers")
    for w, e in _mapping_entries(path, "markers", [] if markers is None else markers, "markers", _MARKER):
        mid = _need(path, e, "id", f"{w}.")
        if isinstance(mid, bool) or not isinstance(mid, int) or not 0 <= mid < size:
            raise FileFormatError(path, f"{w}.id", f"must be an id of dictionary {dictionary} (0..{size - 1}), got {mid!r}")
        if mid in seen:
            raise FileFormatError(path, f"{w}.id", f"duplicate marker id {mid} (also {seen[mid]})")
        seen[mid] = w
        lk = link_field(e, w)
        length = _num(path, f"{w}.length_m", _need(path, e, "length_m", f"{w}."), "marker_length_m")
        T = _pose(path, f"{w}.T_link_marker", _need(path, e, "T_link_marker", f"{w}."))
        mounts.append(MarkerMount(lk, mid, length, Transform(T.matrix, lk, f"marker_{mid}")))

    for w, e in _mapping_entries(path, "bodies", data.get("bodies", []) or [], "body mounts", _BODY):
        if ("file" in e) == ("inline" in e):
            raise FileFormatError(path, f"{w}.file", "give exactly one of 'file' (a body file) or 'inline' (its fields)")
        if "file" in e:
            f = e["file"]
            if not isinstance(f, str):
                raise FileFormatError(path, f"{w}.file", f"must be a file name, got {f!r}")
            fp = Path(f) if Path(f).is_absolute() else path.parent / f
            try:
                body = load_body(fp)
            except InputError as exc:
                raise FileFormatError(path, f"{w}.file", str(exc)) from None
        else:
            fields = e["inline"]
            if not isinstance(fields, dict):
                raise FileFormatError(path, f"{w}.inline", f"must be a mapping of body fields, got {fields!r}")
            fields = {"format_version": 1, "dictionary": dictionary, **fields}
            try:
                body = body_from_fields(path, fields)
            except FileFormatError as exc:
                raise FileFormatError(path, f"{w}.inline.{exc.field}" if exc.field else f"{w}.inline", exc.problem) from None
            except InputError as exc:
                raise FileFormatError(path, f"{w}.inline", str(exc)) from None
        if body.dictionary != dictionary:
            raise FileFormatError(path, f"{w}", f"body '{body.name}' uses dictionary {body.dictionary}, the arm {dictionary}")
        for mid in body.markers:
            if mid in seen:
                raise FileFormatError(path, f"{w}", f"body '{body.name}' marker id {mid} is also {seen[mid]}")
            seen[mid] = f"{w} (body '{body.name}')"
        lk = link_field(e, w)
        T = _pose(path, f"{w}.T_link_body", _need(path, e, "T_link_body", f"{w}."))
        mounts.append(BodyMount(lk, body, Transform(T.matrix, lk, body.name)))

    n = chain.n_joints
    offsets = np.zeros(n)
    if "joint_zero_offsets" in data:
        raw = data["joint_zero_offsets"]
        if not isinstance(raw, list) or len(raw) != n:
            raise FileFormatError(path, "joint_zero_offsets", f"must be a list of {n} numbers, got {raw!r}")
        offsets = np.array([
            _num(path, f"joint_zero_offsets[{k}]", v, LIMIT_CHECKS["prismatic"]) if links[k].joint_type == "prismatic"
            else ang(_num(path, f"joint_zero_offsets[{k}]", v, angle_check))
            for k, v in enumerate(raw)
        ])
    allow = data.get("allow_unmarked", []) or []
    if not isinstance(allow, list):
        raise FileFormatError(path, "allow_unmarked", f"must be a list of link names, got {allow!r}")
    for i, lk in enumerate(allow):
        if lk not in names:
            raise FileFormatError(path, f"allow_unmarked[{i}]", f"unknown link {lk!r} (links: {', '.join(names)})")
    try:
        return ArmDescription(chain, dictionary, tuple(mounts), offsets, tuple(str(x) for x in allow))
    except InputError as exc:  # anything the field checks above did not name
        raise FileFormatError(path, None, str(exc)) from None


# ----- writing -------------------------------------------------------------------------------------
def _tidy(v: float) -> float:
    v = float(v) + 0.0
    r = round(v, 12) + 0.0
    return r if abs(r - v) <= 1e-15 * max(1.0, abs(v)) else v


def _pose_fields(T: Transform) -> dict[str, Any]:
    out: dict[str, Any] = {"xyz_m": [_tidy(v) for v in T.translation]}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # gimbal lock: SciPy's angles still reproduce the matrix
        rpy = [_tidy(round(math.degrees(a), 12)) for a in T.as_rpy()]
    if np.abs(Transform.from_rpy(*np.radians(rpy)).rotation - T.rotation).max() <= 1e-13:
        out["rpy_deg"] = rpy
    else:
        out["quat_xyzw"] = [float(v) for v in T.as_quaternion()]
    return out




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
            {"name": k.name, "a": _tidy(k.a), "alpha": _tidy(k.alpha), "d": _tidy(k.d),
             "theta_offset": _tidy(k.theta_offset), "type": k.joint_type, "limits": [_tidy(k.q_min), _tidy(k.q_max)]}
            for k in chain.links
        ],
    }
    markers, bodies = [], []
    for m in arm.mounts:
        if isinstance(m, MarkerMount):
            markers.append({"id": m.marker_id, "link": m.link, "length_m": _tidy(m.marker_length_m),
                            "T_link_marker": _pose_fields(m.T_link_marker)})
        else:
            inline = {
                "name": m.body.name,
                "markers": [{"id": int(mid), "length_m": _tidy(L), **_pose_fields(T)} for mid, (T, L) in m.body.markers.items()],
            }
            bodies.append({"inline": inline, "link": m.link, "T_link_body": _pose_fields(m.T_link_body)})
    data["markers"] = markers
    if bodies:
        data["bodies"] = bodies
    if np.any(arm.joint_zero_offsets != 0):
        data["joint_zero_offsets"] = [_tidy(v) for v in arm.joint_zero_offsets]
    if arm.allow_unmarked:
        data["allow_unmarked"] = list(arm.allow_unmarked)
    if not np.array_equal(chain.T_world_base.matrix, np.eye(4)):
        data["T_world_base"] = _pose_fields(chain.T_world_base)
    if not np.array_equal(chain.T_last_end.matrix, np.eye(4)):
        data["T_last_end"] = _pose_fields(chain.T_last_end)
    return data


def save_arm(arm: ArmDescription, path: str | Path, header: str = "", overwrite: bool = False) -> Path:
    """Write ``arm`` as an arm file (angles in radians, inline bodies); return the path.

    Raises :class:`InputError` when ``arm`` is not an :class:`ArmDescription`, the directory does not
    exist or the write fails.
    """
    if not isinstance(arm, ArmDescription):
        raise InputError(f"save_arm needs an ArmDescription, got {type(arm).__name__}")
    p = Path(path)
    if not p.parent.is_dir():
        raise InputError(f"cannot write arm file {p}: directory {p.parent} does not exist")
    head = "".join(f"# {line}\n" for line in header.splitlines())
    text = (
        head
        + "# robosight arm: DH chain (a, d metres; alpha, theta_offset, limits radians) and marker mounts\n"
        + "# (T_link_marker: xyz_m metres, rpy_deg intrinsic Z-Y-X degrees; marker frame x right, y up, z out).\n"
        + yaml.dump(arm_to_fields(arm), Dumper=FlowListDumper, sort_keys=False, default_flow_style=None, width=120)
    )
    try:
        atomic_write(p, text, overwrite)  # an existing file is refused unless overwrite
    except OSError as exc:
        raise InputError(f"cannot write arm file {p}: {exc.strerror or exc}") from None
    return p
