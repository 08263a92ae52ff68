"""The one call the CLI makes: :func:`generate` builds a layout and writes it to a file whose suffix
picks the writer (``.svg``, ``.pdf``, ``.png``)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

from robosight.errors import InputError
from robosight.files import atomic_write, check_all_writable
from robosight.markers.printing.checks import PageSpec, require_positive
from robosight.markers.printing.cube import cube_sheet
from robosight.markers.printing.layouts import (
    charuco_board_sheet,
    grid_board_sheet,
    marker_sheet,
)
from robosight.markers.printing.pdf import to_pdf
from robosight.markers.printing.png import MAX_PIXELS, raster_size_px, to_png
from robosight.markers.printing.sheet import Sheet
from robosight.markers.printing.svg import to_svg

LayoutName = Literal["sheet", "grid", "charuco", "cube"]


# ----- the one call the CLI makes ------------------------------------------------------------------------
_WRITERS = (".svg", ".pdf", ".png")


def generate(
    dictionary: str,
    ids: Sequence[int] | str | None,
    length_mm: float,
    out_path: str | Path,
    page: PageSpec = "A4",
    dpi: float = 300,
    layout: LayoutName = "sheet",
    *,
    margin_mm: float = 10.0,
    quiet_zone_cells: float = 1.0,
    cols: int | None = None,
    rows: int | None = None,
    separation_mm: float | None = None,
    square_mm: float | None = None,
    cube_mm: float | None = None,
    legacy_pattern: bool = False,
    overwrite: bool = False,
) -> list[Path]:
    """Build a layout and write it to ``out_path``; the suffix picks the writer (``.svg``, ``.pdf``,
    ``.png`` at ``dpi``). Returns the files written: one for PDF (all pages) or a single page; for a
    multi-page SVG or PNG one file per page, ``name-1.svg``, ``name-2.svg``...

    ``layout``: ``"sheet"`` (:func:`marker_sheet`, ``ids`` required), ``"grid"`` (:func:`grid_board_sheet`,
    needs ``cols``, ``rows``, ``separation_mm``; ``ids`` optional, default ``0..``), ``"charuco"``
    (:func:`charuco_board_sheet` with ``squares_x=cols``, ``squares_y=rows``, ``square_mm`` and
    ``marker_mm=length_mm``), ``"cube"`` (:func:`cube_sheet`, six ``ids``, ``cube_mm``). ``ids`` may be text
    for :func:`parse_ids`. Raises :class:`InputError` for any bad argument, before writing anything.

    >>> import tempfile, pathlib, cv2
    >>> from robosight.markers import MarkerDetector
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> [p.name for p in generate("4x4_50", "0-3", 40, folder / "markers.svg")]
    ['markers.svg']
    >>> png = generate("4x4_50", "0-3", 40, folder / "markers.png", dpi=100)[0]
    >>> image = cv2.imread(str(png))
    >>> image.shape, sorted(MarkerDetector("4x4_50")(image).ids.tolist())  # A4 at 100 dpi, markers 0..3
    ((1169, 827, 3), [0, 1, 2, 3])
    """
    path = Path(out_path)
    suffix = path.suffix.lower()
    if suffix not in _WRITERS:
        raise InputError(f"unknown output type '{path.suffix or path.name}'; use a file name ending in "
                         f"{', '.join(_WRITERS)}")
    if suffix == ".png":
        require_positive("dpi", dpi)

    def need(name: str, value: Any) -> Any:
        if value is None:
            raise InputError(f"layout '{layout}' needs {name}")
        return value

    sheets: list[Sheet]
    if layout == "sheet":
        sheets = marker_sheet(dictionary, need("ids", ids), length_mm, page, margin_mm, quiet_zone_cells)
    elif layout == "grid":
        sheets = [grid_board_sheet(dictionary, need("cols", cols), need("rows", rows), length_mm,
                                   need("separation_mm", separation_mm), ids=ids, page=page, margin_mm=margin_mm,
                                   quiet_zone_cells=quiet_zone_cells)]
    elif layout == "charuco":
        sheets = [charuco_board_sheet(dictionary, need("cols", cols), need("rows", rows),
                                      need("square_mm", square_mm), length_mm, ids=ids,
                                      legacy_pattern=legacy_pattern, page=page, margin_mm=margin_mm,
                                      quiet_zone_cells=quiet_zone_cells)]
    elif layout == "cube":
        sheets = [cube_sheet(dictionary, need("ids", ids), length_mm, need("cube_mm", cube_mm), page, margin_mm,
                             quiet_zone_cells)]
    else:
        raise InputError(f"unknown layout '{layout}'; use sheet, grid, charuco or cube")
    if suffix == ".png":
        for s in sheets:
            w, h = raster_size_px(s, dpi)
            if w * h > MAX_PIXELS:
                raise InputError(f"{w} x {h} pixels at {dpi} dpi is too large; use a lower dpi")

    paths = [path] if suffix == ".pdf" or len(sheets) == 1 else [
        path.with_name(f"{path.stem}-{i}{path.suffix}") for i in range(1, len(sheets) + 1)]
    check_all_writable(paths, overwrite, make_parents=True)  # all of them before the first is written
    if suffix == ".pdf":
        atomic_write(path, to_pdf(sheets), overwrite)
        return [path]
    for s, p in zip(sheets, paths):
        atomic_write(p, to_svg(s) if suffix == ".svg" else to_png(s, dpi), overwrite)
    return paths
