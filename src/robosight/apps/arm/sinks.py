"""Where the arm stage's results go: :func:`arm_record` (JSONL records), :class:`ArmViewerSink` (rerun) and
:class:`JointStreamSink` (TCP NDJSON)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from robosight.apps.arm.stage import ArmFrameResult
from robosight.errors import InputError
from robosight.frames import Frame, Result
from robosight.geometry import Transform


def _pose_fields(T: NDArray[np.float64] | None, prefix: str) -> dict[str, Any]:
    if T is None:
        return {prefix: None}
    t = Transform.of_rigid(T)
    return {prefix: np.round(T, 9).tolist(), f"{prefix}_xyz_m": np.round(t.translation, 9).tolist(),
            f"{prefix}_quat_xyzw": np.round(t.as_quaternion(), 9).tolist()}


def _nan_list(a: NDArray[np.float64] | None, digits: int) -> list[float | None] | None:
    if a is None:
        return None
    return [round(float(x), digits) if math.isfinite(float(x)) else None for x in a]


def arm_record(frame: Frame, result: Result) -> dict[str, Any]:
    """The JSONL record (format ``robosight.arm_track``) of one frame: ``t``, ``index`` and ``arm``, an
    object on every frame the arm stage processed (``null`` only when no arm stage ran), with

    * ``q_rad``, ``q_deg``: joint readings; ``held`` (list of bools, one per joint): ``true`` where the
      joint was *not* estimated from this frame's markers and ``q`` repeats its last estimated value
      (``null`` if it never had one); a frame without arm markers has every joint held, ``n_markers`` 0;
    * ``q_std_deg`` (1-sigma, null where held), ``observable`` (the joints this frame's markers constrain),
      ``joint_names``, ``method``, ``n_markers``, ``marker_ids`` (used), ``rejected_marker_ids`` (arm
      markers detected but set aside: unusable corners), ``rms_px``, ``warm_started``;
    * ``T_cam_base`` (4x4, + ``_xyz_m`` / ``_quat_xyzw``), ``T_cam_end``, ``T_base_end`` (end-effector pose
      in the base frame), and ``q_relative_deg`` when method (a) ran.

    Unknown numbers are ``null``."""
    arm: ArmFrameResult | None = result.arm
    rec: dict[str, Any] = {"t": round(float(frame.t), 6), "index": int(frame.index), "arm": None}
    if arm is None:
        return rec
    entry: dict[str, Any] = {
        "method": arm.method,
        "q_rad": _nan_list(arm.q, 9),
        "q_deg": _nan_list(np.degrees(arm.q), 6),
        "q_std_deg": _nan_list(np.degrees(arm.q_std), 6),
        "held": [bool(x) for x in arm.held],
        "observable": [bool(x) for x in arm.observable],
        "joint_names": list(arm.joint_names),
        "n_markers": arm.n_markers,
        "marker_ids": list(arm.marker_ids),
        "rejected_marker_ids": list(arm.rejected_ids),
        "rms_px": round(arm.rms_px, 6) if math.isfinite(arm.rms_px) else None,
        "warm_started": arm.warm_started,
    }
    entry.update(_pose_fields(None if arm.T_cam_base is None else arm.T_cam_base.matrix, "T_cam_base"))
    entry.update(_pose_fields(None if arm.T_cam_end is None else arm.T_cam_end.matrix, "T_cam_end"))
    entry.update(_pose_fields(arm.T_base_end, "T_base_end"))
    if arm.q_relative is not None:
        entry["q_relative_deg"] = _nan_list(np.degrees(arm.q_relative), 6)
    rec["arm"] = entry
    return rec


def _quality(arm: ArmFrameResult) -> dict[str, Any]:
    return {"rms_px": arm.rms_px, "n_markers": float(arm.n_markers), "q_std_deg": np.degrees(arm.q_std)}


class ArmViewerSink:
    """Logs every frame with an arm estimate to an :class:`~robosight.viz.viewer.ArmViewer` (3-D arm,
    camera, image, joint series, quality); frames that estimated no joint (all held) or whose joints are not
    all known are left out (the viewer keeps showing the last one). The camera image goes with every
    ``image_every``-th frame (0: never; raw images make recordings ~0.5 MB a frame). Closes the viewer."""

    def __init__(self, viewer: Any, image_every: int = 1) -> None:
        if image_every < 0:
            raise InputError("image_every must be >= 0")
        self.viewer = viewer
        self.image_every = int(image_every)
        self.logged = 0

    def write(self, frame: Frame, result: Result) -> None:
        arm: ArmFrameResult | None = result.arm
        if arm is None or arm.T_base_links is None or not arm.estimated:
            return
        self.viewer.log_frame(
            frame.index, frame.t, arm.T_base_links, arm.q,
            image_bgr=frame.image if self.image_every and frame.index % self.image_every == 0 else None,
            T_cam_base=None if arm.T_cam_base is None else arm.T_cam_base.matrix,
            quality=_quality(arm),
        )
        self.logged += 1

    def close(self) -> None:
        self.viewer.close()


class JointStreamSink:
    """Sends each frame's joints as one NDJSON message (:func:`~robosight.io.joint_stream.joint_message`)
    through a :class:`~robosight.io.joint_stream.JointStreamServer`; frames that estimated no joint, or
    with a joint that never had a value, are not sent (a reader keeps its last good state); ``quality.held``
    flags the joints repeated from earlier frames. Closes the server on close when ``owns_server``."""

    def __init__(self, server: Any, owns_server: bool = True) -> None:
        self.server = server
        self.owns_server = owns_server
        self.sent = 0

    def write(self, frame: Frame, result: Result) -> None:
        from robosight.io.joint_stream import joint_message

        arm: ArmFrameResult | None = result.arm
        if arm is None or not arm.estimated or not np.all(np.isfinite(arm.q)):
            return
        T_be = arm.T_base_end
        quality = {"rms_px": arm.rms_px if math.isfinite(arm.rms_px) else None, "n_markers": arm.n_markers,
                   "observable": [bool(x) for x in arm.observable], "held": [bool(x) for x in arm.held],
                   "q_std_deg": _nan_list(np.degrees(arm.q_std), 6)}
        self.server.send(joint_message(
            frame.t, frame.index, arm.q, arm.joint_names,
            T_cam_base=None if arm.T_cam_base is None else arm.T_cam_base.matrix,
            end_effector_xyz_m=None if T_be is None else T_be[:3, 3], quality=quality,
        ))
        self.sent += 1

    def close(self) -> None:
        if self.owns_server:
            self.server.close()
