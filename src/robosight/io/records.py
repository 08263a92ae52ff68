"""JSONL record formats, declared once: name, current version, units and fields; and their reader.

A record file is one JSON object per line: first ``{"header": {"format": ..., "format_version": ...,
"units": {...}, ...}}``, then one record per frame. :class:`~robosight.io.sinks.JsonlSink` writes the
header from the declaration here; :func:`read_pose_records` reads every version back as the current one.

``robosight.poses`` (written by :func:`~robosight.io.sinks.pose_record`), version 2: per frame
``{"t", "index", "source", "markers": [...], "bodies": {...}}`` where ``markers`` is a list with one
entry per detected marker (two printed copies of one id are two entries), each with ``id`` and
``corners_px`` and, when a pose was solved for it, the fields of :data:`POSE_FIELDS`; ``track_id`` in
video mode. Version 1 had ``markers`` as an object keyed by ``str(id)`` (so one entry per id) and no
``source``.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

from robosight.errors import FileFormatError, InputError


@dataclass(frozen=True)
class RecordFormat:
    """A JSONL record format: ``name`` (the header's ``format``), the ``version`` this code writes,
    ``units`` (field name -> unit, written into the header), ``fields`` (entry kind -> the field names an
    entry of that kind may have) and ``required`` (entry kind -> the fields it must have)."""

    name: str
    version: int
    units: Mapping[str, str]
    fields: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    required: Mapping[str, tuple[str, ...]] = field(default_factory=dict)


#: The pose fields of a marker entry, present when a pose was solved for that marker.
POSE_FIELDS = ("T_cam_marker", "xyz_m", "quat_xyzw", "rpy_deg", "distance_m", "reprojection_error_px",
               "side_px", "view_angle_deg", "ambiguous")

POSES = RecordFormat(
    name="robosight.poses",
    version=2,
    units=MappingProxyType({
        "t": "s", "xyz_m": "m", "distance_m": "m", "rpy_deg": "deg", "view_angle_deg": "deg",
        "corners_px": "px", "side_px": "px", "reprojection_error_px": "px", "sigma_xyz_mm": "mm",
        "sigma_rot_deg": "deg",
    }),
    fields=MappingProxyType({
        "frame": ("t", "index", "source", "markers", "bodies"),
        "marker": ("id", "track_id", "corners_px", *POSE_FIELDS),
        "body": ("T_cam_body", "xyz_m", "quat_xyzw", "rpy_deg", "reprojection_error_px", "sigma_xyz_mm",
                 "sigma_rot_deg", "inlier_ids", "outlier_ids", "ambiguous"),
    }),
    required=MappingProxyType({"frame": ("t", "index", "markers"), "marker": ("id",)}),
)

#: Every declared format by name.
FORMATS: Mapping[str, RecordFormat] = MappingProxyType({POSES.name: POSES})


@dataclass(frozen=True)
class RecordHeader:
    """What :func:`read_pose_records` learnt about a file: its ``format`` declaration, the ``version`` it
    was written with (records are returned upgraded to ``format.version``), the header ``fields`` as
    written, whether the last line was ``truncated`` (cut off mid-write, e.g. by a crash; it is dropped),
    and human-readable ``warnings``."""

    format: RecordFormat
    version: int
    fields: dict[str, Any]
    truncated: bool = False
    warnings: tuple[str, ...] = ()


def _poses_v1_to_v2(path: Path, line: int, record: dict[str, Any]) -> dict[str, Any]:
    """v1 kept one marker per id (``markers`` keyed by ``str(id)``) and had no ``source``."""
    markers = record.get("markers")
    if not isinstance(markers, dict):
        raise FileFormatError(path, "markers", f"line {line}: version 1 markers must be an object keyed by id")
    entries = []
    for key, entry in markers.items():
        try:
            mid = int(key)
        except ValueError:
            raise FileFormatError(path, "markers", f"line {line}: key {key!r} is not a marker id") from None
        if not isinstance(entry, dict):
            raise FileFormatError(path, f"markers.{key}", f"line {line}: must be an object")
        entries.append({"id": mid, **entry})
    out = dict(record)
    out["markers"] = entries
    out.setdefault("source", None)
    return out


#: (format name, version) -> upgrade of one record to the next version.
_UPGRADES: dict[tuple[str, int], Callable[[Path, int, dict[str, Any]], dict[str, Any]]] = {
    ("robosight.poses", 1): _poses_v1_to_v2,
}


def _check_pose_record(path: Path, line: int, record: dict[str, Any]) -> None:
    for name in POSES.required["frame"]:
        if name not in record:
            raise FileFormatError(path, name, f"line {line}: missing")
    markers = record["markers"]
    if not isinstance(markers, list):
        raise FileFormatError(path, "markers", f"line {line}: must be a list")
    for k, entry in enumerate(markers):
        if not isinstance(entry, dict):
            raise FileFormatError(path, f"markers[{k}]", f"line {line}: must be an object")
        mid = entry.get("id")
        if isinstance(mid, bool) or not isinstance(mid, int):
            raise FileFormatError(path, f"markers[{k}].id", f"line {line}: must be an integer, got {mid!r}")


def _read(path: str | Path, fmt: RecordFormat,
          check: Callable[[Path, int, dict[str, Any]], None]) -> tuple[RecordHeader, list[dict[str, Any]]]:
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"record file not found: {p}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read {p}: {exc}") from None
    lines = text.splitlines()
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        raise FileFormatError(p, "header", f"empty file: not a {fmt.name} file")
    try:
        first = json.loads(lines[0])
    except json.JSONDecodeError:
        first = None
    if not isinstance(first, dict) or not isinstance(first.get("header"), dict):
        raise FileFormatError(p, "header", f"the first line is not a header: not a {fmt.name} file")
    meta: dict[str, Any] = first["header"]
    if meta.get("format") != fmt.name:
        raise FileFormatError(p, "format", f"is {meta.get('format')!r}, expected {fmt.name!r}")
    version = meta.get("format_version")
    if isinstance(version, bool) or not isinstance(version, int) or version < 1:
        raise FileFormatError(p, "format_version", f"must be a positive integer, got {version!r}")
    if version > fmt.version:
        raise FileFormatError(p, "format_version",
                              f"version {version} is newer than this robosight reads ({fmt.version}); upgrade robosight")
    for v in range(version, fmt.version):
        if (fmt.name, v) not in _UPGRADES:
            raise FileFormatError(p, "format_version", f"version {version} of {fmt.name} cannot be read")
    records: list[dict[str, Any]] = []
    truncated = False
    warnings: list[str] = []
    for n, raw in enumerate(lines[1:], start=2):
        if not raw.strip():
            continue
        try:
            record = json.loads(raw)
        except json.JSONDecodeError:
            if n == len(lines):  # the last line: a write cut off by a crash or a kill
                truncated = True
                warnings.append(f"{p}: line {n} is cut off (the writer stopped mid-line); it was dropped")
                break
            raise FileFormatError(p, None, f"line {n} is not valid JSON") from None
        if not isinstance(record, dict):
            raise FileFormatError(p, None, f"line {n} is not a JSON object")
        for v in range(version, fmt.version):
            record = _UPGRADES[(fmt.name, v)](p, n, record)
        check(p, n, record)
        records.append(record)
    return RecordHeader(fmt, version, meta, truncated, tuple(warnings)), records


def read_pose_records(path: str | Path) -> tuple[RecordHeader, list[dict[str, Any]]]:
    """Read a ``robosight.poses`` JSONL file (``poses.jsonl``) of any version up to the current one.

    Returns the :class:`RecordHeader` and the frame records, each in the current version's shape (a
    version 1 file's ``markers`` object becomes a list of entries with ``id``). A last line cut off
    mid-write is dropped and reported (``header.truncated``, ``header.warnings``).

    Raises :class:`~robosight.errors.InputError` if the file cannot be read and
    :class:`~robosight.errors.FileFormatError` (naming the file and the field) if it is not a poses file,
    its ``format_version`` is newer than :data:`POSES` ``.version`` or invalid, or a record other than the
    last is not valid JSON or lacks a required field.

    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "poses.jsonl"
    >>> _ = p.write_text('{"header": {"format": "robosight.poses", "format_version": 1}}\\n'
    ...                  '{"t": 0.0, "index": 0, "markers": {"7": {"corners_px": []}}}\\n')
    >>> header, records = read_pose_records(p)
    >>> header.version, records[0]["markers"][0]["id"]
    (1, 7)
    """
    return _read(path, POSES, _check_pose_record)
