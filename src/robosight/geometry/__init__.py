"""Geometry: rigid transforms, rotations, pixels and rays. The conventions of the whole library live here.

Conventions
-----------
* **Transforms.** ``T_a_b`` maps the coordinates of a point expressed in frame ``b`` into frame ``a``:
  ``p_a = T_a_b @ p_b``. So ``T_cam_marker`` is the marker's pose in the camera frame and
  ``T_base_cam = T_base_gripper @ T_gripper_cam``. A :class:`Transform` may carry the two frame names
  (``to_frame`` = ``a``, ``from_frame`` = ``b``) and then refuses to be chained with a mismatched one.
* **Units.** Metres and radians inside the library; millimetres and degrees only at the edges (CLI,
  reports), always labelled.
* **Camera frame.** x right, y down, z forward along the optical axis. Right-handed everywhere.
* **Pixels.** ``(u, v)`` = (column, row), continuous; ``(0, 0)`` is the *centre* of the top-left pixel
  (OpenCV's and mrcal's convention), so the image spans ``[-0.5, W - 0.5] x [-0.5, H - 0.5]``.
* **Images.** ``numpy.ndarray`` ``uint8`` ``H x W x 3`` BGR unless a name says ``rgb`` or ``gray``; depth
  images are ``float32`` metres where ``0`` or ``NaN`` means no reading.
* **Quaternions.** ``(x, y, z, w)``, as SciPy.
* **Euler angles.** roll/pitch/yaw are intrinsic Z-Y-X: ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``. Every
  conversion goes through :class:`scipy.spatial.transform.Rotation`.
* **Markers.** A marker's frame has its origin at the marker centre, x to the right and y up as the marker
  is printed, z out of the printed face (towards a camera that sees it). Corners are ordered top-left,
  top-right, bottom-right, bottom-left (OpenCV's order).
"""

from robosight.geometry.rays import depth_to_points, pixels_to_rays, rays_to_pixels
from robosight.geometry.transform import Transform, matrix_to_rpy, rpy_to_matrix

__all__ = [
    "Transform",
    "depth_to_points",
    "matrix_to_rpy",
    "pixels_to_rays",
    "rays_to_pixels",
    "rpy_to_matrix",
]
