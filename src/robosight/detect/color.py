"""HSV colour-blob detection: one :class:`Detections` row per connected blob of a named colour.

The classic robot-tutorial pipeline, done with its details right:

1. BGR -> HSV (OpenCV's convention: ``H`` in ``0..179`` = degrees / 2, ``S`` and ``V`` in ``0..255``);
2. optionally CLAHE on ``V`` (lifts dark regions so a colour under poor light still clears the ``V`` floor;
   ``H`` and ``S`` are left alone, so grey stays grey however much ``V`` is stretched);
3. ``cv2.inRange`` per colour, each colour being one or more :class:`HsvRange` (red has two hue bands,
   either side of 0/180; a range whose lower hue is above its upper hue wraps around 180);
4. morphological opening (drops speckle) then closing (fills pinholes), elliptical kernels;
5. ``cv2.connectedComponentsWithStats`` (8-connected) -> one row per blob of at least ``min_area_px``
   pixels.

Coordinates: boxes follow :class:`~robosight.detect.detections.Detections` (pixel *edges*: a blob covering
pixel columns 10..19 has ``x1 = 10, x2 = 20``). ``data["centroid"]`` is a *point* in the library's pixel
convention ((0, 0) = centre of the top-left pixel, as the camera model uses), so a disc drawn centred on
pixel (u, v) has centroid (u, v) and box centre (u + 0.5, v + 0.5).
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.detect.detections import Detections
from robosight.errors import InputError, require_int

__all__ = [
    "NAMED_COLORS",
    "ColorBlobDetector",
    "ColorSpec",
    "HsvRange",
    "color_spec",
    "parse_hsv_range",
]

_HSV_MAX = (179, 255, 255)


def _triple(value: Sequence[int], what: str) -> tuple[int, int, int]:
    try:
        items = [int(v) for v in value]
    except (TypeError, ValueError):
        raise InputError(f"{what} must be three integers (h, s, v), got {value!r}") from None
    if len(items) != 3:
        raise InputError(f"{what} must be three integers (h, s, v), got {value!r}")
    for v, top, channel in zip(items, _HSV_MAX, "HSV"):
        if not 0 <= v <= top:
            raise InputError(
                f"{what}: {channel} = {v} is outside 0..{top} (OpenCV HSV: H 0..179, S and V 0..255)"
            )
    return items[0], items[1], items[2]


@dataclass(frozen=True)
class HsvRange:
    """An inclusive box in OpenCV HSV space: ``lower <= (h, s, v) <= upper`` channel by channel.

    ``H`` is ``0..179`` (degrees / 2), ``S`` and ``V`` ``0..255``. If ``lower[0] > upper[0]`` the hue
    interval wraps around 180: ``HsvRange((170, 100, 70), (10, 255, 255))`` is hues 170..179 and 0..10.
    Raises :class:`InputError` on values out of range or ``lower > upper`` in ``S`` or ``V``.
    """

    lower: tuple[int, int, int]
    upper: tuple[int, int, int]

    def __post_init__(self) -> None:
        lower = _triple(self.lower, "HsvRange.lower")
        upper = _triple(self.upper, "HsvRange.upper")
        for i, channel in ((1, "S"), (2, "V")):
            if lower[i] > upper[i]:
                raise InputError(
                    f"HsvRange: lower {channel} ({lower[i]}) is above upper {channel} ({upper[i]})"
                )
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)

    @property
    def wraps(self) -> bool:
        """Whether the hue interval wraps around 180 (``lower hue > upper hue``)."""
        return self.lower[0] > self.upper[0]

    def in_range(self, hsv: NDArray[np.uint8]) -> NDArray[np.uint8]:
        """Mask (H, W) uint8, 255 where the HSV image (H, W, 3) uint8 is inside this range."""
        lo, hi = np.array(self.lower, np.uint8), np.array(self.upper, np.uint8)
        if not self.wraps:
            return _u8(cv2.inRange(hsv, lo, hi))
        top = np.array((179, hi[1], hi[2]), np.uint8)
        bottom = np.array((0, lo[1], lo[2]), np.uint8)
        return _u8(cv2.bitwise_or(cv2.inRange(hsv, lo, top), cv2.inRange(hsv, bottom, hi)))

    def __str__(self) -> str:
        return ",".join(map(str, self.lower)) + ":" + ",".join(map(str, self.upper))


@dataclass(frozen=True)
class ColorSpec:
    """A named colour: the union of one or more :class:`HsvRange`."""

    name: str
    ranges: tuple[HsvRange, ...]

    def __post_init__(self) -> None:
        name = str(self.name).strip()
        if not name:
            raise InputError("ColorSpec.name must not be empty")
        ranges = tuple(self.ranges)
        if not ranges or not all(isinstance(r, HsvRange) for r in ranges):
            raise InputError(f"ColorSpec '{name}' needs at least one HsvRange, got {self.ranges!r}")
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "ranges", ranges)

    def in_range(self, hsv: NDArray[np.uint8]) -> NDArray[np.uint8]:
        """Mask (H, W) uint8, 255 where the HSV image is inside any of the ranges."""
        mask = self.ranges[0].in_range(hsv)
        for r in self.ranges[1:]:
            mask = _u8(cv2.bitwise_or(mask, r.in_range(hsv)))
        return mask


def _spec(name: str, *bands: tuple[int, int]) -> ColorSpec:
    # Saturation >= 100 keeps greys, whites and skin-like pastels out; value >= 70 drops near-black pixels,
    # whose hue is noise. Hue bands are disjoint, so one pixel belongs to at most one named colour.
    return ColorSpec(name, tuple(HsvRange((lo, 100, 70), (hi, 255, 255)) for lo, hi in bands))


NAMED_COLORS: Mapping[str, ColorSpec] = MappingProxyType(
    {
        spec.name: spec
        for spec in (
            _spec("red", (0, 10), (170, 179)),
            _spec("orange", (11, 22)),
            _spec("yellow", (23, 34)),
            _spec("green", (35, 85)),
            _spec("cyan", (86, 100)),
            _spec("blue", (101, 130)),
            _spec("purple", (131, 145)),
            _spec("magenta", (146, 169)),
        )
    }
)
"""The built-in colours (OpenCV HSV hue bands, ``S >= 100``, ``V >= 70``)."""

_RANGE_RE = re.compile(r"^\s*(\d+)\s*,\s*(\d+)\s*,\s*(\d+)\s*:\s*(\d+)\s*,\s*(\d+)\s*,\s*(\d+)\s*$")


def parse_hsv_range(text: str) -> HsvRange:
    """``"h1,s1,v1:h2,s2,v2"`` -> :class:`HsvRange` (``h1 > h2`` wraps around 180).

    Raises :class:`InputError` with the expected format on anything else.
    """
    m = _RANGE_RE.match(str(text))
    if m is None:
        raise InputError(
            f"cannot read HSV range '{text}': expected 'h1,s1,v1:h2,s2,v2' "
            "(OpenCV HSV: H 0..179, S and V 0..255), e.g. '35,100,70:85,255,255'"
        )
    v = [int(g) for g in m.groups()]
    return HsvRange((v[0], v[1], v[2]), (v[3], v[4], v[5]))


def color_spec(color: str | ColorSpec | HsvRange) -> ColorSpec:
    """A :class:`ColorSpec` from a built-in name (``"red"``, case-insensitive), a custom range string
    ``"h1,s1,v1:h2,s2,v2"`` (named by that text) or ``"name=h1,s1,v1:h2,s2,v2"``, an :class:`HsvRange`
    (named by its text) or a :class:`ColorSpec` (returned as is).

    Raises :class:`InputError` listing the built-in names for an unknown name.
    """
    if isinstance(color, ColorSpec):
        return color
    if isinstance(color, HsvRange):
        return ColorSpec(str(color), (color,))
    if not isinstance(color, str):
        raise InputError(f"a colour must be a name, an 'h,s,v:h,s,v' string or a ColorSpec, got {color!r}")
    text = color.strip()
    if "=" in text:
        name, _, rng = text.partition("=")
        return ColorSpec(name.strip(), (parse_hsv_range(rng),))
    if ":" in text:
        return ColorSpec(text.replace(" ", ""), (parse_hsv_range(text),))
    spec = NAMED_COLORS.get(text.lower())
    if spec is None:
        raise InputError(
            f"unknown colour '{color}'; known colours are: {', '.join(NAMED_COLORS)} "
            "(or give a range 'h1,s1,v1:h2,s2,v2' in OpenCV HSV)"
        )
    return spec


def _kernel(size: int) -> NDArray[np.uint8] | None:
    return None if size <= 1 else _u8(cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size)))


def _u8(array: Any) -> NDArray[np.uint8]:
    # OpenCV's stubs type every returned image as a generic array; they are uint8 here (no copy made).
    return np.asarray(array, dtype=np.uint8)


class ColorBlobDetector:
    """Blobs of given colours in a BGR image, one :class:`Detections` row per connected blob.

    - ``colors``: names, range strings or :class:`ColorSpec` (see :func:`color_spec`); ``class_id`` indexes
      them and ``class_names`` are their names.
    - ``min_area_px``: smallest blob kept, in pixels of the mask (after morphology).
    - ``clahe``: lift dark regions by CLAHE on the ``V`` channel before thresholding. The lifted ``V`` is
      ``max(V, CLAHE(V))``: equalisation alone would also *darken* a dim object in a bright tile below
      the ``V`` floor, which is the opposite of what it is here for. ``clahe_clip_limit`` and
      ``clahe_tiles`` are OpenCV's ``clipLimit`` and ``tileGridSize`` (tiles per side).
    - ``open_px`` / ``close_px``: diameters of the elliptical opening and closing kernels (0 or 1 = off).
    - ``max_blobs``: at most this many rows per image, the largest blobs kept (None = no cap). Masks are
      (N, H, W) bool, so the cap also bounds memory.
    - ``masks``: whether to return per-blob masks at all.

    Output, per blob: ``xyxy`` from the component's bounding box (pixel edges: ``x, y, x + w, y + h``);
    ``confidence`` = *extent*, the fraction of the box covered by the blob (1 for an axis-aligned
    rectangle, pi/4 for a disc; low for ragged, thin or diagonal strands, which colour noise tends to be);
    ``mask`` (N, H, W) bool; ``data["centroid"]`` (N, 2) float64 subpixel centroid (u, v) with (0, 0) the
    centre of the top-left pixel; ``data["area_px"]`` (N,) int64 pixel count. Rows are ordered by colour
    (``class_id``), then by area, largest first.

    Input: uint8 BGR (H, W, 3). A grey (H, W) or (H, W, 1) image, another channel count or another dtype is
    an :class:`InputError` (colour needs colour).

    >>> image = np.zeros((100, 120, 3), np.uint8)
    >>> _ = cv2.rectangle(image, (10, 20), (39, 49), (0, 0, 255), -1)  # red, columns 10..39, rows 20..49
    >>> _ = cv2.circle(image, (80, 60), 12, (255, 0, 0), -1)  # a blue disc centred on pixel (80, 60)
    >>> blobs = ColorBlobDetector(["red", "blue"], min_area_px=50)(image)
    >>> blobs.names, blobs.xyxy.tolist(), blobs.data["centroid"].round(3).tolist()
    (['red', 'blue'], [[10.0, 20.0, 40.0, 50.0], [68.0, 48.0, 93.0, 73.0]], [[24.5, 34.5], [80.0, 60.0]])
    """

    def __init__(
        self,
        colors: Iterable[str | ColorSpec | HsvRange] | str = ("red", "green", "blue"),
        min_area_px: int = 100,
        clahe: bool = True,
        open_px: int = 3,
        close_px: int = 5,
        max_blobs: int | None = 64,
        masks: bool = True,
        clahe_clip_limit: float = 2.0,
        clahe_tiles: int = 8,
    ) -> None:
        if isinstance(colors, (str, ColorSpec, HsvRange)):
            colors = (colors,)
        self.colors: tuple[ColorSpec, ...] = tuple(color_spec(c) for c in colors)
        if not self.colors:
            raise InputError("ColorBlobDetector needs at least one colour")
        names = [c.name for c in self.colors]
        if len(set(names)) != len(names):
            raise InputError(f"ColorBlobDetector colour names must be unique, got {names}")
        self.class_names: tuple[str, ...] = tuple(names)
        self.min_area_px = require_int("min_area_px", min_area_px, 1)
        self.open_px = require_int("open_px", open_px, 0)
        self.close_px = require_int("close_px", close_px, 0)
        self.max_blobs = None if max_blobs is None else require_int("max_blobs", max_blobs, 1)
        self.masks = bool(masks)
        self.clahe = bool(clahe)
        if not np.isfinite(clahe_clip_limit) or clahe_clip_limit <= 0:
            raise InputError(f"clahe_clip_limit must be > 0, got {clahe_clip_limit!r}")
        tiles = require_int("clahe_tiles", clahe_tiles, 1)
        self._clahe = cv2.createCLAHE(clipLimit=float(clahe_clip_limit), tileGridSize=(tiles, tiles))
        self._open = _kernel(self.open_px)
        self._close = _kernel(self.close_px)

    def hsv(self, image: NDArray[np.uint8]) -> NDArray[np.uint8]:
        """The HSV image (H, W, 3) uint8 thresholding sees (after CLAHE on ``V`` when enabled)."""
        _check_bgr(image)
        hsv = _u8(cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_BGR2HSV))
        if self.clahe:
            v = np.ascontiguousarray(hsv[..., 2])
            hsv[..., 2] = np.maximum(v, self._clahe.apply(v))
        return hsv

    def color_mask(self, image: NDArray[np.uint8], index: int) -> NDArray[np.uint8]:
        """The cleaned (H, W) uint8 mask (0/255) of colour ``index`` in a BGR image, before blob
        selection."""
        return self._clean(self.colors[index].in_range(self.hsv(image)))

    def _clean(self, mask: NDArray[np.uint8]) -> NDArray[np.uint8]:
        if self._open is not None:
            mask = _u8(cv2.morphologyEx(mask, cv2.MORPH_OPEN, self._open))
        if self._close is not None:
            mask = _u8(cv2.morphologyEx(mask, cv2.MORPH_CLOSE, self._close))
        return mask

    def __call__(self, image: NDArray[np.uint8]) -> Detections:
        """Blobs in a uint8 BGR image (H, W, 3); see the class docstring for the output."""
        hsv = self.hsv(image)
        boxes: list[NDArray[Any]] = []
        areas: list[NDArray[Any]] = []
        cents: list[NDArray[Any]] = []
        cids: list[NDArray[Any]] = []
        label_ids: list[NDArray[Any]] = []
        label_maps: list[NDArray[np.int32]] = []
        for cid, spec in enumerate(self.colors):
            mask = self._clean(spec.in_range(hsv))
            n, labels, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
            area = stats[1:n, cv2.CC_STAT_AREA]
            ids = np.flatnonzero(area >= self.min_area_px) + 1  # label 0 is the background
            if ids.size == 0:
                continue
            order = np.argsort(-stats[ids, cv2.CC_STAT_AREA], kind="stable")
            ids = ids[order]
            boxes.append(stats[ids, :4])
            areas.append(stats[ids, cv2.CC_STAT_AREA])
            cents.append(centroids[ids])
            cids.append(np.full(ids.size, cid, np.int32))
            label_ids.append(ids)
            label_maps.append(np.asarray(labels, dtype=np.int32))
        if not boxes:
            return Detections(
                xyxy=np.zeros((0, 4), np.float32),
                confidence=np.zeros(0, np.float32),
                class_id=np.zeros(0, np.int32),
                mask=np.zeros((0, *hsv.shape[:2]), bool) if self.masks else None,
                data={"centroid": np.zeros((0, 2)), "area_px": np.zeros(0, np.int64)},
                class_names=self.class_names,
            )

        xywh = np.concatenate(boxes).astype(np.float32)
        area = np.concatenate(areas).astype(np.int64)
        keep = np.arange(area.size)
        if self.max_blobs is not None and area.size > self.max_blobs:
            keep = np.sort(np.argsort(-area, kind="stable")[: self.max_blobs])  # largest, order kept
        xyxy = np.column_stack([xywh[:, 0], xywh[:, 1], xywh[:, 0] + xywh[:, 2], xywh[:, 1] + xywh[:, 3]])
        extent = area / np.maximum(xywh[:, 2] * xywh[:, 3], 1.0)

        mask_out: NDArray[np.bool_] | None = None
        if self.masks:
            per_colour = []
            start = 0
            for labels, ids in zip(label_maps, label_ids):
                stop = start + ids.size
                chosen = ids[keep[(keep >= start) & (keep < stop)] - start]
                if chosen.size:
                    per_colour.append(labels[None, :, :] == chosen[:, None, None].astype(np.int32))
                start = stop
            mask_out = np.concatenate(per_colour)

        return Detections(
            xyxy=xyxy[keep],
            confidence=extent[keep].astype(np.float32),
            class_id=np.concatenate(cids)[keep],
            mask=mask_out,
            data={"centroid": np.concatenate(cents)[keep].astype(np.float64), "area_px": area[keep]},
            class_names=self.class_names,
        )

    def __repr__(self) -> str:
        return (
            f"ColorBlobDetector(colors={self.class_names}, min_area_px={self.min_area_px}, "
            f"clahe={self.clahe}, open_px={self.open_px}, close_px={self.close_px}, "
            f"max_blobs={self.max_blobs})"
        )


def _check_bgr(image: Any) -> None:
    if not isinstance(image, np.ndarray):
        raise InputError(f"image must be a numpy uint8 BGR array (H, W, 3), got {type(image).__name__}")
    if image.dtype != np.uint8:
        raise InputError(f"image must be uint8 BGR (H, W, 3), got dtype {image.dtype}")
    if image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 1):
        raise InputError(
            f"colour-blob detection needs a 3-channel BGR image, got a grey image of shape {image.shape}"
        )
    if image.ndim != 3 or image.shape[2] != 3:
        raise InputError(f"image must be uint8 BGR with shape (H, W, 3), got shape {image.shape}")
    if image.shape[0] == 0 or image.shape[1] == 0:
        raise InputError(f"image is empty (shape {image.shape})")
