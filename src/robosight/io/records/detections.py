"""``robosight.detections``: object detections per frame (written by
:func:`~robosight.io.sinks.detection_record`; ``robosight detect`` and, with ``tracker_id``,
``robosight track run``).

Version 2: per frame ``{"t", "index", "objects": [...], "source"}`` (``source`` only when known); each
object has ``class_id``, ``class_name``, ``confidence``, ``xyxy_px`` and, when computed, ``tracker_id``,
``interpolated`` (offline tracking), ``position_cam_m`` / ``position_base_m`` and ``grasp_axis_cam``.
Version 1 had no ``interpolated``; its files are read as version 2 unchanged.
"""

from __future__ import annotations

from pathlib import Path
from types import MappingProxyType
from typing import Any, Literal

from pydantic import Field, StrictBool, StrictInt

from robosight.io.records.base import HeaderModel, RecordFormat, RecordModel, Vec3, Vec4


class ObjectEntry(RecordModel):
    """One detected object: ``class_id``, ``class_name``, ``confidence`` (0..1), ``xyxy_px`` (box edges
    x1, y1, x2, y2 in image pixels, (0, 0) the top-left corner of the image), ``tracker_id`` (tracked
    runs), ``position_cam_m`` / ``position_base_m`` (metres, camera / robot base frame) and
    ``grasp_axis_cam`` (unit vector, camera frame; masked objects with depth), ``interpolated`` (offline
    tracking: true for a box filled into a track's gap, false for a tracked detection). A position is ``null``
    where depth had no valid reading and absent where none was computed."""

    class_id: StrictInt
    class_name: str
    confidence: float = Field(ge=0.0, le=1.0)
    xyxy_px: Vec4
    tracker_id: StrictInt | None = None
    position_cam_m: Vec3 | None = None
    position_base_m: Vec3 | None = None
    grasp_axis_cam: Vec3 | None = None
    interpolated: StrictBool | None = None


class DetectionsRecord(RecordModel):
    """One frame of a detections file: ``t`` (s), ``index``, ``objects`` (in the detector's order) and
    ``source`` (the image file or video; absent when unknown)."""

    t: float
    index: StrictInt
    objects: list[ObjectEntry]
    source: str | None = None


class DetectionsHeader(HeaderModel):
    """The header of a detections file: the ``model`` (file or name), its ``class_names``, the
    ``camera_file`` (3-D positions), and for tracked runs the ``tracker`` and ``cmc``
    (camera-motion compensation), and for offline ones ``offline``, ``max_gap`` (frames) and ``smooth``."""

    format: Literal["robosight.detections"]
    model: str | None = None
    class_names: list[str] | None = None
    camera_file: str | None = None
    tracker: str | None = None
    cmc: StrictBool | None = None
    offline: StrictBool | None = None
    max_gap: StrictInt | None = None
    smooth: Literal["gsi", "linear"] | None = None


def detections_v1_to_v2(path: Path, line: int, record: dict[str, Any]) -> dict[str, Any]:
    """v2 only added the optional ``interpolated``: a v1 record is a v2 record."""
    return record


DETECTIONS = RecordFormat(
    name="robosight.detections",
    version=2,
    units=MappingProxyType({
        "t": "s", "xyxy_px": "px", "position_cam_m": "m", "position_base_m": "m",
    }),
    header=DetectionsHeader,
    record=DetectionsRecord,
    entries=MappingProxyType({"frame": DetectionsRecord, "object": ObjectEntry}),
    upgrades=MappingProxyType({1: detections_v1_to_v2}),
    description="Object detections (tracked runs: with tracker_id) per frame, with optional 3-D positions "
                "(robosight detect, robosight track run).",
)
