"""Solving AX = XB (and AX = ZB): the OpenCV closed-form methods, loop residuals, robust averaging,
inconsistent-pose flags, motion checks and the joint reprojection refinement.

Frames, the OpenCV argument mapping and the flagging rule: see the :mod:`robosight.calib.handeye` package
docstring.
"""

from __future__ import annotations

from collections.abc import Sequence
from types import MappingProxyType

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from robosight.calib.handeye.results import (
    SETUPS,
    HandEyeResult,
    MethodResult,
    Setup,
    TargetObservations,
)
from robosight.cvlog import opencv_quiet
from robosight.errors import InputError
from robosight.geometry import Transform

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

#: Below this many poses solving is refused; below :data:`RECOMMENDED_POSES` a warning is given.
MIN_POSES = 3
RECOMMENDED_POSES = 8
#: Motion checks: relative rotations smaller than this are "small"; axes spread less than this is degenerate.
SMALL_ROTATION_DEG = 5.0
MIN_AXIS_SPREAD_DEG = 10.0

# (unknown transform, fixed transform) names per setup, as (to_frame, from_frame).
_FRAMES: dict[str, tuple[tuple[str, str], tuple[str, str]]] = {
    "eye_in_hand": (("gripper", "cam"), ("base", "target")),
    "eye_to_hand": (("base", "cam"), ("gripper", "target")),
}


# ===================================================================================================
# Solving
# ===================================================================================================
def solve_hand_eye(  # noqa: C901
    T_base_gripper: Sequence[Transform],
    T_cam_target: Sequence[Transform],
    setup: Setup = "eye_in_hand",
    method: str = "all",
    refine: TargetObservations | None = None,
    flag_floor_mm: float = 2.0,
    flag_floor_deg: float = 0.5,
) -> HandEyeResult:
    """Solve hand-eye calibration from ``n`` paired poses (see the package docstring for the frames).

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
    tenths of a degree and of a millimetre, see the package docstring).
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
    """X of ``A[i] X B[i] = Y`` by one OpenCV method (see the package docstring for the argument mapping)."""
    # OpenCV logs "Not enough informative motions" on stderr and answers NaN or the identity; the caller
    # reports that per method, so the log line (a second line on the CLI) is silenced.
    with opencv_quiet():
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
    R, t = np.asarray(R, dtype=np.float64), np.asarray(t, dtype=np.float64).reshape(3)
    X = np.full((4, 4), np.nan)
    if np.all(np.isfinite(R)) and np.all(np.isfinite(t)):  # else NaN: the caller says the method failed
        X = np.eye(4)
        X[:3, :3] = _orthonormalize(R)
        X[:3, 3] = t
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
