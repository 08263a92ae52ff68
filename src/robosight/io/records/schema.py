"""JSON Schema files of the record formats, generated from their models and shipped with the package
(``robosight/io/schemas/<format>.schema.json``).

A record file is JSON Lines, so a schema describes one *line*: either the header line
``{"header": {...}}`` or a frame record of the current version (``anyOf`` of the two). Fields with a
declared unit carry it as ``"x-unit"``. After changing a model, regenerate the files with
``python -m robosight.io.records`` (a test fails while they differ from the models).
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from typing import Any, Union

from pydantic import ConfigDict, TypeAdapter, create_model

from robosight.errors import InputError
from robosight.io.records.base import RecordFormat
from robosight.io.records.reader import FORMATS

#: Where the shipped schema files are in a source checkout (and an editable install).
SCHEMA_DIR = Path(__file__).resolve().parent.parent / "schemas"


def schema_file_name(fmt: RecordFormat) -> str:
    return f"{fmt.name}.schema.json"


def find_format(name: str) -> RecordFormat:
    """The declared format named ``name`` (``robosight.poses``, or without the prefix: ``poses``);
    :class:`~robosight.errors.InputError` listing the known names otherwise."""
    fmt = FORMATS.get(name) or FORMATS.get(f"robosight.{name}")
    if fmt is None:
        raise InputError(f"unknown record format {name!r}; known: {', '.join(FORMATS)}")
    return fmt


def _tidy(node: Any, units: dict[str, str]) -> None:
    """Give every property with a declared unit its ``x-unit``; drop pydantic's generated property
    titles ("T Cam Marker"), which say less than the names."""
    if isinstance(node, dict):
        props = node.get("properties")
        if isinstance(props, dict):
            for key, sub in props.items():
                if isinstance(sub, dict):
                    sub.pop("title", None)
                    if key in units:
                        sub["x-unit"] = units[key]
        for value in node.values():
            _tidy(value, units)
    elif isinstance(node, list):
        for value in node:
            _tidy(value, units)


def json_schema(fmt: RecordFormat) -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of one line of a ``fmt`` file, current version."""
    line = create_model(f"{fmt.header.__name__}Line", __config__=ConfigDict(extra="forbid", strict=True),
                        header=(fmt.header, ...))
    union: Any = Union[line, fmt.record]  # noqa: UP007 (a runtime union of classes)
    body = TypeAdapter(union).json_schema()
    _tidy(body, dict(fmt.units))
    # The header model takes any version (older files are read and upgraded); this schema is one version's.
    body["$defs"][fmt.header.__name__]["properties"]["format_version"]["maximum"] = fmt.version
    head: dict[str, Any] = {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": f"{fmt.name} version {fmt.version}: one line of a JSONL record file",
        "description": fmt.description + " The first line of a file is the header ({\"header\": {...}}), "
                       "every other line one frame record.",
        "x-format": fmt.name,
        "x-format-version": fmt.version,
        "x-units": dict(fmt.units),
    }
    return {**head, **body}


def schema_text(fmt: RecordFormat) -> str:
    """:func:`json_schema` as the shipped file holds it (2-space indent, a final newline)."""
    return json.dumps(json_schema(fmt), indent=2, ensure_ascii=False) + "\n"


def shipped_schema_text(fmt: RecordFormat) -> str:
    """The schema file shipped with the installed package (:class:`InputError` if it is missing)."""
    try:
        return resources.files("robosight.io").joinpath("schemas", schema_file_name(fmt)).read_text("utf-8")
    except (FileNotFoundError, OSError) as exc:
        raise InputError(f"the schema file of {fmt.name} is missing from this installation: {exc}") from None


def write_schemas(folder: str | Path = SCHEMA_DIR) -> list[Path]:
    """(Re)generate every format's schema file in ``folder`` (default: the package's ``schemas``
    folder); returns the paths written. Files already up to date are left alone."""
    from robosight.files import atomic_write

    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for fmt in FORMATS.values():
        path = out / schema_file_name(fmt)
        text = schema_text(fmt)
        if not path.exists() or path.read_text("utf-8") != text:
            atomic_write(path, text.encode("utf-8"), overwrite=True)
            written.append(path)
    return written


