"""One-call functions for the common jobs, re-exported at the top level (``robosight.marker_poses``).

Each takes what a user has at hand (an image file or a BGR array, a camera file or a
:class:`~robosight.camera.CameraModel`, a dictionary name or a ``cv2.aruco.DICT_*`` constant) and
returns the library's own types. They are thin: :class:`~robosight.markers.MarkerDetector`,
:func:`~robosight.markers.solve_marker_poses`, :func:`~robosight.camera.load_camera` and
:func:`~robosight.imagefile.read_image` do the work, so video and pipelines, which should keep one
detector across frames, use those directly.

Bad input is a :class:`~robosight.errors.RobosightError`: an :class:`~robosight.errors.InputError` for a
bad argument, a missing file or a camera calibrated at another resolution than the image; a
:class:`~robosight.errors.CameraFileError` for a malformed camera file; a
:class:`~robosight.errors.FrameError` for an unreadable image file.

From files, as in the README's quickstart (a rendered marker 0.5 m in front of the camera):

>>> import tempfile, pathlib, cv2
>>> from robosight.camera import save_camera
>>> from robosight.synth import Placement, Renderer, demo_camera, marker_target
>>> from robosight.synth.scenes import viewed_pose
>>> folder = pathlib.Path(tempfile.mkdtemp())
>>> camera_file = save_camera(demo_camera(), folder / "camera.yaml")
>>> T_cam_true = viewed_pose((0.05, -0.03), 0.5, tilt_rad=0.5, spin_rad=0.4)  # 0.5 m, tilted 29 deg
>>> scene = [Placement(marker_target("6x6_250", 7, 0.05), T_cam_true)]
>>> _ = cv2.imwrite(str(folder / "frame.png"), Renderer(demo_camera()).render(scene).image)
>>> for pose in marker_poses(folder / "frame.png", camera_file, marker_length_m=0.05):
...     print(pose.marker_id, f"{pose.distance_m:.3f} m", pose.T_cam_marker.translation.round(3))
7 0.500 m [ 0.025 -0.015  0.499]
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from robosight.camera import CameraModel, load_camera
from robosight.checks import as_gray
from robosight.errors import CameraFileError, InputError, require_float
from robosight.imagefile import read_image
from robosight.markers import (
    MarkerDetections,
    MarkerDetector,
    MarkerPose,
    solve_marker_poses,
)
from robosight.markers.detect import CornerRefinement
from robosight.markers.dictionary import DictionaryLike, canonical_name

__all__ = ["detect_markers", "load_camera", "marker_poses"]

#: An image as the quick functions take it: a file path, or an (H, W, 3) BGR / (H, W) grey ``uint8`` array.
ImageLike = str | os.PathLike[str] | NDArray[np.uint8]
#: A camera as the quick functions take it: a :class:`CameraModel` or the path of a camera file
#: (OpenCV YAML, ROS camera_info YAML or JSON; see :func:`robosight.camera.load_camera`).
CameraLike = CameraModel | str | os.PathLike[str]


def detect_markers(
    image: ImageLike,
    dictionary: DictionaryLike = "6x6_250",
    camera: CameraLike | None = None,
    *,
    corner_refinement: CornerRefinement = "edges",
) -> MarkerDetections:
    """The markers of ``dictionary`` in ``image``: ids (N,) and corners (N, 4, 2), distorted pixels.

    ``image``: a file path or a ``uint8`` array, (H, W, 3) BGR or (H, W) grey. ``dictionary``: a name
    (``"6x6_250"``, ``"DICT_APRILTAG_36h11"``), a ``cv2.aruco.DICT_*`` constant or a dictionary file.
    ``camera`` (optional: a :class:`CameraModel` or camera file) lets the sub-pixel edge fit work in the
    undistorted image; it must be for the image's resolution. ``corner_refinement``: see
    :class:`~robosight.markers.MarkerDetector`. Corners are (u, v), (0, 0) the centre of the top-left
    pixel, ordered top-left, top-right, bottom-right, bottom-left of the printed marker.

    Raises :class:`~robosight.errors.InputError` on an image that is neither a path nor a ``uint8``
    image array, an unknown dictionary, or a camera for another image size.

    >>> import cv2
    >>> from robosight.synth import Placement, Renderer, demo_camera, marker_target
    >>> from robosight.synth.scenes import viewed_pose
    >>> scene = [Placement(marker_target("4x4_50", 3, 0.05), viewed_pose((0.0, 0.0), 0.4, tilt_rad=0.3))]
    >>> image = Renderer(demo_camera()).render(scene).image
    >>> found = detect_markers(image, cv2.aruco.DICT_4X4_50)
    >>> found.ids.tolist(), found.corners.shape
    ([3], (1, 4, 2))
    >>> len(detect_markers(image, "6x6_250"))  # another dictionary: nothing
    0
    """
    gray = _gray(image)
    cam = None if camera is None else _camera(camera, gray, image)
    return _detector(dictionary, corner_refinement)(gray, cam)


def marker_poses(
    image: ImageLike,
    camera: CameraLike,
    marker_length_m: float,
    dictionary: DictionaryLike = "6x6_250",
    *,
    corner_refinement: CornerRefinement = "edges",
) -> list[MarkerPose]:
    """The pose ``T_cam_marker`` of every marker of ``dictionary`` found in ``image``, in detection order.

    ``camera``: a :class:`CameraModel` or a camera file, for the image's resolution (a file that does not
    record a size takes the image's). ``marker_length_m``: the side of the black square, metres. Each
    :class:`~robosight.markers.MarkerPose` holds ``marker_id``, ``T_cam_marker`` (marker frame -> camera
    frame: x right, y down, z forward; metres), the reprojection error in pixels and IPPE's other
    solution with an ``ambiguous`` flag. A marker whose corners admit no finite pose is left out.

    Raises :class:`~robosight.errors.InputError` on a bad image, camera, dictionary or a
    ``marker_length_m`` that is not a positive number; a malformed camera file is a
    :class:`~robosight.errors.CameraFileError`.

    >>> import math
    >>> from robosight.synth import Placement, Renderer, demo_camera, marker_target
    >>> from robosight.synth.scenes import viewed_pose
    >>> camera = demo_camera()  # 640x480, f = 600 px, mild barrel distortion
    >>> T_cam_true = viewed_pose((0.05, -0.03), 0.5, tilt_rad=0.5, spin_rad=0.4)
    >>> scene = [Placement(marker_target("6x6_250", 7, 0.05), T_cam_true)]
    >>> image = Renderer(camera).render(scene).image
    >>> poses = marker_poses(image, camera, marker_length_m=0.05)
    >>> [(p.marker_id, f"{p.distance_m:.3f} m") for p in poses]
    [(7, '0.500 m')]
    >>> dt_m, angle_rad = poses[0].T_cam_marker.distance_to(T_cam_true)
    >>> dt_m < 0.001, math.degrees(angle_rad) < 1.0
    (True, True)
    """
    length = require_float("marker_length_m", marker_length_m, above=0.0)
    gray = _gray(image)
    cam = _camera(camera, gray, image)
    detections = _detector(dictionary, corner_refinement)(gray, cam)
    return solve_marker_poses(detections, length, cam)


# ----- argument handling -----------------------------------------------------------------------------
def _detector(dictionary: DictionaryLike, corner_refinement: CornerRefinement) -> MarkerDetector:
    # Built per call (~0.2 ms): a detector holds per-instance state (ROI parameters), so sharing one
    # between callers' threads is not safe. The canonical name keeps `detector.dictionary` a name.
    return MarkerDetector(canonical_name(dictionary), corner_refinement)


def _gray(image: Any) -> NDArray[np.uint8]:
    """``image`` (a path or an array) as a grey ``uint8`` array; :class:`InputError` otherwise."""
    if isinstance(image, (str, os.PathLike)):
        image = read_image(Path(image))
    elif not isinstance(image, np.ndarray):
        raise InputError(
            f"image must be an image file path or a uint8 (H, W, 3) BGR / (H, W) grey numpy array, "
            f"got {type(image).__name__}"
        )
    return as_gray(image)


def _camera(camera: Any, gray: NDArray[np.uint8], image: Any) -> CameraModel:
    """``camera`` as a :class:`CameraModel` for ``gray``'s size (a file without a size gets it)."""
    size = (int(gray.shape[1]), int(gray.shape[0]))
    if isinstance(camera, CameraModel):
        cam, source = camera, "the camera"
    elif isinstance(camera, (str, os.PathLike)):
        path = Path(camera)
        source = str(path)
        try:
            cam = load_camera(path)
        except CameraFileError as exc:
            if exc.field not in ("image_width", "image_height"):
                raise
            cam = load_camera(path, image_size=size)  # the file records no size: it is the image's
    else:
        raise InputError(
            f"camera must be a CameraModel or a camera file path, got {type(camera).__name__}"
        )
    if cam.size != size:
        what = str(image) if isinstance(image, (str, os.PathLike)) else "the image"
        raise InputError(
            f"{source} is for {cam.width}x{cam.height} images but {what} is {size[0]}x{size[1]}: "
            "use the camera calibrated at this resolution"
        )
    return cam
