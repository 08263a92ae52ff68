"""One table of number checks, used by the API, the file readers and the CLI.

Every physical or counting parameter a user can set is declared once in :data:`NUMBERS`: its unit, its
valid range and whether it must be a whole number. :func:`check_number` (or :func:`checked`) returns the
value as ``float`` / ``int`` or raises :class:`~robosight.errors.ParameterError` naming the *parameter*
(``marker_length_m``); the CLI maps parameter names to its flags (``--marker-mm``) in one place, so the
library never speaks of flags.

NaN, infinities, booleans, strings and numbers too large for a float are refused everywhere.

The array and image checks live here too: :func:`require_int` / :func:`require_float` (one argument,
:class:`~robosight.errors.InputError`), :func:`require_shape`, :func:`require_finite`, and the image-kind
conversions :func:`as_gray` / :func:`as_bgr` that every module uses instead of its own ``cv2.cvtColor``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Integral, Real
from typing import Any

import numpy as np
from numpy.typing import NDArray

from robosight.errors import InputError, ParameterError
from robosight.errors import require_float as require_float  # re-exported: the one home of checks
from robosight.errors import require_int as require_int


@dataclass(frozen=True)
class NumberCheck:
    """A parameter's valid values: ``lo`` <= value <= ``hi`` (strict where ``*_open``), finite, whole
    if ``integer``; ``unit`` for the message."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    integer: bool = False
    unit: str = ""

    def describe(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        kind = "a whole number" if self.integer else "a finite number"
        parts = []
        if self.lo is not None:
            parts.append(f"{'>' if self.lo_open else '>='} {_fmt(self.lo)}{unit}")
        if self.hi is not None:
            parts.append(f"{'<' if self.hi_open else '<='} {_fmt(self.hi)}{unit}")
        return kind + (" " + " and ".join(parts) if parts else "")


def _fmt(v: float) -> str:
    return str(int(v)) if float(v).is_integer() and abs(v) < 1e15 else f"{v:g}"


POSITIVE = NumberCheck(lo=0.0, lo_open=True)
COUNT = NumberCheck(lo=1, integer=True)

#: The parameters of the API and of the files it reads, by name. Lengths in metres (the library's unit).
NUMBERS: dict[str, NumberCheck] = {
    # markers
    # 10 µm: far below any printed marker, but a length typed in the wrong unit (0.05 "mm") is still
    # let through to the caller's unit warning rather than refused.
    "marker_length_m": NumberCheck(lo=1e-5, hi=100.0, unit="m"),
    "square_length_m": NumberCheck(lo=1e-4, hi=100.0, unit="m"),
    "object_width_m": NumberCheck(lo=1e-4, hi=1e3, unit="m"),
    "depth_scale_m": NumberCheck(lo=0.0, lo_open=True, hi=1e3, unit="m per depth unit"),
    # camera intrinsics
    "fx": NumberCheck(lo=0.0, lo_open=True, hi=1e7, unit="px"),
    "fy": NumberCheck(lo=0.0, lo_open=True, hi=1e7, unit="px"),
    "width": NumberCheck(lo=1, hi=65535, integer=True, unit="px"),
    "height": NumberCheck(lo=1, hi=65535, integer=True, unit="px"),
    # principal point: the size-independent bound (the largest image, widened by one image size on each
    # side); CameraModel checks the bound for its own size, principal_point_check(width or height)
    "cx": NumberCheck(lo=-65535, hi=2 * 65535, unit="px"),
    "cy": NumberCheck(lo=-65535, hi=2 * 65535, unit="px"),
    # counts and seeds
    "seed": NumberCheck(lo=0, hi=2**32 - 1, integer=True),
    "max_frames": NumberCheck(lo=1, hi=10**12, integer=True, unit="frames"),  # a typo, not a run
    "max_views": COUNT,
    "views": COUNT,
    "frames": COUNT,
    "full_frame_every": COUNT,
    "threads": NumberCheck(lo=1, hi=256, integer=True),
    # detection
    "confidence": NumberCheck(lo=0.0, hi=1.0),
    "min_confidence": NumberCheck(lo=0.0, hi=1.0),
    "iou_threshold": NumberCheck(lo=0.0, hi=1.0),
    "fps": NumberCheck(lo=0.0, lo_open=True, hi=1e4, unit="frames/s"),
    "duration_s": NumberCheck(lo=0.0, lo_open=True, hi=600.0, unit="s"),
    "imgsz": NumberCheck(lo=32, hi=8192, integer=True, unit="px"),
    "dpi": NumberCheck(lo=10.0, hi=2400.0, unit="dpi"),
    "margin_mm": NumberCheck(lo=0.0, hi=1000.0, unit="mm"),
    # MOTChallenge data (track/mot.py, track/evaluate.py)
    "seq_length": NumberCheck(lo=1, hi=1_000_000, integer=True, unit="frames"),  # one list item per frame
    # a threshold on det.txt scores: any finite number (DPM's MOT16/17 scores are not in [0, 1]);
    # checked under the parameter's own name, min_confidence
    "mot_min_confidence": NumberCheck(),
    # robots (DH parameters, metres and radians)
    "dh_a_m": NumberCheck(lo=-100.0, hi=100.0, unit="m"),
    "dh_d_m": NumberCheck(lo=-100.0, hi=100.0, unit="m"),
    "angle_rad": NumberCheck(lo=-1e3, hi=1e3, unit="rad"),
    # the same angles written in degrees (hand-written arm files, rpy_deg of poses)
    "angle_deg": NumberCheck(lo=-math.degrees(1e3), hi=math.degrees(1e3), unit="deg"),
    # poses in robot files: offsets on a link (marker / body mounts, tool frame) and the base in a world frame
    "mount_xyz_m": NumberCheck(lo=-100.0, hi=100.0, unit="m"),
    "world_xyz_m": NumberCheck(lo=-1e6, hi=1e6, unit="m"),
    "quat_xyzw": NumberCheck(lo=-1.0 - 1e-9, hi=1.0 + 1e-9),  # a unit quaternion's components (+ rounding)
    "transform_entry": NumberCheck(lo=-1e6, hi=1e6),  # any entry of a 4x4 pose matrix (rotation or metres)
}


def principal_point_check(size_px: int) -> NumberCheck:
    """The valid principal point coordinate ``cx`` (``size_px`` = image width) or ``cy`` (height), in
    pixels: the image (pixel centres ``0 .. size_px - 1``) widened by one image size on each side,
    ``-size_px <= c <= 2 size_px``. A principal point off the image centre, even outside the image, is
    real (crops, shifted sensors); one image size beyond its edge is a unit, sign or field error."""
    return NumberCheck(lo=-float(size_px), hi=2.0 * float(size_px), unit="px")


def check_number(name: str, value: Any, check: NumberCheck | None = None) -> float | int:
    """``value`` as a float (an int for whole-number parameters) if it satisfies ``check`` (default:
    ``NUMBERS[name]``), else :class:`ParameterError` naming ``name``, the value and the valid range.

    >>> check_number("marker_length_m", "0.05"), check_number("seed", 3.0)  # text from YAML; whole numbers
    (0.05, 3)
    >>> check_number("marker_length_m", -1)
    Traceback (most recent call last):
    ...
    robosight.errors.ParameterError: marker_length_m: must be a finite number >= 1e-05 m and <= 100 m, got -1 m
    """
    spec = check if check is not None else NUMBERS.get(name)
    if spec is None:
        raise KeyError(f"no number check declared for {name!r}")  # a programming error, not user input
    if isinstance(value, str):  # YAML reads 1e-3 (no dot) as text
        value = _parse(value)
    if isinstance(value, bool) or not isinstance(value, Real):
        raise ParameterError(name, f"must be {spec.describe()}, got {value!r}")
    try:
        x = float(value)
    except OverflowError:
        raise ParameterError(name, f"must be {spec.describe()}, got a number too large") from None
    if not math.isfinite(x):
        raise ParameterError(name, f"must be {spec.describe()}, got {value!r}")
    if spec.integer:
        if isinstance(value, Integral):
            n = int(value)
        elif x.is_integer():
            n = int(x)
        else:
            raise ParameterError(name, f"must be {spec.describe()}, got {value!r}")
        _bounds(name, n, spec)
        return n
    _bounds(name, x, spec)
    return x


def _parse(text: str) -> Any:
    for kind in (int, float):
        try:
            return kind(text.strip())
        except ValueError:
            pass
    return text


def _bounds(name: str, x: float, spec: NumberCheck) -> None:
    too_low = spec.lo is not None and (x <= spec.lo if spec.lo_open else x < spec.lo)
    too_high = spec.hi is not None and (x >= spec.hi if spec.hi_open else x > spec.hi)
    if too_low or too_high:
        unit = f" {spec.unit}" if spec.unit else ""
        raise ParameterError(name, f"must be {spec.describe()}, got {_fmt(x)}{unit}")


def checked(**values: Any) -> dict[str, float | int]:
    """Check several declared parameters at once: ``checked(marker_length_m=0.05, seed=3)``."""
    return {name: check_number(name, v) for name, v in values.items()}


# ====================================================================================================
# Arrays and images
# ====================================================================================================
def _shape_text(shape: tuple[int | str | None, ...]) -> str:
    parts = ["*" if d is None else str(d) for d in shape]
    return "(" + ", ".join(parts) + ("," if len(parts) == 1 else "") + ")"


def require_shape(name: str, array: Any, shape: tuple[int | str | None, ...]) -> NDArray[Any]:
    """``array`` as a NumPy array if its shape is ``shape``, else :class:`InputError` naming ``name``,
    the expected and the given shape. ``None`` or a string in ``shape`` matches any length (a string
    only names it in the message: ``("N", 4)`` reads "must have shape (N, 4)").

    >>> require_shape("corners", np.zeros((5, 4, 2)), (None, 4, 2)).shape
    (5, 4, 2)
    """
    arr = np.asarray(array)
    ok = arr.ndim == len(shape) and all(
        want is None or isinstance(want, str) or got == want for got, want in zip(arr.shape, shape)
    )
    if not ok:
        raise InputError(f"{name} must have shape {_shape_text(shape)}, got {tuple(arr.shape)}")
    return arr


def require_finite(name: str, array: Any) -> NDArray[Any]:
    """``array`` as a NumPy array if it is numeric and every entry is finite (no NaN, no infinity),
    else :class:`InputError` naming ``name`` and how many entries are not."""
    arr = np.asarray(array)
    if arr.dtype == np.bool_ or not (np.issubdtype(arr.dtype, np.number)):
        raise InputError(f"{name} must be an array of finite numbers, got dtype {arr.dtype}")
    bad = arr.size - int(np.count_nonzero(np.isfinite(arr)))
    if bad:
        raise InputError(f"{name} must be finite, got {bad} NaN or infinite of {arr.size} entries")
    return arr


_IMAGE_KINDS = "a non-empty 8-bit (uint8) grey (H, W), BGR (H, W, 3) or BGRA (H, W, 4) image"


def _image(image: Any, name: str) -> NDArray[np.uint8]:
    img = np.asarray(image)
    if img.dtype != np.uint8 or img.ndim not in (2, 3) or img.size == 0 or (img.ndim == 3 and img.shape[2] not in (1, 3, 4)):
        raise InputError(f"{name} must be {_IMAGE_KINDS}, got dtype {img.dtype} shape {tuple(img.shape)}")
    return img


def as_gray(image: Any, name: str = "image") -> NDArray[np.uint8]:
    """``image`` as an (H, W) ``uint8`` grey image: grey input is returned as it is (a view, never a
    copy; (H, W, 1) is squeezed), BGR and BGRA are converted with OpenCV's ``COLOR_BGR2GRAY`` /
    ``COLOR_BGRA2GRAY`` (ITU-R BT.601 weights). :class:`InputError` naming ``name`` for any other dtype
    or shape, or an empty image.

    >>> as_gray(np.full((2, 3, 3), 255, np.uint8)).shape
    (2, 3)
    """
    img = _image(image, name)
    if img.ndim == 2:
        return img
    channels = img.shape[2]
    if channels == 1:
        return img[:, :, 0]
    import cv2  # here, not at the top: the number checks above are imported by light modules (the CLI)

    code = cv2.COLOR_BGR2GRAY if channels == 3 else cv2.COLOR_BGRA2GRAY
    return np.asarray(cv2.cvtColor(img, code), dtype=np.uint8)


def as_bgr(image: Any, name: str = "image") -> NDArray[np.uint8]:
    """``image`` as an (H, W, 3) ``uint8`` BGR image: BGR input is returned as it is (no copy), grey
    ((H, W) or (H, W, 1)) is converted with ``COLOR_GRAY2BGR`` (three equal channels), BGRA with
    ``COLOR_BGRA2BGR`` (alpha dropped). :class:`InputError` naming ``name`` for any other dtype or shape,
    or an empty image."""
    img = _image(image, name)
    if img.ndim == 3 and img.shape[2] == 3:
        return img
    import cv2

    code = cv2.COLOR_BGRA2BGR if img.ndim == 3 and img.shape[2] == 4 else cv2.COLOR_GRAY2BGR
    return np.asarray(cv2.cvtColor(img, code), dtype=np.uint8)
