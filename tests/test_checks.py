"""robosight.checks: the array and image checks (as_gray, as_bgr, require_shape, require_finite) and the
re-exported number checks."""

from __future__ import annotations

import doctest

import cv2
import numpy as np
import pytest

import robosight.checks
import robosight.errors
from robosight.checks import as_bgr, as_gray, require_finite, require_float, require_int, require_shape
from robosight.errors import InputError

RNG = np.random.default_rng(7)
BGR = RNG.integers(0, 256, (31, 47, 3), dtype=np.uint8)
BGRA = RNG.integers(0, 256, (31, 47, 4), dtype=np.uint8)
GRAY = RNG.integers(0, 256, (31, 47), dtype=np.uint8)


def test_doctests_run():
    assert doctest.testmod(robosight.checks).failed == 0


def test_require_int_and_float_are_the_errors_ones():
    assert require_int is robosight.errors.require_int
    assert require_float is robosight.errors.require_float
    assert require_int("n", 3, 1) == 3
    with pytest.raises(InputError, match="n must be an integer >= 1, got True"):
        require_int("n", True, 1)


# ----- as_gray -----------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("image", "expected"),
    [
        (BGR, cv2.cvtColor(BGR, cv2.COLOR_BGR2GRAY)),
        (BGRA, cv2.cvtColor(BGRA, cv2.COLOR_BGRA2GRAY)),
        (GRAY, GRAY),
        (GRAY[:, :, None], GRAY),
        (BGR[::2, ::3], cv2.cvtColor(np.ascontiguousarray(BGR[::2, ::3]), cv2.COLOR_BGR2GRAY)),
    ],
    ids=["bgr", "bgra", "gray", "gray-1-channel", "bgr-strided"],
)
def test_as_gray_gives_opencvs_conversion_bit_for_bit(image, expected):
    out = as_gray(image)
    assert out.dtype == np.uint8 and out.shape == expected.shape
    np.testing.assert_array_equal(out, expected)


def test_as_gray_returns_grey_input_as_a_view_not_a_copy():
    assert as_gray(GRAY) is GRAY
    squeezed = as_gray(GRAY[:, :, None])
    assert np.shares_memory(squeezed, GRAY) and squeezed.shape == GRAY.shape
    strided = GRAY[::2, 1:]
    assert np.shares_memory(as_gray(strided), GRAY)
    assert not np.shares_memory(as_gray(BGR), BGR)  # a conversion is a new array; the input is untouched


BAD_IMAGES = [
    (BGR.astype(np.float32), "dtype float32"),
    (GRAY.astype(np.uint16), "dtype uint16"),
    (GRAY.astype(bool), "dtype bool"),
    (np.zeros((0, 0), np.uint8), r"shape \(0, 0\)"),
    (np.zeros((0, 5, 3), np.uint8), r"shape \(0, 5, 3\)"),
    (np.zeros((4, 5, 2), np.uint8), r"shape \(4, 5, 2\)"),
    (np.zeros((4, 5, 5), np.uint8), r"shape \(4, 5, 5\)"),
    (np.zeros((2, 2, 2, 2, 2), np.uint8), r"shape \(2, 2, 2, 2, 2\)"),
    (np.zeros(5, np.uint8), r"shape \(5,\)"),
    (np.uint8(3), r"shape \(\)"),
]


@pytest.mark.parametrize(("image", "given"), BAD_IMAGES)
@pytest.mark.parametrize("convert", [as_gray, as_bgr])
def test_bad_images_are_refused_naming_the_argument_and_what_was_given(convert, image, given):
    with pytest.raises(InputError, match=rf"^left camera must be a non-empty 8-bit \(uint8\) grey .* got .*{given}"):
        convert(image, "left camera")


def test_non_array_input_is_refused_with_its_dtype():
    with pytest.raises(InputError, match=r"^image must be .*got dtype <U5"):
        as_gray("hello")
    with pytest.raises(InputError, match="image must be"):
        as_bgr([[1.5, 2.0]])


def test_nested_lists_of_uint8_values_are_not_guessed_to_be_images():
    with pytest.raises(InputError, match="dtype int"):
        as_gray([[1, 2], [3, 4]])


# ----- as_bgr ------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("image", "expected"),
    [
        (GRAY, cv2.cvtColor(GRAY, cv2.COLOR_GRAY2BGR)),
        (GRAY[:, :, None], cv2.cvtColor(GRAY, cv2.COLOR_GRAY2BGR)),
        (BGRA, cv2.cvtColor(BGRA, cv2.COLOR_BGRA2BGR)),
        (BGR, BGR),
    ],
    ids=["gray", "gray-1-channel", "bgra", "bgr"],
)
def test_as_bgr_gives_opencvs_conversion_bit_for_bit(image, expected):
    out = as_bgr(image)
    assert out.dtype == np.uint8 and out.shape == expected.shape
    np.testing.assert_array_equal(out, expected)


def test_as_bgr_returns_bgr_input_as_is_and_grey_as_three_equal_channels():
    assert as_bgr(BGR) is BGR
    assert np.shares_memory(as_bgr(BGR[1:, ::2]), BGR)
    out = as_bgr(GRAY)
    assert all(np.array_equal(out[:, :, c], GRAY) for c in range(3))
    np.testing.assert_array_equal(as_gray(as_bgr(GRAY)), GRAY)  # grey -> BGR -> grey is exact


# ----- require_shape / require_finite -------------------------------------------------------------------


@pytest.mark.parametrize(
    ("shape", "pattern"),
    [
        ((5, 4, 2), (None, 4, 2)),
        ((0, 4, 2), (None, 4, 2)),
        ((5, 4, 2), ("N", 4, 2)),
        ((3,), (3,)),
        ((2, 3), (None, None)),
        ((), ()),
    ],
)
def test_require_shape_accepts_matching_shapes_with_wildcards(shape, pattern):
    arr = np.zeros(shape)
    assert require_shape("corners", arr, pattern) is arr


@pytest.mark.parametrize(
    ("shape", "pattern", "message"),
    [
        ((5, 3, 2), (None, 4, 2), r"corners must have shape \(\*, 4, 2\), got \(5, 3, 2\)"),
        ((4, 2), (None, 4, 2), r"corners must have shape \(\*, 4, 2\), got \(4, 2\)"),
        ((1, 5, 4, 2), (None, 4, 2), r"got \(1, 5, 4, 2\)"),
        ((5, 3), ("N", 4), r"corners must have shape \(N, 4\), got \(5, 3\)"),
        ((2,), (3,), r"corners must have shape \(3,\), got \(2,\)"),
        ((), (3,), r"got \(\)"),
    ],
)
def test_require_shape_says_what_was_expected_and_what_was_given(shape, pattern, message):
    with pytest.raises(InputError, match=message):
        require_shape("corners", np.zeros(shape), pattern)


def test_require_shape_takes_array_likes():
    out = require_shape("uv", [[1.0, 2.0], [3.0, 4.0]], (None, 2))
    assert isinstance(out, np.ndarray) and out.shape == (2, 2)


def test_require_finite():
    arr = np.arange(6.0).reshape(2, 3)
    assert require_finite("points", arr) is arr
    assert require_finite("ids", np.arange(3)).dtype.kind == "i"
    with pytest.raises(InputError, match="points must be finite, got 2 NaN or infinite of 6 entries"):
        require_finite("points", [1.0, np.nan, 3.0, np.inf, 5.0, 6.0])
    with pytest.raises(InputError, match="points must be an array of finite numbers, got dtype <U1"):
        require_finite("points", ["a"])
    with pytest.raises(InputError, match="dtype bool"):
        require_finite("points", [True])
