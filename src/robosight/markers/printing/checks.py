"""Checks of the numbers, page sizes and marker IDs given to the printing layouts; each raises
:class:`InputError` naming what is wrong."""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from typing import Any

import numpy as np

from robosight.errors import InputError
from robosight.markers.dictionary import canonical_name, dictionary_size

#: Named page sizes, (width_mm, height_mm), portrait.
PAGE_SIZES: dict[str, tuple[float, float]] = {
    "a3": (297.0, 420.0),
    "a4": (210.0, 297.0),
    "a5": (148.0, 210.0),
    "letter": (215.9, 279.4),
    "legal": (215.9, 355.6),
}

PageSpec = str | tuple[float, float]


# ----- input checks ---------------------------------------------------------------------------------
def finite_positive(x: Any) -> bool:
    try:
        return math.isfinite(float(x)) and float(x) > 0
    except (TypeError, ValueError):
        return False


def require_positive(name: str, value: Any) -> float:
    if isinstance(value, bool) or not finite_positive(value):
        raise InputError(f"{name} must be a positive number, got {value!r}")
    return float(value)


def require_non_negative(name: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = float("nan")
    if isinstance(value, bool) or not (math.isfinite(v) and v >= 0):
        raise InputError(f"{name} must be a number >= 0, got {value!r}")
    return v


def require_quiet_zone(value: Any) -> float:
    q = require_non_negative("quiet_zone_cells", value)
    if q < 1:
        raise InputError(f"quiet_zone_cells must be at least 1 (the detector needs a white margin), got {value!r}")
    return q


def page_size_mm(page: PageSpec) -> tuple[float, float]:
    """``(width_mm, height_mm)`` of ``page``: a name in :data:`PAGE_SIZES` (case-insensitive, e.g.
    ``"A4"``, ``"letter"``) or a ``(width_mm, height_mm)`` pair. Raises :class:`InputError` otherwise."""
    if isinstance(page, str):
        key = page.strip().lower()
        if key not in PAGE_SIZES:
            raise InputError(f"unknown page size '{page}'; use one of {', '.join(PAGE_SIZES)} or (width_mm, height_mm)")
        return PAGE_SIZES[key]
    try:
        w, h = page
    except (TypeError, ValueError):
        raise InputError(f"page must be a name or a (width_mm, height_mm) pair, got {page!r}") from None
    w, h = require_positive("page width_mm", w), require_positive("page height_mm", h)
    if not (MIN_PAGE_MM <= w <= MAX_PAGE_MM and MIN_PAGE_MM <= h <= MAX_PAGE_MM):
        raise InputError(f"page {w:g} x {h:g} mm: each side must be {MIN_PAGE_MM:g}-{MAX_PAGE_MM:g} mm "
                         "(PDF's largest page is 200 inches)")
    return w, h


def page_orientations(page: PageSpec) -> list[tuple[float, float]]:
    """The page sizes a layout may use for ``page``, in the order to try them: a named page upright
    (portrait), then turned (landscape); a ``(width_mm, height_mm)`` pair only as given (its sides were
    chosen). Raises :class:`InputError` as :func:`page_size_mm`."""
    w, h = page_size_mm(page)
    return [(w, h), (h, w)] if isinstance(page, str) and w != h else [(w, h)]


MIN_PAGE_MM = 10.0
MAX_PAGE_MM = 5080.0  # 14400 PDF units of 1/72 inch: the largest page PDF readers open


def parse_ids(text: str, dictionary: str | None = None) -> list[int]:
    """Marker IDs from a list of numbers and inclusive ranges: ``"0-19,25,30-32"`` -> ``[0, ..., 19, 25,
    30, 31, 32]``, in the order written. Spaces are ignored. With ``dictionary``, every ID must exist in it.
    Raises :class:`InputError` for empty text, a piece that is not ``N`` or ``A-B`` with ``A <= B``, or a
    repeated ID."""
    if not isinstance(text, str) or not text.strip():
        raise InputError(f"marker ids: expected text like '0-19,25,30-32', got {text!r}")
    ids: list[int] = []
    for piece in text.replace(" ", "").split(","):
        m = re.fullmatch(r"(\d+)(?:-(\d+))?", piece)
        if m is None:
            raise InputError(f"marker ids: '{piece}' in '{text}' is not a number N or a range A-B (e.g. '0-19,25')")
        lo = int(m.group(1))
        hi = int(m.group(2)) if m.group(2) is not None else lo
        if hi < lo:
            raise InputError(f"marker ids: range '{piece}' runs backwards; write it as {hi}-{lo}")
        if hi - lo > 100_000:
            raise InputError(f"marker ids: range '{piece}' is too long")
        ids.extend(range(lo, hi + 1))
    if dictionary is not None:
        return validate_ids(dictionary, ids)
    no_repeats(ids)
    return ids


def no_repeats(ids: Sequence[int]) -> None:
    seen: set[int] = set()
    for i in ids:
        if i in seen:
            raise InputError(f"marker id {i} is listed twice")
        seen.add(i)


def validate_ids(dictionary: str, ids: Sequence[int] | str) -> list[int]:
    """``ids`` as a list of ints, each a distinct ID of ``dictionary``; a string goes through
    :func:`parse_ids`. Raises :class:`InputError` (unknown dictionary, empty list, out-of-range ID, repeat)."""
    if isinstance(ids, str):
        return parse_ids(ids, dictionary)
    n = dictionary_size(dictionary)
    out: list[int] = []
    for i in ids:
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)):
            raise InputError(f"marker id {i!r} is not an integer")
        if not 0 <= int(i) < n:
            raise InputError(f"marker id {int(i)} is not in dictionary {canonical_name(dictionary)} (valid ids: 0-{n - 1})")
        out.append(int(i))
    if not out:
        raise InputError("no marker ids given")
    no_repeats(out)
    return out

