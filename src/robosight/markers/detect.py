"""Marker detection: OpenCV's ArUco detector, wrapped to return one vectorized container."""

from __future__ import annotations

import os
import threading
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.camera import CameraModel
from robosight.checks import as_gray
from robosight.errors import InputError
from robosight.markers.align import align_markers
from robosight.markers.decode import count_marker_like, decode_candidates, screen_candidates, white_bit_range
from robosight.markers.dictionary import DictionaryLike, canonical_name, get_dictionary
from robosight.markers.refine import edge_width_px, offset_sides, refine_corners_edges

CornerRefinement = Literal["edges", "none", "subpix", "contour", "apriltag"]

#: OpenCV's CORNER_REFINE_APRILTAG returns corners in AprilTag's convention, (0, 0) at the top-left
#: pixel's outer corner, i.e. +0.5 px in u and v against ours (pixel centres). Measured on exact renders
#: at 0.25-1.0 m (OpenCV 5.1), its corners sit +0.45 px off in both axes (the rest is the bias of its
#: line fit); this is subtracted. ``tests/markers/test_markers.py`` checks every mode on other renders.
APRILTAG_OFFSET_PX = 0.45

#: Markers whose widest edge (:func:`robosight.markers.refine.edge_width_px`) is wider than this are
#: fitted as a whole pattern with their blur (:mod:`robosight.markers.align`, ~5 ms a marker). Measured
#: on renders: sharp edges 1.7-3.0 px (5-95 %, benchmark views), at most 2.9 px in the video-speed
#: scenes; medians under a motion streak of 3 px 2.7 px (where the edge fit alone stays within 0.16 px
#: RMSE), of 5 px 3.3 px, of 7 px 4.3 px.
BLUR_WIDTH_PX = 3.0
#: ... and wider than this share of a cell: the edge fit's window (0.4 cell either side, up to 3 px)
#: takes in such an edge whole on large markers, where the whole-pattern fit would only cost time.
BLUR_WIDTH_CELLS = 0.5

_REFINE = {
    "edges": cv2.aruco.CORNER_REFINE_NONE,  # then robosight's edge-line fit (markers.refine)
    "none": cv2.aruco.CORNER_REFINE_NONE,
    "subpix": cv2.aruco.CORNER_REFINE_SUBPIX,
    "contour": cv2.aruco.CORNER_REFINE_CONTOUR,
    "apriltag": cv2.aruco.CORNER_REFINE_APRILTAG,
}


@dataclass(frozen=True)
class MarkerDetections:
    """N detected markers: ``ids`` (N,) int32 and ``corners`` (N, 4, 2) float64 distorted pixels,
    ordered top-left, top-right, bottom-right, bottom-left of the printed marker.

    One row per physical marker: two printed copies of the same id are two rows with the same id.
    ``undecoded``: in a frame where no marker decoded, how many square candidates looked like a marker of
    some dictionary (dark border, bright ring, white bits inside) but did not decode in this one: a hint
    that the dictionary may be wrong (0 wherever a marker was found: not counted there).
    ``track_ids`` (N,) int64, set in video mode by :class:`~robosight.markers.MarkerTracker`: a key per
    physical marker that stays the same from frame to frame (``None`` outside video mode).
    """

    ids: NDArray[Any]  # (N,) int32 after construction
    corners: NDArray[Any]  # (N, 4, 2) float64 after construction
    undecoded: int = 0
    track_ids: NDArray[Any] | None = None

    def __post_init__(self) -> None:
        ids = np.asarray(self.ids, dtype=np.int32).reshape(-1)
        corners = np.asarray(self.corners, dtype=np.float64).reshape(-1, 4, 2)
        if len(ids) != len(corners):
            raise InputError(f"{len(ids)} ids but {len(corners)} corner quads")
        object.__setattr__(self, "ids", ids)
        object.__setattr__(self, "corners", corners)
        object.__setattr__(self, "undecoded", int(self.undecoded))
        if self.track_ids is not None:
            tids = np.asarray(self.track_ids, dtype=np.int64).reshape(-1)
            if len(tids) != len(ids):
                raise InputError(f"{len(ids)} ids but {len(tids)} track ids")
            object.__setattr__(self, "track_ids", tids)

    @classmethod
    def empty(cls) -> MarkerDetections:
        return cls(np.zeros(0, np.int32), np.zeros((0, 4, 2)))

    def __len__(self) -> int:
        return len(self.ids)

    def __getitem__(self, index: int | slice | NDArray) -> MarkerDetections:
        idx = np.atleast_1d(np.arange(len(self))[index])
        tids = None if self.track_ids is None else self.track_ids[idx]
        return MarkerDetections(self.ids[idx], self.corners[idx], self.undecoded, tids)

    @property
    def side_px(self) -> NDArray[np.float64]:
        """Mean side length of each quad in pixels, (N,)."""
        d = np.linalg.norm(self.corners - np.roll(self.corners, -1, axis=1), axis=2)
        return d.mean(axis=1)


HALF_WINDOW = 9
"""The second adaptive-threshold window (pixels) of the half-resolution candidate pass (``edges``
refinement; the first is 5). A 100 px low-contrast marker in a real ROS bag photo (``../shared/data/ros``,
``aruco_images.bag``, id 111) has borders that fill windows up to 7, which then see no edge; 9 (18
full-resolution pixels) finds it. 9 alone lost a 25-45 px marker under a 7 px motion streak that 5
finds, hence both. Cost there: 1.70 -> 1.97 ms per 1280x960 frame (OpenCV's default detector: 2.40 ms;
a median of 30 calls, measured once; ``robosight bench markers`` has not been rerun with it)."""


class MarkerDetector:
    """Detects square fiducials of one dictionary in BGR or grey images.

    ``corner_refinement``: ``"edges"`` (default: OpenCV's candidates, then each side fitted as a sub-pixel
    line, see :mod:`robosight.markers.refine`), or one of OpenCV's own: ``"apriltag"`` (accurate, ~15x
    slower), ``"subpix"``, ``"contour"``, ``"none"`` (corners biased ~0.5 px inwards).
    Every physical marker is one row: copies of one id are all kept, and candidates are merged by place
    (never by id) across pyramid levels, search boxes and second-chance decoding.

    With ``"edges"``, candidates OpenCV rejected are refined and decoded a second time
    (:mod:`robosight.markers.decode`), which recovers small, blurred markers whose bits OpenCV misread;
    and markers whose edges are blurred wider than :data:`BLUR_WIDTH_PX` (motion blur) get their corners
    from a fit of the whole decoded pattern with its blur (:mod:`robosight.markers.align`).

    Attributes that switch parts off (all on by default): ``second_chance``, ``pyramid`` (the
    half-resolution pass), ``deblur`` (the whole-pattern fit of blurred markers, :mod:`.align`),
    ``concurrent`` (run the two pyramid levels at once where ``cv2.getNumThreads() > 1``).

    Detector parameters differ from OpenCV's defaults, chosen on the demo and benchmark renders (small,
    blurred markers): 8 pixels per cell when reading bits and an error-correction rate of 0.8; with
    ``"edges"`` also one adaptive-threshold window (5 px) instead of three (3, 13, 23), which makes
    OpenCV's search ~2x faster, plus a half-resolution search for large markers; second-chance decoding
    recovers what the other windows would have found (``robosight bench markers``).
    """

    def __init__(self, dictionary: DictionaryLike = "6x6_250", corner_refinement: CornerRefinement = "edges") -> None:
        if corner_refinement not in _REFINE:
            raise InputError(
                f"unknown corner_refinement '{corner_refinement}' (valid: {', '.join(_REFINE)})"
            )
        self.dictionary = canonical_name(dictionary)  # cv2.aruco.DICT_6X6_250 -> "6x6_250"
        self.corner_refinement = corner_refinement
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = _REFINE[corner_refinement]
        params.perspectiveRemovePixelPerCell = 8
        params.errorCorrectionRate = 0.8
        if corner_refinement == "edges":
            # One small window is enough with the half-resolution pass and second-chance decoding.
            params.adaptiveThreshWinSizeMin = 5
            params.adaptiveThreshWinSizeMax = 5
            params.adaptiveThreshWinSizeStep = 10
        self._dictionary = get_dictionary(dictionary)
        self._cells = self._dictionary.markerSize + 2
        self._white = white_bit_range(self._dictionary)
        self.second_chance = True
        self.pyramid = True
        self.deblur = True
        self.concurrent = True
        self._params = params
        self._detector = cv2.aruco.ArucoDetector(self._dictionary, params)
        self._roi_params = _copy_params(params)
        self._roi_rate = -1.0
        # Half resolution searches the same range of marker sizes (relative to the image) as full
        # resolution: its window, twice as wide there, finds low-contrast markers the small one misses,
        # small ones too; their bits, too small to read at half resolution, are decoded at full
        # resolution as second-chance candidates. (Large markers only, 0.15, missed 6 of 720 markers in
        # the bench's crowd scene that OpenCV's three windows found; 0.03, OpenCV's default, none.)
        half_params = _copy_params(params)
        if corner_refinement == "edges":
            half_params.adaptiveThreshWinSizeMin = 5
            half_params.adaptiveThreshWinSizeMax = HALF_WINDOW
            half_params.adaptiveThreshWinSizeStep = HALF_WINDOW - 5
        self._half_detector = cv2.aruco.ArucoDetector(self._dictionary, half_params)
        self._roi_detector = cv2.aruco.ArucoDetector(self._dictionary, self._roi_params)

    def __call__(
        self,
        image: NDArray[np.uint8],
        camera: CameraModel | None = None,
        rois: Sequence[tuple[int, int, int, int]] | None = None,
        second_chance: bool | None = None,
    ) -> MarkerDetections:
        """Detect markers in ``image`` ((H, W) grey or (H, W, 3) BGR, ``uint8``).

        ``camera`` (optional) lets the edge refinement fit sides in the undistorted image. ``rois``:
        search only these pixel boxes ``(x0, y0, x1, y1)`` (used by :class:`MarkerTracker`); corners are
        always refined on the full image. ``second_chance`` overrides :attr:`second_chance` for this call.
        Raises :class:`InputError` on an empty or non-``uint8`` image.

        A rendered 10 cm marker 1 m in front of an f = 500 px camera, facing it: a 50 px square around
        the principal point (319.5, 239.5), corners TL, TR, BR, BL:

        >>> import math
        >>> from robosight.camera import CameraModel
        >>> from robosight.geometry import Transform
        >>> from robosight.synth import Placement, Renderer, marker_target
        >>> cam = CameraModel.from_intrinsics(500.0, 500.0, 319.5, 239.5, 640, 480)
        >>> T_cam_marker = Transform.from_rpy(math.pi, 0.0, 0.0, [0.0, 0.0, 1.0])
        >>> image = Renderer(cam).render([Placement(marker_target("4x4_50", 7, 0.1), T_cam_marker)]).image
        >>> found = MarkerDetector("4x4_50")(image)
        >>> found.ids.tolist(), found.corners.round(1).tolist()
        ([7], [[[294.5, 214.5], [344.5, 214.5], [344.5, 264.5], [294.5, 264.5]]])
        """
        gray = as_gray(image)
        if rois is None:
            if self.corner_refinement == "edges":
                ids, quads, rejected = self._full_and_half_resolution(gray)
            else:
                ids, quads, rejected = self._candidates(gray)
        else:
            boxes = _clip_rois(rois, gray.shape)
            if not boxes:
                return MarkerDetections.empty()
            # One OpenCV call on a mosaic of the boxes: its per-call cost dominates for small crops.
            mosaic, tiles = _mosaic(gray, boxes)
            min_perimeter = self._params.minMarkerPerimeterRate * max(gray.shape)
            ids, quads, rejected = self._candidates(mosaic, (0, 0), min_perimeter)
            ids, quads = _from_mosaic(ids, quads, tiles)
            _, rejected = _from_mosaic(np.zeros(len(rejected), np.int32), rejected, tiles)
            keep = _distinct(quads)
            ids, quads = ids[keep], quads[keep]
        # Rejected candidates where a marker was already accepted are the same marker (an inner contour, a
        # second pyramid level): never decode them again.
        rejected = rejected[_distinct(rejected, quads)] if len(rejected) and len(quads) else rejected
        # Counted only where nothing decoded (a hint that the dictionary is wrong; free on the fast path).
        undecoded = count_marker_like(gray, rejected) if len(quads) == 0 and len(rejected) else 0
        if self.corner_refinement != "edges":
            if self.corner_refinement == "apriltag" and len(quads):
                quads = quads - APRILTAG_OFFSET_PX
            return MarkerDetections(ids, quads, undecoded)
        n = len(ids)
        if not (self.second_chance if second_chance is None else second_chance):
            rejected = rejected[:0]
        elif len(rejected):
            rejected = rejected[screen_candidates(gray, rejected, self._cells, self._white)]
            rejected = rejected[_distinct(rejected, same_size=True)]
        allq = np.concatenate([quads, rejected])
        if len(allq) == 0:
            return MarkerDetections(ids, quads, undecoded)
        refined = refine_corners_edges(gray, allq, self._cells, camera)  # one vectorised pass for all
        if len(rejected):
            extra_ids, extra = decode_candidates(gray, refined[n:], self._dictionary, camera, refine=False)
            undecoded = max(undecoded - len(extra_ids), 0)
            keep = _distinct(extra, refined[:n]) if n and len(extra) else np.ones(len(extra), bool)
            ids = np.concatenate([ids, extra_ids[keep]])
            refined = np.concatenate([refined[:n], extra[keep]])
        refined = refined[: len(ids)]
        if self.deblur and len(ids):
            refined = self._deblur(gray, ids, refined, camera)
        return MarkerDetections(ids, refined, undecoded)

    def _deblur(self, gray, ids, corners, camera):
        """Corners of blurred markers (edges wider than :data:`BLUR_WIDTH_PX`) from a fit of the whole
        decoded pattern with its blur (:func:`robosight.markers.align.align_markers`)."""
        cell = np.linalg.norm(corners - np.roll(corners, -1, axis=1), axis=2).mean(axis=1) / self._cells
        blurred = edge_width_px(gray, corners, self._cells) > np.maximum(BLUR_WIDTH_PX, BLUR_WIDTH_CELLS * cell)
        if not blurred.any():
            return corners
        fit = align_markers(gray, corners[blurred], ids[blurred], self._dictionary, camera)
        out = corners.copy()
        out[np.flatnonzero(blurred)[fit.ok]] = fit.corners[fit.ok]
        return out

    def _full_and_half_resolution(self, gray):
        """OpenCV's candidates at full resolution and, for large markers, at half resolution.

        The small adaptive-threshold window (fast) misses large, low-contrast markers whose cells are
        wider than it; at half resolution they are found for a quarter of the cost. Their corners
        (scaled to full resolution, then refined there) join the full-resolution ones; a marker found at
        both levels (same place, whatever its id) keeps its full-resolution corners. Where OpenCV may
        use more than one thread (``cv2.getNumThreads() > 1``, as for its own default detector, which
        runs its three windows in parallel), the two levels run at the same time."""
        h, w = gray.shape
        if not self.pyramid or min(h, w) < 64:
            return self._candidates(gray)
        small = cv2.resize(gray, (w // 2, h // 2), interpolation=cv2.INTER_AREA)
        if cv2.getNumThreads() > 1 and self.concurrent:
            half = _level_pool().submit(self._candidates, small, detector=self._half_detector)
            ids, quads, rejected = self._candidates(gray)  # OpenCV releases the GIL while it works
            ids2, quads2, rej2 = half.result()
        else:
            ids, quads, rejected = self._candidates(gray)
            ids2, quads2, rej2 = self._candidates(small, detector=self._half_detector)
        # Pixel centres: full = 2 * half + 0.5. OpenCV's half-resolution corners sit ~0.5 half-pixel
        # inside; move them out by another 0.5 full pixel so refinement starts centred on the edge.
        to_full = lambda q: offset_sides(2.0 * q + 0.5, 0.5) if len(q) else q  # noqa: E731
        quads2, rej2 = to_full(quads2), to_full(rej2)
        new = _distinct(quads2, quads, same_size=True) if len(quads) and len(quads2) else np.ones(len(quads2), bool)
        ids = np.concatenate([ids, ids2[new]])
        quads = np.concatenate([quads, quads2[new]])
        rejected = np.concatenate([rejected, rej2])
        return ids, quads, rejected[_distinct(rejected, same_size=True)] if len(rejected) > 1 else rejected

    def _candidates(
        self,
        gray: NDArray[Any],
        offset: tuple[int, int] = (0, 0),
        min_perimeter_px: float | None = None,
        detector: Any = None,
    ) -> tuple[NDArray[np.int32], NDArray[np.float64], NDArray[np.float64]]:
        """OpenCV's accepted (ids, quads) and rejected quads, in full-image pixels.

        ``min_perimeter_px``: for a crop, the smallest marker perimeter of the full frame (OpenCV's limit
        is relative to the image it is given, which would admit tiny noise candidates in a crop)."""
        detector = detector or self._detector
        if min_perimeter_px is not None:
            rate = min(min_perimeter_px / max(gray.shape), 1.0)
            if rate != self._roi_rate:
                self._roi_params.minMarkerPerimeterRate = rate
                self._roi_detector.setDetectorParameters(self._roi_params)
                self._roi_rate = rate
            detector = self._roi_detector
        corners, ids, rejected = detector.detectMarkers(gray)
        n = 0 if ids is None else len(ids)
        off = np.asarray(offset, np.float64)
        quads = np.stack([c.reshape(4, 2) for c in corners]).astype(np.float64) + off if n else np.zeros((0, 4, 2))
        found = ids.reshape(-1).astype(np.int32) if n else np.zeros(0, np.int32)
        rej = (np.stack([r.reshape(4, 2) for r in rejected]).astype(np.float64) + off
               if len(rejected) else np.zeros((0, 4, 2)))
        return found, quads, rej


_POOL: tuple[int, ThreadPoolExecutor] | None = None  # (pid that made it, pool)
_POOL_LOCK = threading.Lock()


def _level_pool() -> ThreadPoolExecutor:
    """One worker thread, shared by every detector, for the half-resolution pass; made on first use
    (a thread per detector would pile up idle threads in programs that make many detectors), and made
    again in a forked child, which inherits the pool but not its thread."""
    global _POOL
    with _POOL_LOCK:
        if _POOL is None or _POOL[0] != os.getpid():
            _POOL = (os.getpid(), ThreadPoolExecutor(max_workers=1, thread_name_prefix="robosight-markers"))
        return _POOL[1]


def _copy_params(params: cv2.aruco.DetectorParameters) -> cv2.aruco.DetectorParameters:
    out = cv2.aruco.DetectorParameters()
    for name in dir(params):
        if not name.startswith("_") and not callable(getattr(params, name)):
            setattr(out, name, getattr(params, name))
    return out


def to_gray(image: NDArray[Any]) -> NDArray[np.uint8]:
    """A ``uint8`` grey view or copy of ``image``; :class:`InputError` on anything else. The old name of
    :func:`robosight.checks.as_gray`, kept for callers."""
    return as_gray(image)


def _clip_rois(rois, shape) -> list[tuple[int, int, int, int]]:
    h, w = shape[:2]
    out = []
    for x0, y0, x1, y1 in rois:
        x0, y0, x1, y1 = max(int(x0), 0), max(int(y0), 0), min(int(x1), w), min(int(y1), h)
        if x1 - x0 >= 8 and y1 - y0 >= 8:
            out.append((x0, y0, x1, y1))
    return out


_TILE_GAP = 6


def _mosaic(gray: NDArray[Any], boxes: list[tuple[int, int, int, int]]):
    """Pack the boxes' pixels into one image (shelf packing, mid-grey gaps). Returns the mosaic and the
    tiles as rows (mosaic x, mosaic y, image x0, image y0, width, height)."""
    sizes = [(x1 - x0, y1 - y0) for x0, y0, x1, y1 in boxes]
    area = sum(w * h for w, h in sizes)
    width = max(max(w for w, _ in sizes), int(np.sqrt(area) * 1.3)) + 2 * _TILE_GAP
    order = sorted(range(len(boxes)), key=lambda k: -sizes[k][1])
    tiles = []
    x = y = _TILE_GAP
    shelf = 0
    for k in order:
        w, h = sizes[k]
        if x + w + _TILE_GAP > width:
            x, y = _TILE_GAP, y + shelf + _TILE_GAP
            shelf = 0
        tiles.append((x, y, boxes[k][0], boxes[k][1], w, h))
        x += w + _TILE_GAP
        shelf = max(shelf, h)
    height = y + shelf + _TILE_GAP
    mosaic = np.full((height, width), 128, np.uint8)
    for mx, my, x0, y0, w, h in tiles:
        mosaic[my : my + h, mx : mx + w] = gray[y0 : y0 + h, x0 : x0 + w]
    return mosaic, np.array(tiles, np.float64)


def _from_mosaic(ids: NDArray[np.int32], quads: NDArray[np.float64], tiles: NDArray[np.float64]):
    """Map quads found in the mosaic back to image pixels; drop any that is not inside one tile."""
    if len(quads) == 0:
        return ids, quads
    lo = quads.min(axis=1)
    hi = quads.max(axis=1)
    inside = ((lo[:, None, 0] >= tiles[None, :, 0]) & (lo[:, None, 1] >= tiles[None, :, 1])
              & (hi[:, None, 0] <= tiles[None, :, 0] + tiles[None, :, 4] - 1)
              & (hi[:, None, 1] <= tiles[None, :, 1] + tiles[None, :, 5] - 1))
    ok = inside.any(axis=1)
    t = tiles[inside.argmax(axis=1)]
    shift = (t[:, 2:4] - t[:, 0:2])[:, None, :]
    return ids[ok], (quads + shift)[ok]


def _distinct(
    quads: NDArray[np.float64], others: NDArray[np.float64] | None = None, same_size: bool = False
) -> NDArray[np.bool_]:
    """Which of (M, 4, 2) ``quads`` are distinct places: not at the place of any of ``others`` (K, 4, 2)
    and, when ``others`` is None, not at the place of an earlier quad of the list itself.

    Two quads are at one place when their centres are closer than a third of the larger one's side
    (and, with ``same_size``, their sides differ by less than 20 %: the same contour, not a marker and
    the quiet zone around it). Distinct physical markers can't be that close (their black squares would
    overlap), so this merges one marker found twice (two search levels, an overlapping search box, an
    inner contour) and never two markers that share an id."""
    m = len(quads)
    if m == 0:
        return np.zeros(0, bool)
    ref = quads if others is None else others
    if len(ref) == 0:
        return np.ones(m, bool)
    ca = (quads[..., 0] + 1j * quads[..., 1]).sum(axis=1) * 0.25  # centres as complex numbers
    cb = (ref[..., 0] + 1j * ref[..., 1]).sum(axis=1) * 0.25
    sa, sb = np.sqrt(_quad_area(quads)), np.sqrt(_quad_area(ref))
    big = np.maximum(sa[:, None], sb[None])
    near = np.abs(ca[:, None] - cb[None]) < big / 3.0
    if same_size:
        near &= np.minimum(sa[:, None], sb[None]) > 0.8 * big
    if others is None:
        near &= np.tri(m, m, -1, dtype=bool)  # only earlier entries count
    return ~near.any(axis=1)


def _quad_area(q: NDArray[np.float64]) -> NDArray[np.float64]:
    d1, d2 = q[:, 2] - q[:, 0], q[:, 3] - q[:, 1]
    return 0.5 * np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])
