"""Names a package serves from its submodules on first use (a module-level ``__getattr__``), so that
importing the package loads no optional dependency: :func:`lazy_attribute`."""

from __future__ import annotations

from collections.abc import Mapping
from importlib import import_module
from typing import Any

__all__ = ["lazy_attribute"]


def lazy_attribute(package: str, table: Mapping[str, str], name: str) -> Any:
    """``name`` imported from the module ``table[name]`` (name -> the module that defines it), for
    ``package``'s ``__getattr__``; :class:`AttributeError` for a name the table does not hold.

    >>> lazy_attribute("robosight.detect", {"box_iou": "robosight.detect.detections"}, "box_iou").__name__
    'box_iou'
    """
    where = table.get(name)
    if where is None:
        raise AttributeError(f"module {package!r} has no attribute {name!r}")
    return getattr(import_module(where), name)
