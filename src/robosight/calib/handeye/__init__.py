"""Hand-eye calibration (AX = XB) that says how good its answer is.

Frames and conventions
----------------------
Transforms follow the library's ``T_a_b`` (``p_a = T_a_b @ p_b``), metres and radians inside; residuals are
reported in degrees and millimetres (labelled). Frame names: ``base`` (robot base), ``gripper`` (flange /
tool), ``cam``, ``target`` (the calibration board's own frame).

* **Eye-in-hand** (``setup="eye_in_hand"``): the camera rides on the gripper; the target is fixed in the
  base frame. Unknown ``X = T_gripper_cam``; also estimated: ``T_base_target``. For every pose ``i``::

      T_base_gripper[i] @ T_gripper_cam @ T_cam_target[i] = T_base_target        (constant)

* **Eye-to-hand** (``setup="eye_to_hand"``): the camera is fixed; the target rides on the gripper. Unknown
  ``X = T_base_cam``; also estimated: ``T_gripper_target``::

      T_gripper_base[i] @ T_base_cam @ T_cam_target[i] = T_gripper_target        (constant)

  with ``T_gripper_base[i] = T_base_gripper[i]^-1``. Both setups are therefore the single problem
  ``A[i] @ X @ B[i] = Y`` with ``B[i] = T_cam_target[i]`` and ``A[i]`` the robot pose (eye-in-hand) or its
  inverse (eye-to-hand).

How OpenCV is called (its argument names read "a2b" = transforms points from a to b, i.e. ``T_b_a``):

* ``cv2.calibrateHandEye(R_gripper2base, t_gripper2base, R_target2cam, t_target2cam, method)`` returns
  ``T_gripper_cam`` ("cam2gripper") from ``T_base_gripper[i]`` and ``T_cam_target[i]``. Eye-in-hand: pass
  ``A[i] = T_base_gripper[i]`` and ``T_cam_target[i]``; the result is ``T_gripper_cam``. Eye-to-hand: pass the
  **inverted** robot poses ``A[i] = T_gripper_base[i]`` in the "gripper2base" slot; the same algebra then
  returns ``T_base_cam`` in the "cam2gripper" slot. Methods ``tsai``, ``park``, ``horaud``, ``andreff``,
  ``daniilidis``.
* ``cv2.calibrateRobotWorldHandEye(R_world2cam, t_world2cam, R_base2gripper, t_base2gripper, method)`` solves
  ``cTw @ wTb = cTg @ gTb`` (AX = ZB) for ``wTb`` ("base2world") and ``cTg`` ("gripper2cam"). Our loop
  rewritten as ``A[i] @ X = Y @ B[i]^-1`` has that form, so we pass ``A[i]`` as "world2cam" and
  ``B[i]^-1 = T_target_cam[i]`` as "base2gripper"; OpenCV's "base2world" is then our ``X`` and its
  "gripper2cam" our ``Y``. (Eye-in-hand: ``T_base_gripper[i]``, ``T_target_cam[i]`` in, ``T_gripper_cam``,
  ``T_base_target`` out; eye-to-hand: ``T_gripper_base[i]``, ``T_target_cam[i]`` in, ``T_base_cam``,
  ``T_gripper_target`` out.) Methods ``shah``, ``li``.

For every method ``Y`` is then re-estimated the same way, as a robust average (Weiszfeld geometric median of
the translations, iteratively reweighted rotation mean) of the per-pose loop closures ``A[i] @ X @ B[i]``,
and the per-pose residual is the distance of each closure from that average: rotation in degrees,
translation in millimetres. A pose is flagged inconsistent when either residual has a robust z-score
(``0.6745 (r - median) / MAD``) above 3.5 or exceeds 3x the median, and also exceeds an absolute floor
(``flag_floor_mm``, ``flag_floor_deg``) so that noise-free data flags nothing.

Robot pose files (:func:`load_robot_poses`)
-------------------------------------------
CSV with a header row: ``x,y,z`` plus one rotation group, ``qx,qy,qz,qw`` (quaternion x, y, z, w),
``rx,ry,rz`` (rotation vector, radians) or ``roll,pitch,yaw`` (intrinsic Z-Y-X, degrees or radians), and an
optional ``name`` or ``image`` column naming the image taken at that pose::

    name,x,y,z,qx,qy,qz,qw
    img_000.png,0.412,-0.105,0.330,0.0,0.7071068,0.0,0.7071068

YAML::

    units: {length: mm, angles: deg}        # angles apply to rotvec and rpy; quaternions have none
    poses:
      - {name: img_000.png, xyz: [412.0, -105.0, 330.0], quat_xyzw: [0.0, 0.7071068, 0.0, 0.7071068]}
      - {xyz: [400.0, -90.0, 310.0], rpy: [180.0, 0.0, 90.0]}
      - {xyz: [400.0, -90.0, 310.0], rotvec: [0.0, 3.14159, 0.0]}

(a plain list of entries at the top level is accepted too, with ``units`` then defaulting to metres and
radians). Every pose is ``T_base_gripper`` (the gripper's pose in the base frame).
"""

# Names that were public in the single-file module but not in its __all__ are re-exported as ``X as X``,
# so every existing ``from robosight.calib.handeye import ...`` keeps working.
from robosight.calib.handeye.poses import LengthUnit as LengthUnit
from robosight.calib.handeye.poses import RobotPoses, load_robot_poses
from robosight.calib.handeye.poses import RotationFormat as RotationFormat
from robosight.calib.handeye.result_file import FORMAT_VERSION as FORMAT_VERSION
from robosight.calib.handeye.result_file import load_hand_eye, save_hand_eye
from robosight.calib.handeye.results import SETUPS as SETUPS
from robosight.calib.handeye.results import (
    HandEyeResult,
    MethodResult,
    TargetObservations,
)
from robosight.calib.handeye.results import Setup as Setup
from robosight.calib.handeye.run import run_hand_eye
from robosight.calib.handeye.solve import (
    HAND_EYE_METHODS,
    METHODS,
    ROBOT_WORLD_METHODS,
    robust_average,
    solve_hand_eye,
)
from robosight.calib.handeye.solve import MIN_AXIS_SPREAD_DEG as MIN_AXIS_SPREAD_DEG
from robosight.calib.handeye.solve import MIN_POSES as MIN_POSES
from robosight.calib.handeye.solve import RECOMMENDED_POSES as RECOMMENDED_POSES
from robosight.calib.handeye.solve import SMALL_ROTATION_DEG as SMALL_ROTATION_DEG

__all__ = [
    "HAND_EYE_METHODS",
    "METHODS",
    "ROBOT_WORLD_METHODS",
    "HandEyeResult",
    "MethodResult",
    "RobotPoses",
    "TargetObservations",
    "load_hand_eye",
    "load_robot_poses",
    "robust_average",
    "run_hand_eye",
    "save_hand_eye",
    "solve_hand_eye",
]
