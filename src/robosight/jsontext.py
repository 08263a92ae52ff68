"""Strict JSON text, both ways: what robosight writes is standard JSON, and what it reads must be.

Python's ``json`` writes ``NaN``, ``Infinity`` and ``-Infinity`` by default and reads them back, but they
are not JSON: browsers, ``jq`` and most other readers refuse them. :func:`dumps` writes every non-finite
float as ``null`` instead; :func:`loads` refuses the three words (a :class:`ValueError`, as ``json``'s
own errors are).
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

__all__ = ["dumps", "finite_or_none", "loads"]


def finite_or_none(value: Any) -> Any:
    """``value`` (nested dicts, lists, tuples, NumPy arrays and scalars) with every non-finite float
    replaced by None; dict keys become strings, as JSON has them.

    >>> finite_or_none({"a": [1.0, float("nan")], "b": np.float32("inf")})
    {'a': [1.0, None], 'b': None}
    """
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): finite_or_none(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite_or_none(v) for v in value]
    if isinstance(value, np.ndarray):
        return finite_or_none(value.tolist())
    if isinstance(value, np.generic):
        return finite_or_none(value.item())
    return value


def dumps(value: Any, **kwargs: Any) -> str:
    """``json.dumps(value, **kwargs)`` as standard JSON: non-finite floats are written as ``null`` (the
    value is only walked when it has one).

    >>> dumps({"error_px": float("inf"), "id": 3})
    '{"error_px": null, "id": 3}'
    """
    try:
        return json.dumps(value, allow_nan=False, **kwargs)
    except ValueError:
        return json.dumps(finite_or_none(value), allow_nan=False, **kwargs)


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not JSON (write non-finite numbers as null)")


def loads(text: str) -> Any:
    """``json.loads(text)`` as the JSON standard has it: ``NaN``, ``Infinity`` and ``-Infinity`` are a
    :class:`ValueError`, as is an integer with more digits than Python converts (from ``json`` itself).

    >>> loads('{"x": null}')
    {'x': None}
    >>> loads('{"x": NaN}')
    Traceback (most recent call last):
    ...
    ValueError: NaN is not JSON (write non-finite numbers as null)
    """
    return json.loads(text, parse_constant=_no_constant)
