"""``robosight.poses``: marker and body poses per frame (written by :func:`~robosight.io.sinks.pose_record`).

Version 2: per frame ``{"t", "index", "source", "markers": [...], "bodies": {...}}`` where ``markers`` is
a list with one entry per detected marker (two printed copies of one id are two entries), each with
``id`` and ``corners_px`` and, when a pose was solved for it, the fields of :data:`POSE_FIELDS`;
``track_id`` in video mode. ``bodies`` (only when bodies were solved): per body name its pose and
quality. Version 1 had ``markers`` as an object keyed by ``str(id)`` (so one entry per id) and no
``source``; it is read as version 2.
"""

from __future__ import annotations

from pathlib import Path
from types import MappingProxyType
from typing import Any, Literal

from pydantic import Field, StrictBool, StrictInt

from robosight.errors import FileFormatError
from robosight.io.records.base import CameraEntry, Corners, HeaderModel, Matrix4, RecordFormat, RecordModel, Vec3, Vec4

#: The pose fields of a marker entry, present when a pose was solved for that marker.
POSE_FIELDS = ("T_cam_marker", "xyz_m", "quat_xyzw", "rpy_deg", "distance_m", "reprojection_error_px",
               "side_px", "view_angle_deg", "ambiguous")


class MarkerEntry(RecordModel):
    """One detected marker (one row of the detections) and, when solved, its pose in the camera frame.

    ``id``; ``track_id`` (video mode); ``corners_px`` (TL, TR, BR, BL, distorted pixels; absent for a pose
    without a detection row); the pose fields (all absent when no pose was solved): ``T_cam_marker``
    (4x4), ``xyz_m`` + ``quat_xyzw`` (x, y, z, w), ``rpy_deg`` (intrinsic Z-Y-X), ``distance_m``,
    ``reprojection_error_px``, ``side_px`` (``null`` when unknown), ``view_angle_deg``, ``ambiguous``."""

    id: StrictInt
    track_id: StrictInt | None = None
    corners_px: Corners | None = None
    T_cam_marker: Matrix4 | None = None
    xyz_m: Vec3 | None = None
    quat_xyzw: Vec4 | None = None
    rpy_deg: Vec3 | None = None
    distance_m: float | None = None
    reprojection_error_px: float | None = None
    side_px: float | None = None
    view_angle_deg: float | None = None
    ambiguous: StrictBool | None = None


class BodyEntry(RecordModel):
    """The pose of a marker body (or board) in the camera frame: ``T_cam_body`` (4x4), ``xyz_m`` +
    ``quat_xyzw``, ``rpy_deg``, ``reprojection_error_px``, the 1-sigma ``sigma_xyz_mm`` (translation,
    camera axes) and ``sigma_rot_deg`` (rotation vector, camera axes), the marker ids the fit used
    (``inlier_ids``) and set aside (``outlier_ids``), ``ambiguous``."""

    T_cam_body: Matrix4
    xyz_m: Vec3
    quat_xyzw: Vec4
    rpy_deg: Vec3
    reprojection_error_px: float
    sigma_xyz_mm: Vec3
    sigma_rot_deg: Vec3
    inlier_ids: list[StrictInt]
    outlier_ids: list[StrictInt]
    ambiguous: StrictBool


class PosesRecord(RecordModel):
    """One frame of a poses file: ``t`` (s), ``index``, ``source`` (the image file, video or stream;
    ``null`` if unknown), ``markers`` (one entry per detected marker, in detection order) and
    ``bodies`` (body name -> pose; empty when no body was solved)."""

    t: float
    index: StrictInt
    source: str | None = None
    markers: list[MarkerEntry]
    bodies: dict[str, BodyEntry] = Field(default_factory=dict)


class PosesHeader(HeaderModel):
    """The header of a poses file: the marker ``dictionary``, whether ``poses`` were solved, the
    ``marker_length_m``, the ``camera_file`` or the ``camera`` itself (the synthetic demo)."""

    format: Literal["robosight.poses"]
    dictionary: str | None = None
    poses: StrictBool | None = None
    marker_length_m: float | None = None
    camera_file: str | None = None
    camera: CameraEntry | None = None


def poses_v1_to_v2(path: Path, line: int, record: dict[str, Any]) -> dict[str, Any]:
    """v1 kept one marker per id (``markers`` keyed by ``str(id)``) and had no ``source``."""
    markers = record.get("markers")
    if not isinstance(markers, dict):
        raise FileFormatError(path, "markers", f"line {line}: version 1 markers must be an object keyed by id")
    entries = []
    for key, entry in markers.items():
        try:
            mid = int(key)
        except ValueError:
            raise FileFormatError(path, "markers", f"line {line}: key {key!r} is not a marker id") from None
        if not isinstance(entry, dict):
            raise FileFormatError(path, f"markers.{key}", f"line {line}: must be an object")
        entries.append({"id": mid, **entry})
    out = dict(record)
    out["markers"] = entries
    out.setdefault("source", None)
    return out


POSES = RecordFormat(
    name="robosight.poses",
    version=2,
    units=MappingProxyType({
        "t": "s", "xyz_m": "m", "distance_m": "m", "rpy_deg": "deg", "view_angle_deg": "deg",
        "corners_px": "px", "side_px": "px", "reprojection_error_px": "px", "sigma_xyz_mm": "mm",
        "sigma_rot_deg": "deg",
    }),
    header=PosesHeader,
    record=PosesRecord,
    entries=MappingProxyType({"frame": PosesRecord, "marker": MarkerEntry, "body": BodyEntry}),
    upgrades=MappingProxyType({1: poses_v1_to_v2}),
    description="Marker and body poses in the camera frame, one record per frame (robosight markers detect, "
                "robosight demo). Version 1 files (markers keyed by id, no source) are read as version 2.",
)
