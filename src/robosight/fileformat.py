"""The one reader and writer behind every robosight file format (camera, arm, marker body, hand-eye result,
robot poses, class names).

Each format keeps its own layout; what they share lives here, once:

* **Text and YAML.** :func:`read_text_file` (UTF-8, BOM allowed; :class:`InputError` for a missing file) and
  :func:`load_yaml_mapping` (YAML 1.2 floats such as ``1e-05``, a mapping at the top level, else a
  :class:`FileFormatError` with the line and column).
* **Header.** :func:`check_version` (``format_version``: a positive whole number, not newer than the code)
  and :func:`check_units` (the ``units`` mapping: known fields only, each one of its allowed units).
* **Fields.** :class:`Fields` reads one mapping of a file: required and optional fields, numbers checked
  against :data:`robosight.checks.NUMBERS`, lists of numbers, lists of entries, poses. Every error is a
  :class:`FileFormatError` naming the file and the dotted field path (``markers[2].T_link_marker.xyz_m[0]``).
* **Writing.** :func:`tidy` (one rounding rule for numbers written), :func:`pose_fields` (a
  :class:`~robosight.geometry.Transform` as ``{xyz_m, rpy_deg}`` or ``{xyz_m, quat_xyzw}``), :func:`dump_yaml`
  (lists of numbers inline) and :func:`write_text_atomic` (through :func:`robosight.files.atomic_write`).

Poses are read and written as ``xyz_m`` (metres) with ``rpy_deg`` (intrinsic Z-Y-X degrees, as
:meth:`Transform.from_rpy`), ``quat_xyzw`` (x, y, z, w) or, where a format allows it, ``matrix`` (4x4).
"""

from __future__ import annotations

import math
import re
import reprlib
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, NoReturn, cast

import numpy as np
import yaml
from numpy.typing import NDArray

from robosight.checks import NUMBERS, NumberCheck, check_number
from robosight.errors import FileFormatError, InputError, ParameterError
from robosight.files import atomic_write, check_writable
from robosight.geometry import Transform

#: A number check: a name in :data:`robosight.checks.NUMBERS`, a :class:`NumberCheck`, or None (any finite number).
Check = str | NumberCheck | None

_ANY = NumberCheck()
_POSITIVE = NumberCheck(lo=0.0, lo_open=True)
_MISSING: Any = object()

#: The rotation fields of a pose, in the order a format lists them (``matrix`` only where allowed).
ROTATION_FIELDS = ("rpy_deg", "quat_xyzw", "matrix")

# Values quoted in messages are shortened: a field holding a 10 MB list must not become a 10 MB message.
_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxdict, _REPR.maxstring, _REPR.maxother = 3, 6, 4, 40, 40


def number_check(check: Check) -> NumberCheck:
    """The :class:`NumberCheck` a :data:`Check` stands for (a ``NUMBERS`` name, itself, or any finite number)."""
    if check is None:
        return _ANY
    if isinstance(check, NumberCheck):
        return check
    return NUMBERS[check]


def short_repr(value: Any) -> str:
    """``repr(value)`` shortened for an error message (long lists and strings end in ``...``)."""
    return _REPR.repr(value)


def one_of_text(allowed: Sequence[Any]) -> str:
    """``'a'``, ``'a' or 'b'``, ``one of 'a', 'b', 'c'``: the allowed values as a message says them."""
    quoted = [f"'{a}'" for a in allowed]
    if len(quoted) <= 2:
        return " or ".join(quoted)
    return "one of " + ", ".join(quoted)


# ===================================================================================================
# Text and YAML
# ===================================================================================================
class DuplicateKeyError(yaml.constructor.ConstructorError):
    """A mapping that gives one key twice (see :class:`Yaml12SafeLoader`)."""


class Yaml12SafeLoader(yaml.SafeLoader):
    """SafeLoader that also reads ``1e-05`` as a float and refuses a key given twice in one mapping.

    PyYAML implements YAML 1.1, where a float needs a dot; C++ writers (yaml-cpp in ROS, OpenCV) emit
    ``1e-05``, which plain ``safe_load`` would return as a string.

    A repeated key (two ``source:`` keys, a stage with ``model:`` twice) is a :class:`DuplicateKeyError`
    at the second one, ``found duplicate key 'model' (first on line 4)``: plain PyYAML keeps the last
    silently, and in a file of ours a repeated key is always an editing mistake. Keys are compared as
    YAML reads them (``1`` and ``0x1`` are one key). Keys brought in by a merge (``<<: *base``) may be
    given again: overriding them is what a merge is for.
    """

    def construct_mapping(self, node: yaml.Node, deep: bool = False) -> dict[Any, Any]:
        if isinstance(node, yaml.MappingNode):
            self._check_unique_keys(node)
        return super().construct_mapping(node, deep=deep)

    def _check_unique_keys(self, node: yaml.MappingNode) -> None:
        """:class:`DuplicateKeyError` at the second of two equal scalar keys written in ``node`` itself."""
        first: dict[Any, yaml.Node] = {}
        for key_node, _ in node.value:
            if not isinstance(key_node, yaml.ScalarNode) or key_node.tag == "tag:yaml.org,2002:merge":
                continue  # merges are flattened by SafeLoader; a non-scalar key is refused there
            key = self.construct_object(key_node)
            if key in first:  # an alias (*k) of an earlier key is the same node: still a second key
                raise DuplicateKeyError("while constructing a mapping", node.start_mark,
                                        f"found duplicate key {key!r} (first on line {first[key].start_mark.line + 1})",
                                        key_node.start_mark)
            first[key] = key_node


Yaml12SafeLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?[0-9]+(?:\.[0-9]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def yaml_error_detail(exc: yaml.YAMLError) -> str:
    """One line saying where PyYAML choked: ``line L, column C: problem``."""
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None)
    if mark is not None and problem:
        return f"line {mark.line + 1}, column {mark.column + 1}: {problem}"
    return " ".join(str(exc).split())


def load_yaml_mapping(
    path: str | Path, text: str, what: str, error: type[FileFormatError] = FileFormatError
) -> dict[str, Any]:
    """Parse ``text`` (the content of ``path``) as YAML whose top level must be a mapping of ``what``
    fields; raise ``error(path, None, problem)`` otherwise."""
    data = load_yaml(path, text, error)
    if not isinstance(data, dict):
        raise error(path, None, f"expected a mapping of {what} fields at the top level, got {type(data).__name__}")
    return data


def load_yaml(path: str | Path, text: str, error: type[FileFormatError] = FileFormatError) -> Any:
    """Parse ``text`` (the content of ``path``) as YAML of any shape; ``error(path, None, ...)`` if invalid
    (an OpenCV FileStorage file, such as an OpenCV camera file, is said to be one)."""
    if text.lstrip("\ufeff").startswith("%YAML:1.") or "!!opencv-matrix" in text:
        raise error(path, None, "this is an OpenCV FileStorage file (%YAML:1.0 or !!opencv-matrix, as OpenCV "
                                "camera files are), not the robosight YAML file expected here")
    try:
        return yaml.load(text, Loader=Yaml12SafeLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as exc:
        raise error(path, None, f"not valid YAML: {yaml_error_detail(exc)}") from None


def read_text_file(path: str | Path, what: str) -> tuple[Path, str]:
    """``(path, text)`` of a UTF-8 (optionally BOM-prefixed) text file; :class:`InputError` naming
    ``what`` ("body file", "robot pose file") when it is missing or unreadable."""
    p = Path(path)
    if p.is_dir():
        raise InputError(f"{what} {p} is a folder, not a file")
    if not p.is_file():
        raise InputError(f"{what} not found: {p}")
    try:
        return p, p.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise InputError(f"{what} {p} is not a text (YAML) file: it is not UTF-8") from None
    except OSError as exc:
        raise InputError(f"cannot read {what} {p}: {exc}") from None


# ===================================================================================================
# Header: version and units
# ===================================================================================================
def check_version(
    path: str | Path,
    data: Mapping[str, Any],
    newest: int,
    required: bool = True,
    *,
    keys: tuple[str, ...] = ("format_version",),
    where: str = "",
    error: type[FileFormatError] = FileFormatError,
) -> int | None:
    """The file's format version (the field ``keys[0]``; later names are accepted spellings): a positive
    whole number (bools and text refused) no newer than ``newest``. Missing: an error if ``required``,
    else None (a file written by another tool)."""
    f = Fields(path, data, where, error)
    key = f.pick(keys, required=False)
    if key is None:
        if required:
            f.fail(keys[0], f"missing (this code writes {newest})")
        return None
    value = data[key]
    if isinstance(value, float) and value.is_integer():  # JSON and OpenCV's FileStorage may write 1.0
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        f.fail(key, f"must be a positive integer, got {short_repr(value)}")
    if value > newest:
        f.fail(key, f"version {value} is newer than this robosight reads ({newest}); upgrade robosight")
    return value


def check_units(
    path: str | Path,
    data: Mapping[str, Any],
    expected: Mapping[str, str | tuple[str, ...]],
    required: tuple[str, ...] = (),
    *,
    where: str = "",
    error: type[FileFormatError] = FileFormatError,
) -> dict[str, str]:
    """The file's ``units`` checked against ``expected`` (unit field -> its unit, or the units allowed, the
    first being the default); returns every expected field's unit. ``units`` is optional unless
    ``required`` names fields, which must then be given; unknown fields are refused; a unit is compared
    without case or surrounding spaces."""
    f = Fields(path, data, where, error)
    allowed = {k: (v,) if isinstance(v, str) else tuple(v) for k, v in expected.items()}
    like = "{" + ", ".join(f"{k}: {v[0]}" for k, v in allowed.items()) + "}"
    if "units" not in data and not required:
        return {k: v[0] for k, v in allowed.items()}
    units = f.sub("units", f"a mapping like {like}")
    units.check_keys(tuple(allowed))
    out = {}
    for key, options in allowed.items():
        if key not in units.data:
            if key in required:
                units.fail(key, f"missing (expected {one_of_text(options)})")
            out[key] = options[0]
            continue
        value = units.data[key]
        if not isinstance(value, str) or value.strip().lower() not in [o.lower() for o in options]:
            units.fail(key, f"must be {one_of_text(options)}, got {short_repr(value)}")
        out[key] = next(o for o in options if o.lower() == value.strip().lower())
    return out


# ===================================================================================================
# Fields
# ===================================================================================================
class Fields:
    """The fields of one mapping read from a file (the whole file, or one entry of it).

    ``where`` is the mapping's own dotted path in the file (``""`` at the top, ``"markers[2]"`` for an
    entry); ``error`` the :class:`FileFormatError` subclass raised. Every reader names the field it read
    by its dotted path (``links[1].a``).
    """

    def __init__(
        self, path: str | Path, data: Mapping[str, Any], where: str = "",
        error: type[FileFormatError] = FileFormatError,
    ) -> None:
        self.path = path
        self.data = data
        self.where = where
        self.error = error

    def field(self, key: str | None) -> str | None:
        """The dotted path of ``key`` in the file (the mapping's own path for None)."""
        if key is None:
            return self.where or None
        return f"{self.where}.{key}" if self.where else key

    def fail(self, key: str | None, problem: str) -> NoReturn:
        """Raise the format's error for field ``key`` (None: this mapping itself)."""
        raise self.error(self.path, self.field(key), problem)

    def __contains__(self, key: object) -> bool:
        return key in self.data

    def need(self, key: str) -> Any:
        """The value of a required field; "missing" otherwise."""
        if key not in self.data:
            self.fail(key, "missing")
        return self.data[key]

    def get(self, key: str, default: Any = None) -> Any:
        """The value of an optional field, or ``default``."""
        return self.data.get(key, default)

    def _value(self, key: str, default: Any) -> Any:
        return self.need(key) if default is _MISSING else self.data.get(key, default)

    def check_keys(self, allowed: Sequence[str]) -> None:
        """Refuse a field not in ``allowed``, naming it and the allowed ones."""
        for key in self.data:
            if key not in allowed:
                self.fail(str(key), f"unknown field (expected: {', '.join(allowed)})")

    def pick(self, keys: Sequence[str], required: bool = True) -> str | None:
        """Which one of the alternative fields ``keys`` is given; two are an error, none too if ``required``."""
        present = [k for k in keys if k in self.data]
        if len(present) > 1:
            self.fail(present[1], f"given together with '{present[0]}'; keep only one")
        if not present:
            if required:
                also = f" (also accepted: {', '.join(keys[1:])})" if len(keys) > 1 else ""
                self.fail(keys[0], f"missing{also}")
            return None
        return present[0]

    def sub(self, key: str, what: str = "a mapping", default: Any = _MISSING) -> Fields:
        """The mapping in field ``key`` as :class:`Fields` (``what`` says what it should be in the message)."""
        value = self._value(key, default)
        if not isinstance(value, dict):
            self.fail(key, f"must be {what}, got {short_repr(value)}")
        return Fields(self.path, value, self.field(key) or "", self.error)

    def mapping_entries(self, key: str, what: str, allowed: Sequence[str], nonempty: bool = False) -> list[Fields]:
        """The entries of the list field ``key`` (a list of ``what``), each a mapping with only ``allowed``
        fields, named ``key[i]``. A missing (or null) field is no entries, or "missing" if ``nonempty``."""
        value = self.need(key) if nonempty else self.data.get(key)
        if value is None and not nonempty:
            return []
        if not isinstance(value, list) or (nonempty and not value):
            self.fail(key, f"must be a {'non-empty ' if nonempty else ''}list of {what}, got {short_repr(value)}")
        out = []
        for i, entry in enumerate(value):
            name = f"{self.field(key)}[{i}]"
            if not isinstance(entry, dict):
                raise self.error(self.path, name, f"must be a mapping with {', '.join(allowed)}, got {short_repr(entry)}")
            f = Fields(self.path, entry, name, self.error)
            f.check_keys(allowed)
            out.append(f)
        return out

    # ----- scalars ---------------------------------------------------------------------------------
    def text(self, key: str, default: Any = _MISSING) -> str:
        """A non-empty string field."""
        value = self._value(key, default)
        if not isinstance(value, str) or not value.strip():
            self.fail(key, f"must be a non-empty string, got {short_repr(value)}")
        return value

    def choice(self, key: str, allowed: Sequence[str], default: Any = _MISSING) -> str:
        """A field whose value must be one of ``allowed``."""
        value = self._value(key, default)
        if value not in allowed:
            self.fail(key, f"must be {one_of_text(allowed)}, got {short_repr(value)}")
        return str(value)

    def _num_at(self, name: str | None, value: Any, check: Check) -> float:
        try:
            return float(check_number(name or "value", value, number_check(check)))
        except ParameterError as exc:
            raise self.error(self.path, name, exc.problem) from None

    def num(self, key: str, check: Check = None, default: Any = _MISSING) -> float:
        """A number field passing ``check`` (a :data:`robosight.checks.NUMBERS` name or a
        :class:`NumberCheck`; None: any finite number). Bools, NaN and infinities are refused, numeric
        text is read as the number.

        >>> f = Fields("arm.yaml", {"a": 0.06, "d": 1e300, "ok": True}, "links[1]")
        >>> f.num("a", "dh_a_m")
        0.06
        >>> f.num("d", "dh_d_m")
        Traceback (most recent call last):
        ...
        robosight.errors.FileFormatError: arm.yaml: field 'links[1].d': must be a finite number >= -100 m and <= 100 m, got 1e+300 m
        >>> f.num("ok")  # a bool is not a number
        Traceback (most recent call last):
        ...
        robosight.errors.FileFormatError: arm.yaml: field 'links[1].ok': must be a finite number, got True
        """
        return self._num_at(self.field(key), self._value(key, default), check)

    def positive(self, key: str, default: Any = _MISSING) -> float:
        """A finite number field > 0."""
        return self.num(key, _POSITIVE, default)

    def integer(
        self, key: str, lo: int | None = None, hi: int | None = None, what: str = "an integer",
        default: Any = _MISSING,
    ) -> int:
        """A whole-number field (``3`` or ``3.0``; bools refused) in ``lo..hi`` where given; the message
        says it must be ``what`` (``"a marker id of 6x6_250"``)."""
        value = self._value(key, default)
        spec = NumberCheck(lo=lo, hi=hi, integer=True)
        try:
            return int(check_number(key, value, spec))
        except ParameterError:
            span = f" ({lo}..{hi})" if lo is not None and hi is not None else (
                f" >= {lo}" if lo is not None else f" <= {hi}" if hi is not None else "")
            self.fail(key, f"must be {what}{span}, got {short_repr(value)}")

    def _nums_at(self, name: str | None, value: Any, n: int | None, check: Check | Sequence[Check]) -> NDArray[np.float64]:
        if not isinstance(value, list) or (n is not None and len(value) != n):
            count = f"{n} " if n is not None else ""
            raise self.error(self.path, name, f"must be a list of {count}numbers, got {short_repr(value)}")
        checks: list[Check] = list(check) if isinstance(check, (list, tuple)) else [cast(Check, check)] * len(value)
        return np.array([self._num_at(f"{name}[{k}]", v, c) for k, (v, c) in enumerate(zip(value, checks))],
                        dtype=np.float64).reshape(len(value))

    def nums(self, key: str, n: int | None, check: Check | Sequence[Check] = None, default: Any = _MISSING) -> NDArray[np.float64]:
        """A list field of ``n`` numbers (any length for None), each checked as :meth:`num` (one check for
        all, or one per entry); ``key[k]`` names a bad one."""
        return self._nums_at(self.field(key), self._value(key, default), n, check)

    # ----- poses -----------------------------------------------------------------------------------
    def pose(
        self,
        key: str | None = None,
        *,
        xyz_check: Check = None,
        angle_check: Check = None,
        quat_check: Check = None,
        matrix: bool = False,
        extra: Sequence[str] = (),
    ) -> Transform:
        """The pose in field ``key`` (a mapping), or made of this mapping's own fields for None: ``xyz_m``
        (metres) with ``rpy_deg`` (intrinsic Z-Y-X, degrees) or ``quat_xyzw`` (normalised here), or, with
        ``matrix=True``, a 4x4 ``matrix`` (entries checked as ``transform_entry``, its translation as
        ``xyz_check``). Each number is checked (None: any finite number); a mapping under ``key`` may also
        hold the fields ``extra``. Returns a :class:`~robosight.geometry.Transform` without frame names.

        >>> f = Fields("body.yaml", {"xyz_m": [0.1, 0, 0], "rpy_deg": [0, 0, 90]})
        >>> f.pose()
        Transform(T_?_?, xyz_m=[0.1, 0.0, 0.0], rpy_deg=[0.0, 0.0, 90.0])
        >>> Fields("arm.yaml", {"T": {"xyz_m": [0, 0, 0], "quat_xyzw": [0, 0, 0, 0]}}).pose("T")
        Traceback (most recent call last):
        ...
        robosight.errors.FileFormatError: arm.yaml: field 'T.quat_xyzw': is zero; a rotation quaternion has norm 1
        """
        rotations = ROTATION_FIELDS if matrix else ROTATION_FIELDS[:2]
        if key is None:
            f = self
        else:
            f = self.sub(key, f"a mapping with xyz_m and {' / '.join(rotations)}")
            f.check_keys(("xyz_m", *rotations, *extra))
        rot = f.pick(rotations, required=False)
        if rot == "matrix":
            return f._matrix_pose(xyz_check)
        xyz = f.nums("xyz_m", 3, xyz_check)
        rot = f.pick(rotations, required=True)  # none given: "missing", once xyz_m is known to be there

        try:
            if rot == "rpy_deg":
                roll, pitch, yaw = np.radians(f.nums("rpy_deg", 3, angle_check))
                return Transform.from_rpy(roll, pitch, yaw, xyz)
            q = f.nums("quat_xyzw", 4, quat_check)
            if np.linalg.norm(q) < 1e-9:
                f.fail("quat_xyzw", "is zero; a rotation quaternion has norm 1")
            return Transform.from_quaternion(q, xyz)
        except InputError as exc:
            f.fail(rot, str(exc))

    def _matrix_pose(self, xyz_check: Check) -> Transform:

        m = self.data["matrix"]
        if not isinstance(m, list) or len(m) != 4:
            self.fail("matrix", "must be 4 rows of 4 numbers")
        name = self.field("matrix")
        mat = np.array([self._nums_at(f"{name}[{r}]", row, 4, "transform_entry") for r, row in enumerate(m)])
        for r in range(3):
            self._num_at(f"{name}[{r}][3]", mat[r, 3], xyz_check)
        if "xyz_m" in self.data and np.abs(self.nums("xyz_m", 3, xyz_check) - mat[:3, 3]).max() > 1e-12:
            self.fail("xyz_m", "disagrees with the matrix's translation; give one")
        try:
            return Transform(mat)
        except InputError as exc:
            self.fail("matrix", str(exc))


# ===================================================================================================
# Writing
# ===================================================================================================
def tidy(v: float) -> float:
    """``v`` as a float to write: rounded to 12 decimals where that changes it by at most 1e-15 relative
    (so ``0.1 + 0.2`` is written ``0.3``), else exact; never ``-0.0``.

    >>> tidy(0.1 + 0.2), tidy(-0.0), tidy(1 / 3)
    (0.3, 0.0, 0.3333333333333333)
    """
    v = float(v) + 0.0
    r = round(v, 12) + 0.0
    return r if abs(r - v) <= 1e-15 * max(1.0, abs(v)) else v


def pose_fields(T: Transform, rotation: str = "rpy_deg", exact: bool = False) -> dict[str, Any]:
    """``T`` as the fields :meth:`Fields.pose` reads: ``xyz_m`` and ``rpy_deg`` (degrees rounded to 12
    decimals, 2e-14 rad; a quaternion instead where the angles would not give the rotation back to 1e-13)
    or ``quat_xyzw``. Numbers go through :func:`tidy`, or are written as they are with ``exact`` (for
    results computed here, such as hand-eye calibrations: every bit kept).

    >>> from robosight.geometry import Transform
    >>> pose_fields(Transform.from_rpy(0.0, 0.0, math.pi / 2, [0.1, 0.2, 0.3]))
    {'xyz_m': [0.1, 0.2, 0.3], 'rpy_deg': [0.0, 0.0, 90.0]}
    """
    if rotation not in ("rpy_deg", "quat_xyzw"):
        raise InputError(f"rotation must be 'rpy_deg' or 'quat_xyzw', got {rotation!r}")
    tidy_ = (lambda v: float(v) + 0.0) if exact else tidy
    out: dict[str, Any] = {"xyz_m": [tidy_(v) for v in T.translation]}
    if rotation == "rpy_deg":

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # gimbal lock: SciPy's angles still reproduce the matrix
            rpy = [tidy_(math.degrees(a) if exact else round(math.degrees(a), 12)) for a in T.as_rpy()]
        if np.abs(Transform.from_rpy(*np.radians(rpy)).rotation - T.rotation).max() <= 1e-13:
            out["rpy_deg"] = rpy
            return out
    out["quat_xyzw"] = [tidy_(v) for v in T.as_quaternion()]
    return out


class FlowListDumper(yaml.SafeDumper):
    """A YAML dumper for robosight's files: lists of numbers inline (``[0.0, 0.0, 0.03]``), everything
    else in block style (``flow_scalars``: lists of any scalars inline, as hand-eye files have always
    written their lists of names)."""

    flow_scalars = False


class _FlowScalarsDumper(FlowListDumper):
    flow_scalars = True


def _is_inline(dumper: FlowListDumper, data: list[Any]) -> bool:
    if dumper.flow_scalars:
        return all(v is None or isinstance(v, (int, float, str)) for v in data)
    return all(isinstance(v, (int, float)) for v in data)


FlowListDumper.add_representer(
    list,
    lambda dumper, data: dumper.represent_sequence(
        "tag:yaml.org,2002:seq", data, flow_style=_is_inline(dumper, data)
    ),
)


def dump_yaml(data: Mapping[str, Any], header: str = "", flow_scalars: bool = False, width: int = 80) -> str:
    """``data`` as robosight writes YAML (keys in order, lists of numbers inline; with ``flow_scalars``
    lists of any scalars; lines folded after ``width`` columns), each line of ``header`` first as a ``#``
    comment."""
    head = "".join(f"# {line}\n" for line in header.splitlines())
    dumper = _FlowScalarsDumper if flow_scalars else FlowListDumper
    return head + yaml.dump(dict(data), Dumper=dumper, sort_keys=False, default_flow_style=None, width=width)


def write_text_atomic(path: str | Path, text: str, what: str, overwrite: bool = False) -> Path:
    """Write ``text`` to ``path`` with :func:`robosight.files.atomic_write` (an existing file only with
    ``overwrite``); :class:`InputError` naming ``what`` ("arm file") when the write fails."""
    p = check_writable(path, overwrite)
    try:
        atomic_write(p, text, overwrite)
    except OSError as exc:
        raise InputError(f"cannot write {what} {p}: {exc.strerror or exc}") from None
    return p
