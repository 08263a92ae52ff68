"""Fiducial markers: dictionaries, detection and single-marker pose (``T_cam_marker``)."""

from robosight.markers.detect import MarkerDetections, MarkerDetector
from robosight.markers.dictionary import DICTIONARY_NAMES, get_dictionary, marker_bits
from robosight.markers.pose import MarkerPose, marker_object_points, solve_marker_pose, solve_marker_poses

__all__ = [
    "DICTIONARY_NAMES",
    "MarkerDetections",
    "MarkerDetector",
    "MarkerPose",
    "get_dictionary",
    "marker_bits",
    "marker_object_points",
    "solve_marker_pose",
    "solve_marker_poses",
]
