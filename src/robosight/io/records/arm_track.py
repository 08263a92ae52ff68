"""``robosight.arm_track``: a robot arm's joints and poses per frame (written by
:func:`~robosight.apps.arm.arm_record`; ``robosight arm track``, ``robosight arm demo``).

Version 1: per frame ``{"t", "index", "arm"}``, ``arm`` an :class:`ArmEntry` on every frame the arm stage
processed (``null`` only when none ran). Files written before held joints were recorded lack ``held`` and
``rejected_marker_ids``; they read with ``held`` = not ``observable`` and no rejected markers.
"""

from __future__ import annotations

from types import MappingProxyType
from typing import Any, Literal

from pydantic import Field, StrictBool, StrictInt, model_validator

from robosight.io.records.base import CameraEntry, HeaderModel, Matrix4, RecordFormat, RecordModel, Vec3, Vec4

#: The per-joint lists of an :class:`ArmEntry`: each has one item per joint.
JOINT_LISTS = ("q_rad", "q_deg", "q_std_deg", "held", "observable", "joint_names", "q_relative_deg")


class ArmEntry(RecordModel):
    """The arm in one frame. Per joint (lists of equal length, see :data:`JOINT_LISTS`): ``q_rad`` /
    ``q_deg`` (``null`` where never estimated), ``q_std_deg`` (1-sigma, ``null`` where held), ``held``
    (not estimated from this frame's markers: ``q`` repeats its last estimate), ``observable`` (the joints
    this frame's markers constrain), ``joint_names``; ``method`` (fit, relative, both), ``n_markers`` and
    ``marker_ids`` (arm markers used), ``rejected_marker_ids`` (detected, set aside: unusable corners),
    ``rms_px`` (the fit's corner RMS), ``warm_started``; ``T_cam_base``, ``T_cam_end`` (camera frame) and
    ``T_base_end`` (end effector in the base frame), each a 4x4 or ``null``, with ``*_xyz_m`` and
    ``*_quat_xyzw`` when known; ``q_relative_deg`` when method (a) ran."""

    method: Literal["fit", "relative", "both"]
    q_rad: list[float | None]
    q_deg: list[float | None]
    q_std_deg: list[float | None]
    held: list[StrictBool] = Field(default_factory=list,
                                   description="When absent (older files): the joints not observable.")
    observable: list[StrictBool]
    joint_names: list[str]
    n_markers: StrictInt = Field(ge=0)
    marker_ids: list[StrictInt]
    rejected_marker_ids: list[StrictInt] = Field(default_factory=list)
    rms_px: float | None
    warm_started: StrictBool
    T_cam_base: Matrix4 | None
    T_cam_base_xyz_m: Vec3 | None = None
    T_cam_base_quat_xyzw: Vec4 | None = None
    T_cam_end: Matrix4 | None
    T_cam_end_xyz_m: Vec3 | None = None
    T_cam_end_quat_xyzw: Vec4 | None = None
    T_base_end: Matrix4 | None
    T_base_end_xyz_m: Vec3 | None = None
    T_base_end_quat_xyzw: Vec4 | None = None
    q_relative_deg: list[float | None] | None = None

    @model_validator(mode="before")
    @classmethod
    def _held_from_observable(cls, data: Any) -> Any:
        # Files from before held joints were recorded: a joint was held exactly when not observable.
        if isinstance(data, dict) and "held" not in data and isinstance(data.get("observable"), list):
            return {**data, "held": [not o if isinstance(o, bool) else o for o in data["observable"]]}
        return data

    @model_validator(mode="after")
    def _one_item_per_joint(self) -> ArmEntry:
        n = len(self.joint_names)
        for name in JOINT_LISTS:
            value = getattr(self, name)
            if value is not None and len(value) != n:
                raise ValueError(f"{name} has {len(value)} items but there are {n} joint_names")
        return self


class ArmTrackRecord(RecordModel):
    """One frame of an arm file: ``t`` (s), ``index`` and ``arm`` (``null`` when no arm stage ran)."""

    t: float
    index: StrictInt
    arm: ArmEntry | None


class ArmTrackHeader(HeaderModel):
    """The header of an arm file: the ``arm`` name and ``arm_file``, the ``camera_file`` or the
    ``camera`` itself (the synthetic demo), the ``method`` and the ``joint_names``."""

    format: Literal["robosight.arm_track"]
    arm: str | None = None
    arm_file: str | None = None
    camera_file: str | None = None
    camera: CameraEntry | None = None
    method: Literal["fit", "relative", "both"] | None = None
    joint_names: list[str] | None = None


ARM_TRACK = RecordFormat(
    name="robosight.arm_track",
    version=1,
    units=MappingProxyType({
        "t": "s", "q_rad": "rad", "q_deg": "deg", "q_std_deg": "deg", "q_relative_deg": "deg", "rms_px": "px",
        "T_cam_base_xyz_m": "m", "T_cam_end_xyz_m": "m", "T_base_end_xyz_m": "m",
    }),
    header=ArmTrackHeader,
    record=ArmTrackRecord,
    entries=MappingProxyType({"frame": ArmTrackRecord, "arm": ArmEntry}),
    description="A robot arm's joint angles, camera pose and end-effector pose per frame, from markers on its "
                "links (robosight arm track, robosight arm demo).",
)
