"""Printable markers, boards and cube nets: sizes measured on the rendered output, not assumed."""

from __future__ import annotations

import itertools
import re
import shutil
import struct
import subprocess
import xml.etree.ElementTree as ET
import zlib

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robosight.errors import InputError
from robosight.markers.dictionary import get_dictionary
from robosight.markers.generate import (
    CUBE_FACES,
    PT_PER_MM,
    Rect,
    Sheet,
    charuco_board_sheet,
    cube_body,
    cube_sheet,
    generate,
    grid_board_sheet,
    marker_cells,
    marker_rects,
    marker_sheet,
    page_size_mm,
    parse_ids,
    render_gray,
    to_pdf,
    to_png,
    to_svg,
)

DICT = "6x6_250"
SVG_NS = "{http://www.w3.org/2000/svg}"


def _detect(gray: np.ndarray, dictionary: str = DICT) -> dict[int, np.ndarray]:
    """id -> (4, 2) sub-pixel corners (pixel-centre convention), straight from OpenCV's detector."""
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    corners, ids, _ = cv2.aruco.ArucoDetector(get_dictionary(dictionary), params).detectMarkers(gray)
    if ids is None:
        return {}
    return {int(i): c.reshape(4, 2).astype(np.float64) for i, c in zip(ids.ravel(), corners)}


def _px_to_mm(uv: np.ndarray, dpi: float) -> np.ndarray:
    """Pixel-centre coordinates -> page millimetres (pixel u covers [u - 0.5, u + 0.5])."""
    return (np.asarray(uv) + 0.5) * 25.4 / dpi


def _side_mm(corners_px: np.ndarray, dpi: float) -> np.ndarray:
    return np.linalg.norm(corners_px - np.roll(corners_px, -1, axis=0), axis=1) * 25.4 / dpi


def _board_only(sheet: Sheet, width_mm: float, height_mm: float) -> Sheet:
    """The sheet's black rectangles moved so the board origin is at (0, 0), on a board-sized page."""
    ox, oy = sheet.board_origin_mm
    return Sheet(width_mm, height_mm, tuple(Rect(r.x_mm - ox, r.y_mm - oy, r.w_mm, r.h_mm) for r in sheet.rects))


# ----- single markers: geometry measured on the raster ---------------------------------------------
def test_png_markers_are_detected_with_their_ids_and_measure_length_mm_at_600_dpi():
    ids, length, dpi = [3, 17, 42], 30.0, 600
    (sheet,) = marker_sheet(DICT, ids, length, page=(150, 130))
    img = render_gray(sheet, dpi)
    assert img.shape == (round(130 / 25.4 * dpi), round(150 / 25.4 * dpi))
    found = _detect(img)
    assert sorted(found) == ids
    for m in sheet.markers:
        c = found[m.marker_id]
        # side from sub-pixel corners, and the corners themselves where the layout put them (TL first:
        # printed upright, in OpenCV's corner order)
        assert np.abs(_side_mm(c, dpi) - length).max() < 0.1
        assert np.abs(_px_to_mm(c, dpi) - m.corners_mm()).max() < 0.1
        # the black square's extent counted in raster pixels: within one pixel (0.042 mm) of length_mm
        x0, y0 = (np.asarray(m.centre_mm) - length / 2 - 2) * dpi / 25.4
        x1, y1 = (np.asarray(m.centre_mm) + length / 2 + 2) * dpi / 25.4
        patch = img[int(y0):int(y1), int(x0):int(x1)] < 128
        cols, rows = np.flatnonzero(patch.any(axis=0)), np.flatnonzero(patch.any(axis=1))
        for extent in (cols[-1] - cols[0] + 1, rows[-1] - rows[0] + 1):
            assert abs(extent * 25.4 / dpi - length) <= 25.4 / dpi


def test_quiet_zone_around_each_marker_is_white_and_cut_marks_lie_outside_it():
    length, dpi, q = 24.0, 300, 1.5
    (sheet,) = marker_sheet(DICT, [0, 1], length, page=(150, 100), quiet_zone_cells=q)
    img = render_gray(sheet, dpi)
    s = dpi / 25.4
    cell = length / 8
    for m in sheet.markers:
        cx, cy = m.centre_mm
        half_zone = length / 2 + q * cell
        ring = img[int(round((cy - half_zone) * s)):int(round((cy + half_zone) * s)),
                   int(round((cx - half_zone) * s)):int(round((cx + half_zone) * s))].copy()
        k = int(round(q * cell * s)) - 1  # the quiet-zone band, one pixel of slack at the black edge
        ring[k:-k, k:-k] = 255
        assert ring.min() == 255, "ink inside the quiet zone"
        # cut marks: every corner of the zone has ink just outside it (diagonal neighbourhood excluded)
        for sx, sy in itertools.product((-1, 1), repeat=2):
            x, y = cx + sx * half_zone, cy + sy * half_zone
            mark = img[int((y + sy * 1.2) * s) - 1:int((y + sy * 1.2) * s) + 2,
                       int((x - 0.3) * s):int((x + 0.3) * s) + 1]
            assert mark.min() < 128


def test_markers_pack_onto_as_few_pages_as_fit_and_labels_name_id_and_size():
    sheets = marker_sheet(DICT, list(range(20)), 50.0, page="A4")
    per_page = [len(s.markers) for s in sheets]
    # 50 mm black + 2 x 6.25 mm quiet zone + cut marks: 2 columns x 3 rows on A4 with 10 mm margins
    assert per_page == [6, 6, 6, 2]
    assert [m.marker_id for s in sheets for m in s.markers] == list(range(20))
    labels = [t.text for t in sheets[0].texts]
    assert "6x6_250 #0  50.0 mm" in labels and "6x6_250 #5  50.0 mm" in labels
    assert any("page 4/4" in t.text for t in sheets[3].texts)
    for s in sheets:  # nothing leaves the printable area
        xs = [v for r in s.rects for v in (r.x_mm, r.x_mm + r.w_mm)] + [v for ln in s.lines for v in (ln.x0_mm, ln.x1_mm)]
        ys = [v for r in s.rects for v in (r.y_mm, r.y_mm + r.h_mm)] + [v for ln in s.lines for v in (ln.y0_mm, ln.y1_mm)]
        assert min(xs) >= 10 - 1e-9 and max(xs) <= 200 + 1e-9 and min(ys) >= 10 - 1e-9 and max(ys) <= 287 + 1e-9


@settings(max_examples=40, deadline=None)
@given(st.sampled_from(["4x4_50", "5x5_100", "6x6_250", "7x7_1000", "apriltag_36h11", "aruco_original"]),
       st.integers(0, 49), st.floats(5.0, 200.0))
def test_merged_rectangles_cover_exactly_the_black_cells(dictionary, marker_id, length):
    cells = marker_cells(dictionary, marker_id)
    n = cells.shape[0]
    rects = marker_rects(dictionary, marker_id, 3.0, 7.0, length)
    cover = np.zeros((n, n), int)
    cell = length / n
    for r in rects:
        c0, r0 = round((r.x_mm - 3.0) / cell), round((r.y_mm - 7.0) / cell)
        c1, r1 = round((r.x_mm + r.w_mm - 3.0) / cell), round((r.y_mm + r.h_mm - 7.0) / cell)
        cover[r0:r1, c0:c1] += 1
    assert cover.max() == 1  # no overlaps
    np.testing.assert_array_equal(cover.astype(bool), cells)
    assert len(rects) < cells.sum()  # actually merged: the border alone is 4 (n)-cell runs


# ----- SVG ---------------------------------------------------------------------------------------------------
def test_svg_is_in_millimetres_and_its_marker_rects_rebuild_opencv_bits():
    length = 50.0
    (sheet,) = marker_sheet(DICT, [17], length, page="A4")
    root = ET.fromstring(to_svg(sheet))
    assert root.tag == f"{SVG_NS}svg"
    assert (root.get("width"), root.get("height"), root.get("viewBox")) == ("210mm", "297mm", "0 0 210 297")
    group = root.find(f".//{SVG_NS}g[@id='marker-17']")
    boxes = np.array([[float(r.get(k)) for k in ("x", "y", "width", "height")] for r in group.iter(f"{SVG_NS}rect")])
    x0, y0 = boxes[:, 0].min(), boxes[:, 1].min()
    assert (boxes[:, 0] + boxes[:, 2]).max() - x0 == pytest.approx(length, abs=1e-3)
    assert (boxes[:, 1] + boxes[:, 3]).max() - y0 == pytest.approx(length, abs=1e-3)
    # sample every cell centre: covered by a rect <=> black in OpenCV's one-pixel-per-cell marker
    d = get_dictionary(DICT)
    n = d.markerSize + 2
    truth = cv2.aruco.generateImageMarker(d, 17, n) < 128
    cell = length / n
    centres = (np.arange(n) + 0.5) * cell
    covered = np.zeros((n, n), bool)
    for i, j in itertools.product(range(n), range(n)):
        u, v = x0 + centres[j], y0 + centres[i]
        covered[i, j] = bool(np.any((boxes[:, 0] <= u) & (u <= boxes[:, 0] + boxes[:, 2])
                                    & (boxes[:, 1] <= v) & (v <= boxes[:, 1] + boxes[:, 3])))
    np.testing.assert_array_equal(covered, truth)
    texts = [t.text for t in root.iter(f"{SVG_NS}text")]
    assert "6x6_250 #17  50.0 mm" in texts


def test_svg_on_letter_paper_says_its_size_in_mm():
    (sheet,) = marker_sheet(DICT, [0], 40.0, page="letter")
    root = ET.fromstring(to_svg(sheet))
    assert (root.get("width"), root.get("height")) == ("215.9mm", "279.4mm")


# ----- PDF ---------------------------------------------------------------------------------------------------
def _pdf_objects(pdf: bytes) -> dict[int, bytes]:
    """Checks the xref table points at every object, then returns {number: body}."""
    startxref = int(re.search(rb"startxref\s+(\d+)\s+%%EOF\s*$", pdf).group(1))
    assert pdf[startxref:startxref + 4] == b"xref"
    m = re.match(rb"xref\n0 (\d+)\n", pdf[startxref:])
    count = int(m.group(1))
    table = pdf[startxref + m.end():startxref + m.end() + 20 * count]
    entries = [table[i:i + 20] for i in range(0, len(table), 20)]
    assert entries[0] == b"0000000000 65535 f \n"
    objects = {}
    for num, entry in enumerate(entries[1:], start=1):
        offset = int(entry[:10])
        assert entry[10:] == b" 00000 n \n"
        assert pdf[offset:].startswith(f"{num} 0 obj".encode()), f"xref entry {num} points at the wrong byte"
        end = pdf.index(b"endobj", offset)
        objects[num] = pdf[offset:end]
    assert re.search(rb"/Size (\d+)", pdf[startxref:]).group(1) == str(count).encode()
    return objects


def test_pdf_has_exact_a4_mediabox_valid_xref_and_one_page_per_sheet():
    sheets = marker_sheet(DICT, list(range(8)), 50.0, page="A4")
    pdf = to_pdf(sheets)
    assert pdf.startswith(b"%PDF-")
    objects = _pdf_objects(pdf)
    boxes = [tuple(map(float, m)) for m in re.findall(rb"/MediaBox \[0 0 ([\d.]+) ([\d.]+)\]", pdf)]
    assert len(boxes) == len(sheets) == 2
    for w, h in boxes:
        assert w == pytest.approx(595.28, abs=0.01) and h == pytest.approx(841.89, abs=0.01)
    assert re.search(rb"/Count 2\b", pdf)
    assert b"/BaseFont /Helvetica" in pdf
    streams = [zlib.decompress(re.search(rb"stream\n(.*)\nendstream", body, re.S).group(1))
               for body in objects.values() if b"stream" in body]
    assert len(streams) == 2
    content = streams[0].decode("latin-1")
    assert content.count(" re\n") == len(sheets[0].rects) and "\nf\n" in content
    assert "(6x6_250 #0  50.0 mm) Tj" in content
    # a rectangle's numbers are the layout's millimetres in points, y measured from the bottom
    r = sheets[0].rects[0]
    x, y, w, h = map(float, re.search(r"([\d.]+) ([\d.]+) ([\d.]+) ([\d.]+) re", content).groups())
    assert (x, w, h) == pytest.approx((r.x_mm * PT_PER_MM, r.w_mm * PT_PER_MM, r.h_mm * PT_PER_MM), abs=1e-3)
    assert y == pytest.approx((297 - r.y_mm - r.h_mm) * PT_PER_MM, abs=1e-3)


@pytest.mark.skipif(shutil.which("pdftoppm") is None,
                    reason="pdftoppm (poppler-utils) not installed: cannot rasterise the PDF independently")
def test_pdf_rasterised_by_poppler_shows_markers_of_length_mm(tmp_path):
    ids, length, dpi = [5, 9, 200], 40.0, 400
    sheets = marker_sheet(DICT, ids, length, page=(160, 120))
    assert len(sheets) == 2
    pdf = tmp_path / "m.pdf"
    pdf.write_bytes(to_pdf(sheets))
    subprocess.run(["pdftoppm", "-r", str(dpi), "-gray", "-png", str(pdf), str(tmp_path / "page")],
                   check=True, capture_output=True, timeout=60)
    pages = sorted(tmp_path.glob("page-*.png"))
    assert len(pages) == 2
    for sheet, page in zip(sheets, pages):
        img = cv2.imread(str(page), cv2.IMREAD_GRAYSCALE)
        assert img.shape == (round(120 / 25.4 * dpi), round(160 / 25.4 * dpi))
        found = _detect(img)
        assert sorted(found) == [m.marker_id for m in sheet.markers]
        for m in sheet.markers:
            assert np.abs(_side_mm(found[m.marker_id], dpi) - length).max() < 0.2
            assert np.abs(_px_to_mm(found[m.marker_id], dpi) - m.corners_mm()).max() < 0.2


# ----- boards against OpenCV's own ---------------------------------------------------------------------------
def test_grid_board_matches_opencv_gridboard_ids_positions_and_pixels():
    cols, rows, length, sep, first = 3, 2, 30.0, 6.0, 5
    sheet = grid_board_sheet(DICT, cols, rows, length, sep, first_id=first, page=(150, 120))
    board = cv2.aruco.GridBoard((cols, rows), length / 1000, sep / 1000, get_dictionary(DICT),
                                np.arange(first, first + cols * rows))
    obj_mm = {int(i): np.asarray(p)[:, :2] * 1000 for i, p in zip(board.getIds().ravel(), board.getObjPoints())}
    # our page, detected: corners in the board frame (mm from board_origin_mm) = OpenCV's object points
    dpi = 600
    found = _detect(render_gray(sheet, dpi))
    assert sorted(found) == sorted(obj_mm)
    for i, c in found.items():
        assert np.abs(_px_to_mm(c, dpi) - sheet.board_origin_mm - obj_mm[i]).max() < 0.1
    # OpenCV's board image at 10 px/mm, detected the same way, gives the same marker centres
    bw, bh = cols * length + (cols - 1) * sep, rows * length + (rows - 1) * sep
    k, margin = 10, 40
    ref = board.generateImage((int(bw * k) + 2 * margin, int(bh * k) + 2 * margin), marginSize=margin, borderBits=1)
    ref_found = _detect(ref)
    assert sorted(ref_found) == sorted(found)
    for i in found:
        ours = _px_to_mm(found[i], dpi).mean(axis=0) - sheet.board_origin_mm
        theirs = (ref_found[i].mean(axis=0) + 0.5 - margin) / k
        assert np.abs(ours - theirs).max() < 0.15
    # and pixel by pixel at the same scale: differences only as one-pixel slivers at edges (rounding)
    ours_img = render_gray(_board_only(sheet, bw, bh), 25.4 * k) > 127
    ref_img = board.generateImage((int(bw * k), int(bh * k)), marginSize=0, borderBits=1) > 127
    diff = (ours_img != ref_img).astype(np.uint8)
    assert diff.mean() < 0.02 and cv2.erode(diff, np.ones((3, 3), np.uint8)).sum() == 0


@pytest.mark.parametrize("legacy", [False, True])
def test_charuco_board_matches_opencv_charucoboard_squares_ids_and_corners(legacy):
    sx, sy, square, marker = 5, 4, 20.0, 15.0  # even rows: the legacy flag changes the pattern
    sheet = charuco_board_sheet(DICT, sx, sy, square, marker, legacy_pattern=legacy, page=(150, 130))
    board = cv2.aruco.CharucoBoard((sx, sy), square / 1000, marker / 1000, get_dictionary(DICT))
    board.setLegacyPattern(legacy)
    other = cv2.aruco.CharucoBoard((sx, sy), square / 1000, marker / 1000, get_dictionary(DICT))
    other.setLegacyPattern(not legacy)
    k = 10
    size_px = (int(sx * square * k), int(sy * square * k))
    ours_img = render_gray(_board_only(sheet, sx * square, sy * square), 25.4 * k) > 127
    ref_img = board.generateImage(size_px, marginSize=0, borderBits=1) > 127
    diff = (ours_img != ref_img).astype(np.uint8)
    assert diff.mean() < 0.02 and cv2.erode(diff, np.ones((3, 3), np.uint8)).sum() == 0
    wrong = other.generateImage(size_px, marginSize=0, borderBits=1) > 127
    assert (ours_img != wrong).mean() > 0.2  # the comparison does tell the two patterns apart
    # OpenCV's ChArUco detector on our page: every inner corner found, where the board says it is
    dpi = 400
    img = render_gray(sheet, dpi)
    corners, corner_ids, marker_corners, marker_ids = cv2.aruco.CharucoDetector(board).detectBoard(img)
    assert corner_ids is not None and len(corner_ids) == (sx - 1) * (sy - 1)
    expected = board.getChessboardCorners()[corner_ids.ravel(), :2] * 1000
    assert np.abs(_px_to_mm(corners.reshape(-1, 2), dpi) - sheet.board_origin_mm - expected).max() < 0.1
    obj = {int(i): np.asarray(p)[:, :2] * 1000 for i, p in zip(board.getIds().ravel(), board.getObjPoints())}
    assert sorted(marker_ids.ravel().tolist()) == sorted(obj) == sorted(m.marker_id for m in sheet.markers)
    for i, c in zip(marker_ids.ravel(), marker_corners):
        assert np.abs(_px_to_mm(c.reshape(4, 2), dpi) - sheet.board_origin_mm - obj[int(i)]).max() < 0.15


def test_board_ids_can_be_given_explicitly_like_opencv_boards():
    ids = [40, 7, 19, 3]
    sheet = grid_board_sheet(DICT, 2, 2, 25.0, 5.0, ids=ids, page=(120, 110))
    assert [m.marker_id for m in sheet.markers] == ids
    found = _detect(render_gray(sheet, 300))
    order = sorted(found, key=lambda i: (round(found[i][:, 1].mean() / 50), found[i][:, 0].mean()))
    assert order == ids  # row-major from the top-left, as GridBoard places ids[k]
    with pytest.raises(InputError, match="4 markers but 3 ids"):
        grid_board_sheet(DICT, 2, 2, 25.0, 5.0, ids=[1, 2, 3])


# ----- the cube ----------------------------------------------------------------------------------------------
CUBE_IDS = [10, 11, 12, 13, 14, 15]


def test_cube_body_is_six_rotations_on_the_faces_with_z_out():
    cube_m = 0.05
    body = cube_body(CUBE_IDS, 0.03, cube_m)
    assert list(body) == CUBE_IDS
    axes = {"+x": [1, 0, 0], "-x": [-1, 0, 0], "+y": [0, 1, 0], "-y": [0, -1, 0], "+z": [0, 0, 1], "-z": [0, 0, -1]}
    for face, mid in zip(CUBE_FACES, CUBE_IDS):
        t = body[mid]
        r, p = t[:3, :3], t[:3, 3]
        np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(r) == pytest.approx(1.0)
        np.testing.assert_array_equal(t[3], [0, 0, 0, 1])
        np.testing.assert_allclose(p, np.multiply(axes[face], cube_m / 2), atol=1e-12)
        np.testing.assert_allclose(r[:, 2], axes[face], atol=1e-12)  # z out of the face


def test_cube_net_folds_shut_every_edge_meets_its_neighbour():
    cube_mm = 50.0
    sheet = cube_sheet(DICT, CUBE_IDS, 30.0, cube_mm)
    body = cube_body(CUBE_IDS, 0.03, cube_mm / 1000)
    h = cube_mm / 2 / 1000
    corners = {face: [] for face in CUBE_FACES}
    for face, mid in zip(CUBE_FACES, CUBE_IDS):
        for x, y in itertools.product((-h, h), repeat=2):
            corners[face].append(tuple(np.round(body[mid] @ [x, y, 0, 1], 9)[:3]))
    # the 24 face corners land on the 8 cube vertices, 3 faces each
    vertices = [v for vs in corners.values() for v in vs]
    assert sorted(set(vertices)) == sorted(itertools.product((-h, h), repeat=3))
    assert all(vertices.count(v) == 3 for v in set(vertices))
    # each of the 12 cube edges is bordered by exactly two faces
    edges = [frozenset(e) for vs in corners.values() for e in itertools.combinations(vs, 2)
             if np.isclose(np.linalg.norm(np.subtract(*e)), 2 * h)]
    assert len(set(edges)) == 12 and all(edges.count(e) == 2 for e in set(edges))
    # faces side by side in the printed net share their hinge point for point: a point of the paper on
    # the fold line lands at the same place of the cube from either face (page y is down, marker y up)
    placed = {m.marker_id: np.asarray(m.centre_mm) for m in sheet.markers}
    hinges = 0
    for a, b in itertools.combinations(CUBE_IDS, 2):
        d = placed[b] - placed[a]
        if not np.isclose(np.abs(d).max(), cube_mm) or not np.isclose(np.abs(d).min(), 0):
            continue
        hinges += 1
        mid_edge = placed[a] + d / 2
        along = np.array([d[1], -d[0]]) / cube_mm * (cube_mm / 2)
        for p in (mid_edge, mid_edge + along * 0.9, mid_edge - along * 0.6):
            pts = []
            for mid in (a, b):
                u, v = (p - placed[mid]) / 1000
                pts.append(body[mid] @ [u, -v, 0, 1])
            np.testing.assert_allclose(pts[0], pts[1], atol=1e-12)
    assert hinges == 5  # a cross-shaped net has 5 folds


def test_cube_sheet_prints_each_id_on_its_face_detectably():
    length, cube, dpi = 30.0, 50.0, 300
    sheet = cube_sheet(DICT, CUBE_IDS, length, cube)
    found = _detect(render_gray(sheet, dpi))
    assert sorted(found) == CUBE_IDS
    for m in sheet.markers:
        assert np.abs(_px_to_mm(found[m.marker_id], dpi) - m.corners_mm()).max() < 0.2
    centres = {m.marker_id: m.centre_mm for m in sheet.markers}
    # the +z face is the middle of the cross, +y above it, -x left, +x right, -y and -z below
    zx, zy = centres[CUBE_IDS[4]]
    expected = {"+x": (cube, 0), "-x": (-cube, 0), "+y": (0, -cube), "-y": (0, cube), "+z": (0, 0), "-z": (0, 2 * cube)}
    for face, mid in zip(CUBE_FACES, CUBE_IDS):
        assert centres[mid] == pytest.approx((zx + expected[face][0], zy + expected[face][1]))
    fold = [ln for ln in sheet.lines if ln.dash_mm]
    assert len(fold) == 5


@pytest.mark.parametrize("kwargs, message", [
    (dict(ids=[1, 2, 3, 4, 5]), "6 marker ids"),
    (dict(ids=[1, 2, 3, 4, 5, 5]), "listed twice"),
    (dict(length_mm=45.0), "quiet zone"),
    (dict(cube_mm=80.0), "page"),
    (dict(ids=[0, 1, 2, 3, 4, 250]), "not in dictionary"),
])
def test_cube_sheet_rejects_bad_ids_and_sizes(kwargs, message):
    args = dict(dictionary=DICT, ids=CUBE_IDS, length_mm=30.0, cube_mm=50.0) | kwargs
    with pytest.raises(InputError, match=message):
        cube_sheet(**args)


# ----- input parsing and checks -----------------------------------------------------------------------------
@pytest.mark.parametrize("text, expected", [
    ("0-19,25,30-32", list(range(20)) + [25, 30, 31, 32]),
    ("5", [5]),
    (" 1, 2 ,3 ", [1, 2, 3]),
    ("7-7", [7]),
    ("9,3,4-5", [9, 3, 4, 5]),
])
def test_parse_ids_accepts_numbers_and_ranges(text, expected):
    assert parse_ids(text) == expected


@pytest.mark.parametrize("text, message", [
    ("", "expected text"),
    ("   ", "expected text"),
    ("a", "not a number"),
    ("1-", "not a number"),
    ("-3", "not a number"),
    ("1,,2", "not a number"),
    ("1;2", "not a number"),
    ("1.5", "not a number"),
    ("5-3", "backwards"),
    ("1,1", "listed twice"),
    ("0-3,2", "listed twice"),
])
def test_parse_ids_rejects_malformed_text(text, message):
    with pytest.raises(InputError, match=message):
        parse_ids(text)


def test_parse_ids_checks_ids_against_the_dictionary():
    assert parse_ids("245-249", DICT) == [245, 246, 247, 248, 249]
    with pytest.raises(InputError, match=r"250 is not in dictionary 6x6_250 \(valid ids: 0-249\)"):
        parse_ids("0-300", DICT)
    assert parse_ids("999", "4x4_1000") == [999]


@pytest.mark.parametrize("kwargs, message", [
    (dict(length_mm=0), "length_mm must be a positive"),
    (dict(length_mm=-5), "length_mm must be a positive"),
    (dict(length_mm=float("nan")), "length_mm must be a positive"),
    (dict(length_mm=300.0), "does.*fit|needs"),
    (dict(page="A7"), "unknown page size 'A7'"),
    (dict(page=(0, 100)), "page width_mm"),
    (dict(page="oops-size"), "unknown page size"),
    (dict(dictionary="6x6_251"), "valid names: .*6x6_250"),
    (dict(ids=[]), "no marker ids"),
    (dict(ids=[-1]), "not in dictionary"),
    (dict(quiet_zone_cells=0.5), "at least 1"),
    (dict(margin_mm=-1), "margin_mm"),
])
def test_marker_sheet_rejects_bad_sizes_pages_and_names(kwargs, message):
    args = dict(dictionary=DICT, ids=[0, 1], length_mm=50.0) | kwargs
    with pytest.raises(InputError, match=message):
        marker_sheet(**args)


def test_largest_marker_that_fits_fits_and_one_more_mm_does_not():
    # A4, 10 mm margins: 190 mm wide; slot = zone + 2 x 4 mm cut marks, zone = 1.25 x length (6x6, 1 cell)
    assert len(marker_sheet(DICT, [0], 145.5)[0].markers) == 1
    with pytest.raises(InputError, match="larger page"):
        marker_sheet(DICT, [0], 146.6)


def test_page_sizes_by_name_and_by_millimetres():
    assert page_size_mm("A4") == (210.0, 297.0) and page_size_mm("letter") == (215.9, 279.4)
    assert page_size_mm((100, 50.5)) == (100.0, 50.5)
    with pytest.raises(InputError):
        page_size_mm((100,))


@pytest.mark.parametrize("call, message", [
    (lambda: charuco_board_sheet(DICT, 5, 4, 20.0, 20.0), "smaller than square_mm"),
    (lambda: charuco_board_sheet(DICT, 1, 4, 20.0, 15.0), "squares_x"),
    (lambda: charuco_board_sheet("4x4_50", 11, 11, 15.0, 10.0), "not in dictionary"),  # 60 markers > 50
    (lambda: grid_board_sheet(DICT, 3, 2, 30.0, 0.0), "separation_mm"),
    (lambda: grid_board_sheet(DICT, 3, 2, 30.0, 5.0, first_id=248), "not in dictionary"),
    (lambda: grid_board_sheet(DICT, 10, 10, 30.0, 5.0), "needs .* mm but the page"),
])
def test_board_sheets_reject_impossible_boards(call, message):
    with pytest.raises(InputError, match=message):
        call()


# ----- generate(): the CLI's entry point -------------------------------------------------------------------
def test_generate_picks_the_writer_by_suffix_and_names_pages(tmp_path):
    svgs = generate(DICT, "0-7", 50.0, tmp_path / "out" / "m.svg")
    assert [p.name for p in svgs] == ["m-1.svg", "m-2.svg"]
    assert all(ET.parse(p).getroot().get("width") == "210mm" for p in svgs)
    (pdf,) = generate(DICT, "0-7", 50.0, tmp_path / "m.pdf")
    assert pdf.read_bytes().startswith(b"%PDF-") and len(_pdf_objects(pdf.read_bytes())) == 3 + 2 * 2
    (png,) = generate(DICT, [3], 20.0, tmp_path / "m.png", page="A5", dpi=200)
    data = png.read_bytes()
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_GRAYSCALE)
    assert img.shape == (round(210 / 25.4 * 200), round(148 / 25.4 * 200))
    i = data.index(b"pHYs")
    ppm_x, ppm_y, unit = struct.unpack(">IIB", data[i + 4:i + 13])
    assert (ppm_x, ppm_y, unit) == (round(200 / 0.0254),) * 2 + (1,)
    assert zlib.crc32(data[i:i + 13]) == struct.unpack(">I", data[i + 13:i + 17])[0]
    assert sorted(_detect(img)) == [3]


def test_generate_builds_each_layout(tmp_path):
    (g,) = generate(DICT, None, 30.0, tmp_path / "g.png", dpi=100, layout="grid", cols=3, rows=4, separation_mm=6.0)
    (c,) = generate(DICT, None, 15.0, tmp_path / "c.png", dpi=100, layout="charuco", cols=5, rows=7,
                    square_mm=20.0)
    (k,) = generate(DICT, "20-25", 30.0, tmp_path / "k.pdf", layout="cube", cube_mm=50.0)
    assert sorted(_detect(cv2.imread(str(g), cv2.IMREAD_GRAYSCALE))) == list(range(12))
    assert sorted(_detect(cv2.imread(str(c), cv2.IMREAD_GRAYSCALE))) == list(range(17))
    assert k.stat().st_size > 500


@pytest.mark.parametrize("kwargs, message", [
    (dict(out_path="m.jpg"), r"unknown output type '\.jpg'"),
    (dict(out_path="markers"), "unknown output type"),
    (dict(layout="poster"), "unknown layout"),
    (dict(layout="grid"), "needs cols"),
    (dict(layout="charuco", cols=5, rows=7), "needs square_mm"),
    (dict(layout="cube"), "needs cube_mm"),
    (dict(ids=None), "needs ids"),
    (dict(out_path="m.png", dpi=0), "dpi"),
    (dict(out_path="m.png", dpi=100000), "too large"),
    (dict(ids="0-10,x"), "not a number"),
])
def test_generate_rejects_bad_requests_before_writing(tmp_path, kwargs, message):
    args = dict(dictionary=DICT, ids="0-5", length_mm=30.0) | kwargs
    args["out_path"] = tmp_path / args.get("out_path", "m.pdf")
    with pytest.raises(InputError, match=message):
        generate(**args)
    assert list(tmp_path.iterdir()) == []


def test_to_png_and_svg_agree_on_where_ink_is():
    (sheet,) = marker_sheet(DICT, [1], 20.0, page=(60, 70))
    img = cv2.imdecode(np.frombuffer(to_png(sheet, 254), np.uint8), cv2.IMREAD_GRAYSCALE)
    root = ET.fromstring(to_svg(sheet))
    for r in root.find(f".//{SVG_NS}g[@id='marker-1']").iter(f"{SVG_NS}rect"):
        x, y, w, h = (float(r.get(k)) * 10 for k in ("x", "y", "width", "height"))
        assert img[int(round(y)):int(round(y + h)), int(round(x)):int(round(x + w))].max() == 0


# ----- page orientation: upright first, turned when only that fits ------------------------------------------
def test_a_board_that_fits_a_named_page_only_turned_is_laid_out_in_landscape():
    # 4x3 markers of 40 mm, 10 mm apart: 208 x 162.5 mm with quiet zone, cut marks and label; A4 leaves
    # 190 x 267 mm upright and 277 x 180 mm turned (10 mm margins, 10 mm footer).
    sheet = grid_board_sheet(DICT, 4, 3, 40.0, 10.0)
    assert (sheet.width_mm, sheet.height_mm) == (297.0, 210.0)
    corners = np.concatenate([m.corners_mm() for m in sheet.markers])
    assert corners[:, 0].min() > 10 and corners[:, 0].max() < 297 - 10
    assert corners[:, 1].min() > 10 and corners[:, 1].max() < 210 - 10 - 10  # above the footer
    assert sheet.board_origin_mm == pytest.approx(tuple(corners.min(axis=0)))
    # upright when it fits upright, and a page given in millimetres is never turned
    assert (grid_board_sheet(DICT, 3, 3, 40.0, 10.0).width_mm, grid_board_sheet(DICT, 3, 3, 40.0, 10.0).height_mm) \
        == (210.0, 297.0)
    with pytest.raises(InputError, match="needs 208.0 x 162.5 mm"):
        grid_board_sheet(DICT, 4, 3, 40.0, 10.0, page=(210.0, 297.0))


def test_a_turned_board_page_renders_its_markers_where_the_sheet_says():
    sheet = grid_board_sheet(DICT, 4, 3, 40.0, 10.0)
    dpi = 100
    found = _detect(render_gray(sheet, dpi))
    assert sorted(found) == list(range(12))
    for m in sheet.markers:
        assert np.abs(_px_to_mm(found[m.marker_id], dpi) - m.corners_mm()).max() < 0.5


@pytest.mark.parametrize("call, needles, absent", [
    # larger than A4 itself, whatever the margin: name a page that fits
    (lambda: charuco_board_sheet(DICT, 5, 7, 40.0, 20.0, margin_mm=0),
     ["larger than the page itself", "(it fits legal or A3)", "smaller squares"], ["smaller margin"]),
    # fits the page, but not above the footer that every page keeps
    (lambda: charuco_board_sheet(DICT, 5, 7, 40.0, 20.0, page=(213, 300), margin_mm=0),
     ["10 mm footer", "(it fits legal or A3)"], ["smaller margin"]),
    # fits with a smaller margin: say how small
    (lambda: grid_board_sheet(DICT, 4, 3, 40.0, 10.0, page=(212, 200)), ["a margin of at most 2 mm"], []),
    (lambda: cube_sheet(DICT, CUBE_IDS, 60.0, 80.0), ["the net of a 80.0 mm cube", "a smaller cube"], []),
])
def test_a_layout_too_large_for_the_page_says_what_limits_it(call, needles, absent):
    with pytest.raises(InputError) as info:
        call()
    text = str(info.value)
    assert all(n in text for n in needles) and not any(a in text for a in absent), text


# ----- the cube's body file --------------------------------------------------------------------------------
def test_generate_writes_the_cube_body_file_beside_the_net(tmp_path):
    from robosight.markers import load_body

    paths = generate(DICT, CUBE_IDS, 30.0, tmp_path / "k.pdf", layout="cube", cube_mm=50.0,
                     body_path=tmp_path / "k.yaml")
    assert paths == [tmp_path / "k.pdf", tmp_path / "k.yaml"]
    body = load_body(tmp_path / "k.yaml")
    assert body.name == "cube" and body.dictionary == DICT and body.ids.tolist() == CUBE_IDS
    truth = cube_body(CUBE_IDS, 0.03, 0.05)
    for mid in CUBE_IDS:
        assert body.marker_length_m(mid) == pytest.approx(0.03)
        np.testing.assert_allclose(body.T_body_marker(mid).matrix, truth[mid], atol=1e-9)


def test_generate_checks_the_body_file_before_writing_the_net(tmp_path):
    from robosight.files import OutputExistsError

    (tmp_path / "k.yaml").write_text("mine\n")
    with pytest.raises(OutputExistsError):
        generate(DICT, CUBE_IDS, 30.0, tmp_path / "k.svg", layout="cube", cube_mm=50.0, body_path=tmp_path / "k.yaml")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["k.yaml"]
    with pytest.raises(InputError, match="body_path is for the cube layout"):
        generate(DICT, "0-3", 30.0, tmp_path / "m.pdf", body_path=tmp_path / "m.yaml")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["k.yaml"]
