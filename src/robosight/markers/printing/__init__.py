"""Printable markers, boards and cube nets at exact physical scale: SVG, PDF and PNG.

A :class:`Sheet` is one page of vector items in **millimetres**, origin at the page's top-left corner,
x to the right and y *down* the page (as SVG and OpenCV images count). Layout functions build sheets
(pure, no I/O); writers turn a sheet into a file's content:

* :func:`to_svg` -- ``width="210mm" height="297mm"`` with a viewBox in mm, so 1 user unit = 1 mm;
* :func:`to_pdf` -- vector PDF, 1 mm = 72/25.4 pt, filled rectangles (``re f``) and Helvetica text,
  several pages in one file, ``/PrintScaling /None`` so viewers don't shrink it to fit;
* :func:`render_gray` / :func:`to_png` -- a raster at ``dpi``, ``round(mm / 25.4 * dpi)`` pixels a side,
  the PNG tagged with its resolution.

A marker's ``length_mm`` is the outer side of its black square (OpenCV's marker length), the black
border included. Each marker has a white quiet zone ``quiet_zone_cells`` cells wide, corner cut marks just
outside that zone and an ID label below. Print at 100 % / "actual size"; every page carries a scale bar
to check the printer with a ruler.

The parts: :mod:`~.sheet` (the layout model), :mod:`~.checks` (numbers, pages, IDs), :mod:`~.metrics`
(text widths, number formats), :mod:`~.parts` (building blocks), :mod:`~.layouts` (marker sheets and
boards), :mod:`~.cube` (the cube net), the writers :mod:`~.svg`, :mod:`~.pdf` and :mod:`~.png`, and
:mod:`~.generate` (:func:`generate`: a layout written to a file in one call; :func:`layout_sheets` and
:func:`write_sheets`, its two steps).

A named page (``"A4"``) is used upright when the layout fits it so, else turned (landscape) when it fits
only that way; a page given as ``(width_mm, height_mm)`` is used as given.
"""

from robosight.markers.printing.checks import (
    MAX_PAGE_MM,
    MIN_PAGE_MM,
    PAGE_SIZES,
    PageSpec,
    page_orientations,
    page_size_mm,
    parse_ids,
    validate_ids,
)
from robosight.markers.printing.cube import (
    CUBE_FACES,
    cube_body,
    cube_marker_body,
    cube_sheet,
)
from robosight.markers.printing.generate import (
    LayoutName,
    LayoutOptions,
    generate,
    layout_sheets,
    write_sheets,
)
from robosight.markers.printing.layouts import (
    charuco_black_squares,
    charuco_board_sheet,
    grid_board_sheet,
    marker_sheet,
)
from robosight.markers.printing.metrics import (
    text_width_mm,
)
from robosight.markers.printing.parts import (
    marker_cells,
    marker_rects,
)
from robosight.markers.printing.pdf import (
    to_pdf,
)
from robosight.markers.printing.png import (
    raster_size_px,
    render_gray,
    to_png,
)
from robosight.markers.printing.sheet import (
    MM_PER_INCH,
    PT_PER_MM,
    Line,
    PlacedMarker,
    Rect,
    Sheet,
    Text,
)
from robosight.markers.printing.svg import (
    to_svg,
)

__all__ = [
    "CUBE_FACES",
    "LayoutName",
    "LayoutOptions",
    "Line",
    "MAX_PAGE_MM",
    "MIN_PAGE_MM",
    "MM_PER_INCH",
    "PAGE_SIZES",
    "PT_PER_MM",
    "PageSpec",
    "PlacedMarker",
    "Rect",
    "Sheet",
    "Text",
    "charuco_black_squares",
    "charuco_board_sheet",
    "cube_body",
    "cube_marker_body",
    "cube_sheet",
    "generate",
    "grid_board_sheet",
    "layout_sheets",
    "marker_cells",
    "marker_rects",
    "marker_sheet",
    "page_orientations",
    "page_size_mm",
    "parse_ids",
    "raster_size_px",
    "render_gray",
    "text_width_mm",
    "to_pdf",
    "to_png",
    "to_svg",
    "validate_ids",
    "write_sheets",
]
