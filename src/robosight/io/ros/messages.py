"""Conversions between ROS messages (objects of a rosbags typestore) and robosight types.

* Images: ``sensor_msgs/Image`` <-> ndarray for ``bgr8``, ``rgb8``, ``mono8`` (colour, returned as BGR or
  gray ``uint8``) and ``16UC1`` / ``32FC1`` (depth: millimetres / metres, returned as float32 metres, 0 =
  no reading, as :mod:`robosight.io.depth`); ``sensor_msgs/CompressedImage`` (jpeg, png) <-> ndarray.
* ``sensor_msgs/CameraInfo`` <-> :class:`~robosight.camera.CameraModel`: ``plumb_bob`` and
  ``rational_polynomial`` are the pinhole model (OpenCV's coefficient order, as ROS), ``equidistant`` is
  the fisheye model; ``P`` is written as ROS' calibrator writes it
  (:func:`robosight.camera.io.rectified_camera_matrix`), ``R = I`` (monocular).
* Header stamps <-> seconds (float, the source clock of :class:`~robosight.frames.Frame`).

Messages read from a ROS 1 bag carry ROS 1 field names (``K``, ``D``); both spellings are accepted.
Results (detections, poses, transforms, joints) become messages in :mod:`robosight.io.ros.results`.
rosbags is imported lazily: :class:`~robosight.errors.MissingDependencyError` without it.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any, cast

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.camera import CameraModel
from robosight.checks import as_bgr
from robosight.cvlog import imdecode_quiet
from robosight.errors import FrameError, InputError, MissingDependencyError

#: Raw image encodings read and written here, by kind.
COLOUR_ENCODINGS = ("bgr8", "rgb8", "mono8")
DEPTH_ENCODINGS = ("16UC1", "32FC1")
IMAGE_TYPE = "sensor_msgs/msg/Image"
COMPRESSED_TYPE = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO_TYPE = "sensor_msgs/msg/CameraInfo"

# encoding -> (dtype, channels); "8UC1"/"8UC3"/"mono16" are the same layouts under other names.
_LAYOUTS: dict[str, tuple[str, int]] = {
    "bgr8": ("u1", 3), "rgb8": ("u1", 3), "mono8": ("u1", 1), "8UC1": ("u1", 1), "8UC3": ("u1", 3),
    "16UC1": ("u2", 1), "mono16": ("u2", 1), "32FC1": ("f4", 1),
}
_ROS_MODELS = {"plumb_bob": "pinhole", "rational_polynomial": "pinhole", "equidistant": "fisheye"}


@lru_cache(maxsize=1)
def ros_typestore() -> Any:
    """rosbags' ROS 2 Humble typestore with the ``vision_msgs`` types registered (cached)."""
    try:
        from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    except ImportError:
        raise MissingDependencyError("rosbags", "ros", "ROS messages and bags") from None
    from robosight.io.ros.vision_msgs import VISION_MSGS_DEFINITIONS

    store = get_typestore(Stores.ROS2_HUMBLE)
    types: dict[str, Any] = {}
    for name, text in VISION_MSGS_DEFINITIONS.items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


# ----- time ------------------------------------------------------------------------------------------
def stamp_to_seconds(stamp: Any) -> float:
    """``builtin_interfaces/Time`` (``sec``, ``nanosec``) -> seconds."""
    return int(stamp.sec) + int(stamp.nanosec) * 1e-9


def seconds_to_nanoseconds(t: float) -> int:
    """Seconds -> integer nanoseconds (rounded); :class:`InputError` if not finite or negative.

    >>> seconds_to_nanoseconds(1.25), stamp_to_seconds(header(1.25, "camera").stamp)
    (1250000000, 1.25)
    """
    if not np.isfinite(t) or t < 0:
        raise InputError(f"a ROS time must be finite and >= 0 seconds, got {t!r}")
    return int(round(float(t) * 1e9))


def header(t: float, frame_id: str, store: Any | None = None) -> Any:
    """``std_msgs/Header`` with the stamp ``t`` seconds and ``frame_id``."""
    store = store or ros_typestore()
    sec, nanosec = divmod(seconds_to_nanoseconds(t), 1_000_000_000)
    stamp = store.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)
    return store.types["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)


# ----- raw images ------------------------------------------------------------------------------------
def image_to_array(msg: Any) -> NDArray[Any]:
    """A ``sensor_msgs/Image`` as an array in its own encoding: (H, W, 3) for 3 channels (in the message's
    channel order), (H, W) for one; rows padded to ``step`` are cut, big-endian data swapped.

    :class:`InputError` on an encoding outside :data:`_LAYOUTS`; :class:`FrameError` when the data do not
    fit ``height``/``step`` (a corrupt message)."""
    layout = _LAYOUTS.get(msg.encoding)
    if layout is None:
        raise InputError(f"unsupported image encoding {msg.encoding!r} "
                         f"(supported: {', '.join(COLOUR_ENCODINGS + DEPTH_ENCODINGS)})")
    kind, channels = layout
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    dtype = np.dtype((">" if msg.is_bigendian else "<") + kind)
    row = w * channels * dtype.itemsize
    data = np.asarray(msg.data, dtype=np.uint8)
    if step < row or data.size < h * step:
        raise FrameError(f"image data ({data.size} bytes) do not fit {w}x{h} {msg.encoding} (step {step})")
    rows = data[: h * step].reshape(h, step)[:, :row]
    arr = rows.view(dtype).reshape((h, w, channels) if channels > 1 else (h, w))
    return arr.astype(dtype.newbyteorder("="), copy=False)


def image_to_bgr(msg: Any) -> NDArray[np.uint8]:
    """A colour ``sensor_msgs/Image`` (``bgr8``, ``rgb8``, ``mono8``) as (H, W, 3) BGR ``uint8``."""
    if msg.encoding not in ("bgr8", "rgb8", "mono8", "8UC1", "8UC3"):
        raise InputError(f"image encoding {msg.encoding!r} is not a colour image "
                         f"(colour: {', '.join(COLOUR_ENCODINGS)}; depth goes to a depth topic)")
    arr = image_to_array(msg)
    if msg.encoding == "rgb8":
        return cast(NDArray[np.uint8], cv2.cvtColor(arr, cv2.COLOR_RGB2BGR))
    return np.ascontiguousarray(as_bgr(arr, f"a {msg.encoding} image message"))  # mono: three equal channels


def depth_to_metres(depth: NDArray[Any], encoding: str) -> NDArray[np.float32]:
    """A depth array in ``encoding`` (``16UC1``/``mono16`` millimetres, ``32FC1`` metres) as (H, W) float32
    metres; NaN, infinite and negative readings become 0 (no reading)."""
    if encoding in ("16UC1", "mono16"):
        return depth.astype(np.float32) * np.float32(0.001)
    if encoding != "32FC1":
        raise InputError(f"image encoding {encoding!r} is not a depth image (depth: {', '.join(DEPTH_ENCODINGS)})")
    out = np.array(depth, dtype=np.float32)
    out[~(np.isfinite(out) & (out > 0))] = 0.0
    return out


def image_msg_to_depth(msg: Any) -> NDArray[np.float32]:
    """A depth ``sensor_msgs/Image`` (``16UC1`` mm or ``32FC1`` m) as (H, W) float32 metres."""
    return depth_to_metres(image_to_array(msg), msg.encoding)


def array_to_image(array: NDArray[Any], encoding: str, t: float, frame_id: str, store: Any | None = None) -> Any:
    """A ``sensor_msgs/Image`` holding ``array`` as ``encoding`` (little-endian, unpadded rows); the
    array's dtype and channels must be those of the encoding (``bgr8``: (H, W, 3) uint8 in BGR order).

    An ``rgb8`` image of a pure red pixel comes back from :func:`image_to_bgr` as BGR ``(0, 0, 255)``:

    >>> msg = array_to_image(np.array([[[255, 0, 0]]], np.uint8), "rgb8", 0.0, "camera")
    >>> msg.encoding, msg.width, msg.height, msg.step, image_to_bgr(msg)[0, 0].tolist()
    ('rgb8', 1, 1, 3, [0, 0, 255])
    """
    layout = _LAYOUTS.get(encoding)
    if layout is None:
        raise InputError(f"unsupported image encoding {encoding!r}")
    kind, channels = layout
    a = np.ascontiguousarray(array, dtype=np.dtype("<" + kind))
    if a.ndim != (3 if channels > 1 else 2) or (channels > 1 and a.shape[2] != channels):
        raise InputError(f"an {encoding} image needs shape (H, W{', %d' % channels if channels > 1 else ''}), got {a.shape}")
    store = store or ros_typestore()
    h, w = a.shape[:2]
    return store.types[IMAGE_TYPE](
        header=header(t, frame_id, store), height=h, width=w, encoding=encoding, is_bigendian=0,
        step=w * channels * a.itemsize, data=a.reshape(-1).view(np.uint8))


# ----- compressed images -----------------------------------------------------------------------------
def compressed_to_array(msg: Any, flags: int = cv2.IMREAD_COLOR) -> NDArray[Any]:
    """Decode a ``sensor_msgs/CompressedImage`` (jpeg, png) with OpenCV: (H, W, 3) BGR by default
    (``flags=cv2.IMREAD_UNCHANGED`` keeps gray, 16-bit PNG). :class:`InputError` for
    ``compressedDepth`` (its extra header is not read here); :class:`FrameError` if the bytes do not
    decode, or are a JPEG that libjpeg decodes only by making pixels up (cut short, damaged image data:
    :func:`robosight.cvlog.libjpeg_damage`; its warnings are captured, never printed)."""
    fmt = str(msg.format)
    if "compresseddepth" in fmt.lower():
        raise InputError(f"CompressedImage format {fmt!r} (compressedDepth) is not supported; "
                         "record depth as a raw 16UC1 or 32FC1 Image")
    data = np.asarray(msg.data, dtype=np.uint8)
    image, damage = imdecode_quiet(data, flags) if data.size else (None, "")
    if image is None:
        why = f": {damage}" if damage else " does not decode"
        raise FrameError(f"CompressedImage ({fmt or 'no format'}, {data.size} bytes){why}")
    return image


def array_to_compressed(
    image: NDArray[Any], t: float, frame_id: str, fmt: str = "jpeg", quality: int = 90, store: Any | None = None
) -> Any:
    """A ``sensor_msgs/CompressedImage`` of ``image`` (BGR or gray) as ``fmt`` ``"jpeg"`` (``quality``
    0..100) or ``"png"``, with ``format`` set as ``compressed_image_transport`` does (``"bgr8; jpeg
    compressed bgr8"``)."""
    if fmt not in ("jpeg", "png"):
        raise InputError(f"CompressedImage format must be 'jpeg' or 'png', got {fmt!r}")
    params = [cv2.IMWRITE_JPEG_QUALITY, int(quality)] if fmt == "jpeg" else []
    ok, buf = cv2.imencode(".jpg" if fmt == "jpeg" else ".png", image, params)
    if not ok:
        raise InputError(f"cannot encode a {image.shape} {image.dtype} image as {fmt}")
    enc = "bgr8" if image.ndim == 3 else ("mono16" if image.dtype == np.uint16 else "mono8")
    store = store or ros_typestore()
    return store.types[COMPRESSED_TYPE](
        header=header(t, frame_id, store), format=f"{enc}; {fmt} compressed {enc}", data=buf.reshape(-1))


# ----- camera info -----------------------------------------------------------------------------------
def _field(msg: Any, name: str) -> Any:
    """A CameraInfo field under its ROS 2 (``k``) or ROS 1 (``K``) name."""
    return getattr(msg, name) if hasattr(msg, name) else getattr(msg, name.upper())


def camera_info_to_model(msg: Any) -> CameraModel | None:
    """A ``sensor_msgs/CameraInfo`` as a :class:`CameraModel` (``K``, ``D``, size, model); ``None`` for an
    uncalibrated camera (``K`` all zero, as drivers publish before calibration).

    :class:`InputError` for a distortion model other than ``plumb_bob``, ``rational_polynomial``,
    ``equidistant`` (or an empty one with no coefficients) and for values a camera model refuses."""
    k = np.asarray(_field(msg, "k"), dtype=np.float64).reshape(3, 3)
    if not k.any():
        return None
    d = np.asarray(_field(msg, "d"), dtype=np.float64).reshape(-1)
    name = str(msg.distortion_model)
    model = _ROS_MODELS.get(name, "pinhole" if name == "" and d.size == 0 else None)
    if model is None:
        raise InputError(f"CameraInfo distortion_model {name!r} is not supported "
                         f"(supported: {', '.join(_ROS_MODELS)})")
    if model == "pinhole" and d.size and not d.any():
        d = np.zeros(0)  # "no distortion" in any length
    try:
        return CameraModel(k, d, int(msg.width), int(msg.height), model)  # type: ignore[arg-type]
    except InputError as exc:
        raise InputError(f"CameraInfo does not give a valid camera: {exc}") from None


def model_to_camera_info(camera: CameraModel, t: float, frame_id: str, store: Any | None = None) -> Any:
    """A ``sensor_msgs/CameraInfo`` of ``camera``: ``distortion_model`` as
    :func:`robosight.camera.io.save_camera` names it, ``R = I``, ``P = [K' | 0]`` with ``K'`` the
    rectified image's camera matrix (:func:`~robosight.camera.io.rectified_camera_matrix`).

    >>> cam = CameraModel.from_intrinsics(500.0, 500.0, 320.0, 240.0, 640, 480, dist=[-0.1, 0.01, 0, 0, 0])
    >>> info = model_to_camera_info(cam, t=1.25, frame_id="camera")
    >>> info.distortion_model, info.k.tolist(), info.header.stamp.sec, info.header.stamp.nanosec
    ('plumb_bob', [500.0, 0.0, 320.0, 0.0, 500.0, 240.0, 0.0, 0.0, 1.0], 1, 250000000)
    >>> camera_info_to_model(info) == cam
    True
    """
    from robosight.camera.io import rectified_camera_matrix

    if camera.model == "fisheye":
        model = "equidistant"
    else:
        model = "plumb_bob" if camera.dist.size <= 5 else "rational_polynomial"
    d = camera.dist if camera.dist.size or model != "plumb_bob" else np.zeros(5)
    p = np.hstack([rectified_camera_matrix(camera), np.zeros((3, 1))])
    store = store or ros_typestore()
    roi = store.types["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    return store.types[CAMERA_INFO_TYPE](
        header=header(t, frame_id, store), height=camera.height, width=camera.width, distortion_model=model,
        d=np.array(d, dtype=np.float64), k=np.array(camera.K, dtype=np.float64).reshape(9), r=np.eye(3).reshape(9),
        p=p.reshape(12), binning_x=0, binning_y=0, roi=roi)
