"""``robosight bench markers``: corner and pose accuracy, detection rate and speed of marker detectors
on the same fixed-seed renders, robosight against OpenCV (and AprilTag 3 when installed).

Every method's corners go through the same pose solver (:func:`solve_marker_pose`, IPPE), so the table
compares detectors, not solvers. Times are per 640x480 frame, detection (and refinement) only.

Detections are matched to the truth by location (:func:`match_by_location`), so scenes may hold several
markers with one id. Further tables, each measured in its own run against OpenCV's default detector: a
crowd of small markers with repeated ids (:func:`run_crowd_bench`), video-mode speed on one core
(:func:`run_video_speed_bench`) and the ids found in real photographs (:func:`run_real_photo_bench`).

- ``common``: bins, goals and the match tolerance, the OpenCV and robosight detector wrappers, matching
  by location, table formatting and statistics, :func:`write_report`.
- ``accuracy``: the accuracy bench over every method (AprilTag 3 in a child process) and its tables.
- ``video``: the tracking-mode, pose-ambiguity and video-mode speed benches and their tables.
- ``crowd``: the crowd of small markers with repeated ids, robosight against OpenCV.
- ``real``: the ids found in OpenCV's ArUco tutorial photographs, robosight against OpenCV.
"""

from robosight.bench.markers.accuracy import MethodRecord, format_report, run_marker_bench, score_detections
from robosight.bench.markers.common import match_by_location, write_report
from robosight.bench.markers.crowd import format_crowd_report, run_crowd_bench
from robosight.bench.markers.real import format_real_photo_report, run_real_photo_bench
from robosight.bench.markers.video import (
    format_ambiguity_report,
    format_tracking_report,
    format_video_speed_report,
    run_ambiguity_bench,
    run_tracking_bench,
    run_video_speed_bench,
)

__all__ = [
    "MethodRecord",
    "format_ambiguity_report",
    "format_crowd_report",
    "format_real_photo_report",
    "format_report",
    "format_tracking_report",
    "format_video_speed_report",
    "match_by_location",
    "run_ambiguity_bench",
    "run_crowd_bench",
    "run_marker_bench",
    "run_real_photo_bench",
    "run_tracking_bench",
    "run_video_speed_bench",
    "score_detections",
    "write_report",
]
