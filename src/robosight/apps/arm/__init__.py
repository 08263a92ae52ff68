"""The arm tracker: markers on a robot arm -> joint angles, camera pose and end-effector pose, per frame.

:class:`ArmTrackStage` detects the arm's markers (video mode: :class:`~robosight.markers.MarkerTracker`)
and estimates joints by (b) :class:`~robosight.robot.ArmFitter` (all corners at once, warm-started), by (a)
:func:`~robosight.robot.joints_from_link_poses` (per-marker IPPE poses, relative link poses), or both.
Sinks: :func:`arm_record` for :class:`~robosight.io.JsonlSink`, :class:`ArmViewerSink` (rerun),
:class:`JointStreamSink` (TCP NDJSON). :func:`run_arm_demo` runs the synthetic sequence
(:class:`~robosight.synth.arm.ArmScene`) and scores it against the truth (:class:`ArmScorer`).

Frames as in :mod:`robosight.robot`: ``T_cam_base`` maps base coordinates into the camera frame; angles
are radians inside, degrees only in records and reports (named ``*_deg``).

Every frame the stage sees gets an estimate, whatever its markers: a joint this frame's markers cannot
fix (its link or the link before it hidden, only the base seen, no arm marker at all, markers with unusable
corners) is *held* at its last estimated value in the stream (NaN before it was ever estimated) and flagged
in :attr:`ArmFrameResult.held` and in the record's ``held`` list; nothing raises and no frame is dropped.

Layout: :mod:`~robosight.apps.arm.stage` (the stage and its per-frame result), :mod:`~robosight.apps.arm.sinks`
(records, viewer, joint stream), :mod:`~robosight.apps.arm.score` (scoring against the synthetic truth) and
:mod:`~robosight.apps.arm.demo` (the demo run, its summary and tables); every public name is importable from
``robosight.apps.arm``.
"""

from robosight.apps.arm.demo import (
    TABLE_COLUMNS,
    ArmSummary,
    run_arm_demo,
    summarize_arm,
    summary_markdown,
    table_rows,
)
from robosight.apps.arm.score import ArmScorer, JointRow, joint_rows, scored_joints
from robosight.apps.arm.sinks import ArmViewerSink, JointStreamSink, arm_record
from robosight.apps.arm.stage import (
    ARM_KEY,
    METHODS,
    ArmFrameResult,
    ArmTrackStage,
    Method,
)

__all__ = [
    "ARM_KEY",
    "METHODS",
    "TABLE_COLUMNS",
    "ArmFrameResult",
    "ArmScorer",
    "ArmSummary",
    "ArmTrackStage",
    "ArmViewerSink",
    "JointRow",
    "JointStreamSink",
    "Method",
    "arm_record",
    "joint_rows",
    "run_arm_demo",
    "scored_joints",
    "summarize_arm",
    "summary_markdown",
    "table_rows",
]
