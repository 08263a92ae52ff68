"""Marker-mount calibration: each marker's ``T_link_marker`` (or body's ``T_link_body``) and the joints' zero
offsets, from frames at known joint readings, by least squares on every observed corner.

What can be told apart (gauge freedoms) and what this module therefore holds fixed:

* The camera pose is always estimated (one ``T_cam_base`` for a fixed camera, or one per frame), so the
  base frame is only pinned by mounts on the base held fixed: ``fixed_markers`` defaults to the base's
  markers. Without a fixed base mount, joint 1's zero offset is a rotation of the whole arm about the
  base z axis, indistinguishable from the camera pose: it is held.
* A zero offset of joint ``j`` turns links ``j..n`` about joint ``j``'s axis; the mounts on link ``j``
  alone can absorb that exactly, so it is identifiable only through a marker on a later link or a held
  mount on link ``j`` or later. In particular the last joint's offset is held unless a marker on the last
  link is in ``fixed_markers`` (that marker then defines the last link's zero).

Frames and units as in :mod:`robosight.robot.arm`; pixels are distorted pixels of ``camera``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares
from scipy.sparse import lil_matrix
from scipy.spatial.transform import Rotation

from robosight.camera import CameraModel
from robosight.errors import InputError
from robosight.geometry import Transform
from robosight.markers.pose import marker_object_points
from robosight.robot.arm import ArmDescription, BodyMount, MarkerMount, Mount
from robosight.robot.dh import BASE_LINK
from robosight.robot.estimate import project_with_jacobian

Frame = tuple[ArrayLike, Mapping[int, ArrayLike]]


@dataclass(frozen=True, eq=False)
class CalibrationResult:
    """The calibrated arm and how well it fits.

    * ``arm``: the input arm with calibrated mounts and ``joint_zero_offsets`` (write it with
      :func:`~robosight.robot.arm.save_arm`).
    * ``T_cam_base``: one pose (fixed camera) or one per frame.
    * ``rms_px`` / ``rms_px_before``: RMS reprojection error per corner coordinate after / before
      (nominal mounts, camera pose fitted alone); ``per_frame_rms_px`` (F,), ``per_marker_rms_px``.
    * ``offsets_calibrated`` (n,): which zero offsets were estimated (others held, see the module
      docstring); ``mounts_calibrated``: per mount of ``arm.mounts``, whether it was estimated.
    * ``mount_change_mm_deg``: per marker id, how far its calibrated pose moved (mm, degrees).
    * ``n_observations``: per marker id, in how many frames it was seen. A mount is only as good as its
      views: one seen in a handful of frames, or only obliquely, is poorly determined.
    """

    arm: ArmDescription
    T_cam_base: tuple[Transform, ...]
    fixed_camera: bool
    rms_px: float
    rms_px_before: float
    per_frame_rms_px: NDArray[np.float64]
    per_marker_rms_px: dict[int, float]
    offsets_calibrated: NDArray[np.bool_]
    mounts_calibrated: tuple[bool, ...]
    mount_change_mm_deg: dict[int, tuple[float, float]]
    n_observations: dict[int, int]
    n_frames: int
    nfev: int
    success: bool

    def report(self) -> str:
        """A short human-readable summary (mm, degrees, pixels)."""
        lines = [
            f"arm '{self.arm.name}': {self.n_frames} frames, RMS {self.rms_px_before:.3f} px -> {self.rms_px:.3f} px"
            f" ({'fixed' if self.fixed_camera else 'moving'} camera, {self.nfev} evaluations)",
        ]
        for j, (ok, off) in enumerate(zip(self.offsets_calibrated, self.arm.joint_zero_offsets)):
            unit = "mm" if self.arm.chain.links[j].joint_type == "prismatic" else "deg"
            val = off * 1000 if unit == "mm" else math.degrees(off)
            lines.append(f"  joint {j + 1} ({self.arm.chain.links[j].name}) zero offset "
                         f"{val:+.3f} {unit}{'' if ok else ' (held)'}")
        for mid, (mm, deg) in sorted(self.mount_change_mm_deg.items()):
            rms = self.per_marker_rms_px.get(mid, float('nan'))
            lines.append(f"  marker {mid} on {self.arm.link_of(mid)}: moved {mm:.2f} mm, {deg:.2f} deg; "
                         f"RMS {rms:.3f} px over {self.n_observations.get(mid, 0)} frames")
        return "\n".join(lines)


def _mount_corners(m: Mount, T_link: NDArray[np.float64]) -> tuple[list[int], NDArray[np.float64]]:
    """Marker ids and their corners (K, 4, 3) in the link frame for mount ``m`` placed at ``T_link``."""
    if isinstance(m, MarkerMount):
        c = marker_object_points(m.marker_length_m) @ T_link[:3, :3].T + T_link[:3, 3]
        return [m.marker_id], c[None]
    ids = [int(i) for i in m.body.ids]
    c = m.body.object_points() @ T_link[:3, :3].T + T_link[:3, 3]
    return ids, c


def _mount_T(m: Mount) -> NDArray[np.float64]:
    return (m.T_link_marker if isinstance(m, MarkerMount) else m.T_link_body).matrix


def _perturbed(T0: NDArray[np.float64], p: NDArray[np.float64]) -> NDArray[np.float64]:
    d = np.eye(4)
    d[:3, :3] = Rotation.from_rotvec(p[:3]).as_matrix()
    d[:3, 3] = p[3:]
    return T0 @ d


def calibrate_mounts(  # noqa: C901
    arm: ArmDescription,
    frames: Sequence[Frame],
    camera: CameraModel,
    fixed_camera: bool = True,
    T_cam_base0: Transform | Sequence[Transform] | None = None,
    calibrate_offsets: bool = True,
    fixed_markers: Iterable[int] | None = None,
    loss: str = "soft_l1",
    f_scale_px: float = 1.5,
    max_nfev: int = 100,
) -> CalibrationResult:
    """Estimate marker mounts and joint zero offsets from ``frames`` ``[(q_known (n,), {id: corners (4, 2)})]``.

    ``fixed_camera``: one camera pose for all frames (else one per frame). ``T_cam_base0``: start pose(s);
    by default from PnP on the nominal arm. ``fixed_markers``: ids whose mounts are held (default: the
    base's markers; a body is held if any of its markers is listed). Mounts never observed are held.
    Raises :class:`InputError` on no frames, a ``q_known`` of the wrong length, malformed corners, or a
    frame with fewer than 2 arm markers when the camera moves (its pose would be guesswork).
    """
    if not isinstance(arm, ArmDescription):
        raise InputError("calibrate_mounts needs an ArmDescription")
    n = arm.n_joints
    names = arm.link_names
    if len(frames) == 0:
        raise InputError("calibrate_mounts needs at least one frame (q_known, observations)")
    # --- flatten the observations -----------------------------------------------------------------
    id_to_mount: dict[int, tuple[int, int]] = {}  # id -> (mount index, row within the mount)
    for mi, m in enumerate(arm.mounts):
        ids, _ = _mount_corners(m, _mount_T(m))
        for r, mid in enumerate(ids):
            id_to_mount[mid] = (mi, r)
    qs = np.zeros((len(frames), n))
    obs_frame, obs_id, obs_uv = [], [], []
    for f, item in enumerate(frames):
        try:
            q, observations = item
        except (TypeError, ValueError):
            raise InputError(f"frames[{f}] must be (q_known, observations)") from None
        qv = np.asarray(q, dtype=np.float64).reshape(-1)
        if qv.shape != (n,) or not np.all(np.isfinite(qv)):
            raise InputError(f"frames[{f}]: q_known must be {n} finite joint values, got shape {qv.shape}")
        qs[f] = qv
        used = 0
        for mid, c in observations.items():
            if int(mid) not in id_to_mount:
                continue
            cc = np.asarray(c, dtype=np.float64).reshape(-1, 2)
            if cc.shape != (4, 2) or not np.all(np.isfinite(cc)):
                raise InputError(f"frames[{f}] marker {mid}: corners must be 4 finite (u, v) points")
            obs_frame.append(f)
            obs_id.append(int(mid))
            obs_uv.append(cc)
            used += 1
        if not fixed_camera and used < 2:
            raise InputError(f"frames[{f}]: a moving camera needs at least 2 arm markers per frame, got {used}")
    if not obs_id:
        raise InputError("no marker of the arm is observed in any frame")
    F = len(frames)
    of = np.array(obs_frame, dtype=np.intp)
    uv = np.array(obs_uv)  # (K, 4, 2)
    K = len(obs_id)
    o_mount = np.array([id_to_mount[i][0] for i in obs_id], dtype=np.intp)
    o_row = np.array([id_to_mount[i][1] for i in obs_id], dtype=np.intp)
    mount_link = np.array([names.index(m.link) for m in arm.mounts], dtype=np.intp)
    o_link = mount_link[o_mount]

    # --- what is free -----------------------------------------------------------------------------
    held_ids = set(arm.markers_on(BASE_LINK)) if fixed_markers is None else {int(i) for i in fixed_markers}
    seen_mounts = set(o_mount.tolist())
    mount_fixed = []
    for mi, m in enumerate(arm.mounts):
        ids, _ = _mount_corners(m, _mount_T(m))
        mount_fixed.append(any(i in held_ids for i in ids) or mi not in seen_mounts)
    free_mounts = [mi for mi in range(len(arm.mounts)) if not mount_fixed[mi]]
    seen_links = set(o_link.tolist())
    fixed_links = {int(mount_link[mi]) for mi in range(len(arm.mounts)) if mount_fixed[mi] and mi in seen_mounts}
    offsets_free = np.zeros(n, dtype=bool)
    if calibrate_offsets:
        for j in range(1, n + 1):
            pinned_base = j > 1 or BASE_LINK in [names[x] for x in fixed_links]
            downstream = any(x > j for x in seen_links) or any(x >= j for x in fixed_links)
            offsets_free[j - 1] = pinned_base and downstream
    off_idx = np.flatnonzero(offsets_free)
    n_cam = 1 if fixed_camera else F
    nm, no = len(free_mounts), len(off_idx)
    n_params = 6 * nm + no + 6 * n_cam
    mount_slot = {mi: s for s, mi in enumerate(free_mounts)}
    T0s = [_mount_T(m) for m in arm.mounts]

    def corners_of(p: NDArray[np.float64]) -> NDArray[np.float64]:
        """Corners (K, 4, 3) of every observation in its link frame."""
        table = []
        for mi, m in enumerate(arm.mounts):
            T = _perturbed(T0s[mi], p[6 * mount_slot[mi]:6 * mount_slot[mi] + 6]) if mi in mount_slot else T0s[mi]
            table.append(_mount_corners(m, T)[1])
        return np.stack([table[mi][r] for mi, r in zip(o_mount, o_row)])

    def offsets_of(p: NDArray[np.float64]) -> NDArray[np.float64]:
        off = arm.joint_zero_offsets.copy()
        off[off_idx] += p[6 * nm:6 * nm + no]
        return off

    def points_base(p: NDArray[np.float64]) -> NDArray[np.float64]:
        T = arm.chain.fk(qs + offsets_of(p))  # (F, n+1, 4, 4)
        Tl = T[of, o_link]  # (K, 4, 4)
        c = corners_of(p)
        return np.einsum("kij,kmj->kmi", Tl[:, :3, :3], c) + Tl[:, None, :3, 3]

    def residuals(p: NDArray[np.float64]) -> NDArray[np.float64]:
        P = points_base(p)
        cam = p[6 * nm + no:].reshape(n_cam, 6)
        out = np.empty((K, 4, 2))
        if fixed_camera:
            out[:] = project_with_jacobian(camera, P.reshape(-1, 3), cam[0, :3], cam[0, 3:])[0].reshape(K, 4, 2)
        else:
            for f in range(F):
                sel = of == f
                if sel.any():
                    out[sel] = project_with_jacobian(camera, P[sel].reshape(-1, 3), cam[f, :3], cam[f, 3:])[0].reshape(-1, 4, 2)
        return (out - uv).reshape(-1)

    # --- start: camera pose(s) by PnP on the nominal arm ---------------------------------------------
    p0 = np.zeros(n_params)
    P_nom = points_base(p0)
    cams = np.zeros((n_cam, 6))
    if T_cam_base0 is not None:
        starts = [T_cam_base0] if isinstance(T_cam_base0, Transform) else list(T_cam_base0)
        if len(starts) != n_cam:
            raise InputError(f"T_cam_base0 must hold {n_cam} pose(s), got {len(starts)}")
        for c, T in enumerate(starts):
            rv, tv = T.as_rvec_tvec()
            cams[c] = np.concatenate([rv, tv])
    else:
        for c in range(n_cam):
            sel = np.ones(K, dtype=bool) if fixed_camera else of == c
            cams[c] = _pnp(camera, P_nom[sel].reshape(-1, 3), uv[sel].reshape(-1, 2))
    p0[6 * nm + no:] = cams.reshape(-1)
    # Before: only the camera pose(s) fitted on the nominal arm.
    rms_before = _camera_only_rms(camera, P_nom, uv, of, cams, fixed_camera)

    # --- sparsity: an observation depends on its mount, the offsets of joints before its link, its camera
    S = lil_matrix((8 * K, n_params), dtype=np.int8)
    for k in range(K):
        rows = slice(8 * k, 8 * k + 8)
        mi = int(o_mount[k])
        if mi in mount_slot:
            s = mount_slot[mi]
            S[rows, 6 * s:6 * s + 6] = 1
        for slot, joint in enumerate(off_idx):
            if o_link[k] >= joint + 1:
                S[rows, 6 * nm + slot] = 1
        ci = 0 if fixed_camera else int(of[k])
        S[rows, 6 * nm + no + 6 * ci:6 * nm + no + 6 * ci + 6] = 1
    res = least_squares(residuals, p0, jac_sparsity=S.tocsr(), method="trf", loss=loss, f_scale=f_scale_px,
                        max_nfev=max_nfev, x_scale="jac", tr_solver="lsmr", ftol=1e-12, xtol=1e-12, gtol=1e-12)
    p = res.x
    rr = residuals(p).reshape(K, 8)

    # --- the calibrated arm -----------------------------------------------------------------------
    new_mounts: list[Mount] = []
    change: dict[int, tuple[float, float]] = {}
    for mi, m in enumerate(arm.mounts):
        if mi not in mount_slot:
            new_mounts.append(m)
            continue
        Tm = _perturbed(T0s[mi], p[6 * mount_slot[mi]:6 * mount_slot[mi] + 6])
        if isinstance(m, MarkerMount):
            Tn = Transform(Tm, m.link, f"marker_{m.marker_id}")
            new_mounts.append(MarkerMount(m.link, m.marker_id, m.marker_length_m, Tn))
        else:
            assert isinstance(m, BodyMount)
            new_mounts.append(BodyMount(m.link, m.body, Transform(Tm, m.link, m.body.name)))
    new_arm = arm.replace(mounts=tuple(new_mounts), joint_zero_offsets=offsets_of(p))
    for mid in new_arm.marker_ids:
        a, b = arm.T_link_marker(int(mid)), new_arm.T_link_marker(int(mid))
        dt, ang = a.distance_to(b)
        if dt > 0 or ang > 0:
            change[int(mid)] = (dt * 1000.0, math.degrees(ang))
    cams = p[6 * nm + no:].reshape(n_cam, 6)
    T_cams = tuple(Transform.from_rvec_tvec(cv[:3], cv[3:], "cam", BASE_LINK) for cv in cams)
    per_frame = np.array([np.sqrt(np.mean(rr[of == f] ** 2)) if np.any(of == f) else np.nan for f in range(F)])
    per_marker = {mid: float(np.sqrt(np.mean(rr[np.array(obs_id) == mid] ** 2))) for mid in sorted(set(obs_id))}
    return CalibrationResult(
        arm=new_arm, T_cam_base=T_cams, fixed_camera=fixed_camera, rms_px=float(np.sqrt(np.mean(rr ** 2))),
        rms_px_before=rms_before, per_frame_rms_px=per_frame, per_marker_rms_px=per_marker,
        offsets_calibrated=offsets_free, mounts_calibrated=tuple(not x for x in mount_fixed),
        mount_change_mm_deg=change, n_observations={mid: obs_id.count(mid) for mid in sorted(set(obs_id))}, n_frames=F, nfev=int(res.nfev), success=bool(res.status > 0),
    )


def _pnp(camera: CameraModel, P: NDArray[np.float64], uv: NDArray[np.float64]) -> NDArray[np.float64]:
    img, dist = camera.pnp_inputs(uv)
    ok, rv, tv = cv2.solvePnP(P, img, camera.K, dist, flags=cv2.SOLVEPNP_SQPNP)
    if not ok:
        raise InputError("could not find a start camera pose (PnP failed)")
    rv, tv = cv2.solvePnPRefineLM(P, img, camera.K, dist, rv, tv)
    return np.concatenate([rv.reshape(-1), tv.reshape(-1)])


def _camera_only_rms(camera: CameraModel, P: NDArray[np.float64], uv: NDArray[np.float64], of: NDArray[np.intp],
                     cams: NDArray[np.float64], fixed_camera: bool) -> float:
    err = []
    for c in range(len(cams)):
        sel = np.ones(len(P), dtype=bool) if fixed_camera else of == c
        if sel.any():
            proj = project_with_jacobian(camera, P[sel].reshape(-1, 3), cams[c, :3], cams[c, 3:])[0]
            err.append((proj - uv[sel].reshape(-1, 2)).reshape(-1))
    e = np.concatenate(err)
    return float(np.sqrt(np.mean(e ** 2)))
