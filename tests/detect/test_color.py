"""HSV colour blobs on synthetic scenes drawn with known shapes, colours and seeded noise."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from robosight.detect import Detector
from robosight.detect.color import (
    NAMED_COLORS,
    ColorBlobDetector,
    ColorSpec,
    HsvRange,
    color_spec,
    parse_hsv_range,
)
from robosight.errors import InputError

H, W = 240, 320

# Moderately bright, saturated colours (max channel ~190), so that at 0.35x lighting their V (~66) falls
# under the V >= 70 floor unless CLAHE lifts it.
RED_LOW_HUE = (40, 40, 190)  # hue ~0
RED_HIGH_HUE = (70, 25, 190)  # hue ~171: the red band on the other side of 180
GREEN = (50, 180, 40)
BLUE = (190, 70, 40)

# (kind, geometry, BGR, colour name); circles (centre u, v, radius), rectangles (x1, y1, x2, y2) inclusive.
SHAPES = [
    ("circle", (70, 65, 28), RED_LOW_HUE, "red"),
    ("circle", (80, 175, 22), RED_HIGH_HUE, "red"),
    ("rect", (170, 35, 231, 84), GREEN, "green"),
    ("circle", (250, 170, 31), BLUE, "blue"),
]


def _background(seed: int = 0) -> np.ndarray:
    """Textured grey (a smooth pattern plus a gradient) - no colour, but not flat either."""
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
    grey = 110 + 30 * np.sin(xx / 17.0) * np.cos(yy / 23.0) + 25 * xx / W
    return np.repeat(grey[..., None], 3, axis=2)


def _noisy(img: np.ndarray, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.clip(img + rng.normal(0.0, 6.0, img.shape), 0, 255).astype(np.uint8)


def _draw(img: np.ndarray, kind: str, geom: tuple[int, ...], bgr: tuple[int, int, int]) -> None:
    if kind == "circle":
        u, v, r = geom
        cv2.circle(img, (u, v), r, bgr, thickness=-1)
    else:
        x1, y1, x2, y2 = geom
        cv2.rectangle(img, (x1, y1), (x2, y2), bgr, thickness=-1)


def _expected_box(kind: str, geom: tuple[int, ...]) -> tuple[float, float, float, float]:
    """xyxy pixel edges of a drawn shape (a filled circle covers columns u - r .. u + r)."""
    if kind == "circle":
        u, v, r = geom
        return (u - r, v - r, u + r + 1, v + r + 1)
    x1, y1, x2, y2 = geom
    return (x1, y1, x2 + 1, y2 + 1)


def _expected_centre(kind: str, geom: tuple[int, ...]) -> tuple[float, float]:
    """Centroid in pixel-centre coordinates."""
    if kind == "circle":
        return (float(geom[0]), float(geom[1]))
    x1, y1, x2, y2 = geom
    return ((x1 + x2) / 2.0, (y1 + y2) / 2.0)


def scene(seed: int = 0) -> np.ndarray:
    img = _background().astype(np.uint8)
    for kind, geom, bgr, _ in SHAPES:
        _draw(img, kind, geom, bgr)
    return _noisy(img.astype(np.float32), seed)


def _match(dets, kind, geom, name):
    """The detection of colour ``name`` whose box is closest to the drawn shape's."""
    exp = np.array(_expected_box(kind, geom), np.float32)
    cand = np.flatnonzero(np.array(dets.names) == name)
    assert cand.size, f"no {name} detection"
    best = cand[np.argmin(np.abs(dets.xyxy[cand] - exp).max(axis=1))]
    return best, exp


def _hue(bgr: tuple[int, int, int]) -> int:
    return int(cv2.cvtColor(np.uint8([[bgr]]), cv2.COLOR_BGR2HSV)[0, 0, 0])


# --- the drawn scene --------------------------------------------------------------------------------


def test_finds_exactly_the_drawn_blobs_with_their_colour_names() -> None:
    dets = ColorBlobDetector()(scene())
    assert dets.class_names == ("red", "green", "blue")
    assert sorted(dets.names) == sorted(name for *_, name in SHAPES)
    assert list(dets.class_id) == sorted(dets.class_id)  # ordered by colour


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("kind, geom, bgr, name", SHAPES)
def test_box_within_one_pixel_and_centroid_within_half_a_pixel_of_the_drawn_shape(
    seed, kind, geom, bgr, name
) -> None:
    dets = ColorBlobDetector()(scene(seed))
    i, exp = _match(dets, kind, geom, name)
    np.testing.assert_allclose(dets.xyxy[i], exp, atol=1.0)
    np.testing.assert_allclose(dets.data["centroid"][i], _expected_centre(kind, geom), atol=0.5)


def test_red_is_found_on_both_sides_of_the_hue_wrap() -> None:
    assert _hue(RED_LOW_HUE) <= 10 and _hue(RED_HIGH_HUE) >= 170  # the scene really uses both bands
    for pure in [(0, 0, 255), (60, 0, 230)]:  # pure red (hue 0) and a magenta-ish red (hue ~172)
        img = _background().astype(np.uint8)
        cv2.circle(img, (160, 120), 30, pure, -1)
        dets = ColorBlobDetector(colors=("red",))(_noisy(img.astype(np.float32), 5))
        assert len(dets) == 1, (pure, _hue(pure))
        np.testing.assert_allclose(dets.xyxy[0], (130, 90, 191, 151), atol=1.0)


def test_masks_area_and_confidence_describe_each_blob() -> None:
    img = scene()
    dets = ColorBlobDetector()(img)
    assert dets.mask is not None and dets.mask.shape == (len(dets), H, W)
    np.testing.assert_array_equal(dets.mask.reshape(len(dets), -1).sum(axis=1), dets.data["area_px"])
    for m, box in zip(dets.mask, dets.xyxy.astype(int)):
        rows, cols = np.nonzero(m)
        assert (cols.min(), rows.min(), cols.max() + 1, rows.max() + 1) == tuple(box)
    assert not np.any(dets.mask.sum(axis=0) > 1)  # blobs do not overlap
    # confidence = extent: ~1 for the rectangle, ~pi/4 for discs
    i, _ = _match(dets, *SHAPES[2][:2], "green")
    assert dets.confidence[i] > 0.97
    j, _ = _match(dets, *SHAPES[3][:2], "blue")
    assert abs(dets.confidence[j] - np.pi / 4) < 0.03
    assert np.all((dets.confidence > 0) & (dets.confidence <= 1))


def test_input_image_is_not_modified() -> None:
    img = scene()
    before = img.copy()
    ColorBlobDetector()(img)
    np.testing.assert_array_equal(img, before)


def test_is_a_detector() -> None:
    assert isinstance(ColorBlobDetector(), Detector)


# --- lighting ----------------------------------------------------------------------------------------


def test_dim_scene_is_still_found_with_clahe_but_not_without() -> None:
    dark = (scene().astype(np.float32) * 0.35).astype(np.uint8)
    with_clahe = ColorBlobDetector(clahe=True)(dark)
    without = ColorBlobDetector(clahe=False)(dark)
    assert sorted(with_clahe.names) == sorted(name for *_, name in SHAPES)
    for kind, geom, _, name in SHAPES:
        i, exp = _match(with_clahe, kind, geom, name)
        np.testing.assert_allclose(with_clahe.xyxy[i], exp, atol=1.5)
    assert len(without) < len(SHAPES)
    assert without.data["area_px"].sum() < 0.5 * with_clahe.data["area_px"].sum()


def test_clahe_does_not_lose_blobs_in_a_bright_scene() -> None:
    img = scene()
    a, b = ColorBlobDetector(clahe=True)(img), ColorBlobDetector(clahe=False)(img)
    assert sorted(a.names) == sorted(b.names)
    np.testing.assert_allclose(np.sort(a.xyxy, axis=0), np.sort(b.xyxy, axis=0), atol=1.0)


# --- filtering ---------------------------------------------------------------------------------------


def test_min_area_drops_small_blobs() -> None:
    img = _background().astype(np.uint8)
    cv2.circle(img, (80, 120), 4, (0, 0, 230), -1)  # ~49 px
    cv2.circle(img, (220, 120), 15, (0, 0, 230), -1)  # ~700 px
    img = _noisy(img.astype(np.float32), 3)
    big_only = ColorBlobDetector(colors="red", min_area_px=100)(img)
    both = ColorBlobDetector(colors="red", min_area_px=20)(img)
    assert len(big_only) == 1 and big_only.data["area_px"][0] > 600
    assert len(both) == 2
    assert list(both.data["area_px"]) == sorted(both.data["area_px"], reverse=True)


def test_max_blobs_keeps_the_largest() -> None:
    img = scene()
    dets = ColorBlobDetector(max_blobs=2)(img)
    everything = ColorBlobDetector(max_blobs=None)(img)
    assert len(dets) == 2
    assert set(dets.data["area_px"]) == set(np.sort(everything.data["area_px"])[-2:])
    assert dets.mask is not None and dets.mask.shape[0] == 2


@pytest.mark.parametrize("seed", [0, 1])
def test_grey_scene_has_no_detections_in_any_colour(seed: int) -> None:
    img = _noisy(_background(), seed)
    for dark in (1.0, 0.35):
        dets = ColorBlobDetector(colors=tuple(NAMED_COLORS), min_area_px=20)(
            (img.astype(np.float32) * dark).astype(np.uint8)
        )
        assert len(dets) == 0
        assert dets.mask is not None and dets.mask.shape == (0, H, W)
        assert dets.data["centroid"].shape == (0, 2)


def test_masks_can_be_switched_off() -> None:
    dets = ColorBlobDetector(masks=False)(scene())
    assert dets.mask is None and len(dets) == len(SHAPES)


# --- colour specs ------------------------------------------------------------------------------------


def test_unknown_colour_name_lists_the_known_ones() -> None:
    with pytest.raises(InputError, match="unknown colour 'teal'.*red.*green.*blue"):
        color_spec("teal")
    with pytest.raises(InputError, match="unknown colour"):
        ColorBlobDetector(colors=("red", "teal"))


def test_names_are_case_insensitive_and_a_single_string_is_one_colour() -> None:
    assert color_spec(" Red ") is NAMED_COLORS["red"]
    assert ColorBlobDetector(colors="green").class_names == ("green",)


def test_range_strings_parse_and_detect() -> None:
    assert parse_hsv_range("35,100,70:85,255,255") == HsvRange((35, 100, 70), (85, 255, 255))
    spec = color_spec("leaf=35,100,70:85,255,255")
    assert spec.name == "leaf"
    assert color_spec("35, 100, 70 : 85, 255, 255").name == "35,100,70:85,255,255"
    dets = ColorBlobDetector(colors=(spec,))(scene())
    assert dets.names == ["leaf"]


def test_a_hue_range_that_wraps_matches_both_red_bands() -> None:
    wrapped = color_spec("170,100,70:10,255,255")
    assert wrapped.ranges[0].wraps
    hsv = ColorBlobDetector(clahe=False).hsv(scene())
    np.testing.assert_array_equal(wrapped.in_range(hsv), NAMED_COLORS["red"].in_range(hsv))


@pytest.mark.parametrize(
    "text",
    ["", "red", "1,2:3,4", "180,0,0:10,255,255", "0,0,0:10,256,255", "10,200,0:20,100,255", "a,b,c:d,e,f"],
)
def test_bad_range_strings_are_input_errors(text: str) -> None:
    with pytest.raises(InputError):
        parse_hsv_range(text)


def test_colour_spec_validation() -> None:
    with pytest.raises(InputError):
        ColorSpec("x", ())
    with pytest.raises(InputError):
        ColorBlobDetector(colors=())
    with pytest.raises(InputError, match="unique"):
        ColorBlobDetector(colors=("red", "red"))
    with pytest.raises(InputError):
        ColorBlobDetector(min_area_px=0)


# --- bad images --------------------------------------------------------------------------------------


@pytest.mark.parametrize("shape", [(H, W), (H, W, 1)])
def test_grey_image_is_a_clear_error(shape) -> None:
    with pytest.raises(InputError, match="3-channel BGR.*grey"):
        ColorBlobDetector()(np.zeros(shape, np.uint8))


@pytest.mark.parametrize(
    "image",
    [
        np.zeros((H, W, 3), np.float32),
        np.zeros((H, W, 3), np.uint16),
        np.zeros((H, W, 4), np.uint8),
        np.zeros((0, W, 3), np.uint8),
        [[0, 0, 0]],
    ],
    ids=["float32", "uint16", "bgra", "empty", "list"],
)
def test_wrong_dtype_or_shape_is_an_input_error(image) -> None:
    with pytest.raises(InputError):
        ColorBlobDetector()(image)


def test_make_detector_parses_colour_names_and_hsv_ranges():
    from robosight.detect.factory import make_detector

    assert make_detector("color:red,green").class_names == ("red", "green")
    assert len(make_detector("color:35,100,70:85,255,255").class_names) == 1
    names = make_detector("color:red;mine=35,100,70:85,255,255").class_names
    assert names[0] == "red" and names[1] == "mine" and len(names) == 2
