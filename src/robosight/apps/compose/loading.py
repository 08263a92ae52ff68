"""Reading a pipeline config: a YAML file with ``key=value`` overrides (:func:`load_config`) or a parsed
mapping (:func:`config_from_data`), into the :class:`~robosight.apps.compose.config.PipelineConfig` it
validates to; errors name the YAML path of the bad value."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from robosight.apps.compose.config import PipelineConfig
from robosight.errors import FileFormatError, InputError

__all__ = ["config_from_data", "load_config"]


def config_from_data(data: Any, where: str = "config") -> PipelineConfig:
    """Validate a parsed YAML/JSON mapping; :class:`FileFormatError` naming the path of the bad value
    (``stages[2].model``) on the first error."""
    if not isinstance(data, dict):
        raise FileFormatError(where, None, f"a pipeline config is a mapping with source, stages and sinks, got {type(data).__name__}")
    try:
        return PipelineConfig.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in err["loc"] if p not in _UNION_TAGS).lstrip(".")
        msg = err["msg"].removeprefix("Value error, ")
        value = None if err["loc"][-1:] == ("token",) else err.get("input")  # a secret is never echoed
        shown = (f" (got {value!r})" if value is not None and not isinstance(value, (dict, list)) and "got " not in msg
                 else "")
        raise FileFormatError(where, loc or None, f"{msg}{shown}") from None


_UNION_TAGS = {"markers", "detect", "locate", "track", "arm", "undistort", "records", "video", "images", "viewer",
               "joint_stream", "live", "foxglove", "bag", "mcap", "dds"}


def load_config(path: str | Path, overrides: Iterable[str] = ()) -> PipelineConfig:
    """A pipeline config from a YAML file, with ``key=value`` overrides (``stages[0].conf=0.4``,
    ``source.input=other.mp4``; values are YAML)."""
    from robosight.fileformat import load_yaml, read_text_file
    from robosight.files import regular_file

    p = regular_file(path, "pipeline config")
    data = load_yaml(p, read_text_file(p, "pipeline config")[1])
    for item in overrides:
        _apply_override(data, item)
    return config_from_data(data, str(p))


def _apply_override(data: Any, item: str) -> None:
    import re

    if "=" not in item:
        raise InputError(f"an override looks like key=value (e.g. stages[0].conf=0.4), got {item!r}")
    key, text = item.split("=", 1)
    parts = [int(p) if p.isdigit() else p for p in re.split(r"\.|\[|\]", key) if p]
    if not parts or not isinstance(data, dict):
        raise InputError(f"cannot set {key!r}")
    node = data
    for part, nxt in zip(parts[:-1], parts[1:]):
        try:
            node = node[part]
        except (KeyError, IndexError, TypeError):
            if isinstance(part, str) and isinstance(node, dict):
                node[part] = [] if isinstance(nxt, int) else {}
                node = node[part]
            else:
                raise InputError(f"cannot set {key!r}: {part!r} does not exist") from None
    value = _override_value(key, text)
    last = parts[-1]
    try:
        node[last] = value
    except (IndexError, TypeError):
        raise InputError(f"cannot set {key!r}: {last!r} does not exist") from None


def _override_value(key: str, text: str) -> Any:
    """The YAML value of an override, read as config files are (``1e-3`` is a number); text that is not
    YAML stays text; a mapping repeating a key is an :class:`InputError`."""
    import yaml

    from robosight.fileformat import DuplicateKeyError, Yaml12SafeLoader

    try:
        return yaml.load(text, Loader=Yaml12SafeLoader)  # noqa: S506 - a SafeLoader subclass
    except DuplicateKeyError as exc:
        raise InputError(f"cannot set {key!r}: {exc.problem}") from None
    except yaml.YAMLError:
        return text
