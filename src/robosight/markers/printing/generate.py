""":func:`generate` builds a layout and writes it to a file whose suffix picks the writer (``.svg``,
``.pdf``, ``.png``); its two steps, :func:`layout_sheets` (pure) and :func:`write_sheets` (every output,
a cube's body file included, checked before the first is written), are what the CLI calls, so that it
can say when a page was turned to landscape."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, TypedDict, cast

from robosight.errors import InputError
from robosight.files import atomic_write, check_all_writable
from robosight.markers.body import MarkerBody, save_body
from robosight.markers.printing.checks import PageSpec, require_positive
from robosight.markers.printing.cube import cube_marker_body, cube_sheet
from robosight.markers.printing.layouts import (
    charuco_board_sheet,
    grid_board_sheet,
    marker_sheet,
)
from robosight.markers.printing.pdf import to_pdf
from robosight.markers.printing.png import MAX_PIXELS, raster_size_px, to_png
from robosight.markers.printing.sheet import Sheet
from robosight.markers.printing.svg import to_svg

if TYPE_CHECKING:
    from typing_extensions import Unpack

LayoutName = Literal["sheet", "grid", "charuco", "cube"]


class LayoutOptions(TypedDict, total=False):
    """The layout keywords :func:`generate` passes on to :func:`layout_sheets` (which gives their defaults
    and meaning): ``margin_mm``, ``quiet_zone_cells``, ``cols``, ``rows``, ``separation_mm``, ``square_mm``,
    ``cube_mm``, ``legacy_pattern``."""

    margin_mm: float
    quiet_zone_cells: float
    cols: int | None
    rows: int | None
    separation_mm: float | None
    square_mm: float | None
    cube_mm: float | None
    legacy_pattern: bool


# ----- one call, or its two steps --------------------------------------------------------------------
_WRITERS = (".svg", ".pdf", ".png")


def layout_sheets(
    dictionary: str,
    ids: Sequence[int] | str | None,
    length_mm: float,
    layout: LayoutName = "sheet",
    page: PageSpec = "A4",
    *,
    margin_mm: float = 10.0,
    quiet_zone_cells: float = 1.0,
    cols: int | None = None,
    rows: int | None = None,
    separation_mm: float | None = None,
    square_mm: float | None = None,
    cube_mm: float | None = None,
    legacy_pattern: bool = False,
) -> list[Sheet]:
    """The sheets of a layout (pure, no I/O); the arguments as :func:`generate` takes them. A named
    ``page`` is turned to landscape where the layout fits only that way: compare a sheet's
    ``width_mm``/``height_mm`` with :func:`page_size_mm` to see whether it was. Raises :class:`InputError`."""

    def need(name: str, value: Any) -> Any:
        if value is None:
            raise InputError(f"layout '{layout}' needs {name}")
        return value

    if layout == "sheet":
        return marker_sheet(dictionary, need("ids", ids), length_mm, page, margin_mm, quiet_zone_cells)
    if layout == "grid":
        return [grid_board_sheet(dictionary, need("cols", cols), need("rows", rows), length_mm,
                                 need("separation_mm", separation_mm), ids=ids, page=page, margin_mm=margin_mm,
                                 quiet_zone_cells=quiet_zone_cells)]
    if layout == "charuco":
        return [charuco_board_sheet(dictionary, need("cols", cols), need("rows", rows),
                                    need("square_mm", square_mm), length_mm, ids=ids,
                                    legacy_pattern=legacy_pattern, page=page, margin_mm=margin_mm,
                                    quiet_zone_cells=quiet_zone_cells)]
    if layout == "cube":
        return [cube_sheet(dictionary, need("ids", ids), length_mm, need("cube_mm", cube_mm), page, margin_mm,
                           quiet_zone_cells)]
    raise InputError(f"unknown layout '{layout}'; use sheet, grid, charuco or cube")


def _output_suffix(path: Path, dpi: float) -> str:
    suffix = path.suffix.lower()
    if suffix not in _WRITERS:
        raise InputError(f"unknown output type '{path.suffix or path.name}'; use a file name ending in "
                         f"{', '.join(_WRITERS)}")
    if suffix == ".png":
        require_positive("dpi", dpi)
    return suffix


def write_sheets(
    sheets: Sequence[Sheet],
    out_path: str | Path,
    dpi: float = 300,
    *,
    overwrite: bool = False,
    body: MarkerBody | None = None,
    body_path: str | Path | None = None,
) -> list[Path]:
    """Write ``sheets`` to ``out_path`` (the suffix picks the writer: one PDF of all pages; one SVG or
    PNG, at ``dpi``, per page, ``name-1.svg``, ``name-2.svg``... where there are several) and, with
    ``body`` and ``body_path``, the body file (:func:`~robosight.markers.save_body`). Every output is
    checked (suffix, size, folder, an existing file without ``overwrite``) before the first is written,
    and each is written atomically. Returns the files written, the body file last."""
    path = Path(out_path)
    suffix = _output_suffix(path, dpi)
    if (body is None) != (body_path is None):
        raise InputError("body and body_path go together (the body and the file to save it to)")
    if not sheets:
        raise InputError("no sheets to write")
    if suffix == ".png":
        for s in sheets:
            w, h = raster_size_px(s, dpi)
            if w * h > MAX_PIXELS:
                raise InputError(f"{w} x {h} pixels at {dpi} dpi is too large; use a lower dpi")
    paths = [path] if suffix == ".pdf" or len(sheets) == 1 else [
        path.with_name(f"{path.stem}-{i}{path.suffix}") for i in range(1, len(sheets) + 1)]
    extra = [Path(body_path)] if body_path is not None else []
    if extra and extra[0].resolve() in {p.resolve() for p in paths}:
        raise InputError(f"the body file {extra[0]} would replace the sheet of the same name")
    check_all_writable(paths + extra, overwrite, make_parents=True)  # all of them before the first is written
    if suffix == ".pdf":
        atomic_write(path, to_pdf(list(sheets)), overwrite)
    else:
        for s, p in zip(sheets, paths):
            atomic_write(p, to_svg(s) if suffix == ".svg" else to_png(s, dpi), overwrite)
    if body is not None and body_path is not None:
        paths.append(save_body(body, body_path, overwrite=overwrite))
    return paths


def generate(
    dictionary: str,
    ids: Sequence[int] | str | None,
    length_mm: float,
    out_path: str | Path,
    page: PageSpec = "A4",
    dpi: float = 300,
    layout: LayoutName = "sheet",
    *,
    overwrite: bool = False,
    body_path: str | Path | None = None,
    **options: Unpack[LayoutOptions],
) -> list[Path]:
    """Build a layout and write it to ``out_path``; the suffix picks the writer (``.svg``, ``.pdf``,
    ``.png`` at ``dpi``). Returns the files written: one for PDF (all pages) or a single page; for a
    multi-page SVG or PNG one file per page, ``name-1.svg``, ``name-2.svg``... (:func:`layout_sheets`
    then :func:`write_sheets`).

    ``layout``: ``"sheet"`` (:func:`marker_sheet`, ``ids`` required), ``"grid"`` (:func:`grid_board_sheet`,
    needs ``cols``, ``rows``, ``separation_mm``; ``ids`` optional, default ``0..``), ``"charuco"``
    (:func:`charuco_board_sheet` with ``squares_x=cols``, ``squares_y=rows``, ``square_mm`` and
    ``marker_mm=length_mm``), ``"cube"`` (:func:`cube_sheet`, six ``ids``, ``cube_mm``; with ``body_path``
    also the cube's body file, :func:`cube_marker_body` named ``"cube"``, returned last). ``ids`` may be
    text for :func:`parse_ids`. ``options``: the layout keywords (:class:`LayoutOptions`), as
    :func:`layout_sheets` takes them. A named ``page`` is turned to landscape where the layout fits only
    that way. Raises :class:`InputError` for any bad argument, before writing anything.

    >>> import tempfile, pathlib, cv2
    >>> from robosight.markers import MarkerDetector
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> [p.name for p in generate("4x4_50", "0-3", 40, folder / "markers.svg")]
    ['markers.svg']
    >>> png = generate("4x4_50", "0-3", 40, folder / "markers.png", dpi=100)[0]
    >>> image = cv2.imread(str(png))
    >>> image.shape, sorted(MarkerDetector("4x4_50")(image).ids.tolist())  # A4 at 100 dpi, markers 0..3
    ((1169, 827, 3), [0, 1, 2, 3])
    >>> [p.name for p in generate("4x4_50", "0-5", 40, folder / "cube.pdf", layout="cube", cube_mm=60,
    ...                           body_path=folder / "cube.yaml")]
    ['cube.pdf', 'cube.yaml']
    """
    path = Path(out_path)
    _output_suffix(path, dpi)
    if body_path is not None and layout != "cube":
        raise InputError(f"body_path is for the cube layout (its body file), not '{layout}'")
    sheets = layout_sheets(dictionary, ids, length_mm, layout, page, **options)
    body = None
    if body_path is not None:  # the cube layout, laid out: its ids and cube_mm were given and checked
        body = cube_marker_body(dictionary, cast("Sequence[int] | str", ids), float(length_mm) / 1000,
                                float(cast(float, options.get("cube_mm"))) / 1000)
    return write_sheets(sheets, path, dpi, overwrite=overwrite, body=body, body_path=body_path)
