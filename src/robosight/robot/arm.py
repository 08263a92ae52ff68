"""An arm as data: a :class:`~robosight.robot.dh.DHChain` plus where its markers are mounted, and its
YAML file format (:func:`load_arm` / :func:`save_arm`).

Frames: link frames are the DH frames of the chain (``"base"`` = frame 0, then each link's name). A
marker mount gives ``T_link_marker``: the marker's frame (robosight's marker convention: origin at the
centre, x right and y up as printed, z out of the face; corners TL, TR, BR, BL) in its link's frame.
A body mount gives ``T_link_body`` for a whole :class:`~robosight.markers.MarkerBody`.

Joint values: the ``q`` every estimator and :meth:`ArmDescription.fk` speak is the robot's own joint
reading. ``joint_zero_offsets`` (n,) is a calibrated correction added before the DH table:
``theta_i = q_i + joint_zero_offsets_i + theta_offset_i`` (prismatic: ``d_i = q_i + offset_i + d``).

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

import dataclasses
import math
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Union

import numpy as np
import yaml
from numpy.typing import ArrayLike, NDArray

from robosight.checks import check_number
from robosight.errors import FileFormatError, InputError, ParameterError, require_int
from robosight.files import atomic_write
from robosight.geometry import Transform
from robosight.markers.body import MarkerBody, body_from_fields, load_body
from robosight.markers.dictionary import canonical_name, dictionary_size
from robosight.markers.pose import marker_object_points
from robosight.robot.dh import (
    BASE_LINK,
    CONVENTIONS,
    DH_NUMBER_CHECKS,
    JOINT_TYPES,
    LIMIT_CHECKS,
    DHChain,
    DHLink,
)
from robosight.yamlio import load_yaml_mapping, read_text_file

FORMAT = "robosight.arm"
FORMAT_VERSION = 1


@dataclass(frozen=True)
class MarkerMount:
    """One square marker ``marker_id`` (side ``marker_length_m``) fixed on link ``link`` at ``T_link_marker``.

    Raises :class:`InputError` on a negative id or a ``T_link_marker`` that is not a Transform, and
    :class:`~robosight.errors.ParameterError` on a length outside ``marker_length_m``'s range
    (:data:`robosight.checks.NUMBERS`)."""

    link: str
    marker_id: int
    marker_length_m: float
    T_link_marker: Transform

    def __post_init__(self) -> None:
        object.__setattr__(self, "marker_id", require_int("marker_id", self.marker_id, 0))
        try:
            L = check_number("marker_length_m", self.marker_length_m)
        except ParameterError as exc:
            raise ParameterError("marker_length_m", f"{exc.problem} (marker {self.marker_id})") from None
        object.__setattr__(self, "marker_length_m", float(L))
        if not isinstance(self.T_link_marker, Transform):
            raise InputError(f"marker {self.marker_id}: T_link_marker must be a Transform")


@dataclass(frozen=True)
class BodyMount:
    """A rigid :class:`~robosight.markers.MarkerBody` fixed on link ``link`` at ``T_link_body``."""

    link: str
    body: MarkerBody
    T_link_body: Transform

    def __post_init__(self) -> None:
        if not isinstance(self.body, MarkerBody):
            raise InputError("BodyMount.body must be a MarkerBody")
        if not isinstance(self.T_link_body, Transform):
            raise InputError(f"body {self.body.name}: T_link_body must be a Transform")


Mount = Union[MarkerMount, BodyMount]


@dataclass(frozen=True, eq=False)
class ArmDescription:
    """A DH chain and its marker mounts (see the module docstring for frames and ``joint_zero_offsets``).

    Raises :class:`InputError` on a mount on a link the chain does not have, a marker id used twice or
    outside ``dictionary``, a body of another dictionary, or ``joint_zero_offsets`` of the wrong shape or
    outside its joint's range (``angle_rad``, prismatic ``dh_d_m`` of :data:`robosight.checks.NUMBERS`).
    Links without markers are allowed here; :func:`load_arm` checks them (``allow_unmarked``).
    """

    chain: DHChain
    dictionary: str
    mounts: tuple[Mount, ...] = ()
    joint_zero_offsets: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    allow_unmarked: tuple[str, ...] = ()
    # Flat marker table, sorted by id: ids (M,), link index (M,), lengths (M,), T_link_marker (M, 4, 4),
    # corners in the link frame (M, 4, 3).
    _ids: NDArray[np.int64] = field(init=False, repr=False)
    _link_idx: NDArray[np.intp] = field(init=False, repr=False)
    _lengths: NDArray[np.float64] = field(init=False, repr=False)
    _T_link_marker: NDArray[np.float64] = field(init=False, repr=False)
    _corners: NDArray[np.float64] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.chain, DHChain):
            raise InputError("ArmDescription.chain must be a DHChain")
        canonical = canonical_name(str(self.dictionary))
        size = dictionary_size(canonical)
        object.__setattr__(self, "dictionary", canonical)
        mounts = tuple(self.mounts)
        names = self.chain.link_names
        rows: dict[int, tuple[int, float, NDArray[np.float64]]] = {}
        for k, m in enumerate(mounts):
            if not isinstance(m, (MarkerMount, BodyMount)):
                raise InputError(f"mounts[{k}] must be a MarkerMount or BodyMount, got {type(m).__name__}")
            if m.link not in names:
                raise InputError(f"mounts[{k}]: link '{m.link}' is not in chain '{self.chain.name}' ({', '.join(names)})")
            li = names.index(m.link)
            if isinstance(m, MarkerMount):
                items = [(m.marker_id, m.marker_length_m, m.T_link_marker.matrix)]
            else:
                if m.body.dictionary != canonical:
                    raise InputError(f"mounts[{k}]: body '{m.body.name}' uses dictionary {m.body.dictionary}, the arm {canonical}")
                items = [(mid, L, m.T_link_body.matrix @ T.matrix) for mid, (T, L) in m.body.markers.items()]
            for mid, L, T in items:
                if not 0 <= mid < size:
                    raise InputError(f"mounts[{k}]: marker id {mid} is not in dictionary {canonical} (0..{size - 1})")
                if mid in rows:
                    raise InputError(f"mounts[{k}]: marker id {mid} is mounted twice")
                rows[mid] = (li, L, np.array(T, dtype=np.float64))
        object.__setattr__(self, "mounts", mounts)
        n = self.chain.n_joints
        off = np.asarray(self.joint_zero_offsets, dtype=np.float64).reshape(-1)
        if off.size == 0:
            off = np.zeros(n)
        if off.shape != (n,):
            raise InputError(f"joint_zero_offsets must be {n} finite numbers, got shape {off.shape}")
        for i, (v, link) in enumerate(zip(off, self.chain.links)):
            try:
                check_number(LIMIT_CHECKS[link.joint_type], v)
            except ParameterError as exc:
                raise ParameterError(f"joint_zero_offsets[{i}]", exc.problem) from None
        off = off.copy()
        off.setflags(write=False)
        object.__setattr__(self, "joint_zero_offsets", off)
        unmarked = tuple(str(x) for x in self.allow_unmarked)
        for x in unmarked:
            if x not in names:
                raise InputError(f"allow_unmarked: link '{x}' is not in chain '{self.chain.name}'")
        object.__setattr__(self, "allow_unmarked", unmarked)
        ids = np.array(sorted(rows), dtype=np.int64)
        link_idx = np.array([rows[i][0] for i in ids], dtype=np.intp)
        lengths = np.array([rows[i][1] for i in ids], dtype=np.float64)
        Ts = np.array([rows[i][2] for i in ids], dtype=np.float64).reshape(-1, 4, 4)
        corners = np.array(
            [Ts[k, :3, :3] @ marker_object_points(lengths[k]).T + Ts[k, :3, 3:4] for k in range(len(ids))]
        ).reshape(-1, 3, 4).transpose(0, 2, 1)
        for key, arr in (("_ids", ids), ("_link_idx", link_idx), ("_lengths", lengths),
                         ("_T_link_marker", Ts), ("_corners", np.ascontiguousarray(corners))):
            arr.setflags(write=False)
            object.__setattr__(self, key, arr)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ArmDescription):
            return NotImplemented
        return (
            self.chain == other.chain
            and self.dictionary == other.dictionary
            and self.mounts == other.mounts
            and np.array_equal(self.joint_zero_offsets, other.joint_zero_offsets)
            and self.allow_unmarked == other.allow_unmarked
        )

    __hash__ = object.__hash__

    # ----- queries -------------------------------------------------------------------------------
    @property
    def name(self) -> str:
        return self.chain.name

    @property
    def n_joints(self) -> int:
        return self.chain.n_joints

    @property
    def link_names(self) -> tuple[str, ...]:
        return self.chain.link_names

    @property
    def marker_ids(self) -> NDArray[np.int64]:
        """Every marker id on the arm (plain mounts and bodies), sorted, (M,)."""
        return self._ids

    @property
    def marker_link_indices(self) -> NDArray[np.intp]:
        """Link frame index (0 = base) of each marker in :attr:`marker_ids`, (M,)."""
        return self._link_idx

    @property
    def marker_corners_link(self) -> NDArray[np.float64]:
        """Corners of each marker in :attr:`marker_ids` in its link frame, (M, 4, 3) metres, TL TR BR BL."""
        return self._corners

    def _row(self, marker_id: int) -> int:
        k = int(np.searchsorted(self._ids, int(marker_id)))
        if k >= len(self._ids) or self._ids[k] != int(marker_id):
            raise InputError(f"marker {marker_id} is not mounted on arm '{self.name}'")
        return k

    def has_marker(self, marker_id: int) -> bool:
        k = int(np.searchsorted(self._ids, int(marker_id)))
        return k < len(self._ids) and self._ids[k] == int(marker_id)

    def markers_on(self, link: str) -> tuple[int, ...]:
        """Ids of the markers (plain and on bodies) fixed to link ``link``, sorted."""
        li = self.chain.link_index(link)
        return tuple(int(i) for i in self._ids[self._link_idx == li])

    def link_of(self, marker_id: int) -> str:
        """Name of the link marker ``marker_id`` is fixed to; :class:`InputError` if not on the arm."""
        return self.link_names[self._link_idx[self._row(marker_id)]]

    def marker_length_m(self, marker_id: int) -> float:
        return float(self._lengths[self._row(marker_id)])

    def T_link_marker(self, marker_id: int) -> Transform:
        """Pose of marker ``marker_id`` in its link frame (``T_{link}_marker_{id}``)."""
        k = self._row(marker_id)
        return Transform(self._T_link_marker[k], self.link_names[self._link_idx[k]], f"marker_{marker_id}")

    def marker_corners_in_link(self, marker_id: int) -> NDArray[np.float64]:
        """Corners (4, 3) of marker ``marker_id`` in its link frame, metres, TL, TR, BR, BL."""
        return self._corners[self._row(marker_id)].copy()

    def unmarked_links(self) -> tuple[str, ...]:
        """Moving links (1..n) that carry no marker and are not listed in ``allow_unmarked``."""
        have = set(self._link_idx.tolist())
        return tuple(
            name for i, name in enumerate(self.link_names) if i > 0 and i not in have and name not in self.allow_unmarked
        )

    # ----- kinematics with the zero offsets ------------------------------------------------------
    def fk(self, q: ArrayLike) -> NDArray[np.float64]:
        """``T_base_link_i`` (..., n + 1, 4, 4) at joint readings ``q`` (..., n) (zero offsets added)."""
        return self.chain.fk(np.asarray(q, dtype=np.float64) + self.joint_zero_offsets)

    def fk_end(self, q: ArrayLike) -> NDArray[np.float64]:
        """``T_base_end`` (..., 4, 4) at joint readings ``q`` (..., n)."""
        return self.chain.fk_end(np.asarray(q, dtype=np.float64) + self.joint_zero_offsets)

    def marker_corners_in_base(self, q: ArrayLike, ids: ArrayLike | None = None) -> NDArray[np.float64]:
        """Corners (..., M, 4, 3) in the base frame of markers ``ids`` (default all, sorted) at ``q`` (..., n)."""
        rows = slice(None) if ids is None else np.array([self._row(int(i)) for i in np.ravel(ids)], dtype=np.intp)
        T = self.fk(q)[..., self._link_idx[rows], :, :]
        c = self._corners[rows]
        return np.einsum("...mij,mkj->...mki", T[..., :3, :3], c) + T[..., None, :3, 3]

    def replace(self, **changes: Any) -> ArmDescription:
        """A copy with some fields changed (``mounts``, ``joint_zero_offsets``, ``chain`` ...)."""
        return dataclasses.replace(self, **changes)


# ===================================================================================================
# YAML
# ===================================================================================================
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


def _arm_from_fields(path: Path, data: dict[str, Any]) -> ArmDescription:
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


class _FlowListDumper(yaml.SafeDumper):
    """Lists of numbers inline, everything else in block style."""


_FlowListDumper.add_representer(
    list,
    lambda dumper, data: dumper.represent_sequence(
        "tag:yaml.org,2002:seq", data, flow_style=all(isinstance(v, (int, float)) for v in data)
    ),
)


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
        + yaml.dump(arm_to_fields(arm), Dumper=_FlowListDumper, sort_keys=False, default_flow_style=None, width=120)
    )
    try:
        atomic_write(p, text, overwrite)  # an existing file is refused unless overwrite
    except OSError as exc:
        raise InputError(f"cannot write arm file {p}: {exc.strerror or exc}") from None
    return p
