"""Reading record files back: :func:`read_records` (typed records of any declared format) and
:func:`read_pose_records` (``robosight.poses`` as plain dicts, the older interface)."""

from __future__ import annotations

import json
import warnings
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError

from robosight import jsontext
from robosight.errors import FileFormatError, InputError
from robosight.files import regular_file
from robosight.io.records.arm_track import ARM_TRACK
from robosight.io.records.base import HeaderModel, RecordFormat, RecordModel
from robosight.io.records.detections import DETECTIONS
from robosight.io.records.poses import POSES

#: Every declared format by name.
FORMATS: Mapping[str, RecordFormat] = {f.name: f for f in (POSES, DETECTIONS, ARM_TRACK)}


class TruncatedRecordWarning(UserWarning):
    """A record file's last line was cut off mid-write (a crash or a kill); the line was dropped."""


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


def field_path(loc: tuple[int | str, ...]) -> str | None:
    """A pydantic error location as the field it names: ``("markers", 0, "id")`` -> ``markers[0].id``."""
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out or None


def _problem(error: Mapping[str, Any], fmt: RecordFormat, version: int) -> str:
    kind = error["type"]
    if kind == "missing":
        return "missing"
    if kind == "extra_forbidden":
        return f"not a field of {fmt.name} version {version}"
    text = str(error["msg"]).removeprefix("Value error, ")
    if "input" in error and kind not in ("model_type", "dict_type"):
        shown = repr(error["input"])
        text += f", got {shown if len(shown) <= 60 else shown[:57] + '...'}"
    return text


def _validated(path: Path, line: int, model: type[BaseModel], data: Any, fmt: RecordFormat, version: int,
               prefix: tuple[str, ...] = ()) -> Any:
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        raise FileFormatError(path, field_path(prefix + tuple(first["loc"])),
                              f"line {line}: {_problem(first, fmt, version)}") from None


def _read_header(path: Path, raw: bytes, expected: RecordFormat | None
                 ) -> tuple[RecordFormat, int, dict[str, Any], HeaderModel]:
    what = f"a {expected.name} file" if expected else "a robosight record file"
    try:
        first = jsontext.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError):
        first = None
    if not isinstance(first, dict) or not isinstance(first.get("header"), dict):
        raise FileFormatError(path, "header", f"line 1: the first line is not a header: not {what}")
    meta: dict[str, Any] = first["header"]
    name = meta.get("format")
    if expected is not None and name != expected.name:
        raise FileFormatError(path, "format", f"line 1: is {name!r}, expected {expected.name!r}")
    fmt = FORMATS.get(name) if isinstance(name, str) else None
    if fmt is None:
        raise FileFormatError(path, "format", f"line 1: unknown format {name!r}; robosight reads "
                                              + ", ".join(FORMATS))
    version = meta.get("format_version")
    if isinstance(version, bool) or not isinstance(version, int) or version < 1:
        raise FileFormatError(path, "format_version", f"line 1: must be a positive integer, got {version!r}")
    if version > fmt.version:
        raise FileFormatError(path, "format_version", f"line 1: version {version} of {fmt.name} is newer than "
                                                      f"this robosight reads ({fmt.version}); upgrade robosight")
    if any(v not in fmt.upgrades for v in range(version, fmt.version)):
        raise FileFormatError(path, "format_version", f"line 1: version {version} of {fmt.name} cannot be read")
    header = _validated(path, 1, fmt.header, meta, fmt, version, ("header",))
    return fmt, version, meta, header


class RecordReader:
    """The records of one file, typed: iterate it for one :attr:`format`'s ``record`` model per frame
    (e.g. :class:`~robosight.io.records.PosesRecord`), in the current version's shape whatever
    :attr:`version` the file was written with. Made by :func:`read_records`, which has already read and
    checked the header (:attr:`header`, the format's header model; :attr:`header_fields`, as written).

    Each iteration reads the file again from the start (lazily, line by line). After an iteration that
    reached the end: :attr:`count` records were read and :attr:`truncated` tells whether the last line
    was cut off mid-write (a crash or a kill; :attr:`truncated_line` is its number and it was dropped).
    That is also reported as a :class:`TruncatedRecordWarning` and in :attr:`warnings`. A malformed line
    anywhere else, or a record that does not match its schema, raises
    :class:`~robosight.errors.FileFormatError` naming the line and the field."""

    def __init__(self, path: Path, fmt: RecordFormat, version: int, header_fields: dict[str, Any],
                 header: HeaderModel) -> None:
        self.path = path
        self.format = fmt
        self.version = version
        self.header = header
        self.header_fields = header_fields
        self.count = 0
        self.truncated = False
        self.truncated_line: int | None = None
        self._header_warnings = [
            f"{path}: the header gives {unit!r} for {key}, but {fmt.name} is in {fmt.units[key]!r}"
            for key, unit in header.units.items() if key in fmt.units and fmt.units[key] != unit
        ]
        #: What a reader of this file should know: header units other than the declared ones, a cut-off line.
        self.warnings: list[str] = list(self._header_warnings)

    def __repr__(self) -> str:
        return f"RecordReader({str(self.path)!r}, {self.format.name} version {self.version})"

    def __iter__(self) -> Iterator[RecordModel]:
        for line, raw in self._raw():
            yield _validated(self.path, line, self.format.record, raw, self.format, self.format.version)
            self.count += 1

    def _raw(self) -> Iterator[tuple[int, dict[str, Any]]]:
        """(line number, record upgraded to the current version as a dict), for every frame record."""
        p, fmt = self.path, self.format
        self.count, self.truncated, self.truncated_line = 0, False, None
        self.warnings = list(self._header_warnings)
        try:
            f = p.open("rb")
        except OSError as exc:
            raise InputError(f"cannot read {p}: {exc.strerror or exc}") from None
        with f:
            f.readline()  # the header, checked by read_records
            for n, data in enumerate(f, start=2):
                if not data.strip():
                    continue
                try:
                    record = jsontext.loads(data.decode("utf-8"))
                except (UnicodeDecodeError, ValueError) as exc:
                    if not data.endswith(b"\n"):  # only the last line can lack its end: a write cut off
                        self.truncated, self.truncated_line = True, n
                        message = f"{p}: line {n} is cut off (the writer stopped mid-line); it was dropped"
                        self.warnings.append(message)
                        warnings.warn(message, TruncatedRecordWarning, stacklevel=3)
                        return
                    detail = ("not UTF-8 text" if isinstance(exc, UnicodeDecodeError)
                              else f"{exc.msg} at column {exc.colno}" if isinstance(exc, json.JSONDecodeError)
                              else str(exc).split("; use sys.")[0])
                    raise FileFormatError(p, None, f"line {n} is not valid JSON ({detail})") from None
                if not isinstance(record, dict):
                    raise FileFormatError(p, None, f"line {n} is not a JSON object")
                for v in range(self.version, fmt.version):
                    record = fmt.upgrades[v](p, n, record)
                yield n, record


def _open(path: str | Path, expected: RecordFormat | None) -> RecordReader:
    p = Path(path)
    if p.exists() and not p.is_dir():
        regular_file(p, "record file")  # a FIFO or a device would block the read or never end
    try:
        with p.open("rb") as f:
            first = f.readline()
    except FileNotFoundError:
        raise InputError(f"record file not found: {p}") from None
    except IsADirectoryError:
        raise InputError(f"{p} is a folder, not a record file") from None
    except OSError as exc:
        raise InputError(f"cannot read {p}: {exc.strerror or exc}") from None
    if not first.strip():
        raise FileFormatError(p, "header", "line 1: empty: not a robosight record file")
    return RecordReader(p, *_read_header(p, first, expected))


def read_records(path: str | Path) -> RecordReader:
    """Open a JSONL record file of any declared format (:data:`FORMATS`: ``robosight.poses``,
    ``robosight.detections``, ``robosight.arm_track``), chosen by its header's ``format``, for reading
    its records as typed models (see :class:`RecordReader`).

    The header is read and checked here: :class:`~robosight.errors.InputError` if the file cannot be
    read; :class:`~robosight.errors.FileFormatError` (naming the file, the field and line 1) if the first
    line is not a header, its ``format`` is not declared, its ``format_version`` is newer than this
    code's or invalid, or a header field has the wrong type. Records are read while iterating.

    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "poses.jsonl"
    >>> _ = p.write_text('{"header": {"format": "robosight.poses", "format_version": 1}}\\n'
    ...                  '{"t": 0.0, "index": 0, "markers": {"7": {"corners_px": [[0, 0], [9, 0], [9, 9], [0, 9]]}}}\\n'
    ...                  '{"t": 0.1, "index": 1, "mark')
    >>> reader = read_records(p)
    >>> reader.format.name, reader.version
    ('robosight.poses', 1)
    >>> import warnings
    >>> with warnings.catch_warnings():
    ...     warnings.simplefilter("ignore")
    ...     records = list(reader)
    >>> records[0].markers[0].id, reader.count, reader.truncated, reader.truncated_line
    (7, 1, True, 3)
    """
    return _open(path, None)


def read_pose_records(path: str | Path) -> tuple[RecordHeader, list[dict[str, Any]]]:
    """Read a ``robosight.poses`` JSONL file (``poses.jsonl``) of any version up to the current one.

    Returns the :class:`RecordHeader` and the frame records as plain dicts, each in the current version's
    shape (a version 1 file's ``markers`` object becomes a list of entries with ``id``) and checked
    against :class:`~robosight.io.records.PosesRecord`. A last line cut off mid-write is dropped and
    reported (``header.truncated``, ``header.warnings``; no Python warning). :func:`read_records` gives
    typed records of every format.

    Raises :class:`~robosight.errors.InputError` if the file cannot be read and
    :class:`~robosight.errors.FileFormatError` (naming the file and the field) if it is not a poses file,
    its ``format_version`` is newer than :data:`POSES` ``.version`` or invalid, or a record other than the
    last is not valid JSON or does not match the schema.

    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "poses.jsonl"
    >>> _ = p.write_text('{"header": {"format": "robosight.poses", "format_version": 1}}\\n'
    ...                  '{"t": 0.0, "index": 0, "markers": {"7": {"corners_px": [[0, 0], [9, 0], [9, 9], [0, 9]]}}}\\n')
    >>> header, records = read_pose_records(p)
    >>> header.version, records[0]["markers"][0]["id"]
    (1, 7)
    """
    reader = _open(path, POSES)
    records = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TruncatedRecordWarning)
        for line, record in reader._raw():
            _validated(reader.path, line, POSES.record, record, POSES, POSES.version)
            records.append(record)
    header = RecordHeader(POSES, reader.version, reader.header_fields, reader.truncated, tuple(reader.warnings))
    return header, records
