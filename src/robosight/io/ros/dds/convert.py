"""Between robosight's data and the ROS 2 messages of :mod:`robosight.io.ros.dds.idl`.

- Time: ``t`` seconds <-> builtin_interfaces/Time (:func:`time_msg`, :func:`seconds`).
- Images: a BGR (H, W, 3) or gray (H, W) ``uint8`` array <-> sensor_msgs/Image (:func:`image_msg`,
  :func:`image_from_msg`) and CompressedImage (:func:`compressed_msg`, :func:`image_from_compressed`).
  Reading gives BGR ``uint8`` as every robosight stage expects, honouring ``step`` (padded rows) and
  ``is_bigendian``; an encoding it cannot turn into BGR, or too little data, is a :class:`FrameError`.
- Detections <-> vision_msgs/Detection2DArray (:func:`detections_msg`, :func:`detections_from_msg`).
  Boxes keep robosight's ``xyxy`` pixel convention (edges, (0, 0) = top-left corner of the image): the
  box centre is ``((x1 + x2) / 2, (y1 + y2) / 2)`` and its size ``(x2 - x1, y2 - y1)``, ``theta`` = 0.
  Each detection carries one hypothesis: ``class_id`` = the class name (``str(class_id)`` without
  names), ``score`` = confidence; ``id`` = the tracker id (empty when untracked).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.cvlog import imdecode_quiet
from robosight.detect.detections import Detections
from robosight.errors import FrameError, InputError
from robosight.io.ros.dds import idl

__all__ = [
    "DECODABLE_ENCODINGS", "compressed_msg", "detections_from_msg", "detections_msg", "image_from_compressed",
    "image_from_msg", "image_msg", "seconds", "time_msg",
]

# encoding -> (channels, dtype, cv2 conversion to BGR or None)
_ENCODINGS: dict[str, tuple[int, type, int | None]] = {
    "bgr8": (3, np.uint8, None),
    "8UC3": (3, np.uint8, None),
    "rgb8": (3, np.uint8, cv2.COLOR_RGB2BGR),
    "bgra8": (4, np.uint8, cv2.COLOR_BGRA2BGR),
    "8UC4": (4, np.uint8, cv2.COLOR_BGRA2BGR),
    "rgba8": (4, np.uint8, cv2.COLOR_RGBA2BGR),
    "mono8": (1, np.uint8, cv2.COLOR_GRAY2BGR),
    "8UC1": (1, np.uint8, cv2.COLOR_GRAY2BGR),
    "mono16": (1, np.uint16, cv2.COLOR_GRAY2BGR),
    "16UC1": (1, np.uint16, cv2.COLOR_GRAY2BGR),
}
#: The sensor_msgs/Image encodings :func:`image_from_msg` turns into BGR (16-bit keeps the high byte).
DECODABLE_ENCODINGS: tuple[str, ...] = tuple(_ENCODINGS)


def time_msg(t: float) -> idl.Time:
    """``t`` (seconds, finite) as builtin_interfaces/Time (``nanosec`` rounded, in 0..999999999)."""
    if not math.isfinite(t):
        raise InputError(f"a ROS time must be finite, got {t!r}")
    sec = math.floor(t)
    nanosec = round((t - sec) * 1e9)
    if nanosec >= 1_000_000_000:
        sec, nanosec = sec + 1, nanosec - 1_000_000_000
    if not -(2**31) <= sec < 2**31:
        raise InputError(f"a ROS time must fit int32 seconds, got {t!r}")
    return idl.Time(sec=int(sec), nanosec=int(nanosec))


def seconds(stamp: idl.Time) -> float:
    """builtin_interfaces/Time as seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def image_msg(image: NDArray[np.uint8], t: float, frame_id: str = "") -> idl.Image:
    """A sensor_msgs/Image of a BGR (H, W, 3) (``bgr8``) or gray (H, W) (``mono8``) ``uint8`` image
    stamped ``t`` seconds. :class:`InputError` on another shape or dtype."""
    img = np.asarray(image)
    if img.dtype != np.uint8 or not (img.ndim == 2 or (img.ndim == 3 and img.shape[2] == 3)):
        raise InputError(f"image must be (H, W, 3) BGR or (H, W) gray uint8, got {img.shape} {img.dtype}")
    img = np.ascontiguousarray(img)
    h, w = img.shape[:2]
    channels = 1 if img.ndim == 2 else 3
    return idl.Image(header=idl.Header(time_msg(t), frame_id), height=h, width=w,
                     encoding="mono8" if channels == 1 else "bgr8", is_bigendian=0, step=w * channels, data=img)


def image_from_msg(msg: idl.Image) -> NDArray[np.uint8]:
    """The BGR (H, W, 3) ``uint8`` image of a sensor_msgs/Image (a copy; see the module for encodings).

    :class:`FrameError` on an unsupported encoding, a ``step`` shorter than a row, or too little data."""
    spec = _ENCODINGS.get(msg.encoding)
    if spec is None:
        raise FrameError(f"unsupported image encoding {msg.encoding!r}")
    channels, dtype, conversion = spec
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    row = w * channels * np.dtype(dtype).itemsize
    data = memoryview(bytes(msg.data) if isinstance(msg.data, list) else msg.data).cast("B")
    if h == 0 or w == 0:
        raise FrameError("empty image (height or width 0)")
    if step < row or len(data) < step * (h - 1) + row:
        raise FrameError(f"image data too short: {len(data)} bytes for {h} rows of step {step}")
    # Rows of ``step`` bytes, of which the first ``row`` are pixels (the bound above keeps this in range).
    buf = np.frombuffer(data, np.uint8)
    pixels = np.lib.stride_tricks.as_strided(buf, shape=(h, row), strides=(step, 1), writeable=False)
    if np.dtype(dtype).itemsize == 2:
        order = ">" if msg.is_bigendian else "<"
        pixels = (np.ascontiguousarray(pixels).view(order + "u2") >> 8).astype(np.uint8)
    img = np.array(pixels, np.uint8, order="C").reshape((h, w, channels) if channels > 1 else (h, w))
    return cv2.cvtColor(img, conversion) if conversion is not None else img


def compressed_msg(image: NDArray[np.uint8], t: float, frame_id: str = "", fmt: str = "jpeg",
                   quality: int = 90) -> idl.CompressedImage:
    """A sensor_msgs/CompressedImage of a BGR or gray image, ``fmt`` ``jpeg`` or ``png``."""
    if fmt not in ("jpeg", "png"):
        raise InputError(f"compressed format must be 'jpeg' or 'png', got {fmt!r}")
    params = [cv2.IMWRITE_JPEG_QUALITY, int(quality)] if fmt == "jpeg" else []
    ok, buf = cv2.imencode(".jpg" if fmt == "jpeg" else ".png", np.asarray(image), params)
    if not ok:
        raise InputError(f"cannot encode the image as {fmt}")
    return idl.CompressedImage(header=idl.Header(time_msg(t), frame_id), format=fmt, data=buf.tobytes())


def image_from_compressed(msg: idl.CompressedImage) -> NDArray[np.uint8]:
    """The BGR image in a sensor_msgs/CompressedImage (any format OpenCV decodes, jpeg and png included);
    :class:`FrameError` if it does not decode, or is a JPEG that libjpeg decodes only by making pixels up
    (:func:`robosight.cvlog.libjpeg_damage`; its warnings are captured, never printed)."""
    buf = np.frombuffer(bytes(msg.data) if isinstance(msg.data, list) else msg.data, np.uint8)
    img, damage = imdecode_quiet(buf, cv2.IMREAD_COLOR) if buf.size else (None, "")
    if img is None:
        raise FrameError(f"undecodable compressed image (format {msg.format!r}){': ' + damage if damage else ''}")
    return img


def detections_msg(det: Detections, t: float, frame_id: str = "") -> idl.Detection2DArray:
    """A vision_msgs/Detection2DArray of ``det`` (one Detection2D per row; see the module)."""
    header = idl.Header(time_msg(t), frame_id)
    xyxy = det.xyxy.astype(np.float64)
    names = det.names
    out = []
    for i in range(len(det)):
        x1, y1, x2, y2 = (float(v) for v in xyxy[i])
        box = idl.BoundingBox2D(idl.VisionPose2D(idl.Point2D((x1 + x2) / 2, (y1 + y2) / 2), 0.0), x2 - x1, y2 - y1)
        hyp = idl.ObjectHypothesisWithPose(idl.ObjectHypothesis(names[i], float(det.confidence[i])))
        track = "" if det.tracker_id is None else str(int(det.tracker_id[i]))
        out.append(idl.Detection2D(header=header, results=[hyp], bbox=box, id=track))
    return idl.Detection2DArray(header=header, detections=out)


def _class_index(name: str, class_names: Sequence[str]) -> int:
    if name in class_names:
        return list(class_names).index(name)
    try:
        return int(name)
    except ValueError:
        return -1


def detections_from_msg(msg: idl.Detection2DArray, class_names: Sequence[str] = ()) -> Detections:
    """:class:`Detections` of a vision_msgs/Detection2DArray: per detection its best-scoring hypothesis
    (class id = index of its name in ``class_names``, else the name as an integer, else -1; confidence
    = score clipped to [0, 1]); ``tracker_id`` when every ``id`` is an integer."""
    n = len(msg.detections)
    xyxy = np.zeros((n, 4), np.float64)
    conf = np.zeros(n, np.float32)
    cls = np.full(n, -1, np.int32)
    ids: list[str] = []
    for i, d in enumerate(msg.detections):
        c, b = d.bbox.center.position, d.bbox
        xyxy[i] = (c.x - b.size_x / 2, c.y - b.size_y / 2, c.x + b.size_x / 2, c.y + b.size_y / 2)
        if d.results:
            best = max(d.results, key=lambda r: r.hypothesis.score).hypothesis
            conf[i] = min(max(best.score, 0.0), 1.0)
            cls[i] = _class_index(best.class_id, class_names)
        ids.append(d.id)
    tracked = n > 0 and all(s.lstrip("-").isdigit() for s in ids)
    return Detections(xyxy=xyxy, confidence=conf, class_id=cls,
                      tracker_id=np.array([int(s) for s in ids], np.int64) if tracked else None,
                      class_names=tuple(class_names))
