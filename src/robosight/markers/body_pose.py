"""Joint 6-DoF pose of a :class:`~robosight.markers.body.MarkerBody` (cube, bracket, board) from every
visible corner, with RANSAC over the per-marker IPPE solutions, Levenberg-Marquardt refinement in
distorted pixels, and a covariance. Frames and units: see :mod:`robosight.markers.body`."""

from __future__ import annotations

import numbers
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from robosight.camera import CameraModel
from robosight.checks import require_int
from robosight.errors import InputError
from robosight.geometry import Transform
from robosight.markers.body import MarkerBody
from robosight.markers.charuco import CharucoBoard, CharucoDetection, detect_charuco
from robosight.markers.detect import MarkerDetections
from robosight.markers.pose import (
    AMBIGUITY_MARGIN_PX,
    AMBIGUITY_RATIO,
    solve_marker_pose,
)

#: Lower bound (pixels) on the corner noise used for :attr:`BodyPose.covariance`: on perfect data the
#: residuals vanish, and a zero covariance would claim a certainty no real detector has.
COVARIANCE_SIGMA_FLOOR_PX = 0.1

# ===================================================================================================
# Pose
# ===================================================================================================
@dataclass(frozen=True, eq=False)
class BodyPose:
    """The pose of a marker body (or board) in the camera frame and the quality of the fit.

    * ``T_cam_body``: body frame -> camera frame (``to_frame="cam"``, ``from_frame=body_name``).
    * ``marker_ids_used``: ids of the body's markers that were detected and considered, in detection order
      (an id detected twice appears twice); ``detection_indices`` are their rows in the input detections,
      ``inlier_mask`` which of them the final fit used. :attr:`inlier_ids` / :attr:`outlier_ids` split them.
    * ``reprojection_error_px``: RMS reprojection error over the inlier corners (ChArUco: chessboard
      corners), pixels, per coordinate as :class:`~robosight.markers.MarkerPose` and OpenCV's
      ``solvePnPGeneric`` report it (the RMS point distance is ``sqrt(2)`` times larger).
    * ``covariance`` (6, 6): of the small correction ``(w, dt)`` that takes this pose to the true one,
      ``R_true = exp([w]x) @ R``, ``t_true = t + dt`` — ``w`` a rotation vector in the camera frame
      (radians), ``dt`` the translation error in the camera frame (metres). Gauss-Newton approximation
      ``sigma^2 (J^T J)^-1`` with ``sigma^2`` the residual variance (dof-corrected) floored at
      :data:`COVARIANCE_SIGMA_FLOOR_PX` squared. It models noise only, not a wrong (flipped) solution.
    * ``ambiguous``: True only when the inliers are one planar marker whose two IPPE solutions are about
      equally good (see :class:`~robosight.markers.MarkerPose`; ChArUco: exactly 4 corners); the other is
      then ``alternative``.
    * ``n_points``: image points in the final fit; ``sigma_px`` the noise estimate used for ``covariance``.
    """

    body_name: str
    T_cam_body: Transform
    marker_ids_used: tuple[int, ...]
    detection_indices: tuple[int, ...]
    inlier_mask: tuple[bool, ...]
    reprojection_error_px: float
    covariance: NDArray[np.float64]
    ambiguous: bool
    n_points: int
    sigma_px: float
    alternative: Transform | None = None

    @property
    def inlier_ids(self) -> tuple[int, ...]:
        return tuple(i for i, ok in zip(self.marker_ids_used, self.inlier_mask) if ok)

    @property
    def outlier_ids(self) -> tuple[int, ...]:
        return tuple(i for i, ok in zip(self.marker_ids_used, self.inlier_mask) if not ok)

    @property
    def rotation_sigma_rad(self) -> NDArray[np.float64]:
        """Standard deviations of ``w`` (camera-frame rotation vector), radians, (3,)."""
        return np.sqrt(np.diag(self.covariance)[:3])

    @property
    def translation_sigma_m(self) -> NDArray[np.float64]:
        """Standard deviations of the translation (camera frame), metres, (3,)."""
        return np.sqrt(np.diag(self.covariance)[3:])

    @property
    def distance_m(self) -> float:
        return float(np.linalg.norm(self.T_cam_body.translation))


def solve_body_pose(
    detections: MarkerDetections,
    body: MarkerBody,
    camera: CameraModel,
    ransac_threshold_px: float = 2.0,
) -> BodyPose | None:
    """Pose ``T_cam_body`` of ``body`` from all its detected markers jointly; None if none is usable.

    Detections whose id is not on the body are ignored. Every detected body marker proposes two poses
    (its two IPPE solutions, mapped through ``T_body_marker^-1``); each proposal is scored on *all*
    detected body markers by the number of corners it reprojects within ``ransac_threshold_px`` pixels
    (markers it turns away from the camera score nothing; ties go to the lower truncated squared error).
    The hypotheses are few (two per marker), so all are tried: a deterministic RANSAC. The best is refined
    by Levenberg-Marquardt on the corners of its inlier markers (a marker is an inlier when all four of
    its corners reproject within the threshold), in distorted pixels through the camera's own model
    (pinhole or fisheye), and the inlier set is re-evaluated with the refined pose until it settles.
    With a single body marker this reduces to its IPPE pose, refined; its ``ambiguous`` flag passes through.

    Returns None when no body marker is detected, or when no proposal has an inlier marker. Raises
    :class:`InputError` on a non-positive threshold.
    """
    if not (isinstance(ransac_threshold_px, numbers.Real) and ransac_threshold_px > 0):
        raise InputError(f"ransac_threshold_px must be a positive number of pixels, got {ransac_threshold_px!r}")
    thr = float(ransac_threshold_px)
    det_idx = np.flatnonzero(body.contains(detections.ids))
    if len(det_idx) == 0:
        return None
    ids = detections.ids[det_idx].astype(np.int64)
    obs = detections.corners[det_idx]  # (M, 4, 2)
    pts = body.object_points(ids)  # (M, 4, 3)
    normals = body.normals(ids)
    centres = body.centres(ids)

    # ---- hypotheses: both IPPE solutions of every marker -----------------------------------------
    hyps: list[tuple[Transform, int]] = []  # (T_cam_body, index of the marker that proposed it)
    marker_poses = {}
    for k, (mid, quad) in enumerate(zip(ids, obs)):
        T_body_marker, length = body.markers[int(mid)]
        try:
            mp = solve_marker_pose(quad, length, camera, int(mid))
        except InputError:
            continue
        marker_poses[k] = mp
        T_marker_body = T_body_marker.inverse()
        for T in (mp.T_cam_marker, mp.alternative):
            if T is not None:
                hyps.append((T @ T_marker_body, k))
    if not hyps:
        return None
    R = np.stack([T.rotation for T, _ in hyps])
    t = np.stack([T.translation for T, _ in hyps])
    err, facing = _corner_errors(R, t, pts, normals, centres, obs, camera)  # (H, M, 4), (H, M)
    ok = (err < thr) & facing[:, :, None]
    n_in = ok.sum(axis=(1, 2))
    truncated = np.minimum(np.where(facing[:, :, None], err, np.inf), thr) ** 2
    score = n_in - truncated.sum(axis=(1, 2)) / (thr * thr * (err[0].size + 1))  # count, then MSAC
    best = int(np.argmax(score))
    inliers = ok[best].all(axis=1)
    if not inliers.any():
        return None

    # ---- local optimisation: refine on the inliers, re-classify, until the set settles ------------
    Rb, tb = R[best], t[best]
    for _ in range(5):
        fitted = inliers
        Rb, tb, res, J = _refine(pts[fitted].reshape(-1, 3), obs[fitted].reshape(-1, 2), camera, Rb, tb)
        e, f = _corner_errors(Rb[None], tb[None], pts, normals, centres, obs, camera)
        new = ((e[0] < thr) & f[0][:, None]).all(axis=1)
        if np.array_equal(new, inliers) or not new.any():
            break
        inliers = new
    if not np.array_equal(fitted, inliers):  # the set still moved on the last round: fit the final one
        Rb, tb, res, J = _refine(pts[inliers].reshape(-1, 3), obs[inliers].reshape(-1, 2), camera, Rb, tb)

    ambiguous = False
    alternative = None
    inlier_k = np.flatnonzero(inliers)
    if len(inlier_k) == 1 and inlier_k[0] in marker_poses:
        mp = marker_poses[int(inlier_k[0])]
        ambiguous = mp.ambiguous
        if mp.ambiguous and mp.alternative is not None:
            T_body_marker = body.markers[int(ids[inlier_k[0]])][0]
            alternative = mp.alternative @ T_body_marker.inverse()  # T_cam_body
    return _make_pose(
        body.name, Rb, tb, res, J, ambiguous, alternative,
        marker_ids=tuple(int(i) for i in ids),
        detection_indices=tuple(int(i) for i in det_idx),
        inlier_mask=tuple(bool(b) for b in inliers),
    )


def solve_charuco_pose(
    image: NDArray[np.uint8],
    board: CharucoBoard | cv2.aruco.CharucoBoard,
    camera: CameraModel,
    name: str = "charuco",
    min_corners: int = 4,
) -> BodyPose | None:
    """Pose ``T_cam_body`` of a ChArUco ``board`` in a BGR or grey ``image``; None if not enough is seen.

    :func:`~robosight.markers.detect_charuco` finds the markers and interpolates the chessboard corners
    (given the camera's K and distortion for a pinhole camera; by local homographies for fisheye); the
    pose is :func:`solve_charuco_detection_pose` of that detection. ``board`` is a
    :class:`~robosight.markers.CharucoBoard` or a ``cv2.aruco.CharucoBoard``. For boards printed before
    OpenCV 4.6 with an even row count use ``legacy_pattern=True`` (otherwise no corners are found).
    """
    min_corners = require_int("min_corners", min_corners, 4)
    return solve_charuco_detection_pose(detect_charuco(image, board, camera), camera, name, min_corners)


def solve_charuco_detection_pose(
    detection: CharucoDetection,
    camera: CameraModel,
    name: str = "charuco",
    min_corners: int = 4,
) -> BodyPose | None:
    """Pose ``T_cam_body`` of the board of a :class:`~robosight.markers.CharucoDetection`; None with
    fewer than ``min_corners`` (>= 4) corners, or collinear ones.

    The pose is IPPE on the corners (:func:`cv2.solvePnPGeneric`, both solutions kept), then refined as
    in :func:`solve_body_pose`. Body frame: OpenCV's board frame (``board.getChessboardCorners()``: origin
    at the chessboard's top-left corner, x right, y down, z into the board). ``marker_ids_used`` lists the
    board markers seen; ``n_points`` the chessboard corners used. ``ambiguous`` is True only for exactly 4
    corners whose two IPPE solutions fit about equally (the single-marker case).
    """
    min_corners = require_int("min_corners", min_corners, 4)
    if not detection.usable(min_corners):
        return None
    obj, img = detection.object_points, detection.corners
    poses = _planar_pnp(obj, img, camera)
    if not poses:
        return None
    (r0, t0, e0), alt = poses[0], (poses[1] if len(poses) > 1 else None)
    R, t, res, J = _refine(obj, img, camera, r0, t0)
    # As solve_body_pose: only the minimal planar case (4 corners, like one marker) is called ambiguous.
    # With more corners the two IPPE solutions of a near-frontal board both fit, but lie within a degree
    # or two of each other, inside the covariance: that is noise, not a flip.
    ambiguous = bool(
        len(obj) == 4 and alt is not None and alt[2] < max(AMBIGUITY_RATIO * e0, e0 + AMBIGUITY_MARGIN_PX)
    )
    alternative = Transform.from_rt(alt[0], alt[1], "cam", name) if ambiguous and alt is not None else None
    seen = [int(i) for i in detection.marker_ids]
    return _make_pose(
        name, R, t, res, J, ambiguous, alternative,
        marker_ids=tuple(seen), detection_indices=tuple(range(len(seen))), inlier_mask=(True,) * len(seen),
    )


# ----- internals ------------------------------------------------------------------------------------
def _make_pose(name, R, t, res, J, ambiguous, alternative, *, marker_ids, detection_indices, inlier_mask):
    n_res = res.size
    rms = float(np.sqrt(np.mean(res * res)))
    dof = max(n_res - 6, 1)
    sigma = max(float(np.sqrt(res @ res / dof)), COVARIANCE_SIGMA_FLOOR_PX)
    try:
        cov = sigma * sigma * np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        cov = np.full((6, 6), np.inf)
    cov = 0.5 * (cov + cov.T)
    cov.setflags(write=False)
    return BodyPose(
        body_name=name,
        T_cam_body=Transform.from_rt(R, t, "cam", name),
        marker_ids_used=marker_ids,
        detection_indices=detection_indices,
        inlier_mask=inlier_mask,
        # Per coordinate, like MarkerPose (OpenCV's solvePnPGeneric); the RMS distance is sqrt(2) x this.
        reprojection_error_px=rms,
        covariance=cov,
        ambiguous=bool(ambiguous),
        n_points=n_res // 2,
        sigma_px=sigma,
        alternative=alternative,
    )


def _corner_errors(R, t, pts, normals, centres, obs, camera):
    """Reprojection distance (H, M, 4) of every marker corner under each of H poses, and whether each
    marker faces the camera (H, M). Corners behind the camera get ``inf``."""
    h, m = len(R), len(pts)
    pc = np.einsum("hij,nj->hni", R, pts.reshape(-1, 3)) + t[:, None, :]  # (H, 4M, 3)
    err = np.full((h, 4 * m), np.inf)
    front = pc[..., 2] > 1e-6
    if front.any():
        uv = camera.project(pc[front])
        err[front] = np.linalg.norm(uv - np.broadcast_to(obs.reshape(1, -1, 2), (h, 4 * m, 2))[front], axis=1)
    n_cam = np.einsum("hij,mj->hmi", R, normals)
    c_cam = np.einsum("hij,mj->hmi", R, centres) + t[:, None, :]
    facing = np.einsum("hmi,hmi->hm", n_cam, c_cam) < 0
    return err.reshape(h, m, 4), facing


def _residuals(obj, img, camera, R, t):
    pc = obj @ R.T + t
    if np.any(pc[:, 2] <= 1e-9):
        return None, pc
    return (camera.project(pc) - img).reshape(-1), pc


def _jacobian(camera, pc, rot_pts):
    """d residual / d (w, dt) for the left perturbation ``R <- exp([w]x) R``, ``t <- t + dt``; (2K, 6).

    The projection's derivative is taken by central differences through ``camera.project``, so it holds
    for every camera model the library has, distortion included.
    """
    k = len(pc)
    dproj = np.empty((k, 2, 3))
    step = 1e-6 * np.maximum(pc[:, 2], 1e-3)
    for axis in range(3):
        d = np.zeros_like(pc)
        d[:, axis] = step
        dproj[:, :, axis] = (camera.project(pc + d) - camera.project(pc - d)) / (2 * step[:, None])
    x, y, z = rot_pts.T
    zero = np.zeros(k)
    # d(exp([w]x) p)/dw at w = 0 is -[p]x.
    neg_skew = -np.stack([np.stack([zero, -z, y], 1), np.stack([z, zero, -x], 1), np.stack([-y, x, zero], 1)], 1)
    j = np.concatenate([dproj @ neg_skew, dproj], axis=2)  # (K, 2, 6)
    return j.reshape(2 * k, 6)


def _refine(obj, img, camera, R, t, max_iter: int = 50):
    """Levenberg-Marquardt on the reprojection error in distorted pixels; returns R, t, residuals, J."""
    R = np.asarray(R, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    r, pc = _residuals(obj, img, camera, R, t)
    if r is None:
        raise InputError("initial pose puts points behind the camera")
    cost = float(r @ r)
    J = _jacobian(camera, pc, obj @ R.T)
    lam = 1e-3
    for _ in range(max_iter):
        H = J.T @ J
        g = J.T @ r
        try:
            dx = -np.linalg.solve(H + lam * np.diag(np.diag(H) + 1e-12), g)
        except np.linalg.LinAlgError:
            break
        Rn = Rotation.from_rotvec(dx[:3]).as_matrix() @ R
        tn = t + dx[3:]
        rn, pcn = _residuals(obj, img, camera, Rn, tn)
        cost_n = float(rn @ rn) if rn is not None else np.inf
        if cost_n <= cost:
            small = np.abs(dx[:3]).max() < 1e-12 and np.abs(dx[3:]).max() < 1e-12 * (1 + np.abs(t).max())
            R, t, r, cost = Rn, tn, rn, cost_n
            J = _jacobian(camera, pcn, obj @ R.T)
            lam = max(lam / 10, 1e-12)
            if small:
                break
        else:
            lam *= 10
            if lam > 1e10:
                break
    # Re-orthonormalise against drift before it becomes a Transform.
    u, _, vt = np.linalg.svd(R)
    return u @ vt, t, r, J


def _planar_pnp(obj, img, camera):
    """Both IPPE solutions for coplanar ``obj`` (K, 3): [(R, t, rms_px), ...], best first."""
    pix, dist = camera.pnp_inputs(img)
    out = []
    for flag in (cv2.SOLVEPNP_IPPE, cv2.SOLVEPNP_SQPNP):
        n, rvecs, tvecs, errs = cv2.solvePnPGeneric(obj, pix.reshape(-1, 1, 2), camera.K, dist, flags=flag)
        errs = np.asarray(errs, dtype=np.float64).reshape(-1)
        for k in range(n):
            if np.all(np.isfinite(rvecs[k])) and np.all(np.isfinite(tvecs[k])) and np.isfinite(errs[k]):
                r = cv2.Rodrigues(rvecs[k])[0]
                out.append((r, np.asarray(tvecs[k], dtype=np.float64).reshape(3), float(errs[k])))
        if out:
            break
    out.sort(key=lambda s: s[2])
    return out

