"""End to end: a robot pose file plus images of the board (or target poses) -> :class:`HandEyeResult`,
optionally written to a result file."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.calib.handeye.poses import LengthUnit, RotationFormat, load_robot_poses
from robosight.calib.handeye.result_file import save_hand_eye
from robosight.calib.handeye.results import HandEyeResult, Setup, TargetObservations
from robosight.calib.handeye.solve import MIN_POSES, solve_hand_eye
from robosight.camera import CameraModel
from robosight.errors import FrameError, InputError
from robosight.files import check_writable
from robosight.geometry import Transform
from robosight.imagefile import read_image


# ===================================================================================================
# End to end: pose file + images (or target poses) -> result file
# ===================================================================================================
def _detect_board(image: NDArray, board: Any, camera: CameraModel):
    """(T_cam_target, object points (N, 3), image points (N, 2)) or None if the board is not found."""
    from robosight.markers import (
        MarkerBody,
        MarkerDetector,
        detect_charuco,
        solve_body_pose,
        solve_charuco_detection_pose,
    )

    if isinstance(board, MarkerBody):
        det = MarkerDetector(board.dictionary)(image, camera)
        pose = solve_body_pose(det, board, camera)
        if pose is None:
            return None
        idx = np.asarray(pose.detection_indices)[np.asarray(pose.inlier_mask, dtype=bool)]
        obj = board.object_points(det.ids[idx]).reshape(-1, 3)
        img = det.corners[idx].reshape(-1, 2)
        return pose.T_cam_body, obj, img
    found = detect_charuco(image, board, camera)  # once: the pose and the refinement use the same corners
    charuco_pose = solve_charuco_detection_pose(found, camera)
    if charuco_pose is None:
        return None
    return charuco_pose.T_cam_body, found.object_points, found.corners


def check_image_size(image: NDArray, camera: CameraModel, label: str) -> None:
    """:class:`InputError` when ``image`` is not the size ``camera`` was calibrated for: its corners would
    be read through the wrong lens, and every pose (and so the hand-eye answer) would be silently wrong."""
    h, w = np.asarray(image).shape[:2]
    if (w, h) != (camera.width, camera.height):
        raise InputError(f"the camera is for {camera.width}x{camera.height} images but {label} is {w}x{h}: "
                         "use the camera file calibrated at this resolution")


def run_hand_eye(  # noqa: C901
    robot_poses_path: str | Path,
    target_poses: Sequence[Transform] | None = None,
    images: Sequence[str | Path | NDArray[np.uint8]] | None = None,
    board: Any = None,
    camera: CameraModel | None = None,
    setup: Setup = "eye_in_hand",
    method: str = "all",
    out_path: str | Path | None = None,
    unit: LengthUnit | None = None,
    rotation: RotationFormat | None = None,
    refine: bool = True,
    overwrite: bool = False,
) -> HandEyeResult:
    """Calibrate from a robot pose file and either ``target_poses`` (``T_cam_target`` per robot pose) or
    ``images`` of ``board`` seen by ``camera``; write the result to ``out_path`` if given.

    ``board``: a :class:`~robosight.markers.MarkerBody` (e.g. :func:`~robosight.markers.grid_board_body`),
    a :class:`~robosight.markers.CharucoBoard` (or a ``cv2.aruco.CharucoBoard``), or a ChArUco spec
    ``{type: charuco, squares: [cols, rows], square_length_m, marker_length_m, dictionary}``
    (:meth:`~robosight.markers.CharucoBoard.from_mapping`). Images are paired with robot poses by file name when
    the pose file has a ``name``/``image`` column, otherwise by order. An image in which the board is not
    found is skipped (with its pose) and reported. With images and ``refine``, the corner observations
    drive the joint reprojection refinement.

    Returns the :class:`HandEyeResult`; skipped pairs are listed in ``result.skipped`` and
    ``result.warnings``. Raises :class:`InputError` when neither or
    both of ``target_poses`` and ``images`` are given, counts differ ("12 robot poses but 11 images"), an
    image cannot be read or is not the camera's image size, images come without a board or camera, the
    dictionary is unknown, or fewer than 3 pairs remain.
    """
    if out_path is not None:
        check_writable(out_path, overwrite)  # before any work: a result is never lost at the end
    robot = load_robot_poses(robot_poses_path, unit=unit, rotation=rotation)
    if (target_poses is None) == (images is None):
        raise InputError("give either target_poses (T_cam_target per robot pose) or images of the board, not both")
    notes: list[str] = []
    if target_poses is not None:
        if len(target_poses) != len(robot):
            raise InputError(f"{len(robot)} robot poses but {len(target_poses)} target poses")
        result = solve_hand_eye(list(robot.transforms), list(target_poses), setup=setup, method=method)
        result = replace(result, pose_names=robot.names)
    else:
        images = list(images) if images is not None else []
        if len(images) != len(robot):
            raise InputError(f"{len(robot)} robot poses but {len(images)} images")
        if board is None or camera is None:
            raise InputError("detecting the board in images needs board= and camera=")
        from robosight.markers import CharucoBoard, MarkerBody

        if isinstance(board, Mapping):
            board = CharucoBoard.from_mapping(board)
        if not isinstance(board, (MarkerBody, CharucoBoard, cv2.aruco.CharucoBoard)):
            raise InputError("board must be a MarkerBody, a CharucoBoard (or cv2.aruco.CharucoBoard) or a ChArUco "
                             f"spec, got {type(board).__name__}")
        order = list(range(len(robot)))
        if all(n is not None for n in robot.names) and all(isinstance(im, (str, Path)) for im in images):
            by_name = {Path(str(im)).name: k for k, im in enumerate(images)}
            missing = [n for n in robot.names if Path(str(n)).name not in by_name]
            if missing:
                raise InputError(f"robot poses name images that were not given: {missing[:5]}")
            order = [by_name[Path(str(n)).name] for n in robot.names]
        poses, tgt, objs, imgs = [], [], [], []
        kept_names: list[str | None] = []
        for i, k in enumerate(order):
            src = images[k]
            label = str(src) if isinstance(src, (str, Path)) else f"image {k}"
            if isinstance(src, (str, Path)):
                try:
                    arr = read_image(src)
                except FrameError as exc:
                    raise InputError(str(exc)) from None
            else:
                arr = np.asarray(src)
            check_image_size(arr, camera, label)
            found = _detect_board(arr, board, camera)
            if found is None:
                notes.append(f"pose {i} ({label}): board not found, pair skipped")
                continue
            T, o, p = found
            poses.append(robot.transforms[i])
            kept_names.append(robot.names[i])
            tgt.append(Transform(T.matrix, "cam", "target"))
            objs.append(o)
            imgs.append(p)
        if len(poses) < MIN_POSES:
            raise InputError(
                f"the board was found in only {len(poses)} of {len(images)} images; hand-eye needs at least {MIN_POSES}"
            )
        obs = TargetObservations(camera, tuple(objs), tuple(imgs)) if refine else None
        result = solve_hand_eye(poses, tgt, setup=setup, method=method, refine=obs)
        result = replace(
            result, warnings=result.warnings + tuple(notes), skipped=tuple(notes), pose_names=tuple(kept_names)
        )
    if out_path is not None:
        save_hand_eye(result, out_path, overwrite)
    return result
