"""Camera models: intrinsics, lens distortion, projection, undistortion, and calibration file I/O."""

from robosight.camera.io import load_camera, save_camera
from robosight.camera.model import DISTORTION_LENGTHS, CameraModel

__all__ = ["DISTORTION_LENGTHS", "CameraModel", "load_camera", "save_camera"]
