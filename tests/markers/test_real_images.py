"""Marker detection on real camera images: OpenCV's ArUco tutorial photographs (opencv_contrib 3.4,
modules/aruco/tutorials), see ``shared/data/real/PROVENANCE.md``.

Real images have no ground-truth corners, so corner checks are sanity bounds against stock OpenCV 5.1
(``CORNER_REFINE_APRILTAG`` and ``CORNER_REFINE_SUBPIX``), not accuracy figures.

``gboriginal.png`` (the tutorial's 5x7 GridBoard) is *not* printed with a predefined dictionary: its 35
markers are a custom 6x6 set from the original ArUco library, which OpenCV ships separately as
``samples/cpp/tutorial_code/objectDetection/tutorial_dict.yml`` (opencv_contrib PR #3126: "gboriginal.png
- need custom dictionary to detect markers"). The tests below pin that finding.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import cv2
import numpy as np
import pytest

from robosight.markers import MarkerDetector

REAL = Path(__file__).resolve().parents[3] / "shared" / "data" / "real"  # /work/shared/data/real
CHARUCO = REAL / "charuco"

pytestmark = pytest.mark.skipif(
    not CHARUCO.is_dir(), reason=f"real test images not present at {CHARUCO} (see shared/data/real/PROVENANCE.md)"
)

#: Exact ids per image (DICT_6X6_250). ``chocclusion_original.jpg``: a mouse covers markers 11, 13, 14
#: and 16 of the 17-marker ChArUco board (checked by eye; OpenCV's own test expects the same 13).
EXPECTED = {
    "singlemarkersoriginal.jpg": [23, 40, 62, 98, 124, 203],
    "choriginal.jpg": list(range(17)),
    "chocclusion_original.jpg": [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 12, 15],
}

#: SHA-256 of the 35 marker strings of OpenCV's tutorial_dict.yml (marker_0 ... marker_34, each 36 '0'/'1'
#: characters, row-major, concatenated in id order).
TUTORIAL_DICT_SHA256 = "de01ba28fccc81f5d65bd24969a3f9fb973ce6b20cfd498addf900e5fc220f66"


def _gray(name: str) -> np.ndarray:
    path = CHARUCO / name
    if not path.is_file():
        pytest.skip(f"real test image {path} not present")
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    assert img is not None, f"cannot read {path}"
    return img


def _stock(gray, refinement, dictionary=None, **params):
    """Stock OpenCV detection with default parameters: {id: (4, 2) corners}."""
    p = cv2.aruco.DetectorParameters()
    p.cornerRefinementMethod = refinement
    for k, v in params.items():
        setattr(p, k, v)
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_6X6_250) if dictionary is None else dictionary
    corners, ids, _ = cv2.aruco.ArucoDetector(d, p).detectMarkers(gray)
    if ids is None:
        return {}
    assert len(set(ids.ravel().tolist())) == len(ids), "duplicate ids from stock OpenCV"
    return {int(i): c.reshape(4, 2).astype(np.float64) for i, c in zip(ids.ravel(), corners)}


def _by_id(det):
    assert len(set(det.ids.tolist())) == len(det), f"duplicate ids {sorted(det.ids.tolist())}"
    return {int(i): c for i, c in zip(det.ids, det.corners)}


def _corner_dist(a: dict, b: dict) -> np.ndarray:
    """Per-corner distances (N*4,) between two {id: corners} over a's ids (all must be in b)."""
    assert set(a) <= set(b), f"ids {sorted(set(a) - set(b))} missing from the reference"
    return np.concatenate([np.linalg.norm(a[k] - b[k], axis=1) for k in sorted(a)])


# --------------------------------------------------------------------------- ids


@pytest.mark.parametrize("refinement", ["edges", "none"])
@pytest.mark.parametrize("name", list(EXPECTED))
def test_exact_ids(name, refinement):
    det = MarkerDetector("6x6_250", refinement)(_gray(name))
    assert sorted(det.ids.tolist()) == EXPECTED[name]  # exact: no misses, no false positives, no repeats


@pytest.mark.parametrize("name", list(EXPECTED))
def test_bgr_input_gives_same_ids(name):
    bgr = cv2.imread(str(CHARUCO / name), cv2.IMREAD_COLOR)
    if bgr is None:
        pytest.skip(f"real test image {CHARUCO / name} not present")
    assert sorted(MarkerDetector("6x6_250")(bgr).ids.tolist()) == EXPECTED[name]


@pytest.mark.parametrize("name", list(EXPECTED))
def test_stock_opencv_agrees_on_ids(name):
    """The expected sets are what stock OpenCV finds too, so robosight misses nothing OpenCV finds."""
    gray = _gray(name)
    for refinement in (cv2.aruco.CORNER_REFINE_NONE, cv2.aruco.CORNER_REFINE_SUBPIX):
        assert sorted(_stock(gray, refinement)) == EXPECTED[name]


@pytest.mark.parametrize("refinement", ["edges", "none"])
def test_many_markers_in_one_frame(refinement):
    """A 2x2 mosaic of choriginal.jpg: 68 markers (each id 4 times, all kept). More than ~24 quads in
    one frame overflowed cv2.remap's 32767-column map limit in the edge refinement."""
    gray = _gray("choriginal.jpg")
    mosaic = np.block([[gray, gray], [gray, gray]])
    det = MarkerDetector("6x6_250", refinement)(mosaic)
    assert sorted(det.ids.tolist()) == sorted(EXPECTED["choriginal.jpg"] * 4)


# --------------------------------------------------------------------------- corners


@pytest.mark.parametrize("name", list(EXPECTED))
def test_edges_corners_near_opencv_refiners(name):
    """Sanity bounds only (no ground truth). Measured max / median (px) for "edges":
    vs APRILTAG 0.83-0.89 / 0.61-0.65; vs SUBPIX 0.80-2.15 / 0.56-1.19, the 2.15 on choriginal.jpg where
    SUBPIX itself is the outlier (11x11 window on 20-30 px markers: it slides along the edges or into the
    bit pattern; "edges" and APRILTAG agree within 0.9 px there)."""
    gray = _gray(name)
    ours = _by_id(MarkerDetector("6x6_250", "edges")(gray))
    april = _corner_dist(ours, _stock(gray, cv2.aruco.CORNER_REFINE_APRILTAG))
    subpix = _corner_dist(ours, _stock(gray, cv2.aruco.CORNER_REFINE_SUBPIX))
    assert april.max() <= 1.5, f"max {april.max():.2f} px from OpenCV APRILTAG corners"
    assert np.median(subpix) <= 1.5, f"median {np.median(subpix):.2f} px from OpenCV SUBPIX corners"
    assert subpix.max() <= 2.5, f"max {subpix.max():.2f} px from OpenCV SUBPIX corners"


@pytest.mark.parametrize("name", list(EXPECTED))
def test_unrefined_corners_near_opencv_subpix(name):
    gray = _gray(name)
    ours = _by_id(MarkerDetector("6x6_250", "none")(gray))
    d = _corner_dist(ours, _stock(gray, cv2.aruco.CORNER_REFINE_SUBPIX))
    assert d.max() <= 1.5, f"max {d.max():.2f} px from OpenCV SUBPIX corners"


@pytest.mark.parametrize("name", list(EXPECTED))
def test_edge_refinement_applied_and_bounded(name):
    """Every marker's corners were actually refined (a failed fit returns the input corners unchanged)
    and moved less than 3 px from OpenCV's unrefined corners. Measured: 0.48-1.36 px per marker."""
    gray = _gray(name)
    edges = _by_id(MarkerDetector("6x6_250", "edges")(gray))
    unrefined = _by_id(MarkerDetector("6x6_250", "none")(gray))
    stock = _stock(gray, cv2.aruco.CORNER_REFINE_NONE)
    for k in sorted(edges):
        moved = np.linalg.norm(edges[k] - unrefined[k], axis=1).max()
        assert moved > 0.05, f"marker {k}: edge refinement left the corners unchanged (fit failed?)"
        shift = np.linalg.norm(edges[k] - stock[k], axis=1).max()
        assert shift < 3.0, f"marker {k}: {shift:.2f} px from OpenCV's unrefined corners"


# --------------------------------------------------------------------------- gboriginal.png

_PREDEFINED = sorted({getattr(cv2.aruco, n) for n in dir(cv2.aruco) if n.startswith("DICT_")})
# Small dictionaries (4x4, AprilTag 16h5: min distance 2-5 bits) decode a few chance hits in any busy
# image and say nothing about the board; leave them out of the "nothing decodes" check.
_SMALL = {cv2.aruco.DICT_4X4_50, cv2.aruco.DICT_4X4_100, cv2.aruco.DICT_4X4_250, cv2.aruco.DICT_4X4_1000,
          cv2.aruco.DICT_APRILTAG_16h5}


def _gb_candidates(gray):
    """OpenCV's rejected candidate quads in gboriginal.png (clockwise, arbitrary start corner)."""
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_6X6_250)
    _, ids, rejected = cv2.aruco.ArucoDetector(d, cv2.aruco.DetectorParameters()).detectMarkers(gray)
    assert ids is None or len(ids) == 0
    return [r.reshape(4, 2).astype(np.float32) for r in rejected]


def _read_cells(gray, quad, cells, ppc=12):
    """Warp a quad to cells x cells and return (binary cells, cell purity): purity is the mean grey std
    inside each cell's central half over the warp's std (small when the grid matches the print)."""
    size = cells * ppc
    dst = np.float32([[0, 0], [size, 0], [size, size], [0, size]])
    warp = cv2.warpPerspective(gray, cv2.getPerspectiveTransform(quad, dst), (size, size))
    thr, _ = cv2.threshold(warp, 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
    q = ppc // 4
    blocks = warp.reshape(cells, ppc, cells, ppc)[:, q:ppc - q, :, q:ppc - q].astype(np.float64)
    bits = (blocks.mean(axis=(1, 3)) > thr).astype(np.uint8)
    purity = blocks.std(axis=(1, 3)).mean() / max(float(warp.std()), 1e-9)
    return bits, purity, float(warp.std())


def _gb_markers(gray):
    """The printed markers among the candidates: [(quad, 8x8 cells)] with a clean black 1-cell border."""
    out = []
    for quad in _gb_candidates(gray):
        cells, _, std = _read_cells(gray, quad, 8)
        border = np.concatenate([cells[0], cells[-1], cells[1:-1, 0], cells[1:-1, -1]])
        if std > 20 and border.sum() <= 1:
            out.append((quad, cells))
    return out


def _board_order(markers):
    """Markers sorted row-major on the 5x7 board, each quad rolled to start at its printed top-left."""
    rolled = []
    for quad, _ in markers:
        q = np.roll(quad, -int(np.argmin(quad.sum(axis=1))), axis=0)  # TL: smallest x + y (tilt < 45 deg)
        rolled.append(q)
    top = np.mean([q[1] - q[0] for q in rolled], axis=0)
    u = top / np.linalg.norm(top)
    v = np.array([-u[1], u[0]])
    centres = np.array([q.mean(axis=0) for q in rolled])
    rows = np.argsort(centres @ v).reshape(7, 5)
    order = [j for row in rows for j in sorted(row, key=lambda j: centres[j] @ u)]
    return [rolled[j] for j in order]


def _payload_distance(payload, dictionary):
    """Smallest Hamming distance of a 6x6 payload to any code of ``dictionary``, over the 4 rotations,
    mirrored and colour-inverted."""
    n = dictionary.markerSize
    codes = np.stack([cv2.aruco.Dictionary.getBitsFromByteList(dictionary.bytesList[i:i + 1], n)
                      for i in range(len(dictionary.bytesList))])  # (N, n, n)
    codes = np.concatenate([np.rot90(codes, k, axes=(1, 2)) for k in range(4)]).reshape(-1, n * n)
    best = n * n
    for inverted in (0, 1):
        for mirrored in (False, True):
            x = payload ^ inverted
            x = x[:, ::-1] if mirrored else x
            best = min(best, int((codes != x.reshape(1, -1)).sum(axis=1).min()))
    return best


def test_gboriginal_robosight_finds_nothing():
    """No false positives on a board of markers from a foreign dictionary."""
    gray = _gray("gboriginal.png")
    for refinement in ("edges", "none"):
        assert len(MarkerDetector("6x6_250", refinement)(gray)) == 0


def test_gboriginal_no_predefined_dictionary_decodes():
    """Not a parameter problem: no predefined dictionary (other than the tiny ones) decodes a single
    marker, whatever the border width (1 or 2 cells), polarity or bit-sampling resolution."""
    gray = _gray("gboriginal.png")
    for dict_id in sorted(set(_PREDEFINED) - _SMALL):
        dictionary = cv2.aruco.getPredefinedDictionary(dict_id)
        for border in (1, 2):
            for inverted in (False, True):
                for ppc in (4, 8):
                    found = _stock(gray, cv2.aruco.CORNER_REFINE_NONE, dictionary, markerBorderBits=border,
                                   detectInvertedMarker=inverted, perspectiveRemovePixelPerCell=ppc)
                    assert not found, (dict_id, border, inverted, ppc, sorted(found))


def test_gboriginal_markers_are_clean_6x6_with_one_cell_border():
    """All 35 markers are found as candidates and read cleanly: the print is 8 cells across (6x6 bits
    + a 1-cell border, not markerBorderBits=2: that would be 10 cells), with no more than one border
    error per marker. So geometry, resolution and binarisation are fine; only the codes are foreign."""
    gray = _gray("gboriginal.png")
    markers = _gb_markers(gray)
    assert len(markers) == 35
    purity = {n: np.median([_read_cells(gray, q, n)[1] for q, _ in markers]) for n in range(5, 12)}
    assert min(purity, key=purity.get) == 8, purity  # measured: 8 -> 0.14, next best 11 -> 0.24
    assert purity[8] < 0.2 and purity[10] > 0.2, purity


def test_gboriginal_payloads_far_from_every_predefined_6x6_code():
    """A noisy read of a real DICT_6X6_* / AprilTag 36hXX / ArUco MIP marker would be 0-1 bits from its
    code; these are >= 4 bits from every code (measured minimum 4, median 6-9), i.e. unrelated."""
    # The reader and distance work: real DICT_6X6_250 markers read the same way are 0 bits off.
    single = _gray("singlemarkersoriginal.jpg")
    d6 = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_6X6_250)
    for quad in _stock(single, cv2.aruco.CORNER_REFINE_NONE).values():
        cells, _, _ = _read_cells(single, quad.astype(np.float32), 8)
        assert _payload_distance(cells[1:-1, 1:-1], d6) == 0

    gray = _gray("gboriginal.png")
    markers = _gb_markers(gray)
    six = [d for d in _PREDEFINED if cv2.aruco.getPredefinedDictionary(d).markerSize == 6]
    assert len(six) >= 7
    for dict_id in six:
        dictionary = cv2.aruco.getPredefinedDictionary(dict_id)
        dists = [_payload_distance(cells[1:-1, 1:-1], dictionary) for _, cells in markers]
        assert min(dists) >= 3, (dict_id, sorted(dists))


def test_gboriginal_is_the_opencv_tutorial_dictionary():
    """Read in board order (row-major from the printed top-left), the 35 payloads are exactly the
    markers 0..34 of OpenCV's tutorial_dict.yml (pinned by its SHA-256), and a Dictionary built from
    them lets stock OpenCV detect the whole board, ids 0..34, id 0 at the printed top-left."""
    gray = _gray("gboriginal.png")
    quads = _board_order(_gb_markers(gray))
    payloads = [_read_cells(gray, q, 8)[0][1:-1, 1:-1] for q in quads]
    text = "".join("".join(str(b) for b in p.ravel()) for p in payloads)
    assert hashlib.sha256(text.encode()).hexdigest() == TUTORIAL_DICT_SHA256

    bytes_list = np.concatenate([cv2.aruco.Dictionary.getByteListFromBits(np.ascontiguousarray(p))
                                 for p in payloads])
    custom = cv2.aruco.Dictionary(bytes_list, 6, 6)  # codes >= 14 bits apart: correct up to 6 bits
    found = _stock(gray, cv2.aruco.CORNER_REFINE_NONE, custom)
    assert sorted(found) == list(range(35))
    for k, quad in enumerate(quads):
        assert np.linalg.norm(found[k] - quad, axis=1).max() < 1.0  # same corner, same orientation
    assert np.all(found[0].mean(axis=0) < [270, 95])  # top-left marker of the print
