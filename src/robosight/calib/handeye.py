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

from __future__ import annotations

import csv
import numbers
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any, Literal

import cv2
import numpy as np
import yaml
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from robosight.camera import CameraModel
from robosight.errors import FileFormatError, FrameError, InputError
from robosight.files import atomic_write, check_writable
from robosight.imagefile import read_image
from robosight.geometry import Transform
from robosight.yamlio import Yaml12SafeLoader, read_text_file

Setup = Literal["eye_in_hand", "eye_to_hand"]

#: Closed-form methods of ``cv2.calibrateHandEye`` (AX = XB).
HAND_EYE_METHODS: dict[str, int] = {
    "tsai": cv2.CALIB_HAND_EYE_TSAI,
    "park": cv2.CALIB_HAND_EYE_PARK,
    "horaud": cv2.CALIB_HAND_EYE_HORAUD,
    "andreff": cv2.CALIB_HAND_EYE_ANDREFF,
    "daniilidis": cv2.CALIB_HAND_EYE_DANIILIDIS,
}
#: Closed-form methods of ``cv2.calibrateRobotWorldHandEye`` (AX = ZB, X and Y jointly).
ROBOT_WORLD_METHODS: dict[str, int] = {
    "shah": cv2.CALIB_ROBOT_WORLD_HAND_EYE_SHAH,
    "li": cv2.CALIB_ROBOT_WORLD_HAND_EYE_LI,
}
METHODS: tuple[str, ...] = (*HAND_EYE_METHODS, *ROBOT_WORLD_METHODS)

SETUPS: tuple[str, ...] = ("eye_in_hand", "eye_to_hand")

#: Below this many poses solving is refused; below :data:`RECOMMENDED_POSES` a warning is given.
MIN_POSES = 3
RECOMMENDED_POSES = 8
#: Motion checks: relative rotations smaller than this are "small"; axes spread less than this is degenerate.
SMALL_ROTATION_DEG = 5.0
MIN_AXIS_SPREAD_DEG = 10.0

FORMAT_VERSION = 1

# (unknown transform, fixed transform) names per setup, as (to_frame, from_frame).
_FRAMES: dict[str, tuple[tuple[str, str], tuple[str, str]]] = {
    "eye_in_hand": (("gripper", "cam"), ("base", "target")),
    "eye_to_hand": (("base", "cam"), ("gripper", "target")),
}


# ===================================================================================================
# Data types
# ===================================================================================================
@dataclass(frozen=True)
class TargetObservations:
    """Per-pose observations of the target for the joint reprojection refinement.

    ``object_points[i]`` (N_i, 3) metres in the target frame and ``image_points[i]`` (N_i, 2) distorted
    pixels of ``camera``, for pose ``i`` (same order as the poses handed to :func:`solve_hand_eye`).
    Raises :class:`InputError` on mismatched lengths or shapes.
    """

    camera: CameraModel
    object_points: tuple[NDArray[np.float64], ...]
    image_points: tuple[NDArray[np.float64], ...]

    def __post_init__(self) -> None:
        if not isinstance(self.camera, CameraModel):
            raise InputError(f"camera must be a CameraModel, got {type(self.camera).__name__}")
        if len(self.object_points) != len(self.image_points):
            raise InputError(
                f"{len(self.object_points)} object point sets but {len(self.image_points)} image point sets"
            )
        objs, imgs = [], []
        for i, (o, p) in enumerate(zip(self.object_points, self.image_points)):
            o = np.asarray(o, dtype=np.float64).reshape(-1, 3) if np.size(o) % 3 == 0 else np.asarray(o)
            p = np.asarray(p, dtype=np.float64).reshape(-1, 2) if np.size(p) % 2 == 0 else np.asarray(p)
            if o.ndim != 2 or o.shape[1] != 3 or p.ndim != 2 or p.shape[1] != 2 or len(o) != len(p):
                raise InputError(
                    f"pose {i}: object points must be (N, 3) and image points (N, 2) with the same N, "
                    f"got {np.shape(o)} and {np.shape(p)}"
                )
            if len(o) < 3 or not (np.all(np.isfinite(o)) and np.all(np.isfinite(p))):
                raise InputError(f"pose {i}: need at least 3 finite point correspondences, got {len(o)}")
            o.setflags(write=False)
            p.setflags(write=False)
            objs.append(o)
            imgs.append(p)
        object.__setattr__(self, "object_points", tuple(objs))
        object.__setattr__(self, "image_points", tuple(imgs))

    def __len__(self) -> int:
        return len(self.object_points)


@dataclass(frozen=True)
class MethodResult:
    """One method's answer: ``X`` (the unknown), ``Y`` (the fixed transform), per-pose loop residuals."""

    method: str
    X: Transform
    Y: Transform
    rotation_residual_deg: NDArray[np.float64]
    translation_residual_mm: NDArray[np.float64]
    reprojection_rms_px: float | None = None

    @property
    def median_rotation_deg(self) -> float:
        return float(np.median(self.rotation_residual_deg))

    @property
    def median_translation_mm(self) -> float:
        return float(np.median(self.translation_residual_mm))


@dataclass(frozen=True)
class HandEyeResult:
    """Result of :func:`solve_hand_eye`.

    * ``transform``: the unknown, ``T_gripper_cam`` (eye-in-hand) or ``T_base_cam`` (eye-to-hand), with
      frame names; ``target_transform``: ``T_base_target`` or ``T_gripper_target``.
    * ``method``: the method that gave ``transform`` (``"tsai"`` ... or ``"<method>+refined"``).
    * ``rotation_residual_deg`` / ``translation_residual_mm`` (n,): closed-loop residual of every pose.
    * ``inconsistent_poses``: indices of poses whose residuals stand out (see the module docstring).
    * ``warnings``: human-readable problems with the data (few poses, degenerate or small motion, ...).
    * ``methods``: every closed-form method that was run, by name (plus ``"refined"`` if refinement ran).
    * ``reprojection_rms_before_px`` / ``after``: RMS pixel distance over all observed points with the best
      closed-form answer and after the joint refinement (None without observations).
    * ``pose_names``: image name of each pose where known (:func:`run_hand_eye`); ``skipped``: pose/image
      pairs :func:`run_hand_eye` dropped because the board was not found, one line each.
    * ``axis_spread_deg``: the largest angle between the axes of the robot's relative rotations;
      ``max_relative_rotation_deg``: the largest relative rotation between two poses.
    """

    setup: str
    method: str
    transform: Transform
    target_transform: Transform
    rotation_residual_deg: NDArray[np.float64]
    translation_residual_mm: NDArray[np.float64]
    inconsistent_poses: tuple[int, ...]
    warnings: tuple[str, ...]
    methods: Mapping[str, MethodResult]
    reprojection_rms_before_px: float | None = None
    reprojection_rms_after_px: float | None = None
    axis_spread_deg: float = float("nan")
    max_relative_rotation_deg: float = float("nan")
    pose_names: tuple[str | None, ...] = field(default=())
    skipped: tuple[str, ...] = field(default=())

    @property
    def n_poses(self) -> int:
        return len(self.rotation_residual_deg)

    @property
    def refined(self) -> bool:
        return self.method.endswith("+refined")

    @property
    def T_gripper_cam(self) -> Transform:
        """The eye-in-hand answer; :class:`InputError` for an eye-to-hand result."""
        return self._named("eye_in_hand", self.transform, "T_gripper_cam")

    @property
    def T_base_target(self) -> Transform:
        return self._named("eye_in_hand", self.target_transform, "T_base_target")

    @property
    def T_base_cam(self) -> Transform:
        """The eye-to-hand answer; :class:`InputError` for an eye-in-hand result."""
        return self._named("eye_to_hand", self.transform, "T_base_cam")

    @property
    def T_gripper_target(self) -> Transform:
        return self._named("eye_to_hand", self.target_transform, "T_gripper_target")

    def _named(self, setup: str, value: Transform, name: str) -> Transform:
        if self.setup != setup:
            raise InputError(f"{name} is the {setup} unknown; this result is {self.setup}")
        return value

    def table(self) -> str:
        """A plain-text table comparing the methods (median and max loop residuals, reprojection RMS)."""
        head = f"{'method':<12} {'med rot deg':>11} {'max rot deg':>11} {'med trans mm':>12} {'max trans mm':>12} {'reproj px':>9}"
        lines = [head, "-" * len(head)]
        for name, m in self.methods.items():
            rp = "-" if m.reprojection_rms_px is None else f"{m.reprojection_rms_px:.3f}"
            mark = " *" if self.method.split("+")[0] == name or (name == "refined" and self.refined) else ""
            lines.append(
                f"{name:<12} {m.median_rotation_deg:>11.4f} {m.rotation_residual_deg.max():>11.4f} "
                f"{m.median_translation_mm:>12.3f} {m.translation_residual_mm.max():>12.3f} {rp:>9}{mark}"
            )
        return "\n".join(lines)


# ===================================================================================================
# Solving
# ===================================================================================================
def solve_hand_eye(
    T_base_gripper: Sequence[Transform],
    T_cam_target: Sequence[Transform],
    setup: Setup = "eye_in_hand",
    method: str = "all",
    refine: TargetObservations | None = None,
    flag_floor_mm: float = 2.0,
    flag_floor_deg: float = 0.5,
) -> HandEyeResult:
    """Solve hand-eye calibration from ``n`` paired poses (see the module docstring for the frames).

    ``T_base_gripper[i]``: the gripper's pose in the robot base frame (metres); ``T_cam_target[i]``: the
    target's pose in the camera frame at the same instant. ``setup``: ``"eye_in_hand"`` (returns
    ``T_gripper_cam`` and ``T_base_target``) or ``"eye_to_hand"`` (``T_base_cam``, ``T_gripper_target``).
    ``method``: one of :data:`METHODS` or ``"all"`` (every method is run and the one with the smallest
    median loop residual -- or reprojection RMS, given observations -- is reported; see
    :meth:`HandEyeResult.table`). ``refine``: per-pose :class:`TargetObservations`; when given, ``X`` and
    ``Y`` are refined jointly by minimising the pixel reprojection error over all poses not flagged
    inconsistent, starting from the best closed-form answer.

    Raises :class:`InputError` with fewer than 3 poses, mismatched counts, unknown setup or method, a
    transform whose frame names show it is the inverse of what is asked for, or observations of another
    length. Problems that still allow an answer (fewer than 8 poses, degenerate or small rotations,
    inconsistent poses) go to ``result.warnings``. ``flag_floor_mm`` / ``flag_floor_deg``: a pose is only
    flagged inconsistent when its loop residual also exceeds these (single-view PnP alone scatters a few
    tenths of a degree and of a millimetre, see the module docstring).
    """
    if setup not in SETUPS:
        raise InputError(f"unknown setup '{setup}' (valid: {', '.join(SETUPS)})")
    if method != "all" and method not in METHODS:
        raise InputError(f"unknown hand-eye method '{method}' (valid: {', '.join(METHODS)}, all)")
    robot = _check_poses(T_base_gripper, "T_base_gripper", ("base", "gripper"))
    target = _check_poses(T_cam_target, "T_cam_target", ("cam", None))
    n = len(robot)
    if n != len(target):
        raise InputError(f"{n} robot poses but {len(target)} target poses; they must pair up one to one")
    if n < MIN_POSES:
        raise InputError(
            f"hand-eye calibration needs at least {MIN_POSES} poses (two motions about different axes), got {n}"
        )
    if refine is not None:
        if not isinstance(refine, TargetObservations):
            raise InputError(f"refine must be TargetObservations or None, got {type(refine).__name__}")
        if len(refine) != n:
            raise InputError(f"{n} poses but observations for {len(refine)}")

    A = robot if setup == "eye_in_hand" else np.linalg.inv(robot)
    B = target
    warns: list[str] = []
    if n < RECOMMENDED_POSES:
        warns.append(f"only {n} poses: use at least {RECOMMENDED_POSES} (15-20 is better) for a reliable answer")
    spread, max_angle, motion_warns = _motion_checks(A)
    warns.extend(motion_warns)

    names = list(METHODS) if method == "all" else [method]
    x_frames, y_frames = _FRAMES[setup]
    results: dict[str, MethodResult] = {}
    failed: list[str] = []
    for name in names:
        try:
            X = _closed_form(name, A, B)
        except cv2.error as exc:  # a method may fail on degenerate data; the others still answer
            failed.append(f"{name}: {' '.join(str(exc).split())[:120]}")
            continue
        if not np.all(np.isfinite(X)):
            failed.append(f"{name}: returned non-finite values")
            continue
        if np.array_equal(X, np.eye(4)):
            # OpenCV's Tsai logs "not enough informative motions" and returns the identity instead of failing.
            failed.append(f"{name}: OpenCV returned the identity (no informative motions: rotations too small)")
            continue
        results[name] = _evaluate(name, X, A, B, refine, x_frames, y_frames)
    if not results:
        raise InputError("every hand-eye method failed: " + "; ".join(failed))
    warns.extend(f"method {f}" for f in failed)

    best = min(results.values(), key=_score)
    chosen = best
    rms_before = best.reprojection_rms_px
    rms_after = None
    flagged = _flag(best, flag_floor_mm, flag_floor_deg)
    if refine is not None:
        keep = np.setdiff1d(np.arange(n), flagged)
        if len(keep) >= MIN_POSES:
            Xr, Yr = _refine(best.X.matrix, best.Y.matrix, A, refine, keep)
            refined = _evaluate("refined", Xr, A, B, refine, x_frames, y_frames, Y=Yr)
            results["refined"] = refined
            rms_after = refined.reprojection_rms_px
            chosen = refined
            flagged = _flag(refined, flag_floor_mm, flag_floor_deg)
        else:
            warns.append("refinement skipped: fewer than 3 consistent poses")
    for i in flagged:
        warns.append(
            f"pose {i} is inconsistent with the others (loop residual {chosen.rotation_residual_deg[i]:.3f} deg, "
            f"{chosen.translation_residual_mm[i]:.2f} mm; median {chosen.median_rotation_deg:.3f} deg, "
            f"{chosen.median_translation_mm:.2f} mm): check its robot pose and detection, or drop it"
        )
    return HandEyeResult(
        setup=setup,
        method=f"{best.method}+refined" if chosen is not best else best.method,
        transform=chosen.X,
        target_transform=chosen.Y,
        rotation_residual_deg=chosen.rotation_residual_deg,
        translation_residual_mm=chosen.translation_residual_mm,
        inconsistent_poses=tuple(int(i) for i in flagged),
        warnings=tuple(warns),
        methods=MappingProxyType(results),
        reprojection_rms_before_px=rms_before,
        reprojection_rms_after_px=rms_after,
        axis_spread_deg=spread,
        max_relative_rotation_deg=max_angle,
    )


def _check_poses(poses: Sequence[Transform], name: str, frames: tuple[str, str | None]) -> NDArray[np.float64]:
    if isinstance(poses, Transform) or not isinstance(poses, Sequence):
        raise InputError(f"{name} must be a list of Transform, got {type(poses).__name__}")
    out = np.empty((len(poses), 4, 4))
    to, frm = frames
    for i, T in enumerate(poses):
        if not isinstance(T, Transform):
            raise InputError(f"{name}[{i}] must be a Transform, got {type(T).__name__}")
        # Names are optional; but a transform named the other way round is the classic hand-eye mistake.
        if T.to_frame is not None and T.from_frame is not None and (T.from_frame == to or (frm and T.to_frame == frm)):
            raise InputError(
                f"{name}[{i}] is named T_{T.to_frame}_{T.from_frame}: that looks inverted (expected {name}); "
                "pass .inverse()"
            )
        out[i] = T.matrix
    return out


def _closed_form(name: str, A: NDArray, B: NDArray) -> NDArray[np.float64]:
    """X of ``A[i] X B[i] = Y`` by one OpenCV method (see the module docstring for the argument mapping)."""
    if name in HAND_EYE_METHODS:
        R, t = cv2.calibrateHandEye(
            list(A[:, :3, :3]), list(A[:, :3, 3:]), list(B[:, :3, :3]), list(B[:, :3, 3:]),
            method=HAND_EYE_METHODS[name],
        )
    else:
        Binv = np.linalg.inv(B)
        R, t, _, _ = cv2.calibrateRobotWorldHandEye(
            list(A[:, :3, :3]), list(A[:, :3, 3:]), list(Binv[:, :3, :3]), list(Binv[:, :3, 3:]),
            method=ROBOT_WORLD_METHODS[name],
        )
    X = np.eye(4)
    X[:3, :3] = _orthonormalize(np.asarray(R, dtype=np.float64))
    X[:3, 3] = np.asarray(t, dtype=np.float64).reshape(3)
    return X


def _orthonormalize(R: NDArray) -> NDArray[np.float64]:
    u, _, vt = np.linalg.svd(R)
    r = u @ vt
    if np.linalg.det(r) < 0:
        r = u @ np.diag([1.0, 1.0, -1.0]) @ vt
    return r


def _evaluate(name, X, A, B, obs, x_frames, y_frames, Y=None) -> MethodResult:
    loops = A @ X @ B  # (n, 4, 4): each pose's estimate of Y
    if Y is None:
        Y = robust_average(loops)
    rot, trans = _loop_residuals(loops, Y)
    rms = None if obs is None else _reprojection_rms(X, Y, A, obs)
    return MethodResult(
        method=name,
        X=Transform(X, *x_frames),
        Y=Transform(Y, *y_frames),
        rotation_residual_deg=rot,
        translation_residual_mm=trans,
        reprojection_rms_px=rms,
    )


def _loop_residuals(loops: NDArray, Y: NDArray) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    rel = np.einsum("ji,njk->nik", Y[:3, :3], loops[:, :3, :3])
    rot = np.degrees(Rotation.from_matrix(rel).magnitude())
    trans = 1000.0 * np.linalg.norm(loops[:, :3, 3] - Y[:3, 3], axis=1)
    for a in (rot, trans):
        a.setflags(write=False)
    return rot, trans


def robust_average(transforms: ArrayLike, iterations: int = 50) -> NDArray[np.float64]:
    """Robust mean of rigid transforms (n, 4, 4): geometric median of the translations (Weiszfeld) and an
    iteratively reweighted (L1-like) chordal mean of the rotations. Returns a 4x4 matrix."""
    T = np.asarray(transforms, dtype=np.float64)
    t = T[:, :3, 3]
    m = np.median(t, axis=0)
    for _ in range(iterations):
        d = np.linalg.norm(t - m, axis=1)
        w = 1.0 / np.maximum(d, 1e-9)
        new = (w[:, None] * t).sum(axis=0) / w.sum()
        if np.linalg.norm(new - m) < 1e-12:
            m = new
            break
        m = new
    rots = Rotation.from_matrix(T[:, :3, :3])
    r = rots.mean()
    for _ in range(iterations):
        ang = (r.inv() * rots).magnitude()
        w = 1.0 / np.maximum(ang, 1e-9)
        new = rots.mean(weights=w)
        if (new.inv() * r).magnitude() < 1e-13:
            r = new
            break
        r = new
    out = np.eye(4)
    out[:3, :3] = r.as_matrix()
    out[:3, 3] = m
    return out


def _score(m: MethodResult) -> tuple[float, float]:
    if m.reprojection_rms_px is not None:
        return (m.reprojection_rms_px, m.median_translation_mm)
    # 1 mm of translation residual weighs like 0.1 deg of rotation residual.
    return (m.median_translation_mm + 10.0 * m.median_rotation_deg, 0.0)


def _flag(m: MethodResult, floor_mm: float, floor_deg: float) -> NDArray[np.intp]:
    bad = np.zeros(len(m.rotation_residual_deg), dtype=bool)
    for r, floor in ((m.translation_residual_mm, floor_mm), (m.rotation_residual_deg, floor_deg)):
        med = np.median(r)
        mad = np.median(np.abs(r - med))
        z = 0.6745 * (r - med) / max(mad, 1e-12)
        bad |= ((z > 3.5) | (r > 3.0 * med)) & (r > floor)
    return np.flatnonzero(bad)


def _motion_checks(A: NDArray) -> tuple[float, float, list[str]]:
    """Spread of the relative-rotation axes and the largest relative rotation of the robot poses ``A``."""
    n = len(A)
    i, j = np.triu_indices(n, 1)
    if len(i) > 3000:  # many poses: an even subset of pairs says the same
        sel = np.linspace(0, len(i) - 1, 3000).astype(int)
        i, j = i[sel], j[sel]
    rel = np.einsum("nji,njk->nik", A[i, :3, :3], A[j, :3, :3])  # R_i^T R_j
    rv = Rotation.from_matrix(rel).as_rotvec()
    ang = np.linalg.norm(rv, axis=1)
    max_angle = float(np.degrees(ang.max())) if len(ang) else 0.0
    warns: list[str] = []
    if max_angle < SMALL_ROTATION_DEG:
        warns.append(
            f"small rotations: the largest rotation between two poses is {max_angle:.1f} deg "
            f"(< {SMALL_ROTATION_DEG:.0f}); rotate the gripper by 20-60 deg between poses"
        )
    use = ang > np.radians(1.0)  # the axis of a tiny rotation is mostly noise
    if use.sum() < 2:
        warns.append("degenerate motion: fewer than two relative rotations to find the axis from")
        return 0.0, max_angle, warns
    axes = rv[use] / ang[use, None]
    cos = np.clip(np.abs(axes @ axes.T), 0.0, 1.0)  # sign-free: a and -a are the same axis
    spread = float(np.degrees(np.arccos(cos.min())))
    if spread < MIN_AXIS_SPREAD_DEG:
        warns.append(
            f"degenerate motion: all relative rotations are about (nearly) parallel axes (spread {spread:.1f} deg "
            f"< {MIN_AXIS_SPREAD_DEG:.0f}); the translation along that axis is not observable -- rotate about "
            "at least two different axes"
        )
    return spread, max_angle, warns


# ----- reprojection refinement ----------------------------------------------------------------------
def _predicted_cam_target(X: NDArray, Y: NDArray, A: NDArray) -> NDArray[np.float64]:
    """T_cam_target[i] = X^-1 A[i]^-1 Y, (n, 4, 4)."""
    return np.linalg.inv(X) @ np.linalg.inv(A) @ Y


def _project_all(X, Y, A, obs: TargetObservations, idx: NDArray) -> NDArray[np.float64] | None:
    P = _predicted_cam_target(X, Y, A[idx])
    pc = np.concatenate([obs.object_points[k] @ P[m, :3, :3].T + P[m, :3, 3] for m, k in enumerate(idx)])
    if np.any(pc[:, 2] <= 1e-6):
        return None
    return obs.camera.project(pc)


def _reprojection_rms(X, Y, A, obs: TargetObservations, idx: NDArray | None = None) -> float:
    idx = np.arange(len(obs)) if idx is None else idx
    uv = _project_all(X, Y, A, obs, idx)
    if uv is None:
        return float("inf")
    img = np.concatenate([obs.image_points[k] for k in idx])
    return float(np.sqrt(np.mean(np.sum((uv - img) ** 2, axis=1))))


def _compose(x: NDArray, X0: NDArray, Y0: NDArray) -> tuple[NDArray, NDArray]:
    X = X0.copy()
    X[:3, :3] = Rotation.from_rotvec(x[0:3]).as_matrix() @ X0[:3, :3]
    X[:3, 3] = X0[:3, 3] + x[3:6]
    Y = Y0.copy()
    Y[:3, :3] = Rotation.from_rotvec(x[6:9]).as_matrix() @ Y0[:3, :3]
    Y[:3, 3] = Y0[:3, 3] + x[9:12]
    return X, Y


def _refine(X0, Y0, A, obs: TargetObservations, idx: NDArray) -> tuple[NDArray, NDArray]:
    """Minimise the pixel reprojection error over poses ``idx`` in (X, Y), rotation vectors as increments."""
    img = np.concatenate([obs.image_points[k] for k in idx]).reshape(-1)
    big = 1e3 * obs.camera.width  # residual for points pushed behind the camera: keeps the solver away

    def residuals(x):
        X, Y = _compose(x, X0, Y0)
        uv = _project_all(X, Y, A, obs, idx)
        if uv is None:
            return np.full(img.shape, big)
        return uv.reshape(-1) - img

    sol = least_squares(residuals, np.zeros(12), method="lm", x_scale="jac", xtol=1e-12, ftol=1e-12)
    X, Y = _compose(sol.x, X0, Y0)
    X[:3, :3] = _orthonormalize(X[:3, :3])
    Y[:3, :3] = _orthonormalize(Y[:3, :3])
    return X, Y


# ===================================================================================================
# Robot pose files
# ===================================================================================================
LengthUnit = Literal["m", "mm"]
RotationFormat = Literal["quat_xyzw", "rotvec", "rpy_deg", "rpy_rad"]

_LENGTH_SCALE = {"m": 1.0, "mm": 1e-3}
_CSV_ROTATION_COLUMNS: dict[str, tuple[str, ...]] = {
    "quat_xyzw": ("qx", "qy", "qz", "qw"),
    "rotvec": ("rx", "ry", "rz"),
    "rpy_deg": ("roll", "pitch", "yaw"),
    "rpy_rad": ("roll", "pitch", "yaw"),
}
_QUAT_NORM_TOL = 1e-2  # |norm - 1| up to this is rounding in a printed quaternion; beyond it, a wrong value


@dataclass(frozen=True)
class RobotPoses:
    """Robot poses ``T_base_gripper`` read from a file, with the optional image name of each."""

    transforms: tuple[Transform, ...]
    names: tuple[str | None, ...]
    path: str | None = None

    def __len__(self) -> int:
        return len(self.transforms)

    def __getitem__(self, i: int) -> Transform:
        return self.transforms[i]

    def __iter__(self) -> Iterator[Transform]:
        return iter(self.transforms)


def load_robot_poses(
    path: str | Path,
    unit: LengthUnit | None = None,
    rotation: RotationFormat | None = None,
) -> RobotPoses:
    """Read robot poses ``T_base_gripper`` from a CSV or YAML file (formats in the module docstring).

    ``unit``: the length unit of the file's positions; for CSV it defaults to metres, for YAML it comes
    from the file's ``units`` (giving a different one here is an error). ``rotation``: which rotation
    columns or field to read; None picks the one present (an error if the columns are ambiguous, e.g.
    ``roll,pitch,yaw`` in a CSV without saying ``rpy_deg`` or ``rpy_rad``). Quaternions within 1% of unit
    norm are normalised. Returns :class:`RobotPoses` (``T_base_gripper`` in metres, named ``base``/``gripper``).

    Raises :class:`InputError` for a missing file or a bad ``unit``/``rotation`` argument, and
    :class:`FileFormatError` naming the row (``row 3``) for malformed rows: a wrong number of values, a
    non-numeric or non-finite value, a quaternion far from unit norm, a missing column or field, an
    unknown unit in the file, or no poses at all.
    """
    if unit is not None and unit not in _LENGTH_SCALE:
        raise InputError(f"unknown length unit '{unit}' (valid: m, mm)")
    if rotation is not None and rotation not in _CSV_ROTATION_COLUMNS:
        raise InputError(f"unknown rotation format '{rotation}' (valid: {', '.join(_CSV_ROTATION_COLUMNS)})")
    p, text = read_text_file(path, "robot pose file")
    if p.suffix.lower() in (".yaml", ".yml"):
        return _load_yaml_poses(p, text, unit, rotation)
    if p.suffix.lower() in (".csv", ".txt"):
        return _load_csv_poses(p, text, unit, rotation)
    raise InputError(f"robot pose file {p}: unknown extension '{p.suffix}' (use .csv or .yaml)")


def _pose_from_values(p: Path, where: str, xyz, rot, kind: str, scale: float, deg: bool) -> Transform:
    xyz = np.asarray(xyz, dtype=np.float64) * scale
    rot = np.asarray(rot, dtype=np.float64)
    if not (np.all(np.isfinite(xyz)) and np.all(np.isfinite(rot))):
        raise FileFormatError(p, where, "values must be finite numbers")
    if kind == "quat_xyzw":
        norm = float(np.linalg.norm(rot))
        if abs(norm - 1.0) > _QUAT_NORM_TOL:
            raise FileFormatError(
                p, where, f"quaternion (x, y, z, w) has norm {norm:.4g}, not 1 (is it a quaternion? in x, y, z, w order?)"
            )
        R = Rotation.from_quat(rot / norm).as_matrix()
    elif kind == "rotvec":
        R = Rotation.from_rotvec(np.radians(rot) if deg else rot).as_matrix()
    else:  # rpy: intrinsic Z-Y-X, R = Rz(yaw) Ry(pitch) Rx(roll)
        roll, pitch, yaw = np.radians(rot) if deg else rot
        R = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()
    return Transform.from_rt(R, xyz, "base", "gripper")


def _load_csv_poses(p: Path, text: str, unit, rotation) -> RobotPoses:
    rows = [r for r in csv.reader(text.splitlines()) if r and not (len(r) == 1 and not r[0].strip())]
    rows = [r for r in rows if not r[0].lstrip().startswith("#")]
    if not rows:
        raise FileFormatError(p, None, "empty file: expected a header row (x,y,z,...) and one row per pose")
    header = [h.strip().lower() for h in rows[0]]
    if len(set(header)) != len(header):
        raise FileFormatError(p, "header", f"duplicate column names in {rows[0]}")
    for c in ("x", "y", "z"):
        if c not in header:
            raise FileFormatError(p, "header", f"missing column '{c}' (header: {','.join(rows[0])})")
    present = [k for k, cols in _CSV_ROTATION_COLUMNS.items() if all(c in header for c in cols)]
    if rotation is None:
        groups = {_CSV_ROTATION_COLUMNS[k] for k in present}
        if not groups:
            raise FileFormatError(
                p, "header", "no rotation columns: expected qx,qy,qz,qw or rx,ry,rz or roll,pitch,yaw"
            )
        if len(groups) > 1:
            raise FileFormatError(p, "header", "several rotation column groups; pass rotation= to pick one")
        if present[0] in ("rpy_deg", "rpy_rad"):
            raise FileFormatError(
                p, "header", "roll,pitch,yaw columns: pass rotation='rpy_deg' or 'rpy_rad' to say their unit"
            )
        rotation = present[0]
    elif rotation not in present:
        raise FileFormatError(
            p, "header", f"rotation='{rotation}' needs columns {','.join(_CSV_ROTATION_COLUMNS[rotation])}"
        )
    name_col = next((header.index(c) for c in ("name", "image") if c in header), None)
    idx_xyz = [header.index(c) for c in ("x", "y", "z")]
    idx_rot = [header.index(c) for c in _CSV_ROTATION_COLUMNS[rotation]]
    scale = _LENGTH_SCALE[unit or "m"]
    poses, names = [], []
    for k, row in enumerate(rows[1:], start=1):
        where = f"row {k}"
        if len(row) != len(header):
            raise FileFormatError(p, where, f"{len(row)} values but the header has {len(header)} columns")
        try:
            xyz = [float(row[i]) for i in idx_xyz]
            rot = [float(row[i]) for i in idx_rot]
        except ValueError:
            bad = next(header[i] for i in idx_xyz + idx_rot if not _is_float(row[i]))
            raise FileFormatError(p, where, f"column '{bad}' is not a number: {row[header.index(bad)]!r}") from None
        poses.append(_pose_from_values(p, where, xyz, rot, rotation, scale, rotation == "rpy_deg"))
        names.append(row[name_col].strip() or None if name_col is not None else None)
    if not poses:
        raise FileFormatError(p, None, "no poses: the file has a header but no data rows")
    return RobotPoses(tuple(poses), tuple(names), str(p))


def _is_float(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


_YAML_ROTATIONS = {"quat_xyzw": "quat_xyzw", "rotvec": "rotvec", "rpy": "rpy"}


def _load_yaml_poses(p: Path, text: str, unit, rotation) -> RobotPoses:
    try:
        data = yaml.load(text, Loader=Yaml12SafeLoader)
    except yaml.YAMLError as exc:
        raise FileFormatError(p, None, f"not valid YAML: {' '.join(str(exc).split())}") from None
    units: Any = {}
    if isinstance(data, dict):
        if "poses" not in data:
            raise FileFormatError(p, "poses", "missing: expected a list of {xyz, quat_xyzw | rotvec | rpy}")
        units = data.get("units", {})
        entries = data["poses"]
    else:
        entries = data
    if not isinstance(units, dict):
        raise FileFormatError(p, "units", f"expected a mapping like {{length: m, angles: deg}}, got {units!r}")
    length = units.get("length", unit or "m")
    angles = units.get("angles", "rad")
    if length not in _LENGTH_SCALE:
        raise FileFormatError(p, "units.length", f"unknown length unit {length!r} (valid: m, mm)")
    if angles not in ("rad", "deg"):
        raise FileFormatError(p, "units.angles", f"unknown angle unit {angles!r} (valid: rad, deg)")
    if unit is not None and unit != length:
        raise InputError(f"{p}: unit='{unit}' given but the file says units.length: {length}")
    if not isinstance(entries, list) or not entries:
        raise FileFormatError(p, "poses", "expected a non-empty list of pose entries")
    want = None
    if rotation is not None:
        want = "rpy" if rotation.startswith("rpy") else rotation
    poses, names = [], []
    for k, e in enumerate(entries, start=1):
        where = f"row {k}"
        if not isinstance(e, dict):
            raise FileFormatError(p, where, f"expected a mapping with xyz and a rotation, got {e!r}")
        unknown = set(e) - {"xyz", "name", "image", *_YAML_ROTATIONS}
        if unknown:
            raise FileFormatError(p, where, f"unknown field(s) {sorted(unknown)}")
        rots = [r for r in _YAML_ROTATIONS if r in e]
        if len(rots) != 1:
            raise FileFormatError(p, where, f"give exactly one of quat_xyzw, rotvec, rpy (got {rots or 'none'})")
        kind = rots[0]
        if want is not None and kind != want:
            raise FileFormatError(p, where, f"has {kind} but rotation='{rotation}' was asked for")
        need = 4 if kind == "quat_xyzw" else 3
        for fld, size in (("xyz", 3), (kind, need)):
            v = e.get(fld)
            if (
                not isinstance(v, list)
                or len(v) != size
                or not all(isinstance(a, numbers.Real) and not isinstance(a, bool) for a in v)
            ):
                raise FileFormatError(p, f"{where}.{fld}", f"expected {size} numbers, got {v!r}")
        poses.append(_pose_from_values(p, where, e["xyz"], e[kind], kind, _LENGTH_SCALE[length], angles == "deg"))
        nm = e.get("name", e.get("image"))
        names.append(None if nm is None else str(nm))
    return RobotPoses(tuple(poses), tuple(names), str(p))


# ===================================================================================================
# Result files
# ===================================================================================================
def _transform_fields(T: Transform) -> dict[str, Any]:
    return {
        "to_frame": T.to_frame,
        "from_frame": T.from_frame,
        "xyz_m": [float(v) for v in T.translation],
        "quat_xyzw": [float(v) for v in T.as_quaternion()],
    }


def _transform_from(p: Path, where: str, d: Any) -> Transform:
    try:
        return Transform.from_quaternion(d["quat_xyzw"], d["xyz_m"], d.get("to_frame"), d.get("from_frame"))
    except (KeyError, TypeError, InputError) as exc:
        raise FileFormatError(p, where, f"expected {{xyz_m: [3], quat_xyzw: [4]}}: {exc}") from None


def save_hand_eye(result: HandEyeResult, path: str | Path, overwrite: bool = False) -> Path:
    """Write ``result`` as YAML (format_version 1, lengths in metres, residuals in deg and mm), atomically;
    return the path. An existing file is refused unless ``overwrite``.

    Raises :class:`InputError` if ``result`` is not a :class:`HandEyeResult` or the file cannot be written.
    """
    if not isinstance(result, HandEyeResult):
        raise InputError(f"save_hand_eye needs a HandEyeResult, got {type(result).__name__}")
    p = Path(path)
    x_name = "T_gripper_cam" if result.setup == "eye_in_hand" else "T_base_cam"
    y_name = "T_base_target" if result.setup == "eye_in_hand" else "T_gripper_target"
    data: dict[str, Any] = {
        "format_version": FORMAT_VERSION,
        "units": {"length": "m", "residual_rotation": "deg", "residual_translation": "mm", "reprojection": "px"},
        "setup": result.setup,
        "method": result.method,
        x_name: _transform_fields(result.transform),
        y_name: _transform_fields(result.target_transform),
        "n_poses": result.n_poses,
        "residuals": {
            "rotation_deg": [float(v) for v in result.rotation_residual_deg],
            "translation_mm": [float(v) for v in result.translation_residual_mm],
        },
        "inconsistent_poses": list(result.inconsistent_poses),
        "pose_names": list(result.pose_names),
        "skipped": list(result.skipped),
        "warnings": list(result.warnings),
        "reprojection_rms_px": {"before": result.reprojection_rms_before_px, "after": result.reprojection_rms_after_px},
        "axis_spread_deg": float(result.axis_spread_deg),
        "max_relative_rotation_deg": float(result.max_relative_rotation_deg),
        "methods": {
            name: {
                "X": _transform_fields(m.X),
                "Y": _transform_fields(m.Y),
                "rotation_residual_deg": [float(v) for v in m.rotation_residual_deg],
                "translation_residual_mm": [float(v) for v in m.translation_residual_mm],
                "reprojection_rms_px": m.reprojection_rms_px,
            }
            for name, m in result.methods.items()
        },
    }
    text = (
        f"# robosight hand-eye calibration: {x_name} (p_{x_name.split('_')[1]} = T @ p_{x_name.split('_')[2]}), "
        "metres, quaternion x, y, z, w\n" + yaml.safe_dump(data, sort_keys=False, default_flow_style=None)
    )
    try:
        atomic_write(p, text, overwrite)
    except OSError as exc:
        raise InputError(f"cannot write hand-eye file {p}: {exc.strerror or exc}") from None
    return p


def load_hand_eye(path: str | Path) -> HandEyeResult:
    """Read a file written by :func:`save_hand_eye`. Raises :class:`InputError` for a missing file and
    :class:`FileFormatError` (naming the field) for a malformed one or a newer ``format_version``."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"hand-eye file not found: {p}")
    try:
        data = yaml.load(p.read_text(encoding="utf-8-sig"), Loader=Yaml12SafeLoader)
    except yaml.YAMLError as exc:
        raise FileFormatError(p, None, f"not valid YAML: {' '.join(str(exc).split())}") from None
    if not isinstance(data, dict):
        raise FileFormatError(p, None, "expected a mapping at the top level")
    version = data.get("format_version")
    if not isinstance(version, int) or version > FORMAT_VERSION or version < 1:
        raise FileFormatError(p, "format_version", f"unsupported version {version!r} (this code reads {FORMAT_VERSION})")
    units = data.get("units")
    if not isinstance(units, dict) or units.get("length") != "m":
        raise FileFormatError(p, "units", f"expected units.length: m, got {units!r}")
    setup = data.get("setup")
    if setup not in SETUPS:
        raise FileFormatError(p, "setup", f"expected one of {', '.join(SETUPS)}, got {setup!r}")
    x_name = "T_gripper_cam" if setup == "eye_in_hand" else "T_base_cam"
    y_name = "T_base_target" if setup == "eye_in_hand" else "T_gripper_target"
    X = _transform_from(p, x_name, data.get(x_name))
    Y = _transform_from(p, y_name, data.get(y_name))
    try:
        res = data["residuals"]
        rot = np.asarray(res["rotation_deg"], dtype=np.float64)
        trans = np.asarray(res["translation_mm"], dtype=np.float64)
        methods = {}
        for name, m in (data.get("methods") or {}).items():
            methods[name] = MethodResult(
                name,
                _transform_from(p, f"methods.{name}.X", m["X"]),
                _transform_from(p, f"methods.{name}.Y", m["Y"]),
                np.asarray(m["rotation_residual_deg"], dtype=np.float64),
                np.asarray(m["translation_residual_mm"], dtype=np.float64),
                m.get("reprojection_rms_px"),
            )
        rp = data.get("reprojection_rms_px") or {}
        return HandEyeResult(
            setup=setup,
            method=str(data.get("method")),
            transform=X,
            target_transform=Y,
            rotation_residual_deg=rot,
            translation_residual_mm=trans,
            inconsistent_poses=tuple(int(i) for i in data.get("inconsistent_poses") or ()),
            warnings=tuple(str(w) for w in data.get("warnings") or ()),
            methods=MappingProxyType(methods),
            reprojection_rms_before_px=rp.get("before"),
            reprojection_rms_after_px=rp.get("after"),
            axis_spread_deg=float(data.get("axis_spread_deg", float("nan"))),
            max_relative_rotation_deg=float(data.get("max_relative_rotation_deg", float("nan"))),
            pose_names=tuple(None if v is None else str(v) for v in data.get("pose_names") or ()),
            skipped=tuple(str(v) for v in data.get("skipped") or ()),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise FileFormatError(p, "residuals", f"malformed: {exc}") from None


# ===================================================================================================
# End to end: pose file + images (or target poses) -> result file
# ===================================================================================================
def _charuco_from_spec(spec: Mapping[str, Any]) -> cv2.aruco.CharucoBoard:
    from robosight.markers import get_dictionary

    try:
        cols, rows = (int(v) for v in spec["squares"])
        square = float(spec["square_length_m"])
        marker = float(spec["marker_length_m"])
        dictionary = str(spec["dictionary"])
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(
            "a ChArUco spec needs {type: charuco, squares: [cols, rows], square_length_m, marker_length_m, "
            f"dictionary}}: {exc}"
        ) from None
    if not (cols >= 2 and rows >= 2 and 0 < marker < square):
        raise InputError("ChArUco spec: need squares >= 2x2 and 0 < marker_length_m < square_length_m")
    return cv2.aruco.CharucoBoard((cols, rows), square, marker, get_dictionary(dictionary))


def _detect_board(image: NDArray, board: Any, camera: CameraModel):
    """(T_cam_target, object points (N, 3), image points (N, 2)) or None if the board is not found."""
    from robosight.markers import (
        MarkerBody,
        MarkerDetector,
        solve_body_pose,
        solve_charuco_pose,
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
    pose = solve_charuco_pose(image, board, camera)
    if pose is None:
        return None
    params = cv2.aruco.CharucoParameters()
    if camera.model == "pinhole":
        params.cameraMatrix = camera.K
        params.distCoeffs = camera.dist if camera.dist.size else np.zeros(4)
    gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    ch_corners, ch_ids, _, _ = cv2.aruco.CharucoDetector(board, params).detectBoard(gray)
    ids = np.asarray(ch_ids).reshape(-1)
    obj = np.asarray(board.getChessboardCorners(), dtype=np.float64)[ids]
    return pose.T_cam_body, obj, np.asarray(ch_corners, dtype=np.float64).reshape(-1, 2)


def run_hand_eye(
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
    a ``cv2.aruco.CharucoBoard``, or a ChArUco spec ``{type: charuco, squares: [cols, rows],
    square_length_m, marker_length_m, dictionary}``. Images are paired with robot poses by file name when
    the pose file has a ``name``/``image`` column, otherwise by order. An image in which the board is not
    found is skipped (with its pose) and reported. With images and ``refine``, the corner observations
    drive the joint reprojection refinement.

    Returns the :class:`HandEyeResult`; skipped pairs are listed in ``result.skipped`` and
    ``result.warnings``. Raises :class:`InputError` when neither or
    both of ``target_poses`` and ``images`` are given, counts differ ("12 robot poses but 11 images"), an
    image cannot be read, images come without a board or camera, the dictionary is unknown, or fewer
    than 3 pairs remain.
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
        if isinstance(board, Mapping):
            board = _charuco_from_spec(board)
        from robosight.markers import MarkerBody

        if not isinstance(board, (MarkerBody, cv2.aruco.CharucoBoard)):
            raise InputError(f"board must be a MarkerBody, a cv2.aruco.CharucoBoard or a ChArUco spec, got {type(board).__name__}")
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
