"""Numbers for report tables (demo summaries, benchmarks): one way to format a cell and to take a
percentile of the finite values, so every table prints a missing value the same way ("–")."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike


def format_cell(x: float, digits: int = 1, signed: bool = False) -> str:
    """``x`` with ``digits`` decimals (always with a sign when ``signed``); "–" when not finite.

    >>> format_cell(1.234), format_cell(0.5, 2, signed=True), format_cell(float("nan"))
    ('1.2', '+0.50', '–')
    """
    return "–" if not math.isfinite(x) else f"{x:{'+' if signed else ''}.{digits}f}"


def finite_percentile(a: ArrayLike, q: float) -> float:
    """Percentile ``q`` (0-100) of the finite values of ``a``; NaN when there are none."""
    v = np.asarray(a, dtype=np.float64).ravel()
    v = v[np.isfinite(v)]
    return float(np.percentile(v, q)) if v.size else float("nan")
