"""The cube: the cross-shaped net of six markers to print, cut and fold (:func:`cube_sheet`), and the
poses of its markers once folded (:func:`cube_body`; as a body to save as a body file:
:func:`cube_marker_body`)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from robosight.errors import InputError
from robosight.geometry import Transform
from robosight.markers.body import MarkerBody
from robosight.markers.dictionary import canonical_name, get_dictionary
from robosight.markers.printing.checks import (
    PageSpec,
    no_repeats,
    parse_ids,
    require_non_negative,
    require_positive,
    require_quiet_zone,
    validate_ids,
)
from robosight.markers.printing.metrics import CAP_HEIGHT_EM, fmt_mm, text_width_mm
from robosight.markers.printing.parts import (
    FOOTER_MM,
    fit_label,
    footer,
    marker_rects,
    place_on_page,
)
from robosight.markers.printing.sheet import (
    LABEL_MM,
    Line,
    PlacedMarker,
    Rect,
    Sheet,
    Text,
)

#: Cube faces, by the cube-frame axis of their outward normal; ``ids`` of a cube are given in this order.
CUBE_FACES: tuple[str, ...] = ("+x", "-x", "+y", "-y", "+z", "-z")


# ----- the cube ------------------------------------------------------------------------------------------
# The cross-shaped net, in face units on the page (column, row; row down), and the face each one folds
# onto. Folding keeps the printed side out: every face turns 90 degrees away from the viewer about its
# hinge with its parent, the centre face (+z) staying put.
#
#          [+y]
#     [-x] [+z] [+x]
#          [-y]
#          [-z]
_NET: dict[str, tuple[int, int, str | None]] = {
    "+z": (1, 1, None),
    "+y": (1, 0, "+z"),
    "-x": (0, 1, "+z"),
    "+x": (2, 1, "+z"),
    "-y": (1, 2, "+z"),
    "-z": (1, 3, "-y"),
}


def _rot90(axis: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation by +90 degrees about unit ``axis``: R v = (a.v) a + a x v."""
    a = axis / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.outer(a, a) + k


def _net_centre_m(face: str, cube_m: float) -> NDArray[np.float64]:
    """Face centre in the flat net frame: x right, y up the page, z out of the printed side, metres."""
    col, row, _ = _NET[face]
    return np.array([col * cube_m, -row * cube_m, 0.0])


def _fold(face: str, cube_m: float) -> NDArray[np.float64]:
    """4x4 taking flat-net coordinates of a point on ``face`` to its folded position (still in the net
    frame, the centre face fixed)."""
    parent = _NET[face][2]
    if parent is None:
        return np.eye(4)
    p_c, c_c = _net_centre_m(parent, cube_m), _net_centre_m(face, cube_m)
    u = (c_c - p_c) / cube_m  # in-page direction from the parent to this face
    hinge = (p_c + c_c) / 2
    rot = _rot90(np.cross([0.0, 0.0, 1.0], u))  # turns u into -z: away from the viewer
    fold = np.eye(4)
    fold[:3, :3] = rot
    fold[:3, 3] = hinge - rot @ hinge
    return _fold(parent, cube_m) @ fold


def cube_body(ids: Sequence[int], length_m: float, cube_m: float) -> dict[int, NDArray[np.float64]]:
    """``T_cube_marker`` (4x4, metres) of each of the six markers of :func:`cube_sheet`, keyed by id.

    ``ids`` are given in :data:`CUBE_FACES` order (+x, -x, +y, -y, +z, -z: the cube-frame axis each face's
    outward normal points along). Cube frame: origin at the cube centre; the +z face is the centre of the
    printed cross, +y above it, -x left, +x right, -y below and -z below that; x and y of the cube frame
    are right and up as the +z face is printed. Marker frame: origin at the marker centre (= face centre),
    x right and y up as printed, z out of the face. Raises :class:`InputError` unless there are six
    distinct ids and ``0 < length_m < cube_m``.
    """
    id_list = _cube_ids(ids)
    cube = require_positive("cube_m", cube_m)
    length = require_positive("length_m", length_m)
    if length >= cube:
        raise InputError(f"marker length {length} m does not fit on a {cube} m cube face")
    t_cube_net = np.eye(4)
    t_cube_net[:3, 3] = [-cube, cube, cube / 2]  # cube centre: c/2 behind the +z face, at (c, -c) in the net
    out: dict[int, NDArray[np.float64]] = {}
    for face, mid in zip(CUBE_FACES, id_list):
        t_net_marker = np.eye(4)
        t_net_marker[:3, 3] = _net_centre_m(face, cube)
        t = t_cube_net @ _fold(face, cube) @ t_net_marker
        t[:3, :3] = np.round(t[:3, :3])  # exact quarter turns; removes 1e-17 noise
        out[mid] = t
    return out


def cube_marker_body(dictionary: str, ids: Sequence[int] | str, length_m: float, cube_m: float,
                     name: str = "cube") -> MarkerBody:
    """The folded cube of :func:`cube_sheet` as a :class:`~robosight.markers.MarkerBody` named ``name``:
    each marker at its :func:`cube_body` pose (cube frame: origin at the cube centre, axes as there) with
    black square ``length_m``. Save it with :func:`~robosight.markers.save_body` to get the body file that
    ``MarkerBody`` pose solving reads. Raises :class:`InputError` as :func:`cube_body` does, and for ids
    not in ``dictionary``."""
    id_list = validate_ids(canonical_name(dictionary), _cube_ids(ids))
    poses = cube_body(id_list, length_m, cube_m)
    length = float(length_m)
    return MarkerBody(name, dictionary, {mid: (Transform.of_rigid(T), length) for mid, T in poses.items()})


def _cube_ids(ids: Sequence[int] | str) -> list[int]:
    if isinstance(ids, str):
        ids = parse_ids(ids)
    id_list = [int(i) for i in ids]
    if len(id_list) != 6:
        raise InputError(f"a cube needs 6 marker ids (faces {', '.join(CUBE_FACES)}), got {len(id_list)}")
    no_repeats(id_list)
    return id_list


def cube_sheet(
    dictionary: str,
    ids: Sequence[int] | str,
    length_mm: float,
    cube_mm: float,
    page: PageSpec = "A4",
    margin_mm: float = 10.0,
    quiet_zone_cells: float = 1.0,
) -> Sheet:
    """The cross-shaped net of a ``cube_mm`` cube with one ``length_mm`` marker centred on each face,
    solid cut outline and dashed fold lines; fold the printed side out. ``ids`` in :data:`CUBE_FACES`
    order; the poses of the folded markers are :func:`cube_body`. Raises :class:`InputError` when the
    marker and its quiet zone don't fit a face or the net doesn't fit the page."""
    name = canonical_name(dictionary)
    id_list = validate_ids(name, _cube_ids(ids))
    length = require_positive("length_mm", length_mm)
    cube = require_positive("cube_mm", cube_mm)
    cells = get_dictionary(name).markerSize + 2
    zone = length * (1 + 2 * require_quiet_zone(quiet_zone_cells) / cells)
    if zone > cube:
        raise InputError(f"a {fmt_mm(length)} mm marker with its quiet zone needs {zone:.1f} mm but the cube face "
                         f"is {fmt_mm(cube)} mm; use a smaller marker or a larger cube")
    margin = require_non_negative("margin_mm", margin_mm)
    title = f"cube {fmt_mm(cube)} mm, {name} markers {fmt_mm(length)} mm, ids {','.join(map(str, id_list))}"
    need_w, need_h = 3 * cube, 4 * cube + 2 * LABEL_MM
    pw, ph = place_on_page(f"the net of a {fmt_mm(cube)} mm cube", need_w, need_h, page, margin, "a smaller cube")
    area_w, area_h = pw - 2 * margin, ph - 2 * margin - FOOTER_MM
    x0 = margin + (area_w - need_w) / 2
    y0 = margin + (area_h - need_h) / 2
    rects: list[Rect] = []
    placed: list[PlacedMarker] = []
    texts: list[Text] = []
    lines: list[Line] = []
    occupied = {(col, row) for col, row, _ in _NET.values()}
    gap = (cube - length) / 2
    for face, mid in zip(CUBE_FACES, id_list):
        col, row, _ = _NET[face]
        fx, fy = x0 + col * cube, y0 + row * cube
        mx, my = fx + gap, fy + gap
        rects.extend(marker_rects(name, mid, mx, my, length))
        placed.append(PlacedMarker(name, mid, (fx + cube / 2, fy + cube / 2), length))
        room = (cube - zone) / 2  # white below the quiet zone, inside the face
        label = fit_label(f"{face}  #{mid}", cube - 2.0)
        if label is not None and room >= 1.5:
            size = min(label.size_mm, 0.7 * room / CAP_HEIGHT_EM)
            texts.append(Text(fx + cube / 2, fy + cube - (room - CAP_HEIGHT_EM * size) / 2, label.text, size,
                              "middle"))
        # each edge: fold line if the neighbour across it is in the net, else cut line
        for (dc, dr), (ax, ay, bx, by) in (((0, -1), (0, 0, 1, 0)), ((0, 1), (0, 1, 1, 1)),
                                           ((-1, 0), (0, 0, 0, 1)), ((1, 0), (1, 0, 1, 1))):
            neighbour = (col + dc, row + dr) in occupied
            if neighbour and (dc, dr) in ((0, -1), (-1, 0)):
                continue  # shared edge: drawn once, by the face above / to the left
            seg = (fx + ax * cube, fy + ay * cube, fx + bx * cube, fy + by * cube)
            lines.append(Line(*seg, 0.25, 0.45, (2.0, 1.5)) if neighbour else Line(*seg, 0.25))
    texts.append(Text(x0 + need_w / 2, y0 + 4 * cube + 1.5 * LABEL_MM, title,
                      min(LABEL_MM, need_w * 1000 / text_width_mm(title, 1000.0)), "middle"))
    fl, ft = footer(pw, ph, margin, "robosight cube net: cut the solid outline, fold the dashed lines "
                                     "printed side out; print at 100 % (actual size)")
    return Sheet(pw, ph, tuple(rects), tuple(lines + fl), tuple(texts + ft), tuple(placed))
