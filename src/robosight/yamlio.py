"""YAML reading shared by the file formats (camera files, marker bodies)."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

from robosight.errors import FileFormatError, InputError


class Yaml12SafeLoader(yaml.SafeLoader):
    """SafeLoader that also reads ``1e-05`` as a float.

    PyYAML implements YAML 1.1, where a float needs a dot; C++ writers (yaml-cpp in ROS, OpenCV) emit
    ``1e-05``, which plain ``safe_load`` would return as a string.
    """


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
    try:
        data = yaml.load(text, Loader=Yaml12SafeLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as exc:
        raise error(path, None, f"not valid YAML: {yaml_error_detail(exc)}") from None
    if not isinstance(data, dict):
        raise error(path, None, f"expected a mapping of {what} fields at the top level, got {type(data).__name__}")
    return data


def read_text_file(path: str | Path, what: str) -> tuple[Path, str]:
    """``(path, text)`` of a UTF-8 (optionally BOM-prefixed) text file; :class:`InputError` naming
    ``what`` ("body file", "robot pose file") when it is missing or unreadable."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{what} not found: {p}")
    try:
        return p, p.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read {what} {p}: {exc}") from None


class FlowListDumper(yaml.SafeDumper):
    """A YAML dumper for robosight's files: lists of numbers inline (``[0.0, 0.0, 0.03]``), everything
    else in block style."""


FlowListDumper.add_representer(
    list,
    lambda dumper, data: dumper.represent_sequence(
        "tag:yaml.org,2002:seq", data, flow_style=all(isinstance(v, (int, float)) for v in data)
    ),
)
