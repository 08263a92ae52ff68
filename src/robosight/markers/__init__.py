"""Fiducial markers: dictionaries, detection, single-marker pose (``T_cam_marker``), rigid multi-marker
bodies and boards (``T_cam_body``), temporal disambiguation and smoothing, printable generation."""

from robosight.markers.ambiguity import AmbiguityResolver
from robosight.markers.body import MarkerBody, body_from_opencv_board, grid_board_body, load_body, save_body
from robosight.markers.body_pose import BodyPose, solve_body_pose, solve_charuco_detection_pose, solve_charuco_pose
from robosight.markers.charuco import CharucoBoard, CharucoDetection, detect_charuco
from robosight.markers.detect import MarkerDetections, MarkerDetector
from robosight.markers.dictionary import DICTIONARY_NAMES, get_dictionary, marker_bits
from robosight.markers.pose import MarkerPose, marker_object_points, solve_marker_pose, solve_marker_poses
from robosight.markers.tracking import MarkerTracker

__all__ = [
    "DICTIONARY_NAMES",
    "AmbiguityResolver",
    "BodyPose",
    "CharucoBoard",
    "CharucoDetection",
    "MarkerBody",
    "MarkerDetections",
    "MarkerDetector",
    "MarkerPose",
    "MarkerTracker",
    "body_from_opencv_board",
    "detect_charuco",
    "get_dictionary",
    "grid_board_body",
    "load_body",
    "marker_bits",
    "marker_object_points",
    "save_body",
    "solve_body_pose",
    "solve_charuco_detection_pose",
    "solve_charuco_pose",
    "solve_marker_pose",
    "solve_marker_poses",
]
