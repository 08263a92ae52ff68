"""Joint angles of a marker-tracked arm, two ways.

(a) :func:`joints_from_link_poses` — *relative*: each link's pose from its own markers
    (:func:`link_poses_from_markers`), then joint ``i`` from the relative pose of links ``i-1`` and ``i``
    projected on the joint's axis. Closed form, needs no camera pose, but every joint needs both of its
    neighbouring links seen (joint 1 needs the base: a base marker or a known ``T_cam_base``).
(b) :class:`ArmFitter` — *joint fit*: all visible marker corners at once against ``FK(q)`` and the
    camera pose ``T_cam_base``, by robust non-linear least squares in distorted pixels, warm-started
    from the previous frame. Gives covariances and says which joints the visible markers constrain.

Frames: ``T_cam_link`` is link frame -> camera frame; link frames are the DH frames of
:mod:`robosight.robot.dh`; ``q`` are joint readings (see :mod:`robosight.robot.arm` for the zero offsets).
Pixels are distorted pixels of the given :class:`~robosight.camera.CameraModel`.

Bad observations never fail a frame: :func:`screen_observations` (:mod:`robosight.robot.observations`) sets
aside markers whose corners are not finite, lie far outside the image or span no area (collinear or
coincident corners), and names them; the fit uses the rest. A joint the remaining markers do not constrain is
*held* at its previous value and flagged (``ArmFit.observable`` / ``ArmFit.held``).

Method (a) lives in :mod:`robosight.robot.relative`, the marker screening in
:mod:`robosight.robot.observations` and the camera projection in :mod:`robosight.robot.projection`; their
public names are importable from here too.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares

from robosight.camera import CameraModel
from robosight.errors import InputError
from robosight.geometry import Transform
from robosight.robot.arm import ArmDescription
from robosight.robot.dh import BASE_LINK
from robosight.robot.observations import (
    MAX_OUTSIDE_IMAGE,
    MIN_QUAD_AREA_PX2,
    marker_poses_from_observations,
    observations_from_detections,
    quad_problem,
    screen_observations,
)
from robosight.robot.projection import project_arm_markers, project_with_jacobian
from robosight.robot.relative import (
    JointEstimate,
    joint_from_relative_pose,
    joints_from_link_poses,
    link_poses_from_markers,
)

#: Lower bound (pixels) on the corner noise behind :attr:`ArmFit.q_cov` (as the body pose does): perfect
#: synthetic data would otherwise claim zero uncertainty.
COVARIANCE_SIGMA_FLOOR_PX = 0.1

#: A joint whose pixel Jacobian column is below this (pixels per radian or per metre) is unobservable.
MIN_JACOBIAN_PX = 1e-3

#: A corner residual above this many ``f_scale_px`` switches the fit to the robust loss.
OUTLIER_FACTOR = 4.0
# A joint whose 1-sigma uncertainty at the solution exceeds this is unobservable in practice (two joint
# axes lined up at a singularity, a joint only the camera pose could explain): the most uncertain one is
# held (at its previous value, see ArmFit.q) and flagged, and the rest solved again.
MAX_JOINT_STD_RAD = 0.1

class ArmNotVisibleError(InputError):
    """No usable marker of the arm is among the observations (or none gives a start pose): there is
    nothing to fit. A tracker holds every joint for that frame (see :class:`ArmFit`)."""


# ===================================================================================================
# (b) the joint fit
# ===================================================================================================
@dataclass(frozen=True, eq=False)
class ArmFit:
    """The result of one :meth:`ArmFitter.fit`.

    * ``q`` (n,): joint readings (radians / metres); a joint not :attr:`observable` is *held*: it keeps
      the previous solution's value (or ``q0``'s), and with neither its start value (method (a) or 0).
    * ``q_cov`` (n, n): Gauss-Newton covariance ``sigma^2 (J^T J)^-1`` of the observable joints (with the
      camera pose as nuisance), ``sigma`` the residual RMS floored at :data:`COVARIANCE_SIGMA_FLOOR_PX`;
      rows and columns of unobservable joints are NaN. ``q_std`` (n,) its diagonal's square root.
    * ``observable`` (n,): joints the visible markers constrain: a visible marker lies on a link the joint
      moves, and (unless the camera pose is fixed) another on a link before it, and the joint's pixel
      Jacobian is not ~0.
    * ``T_cam_base`` / ``T_cam_end``: base and end-effector poses in the camera frame; ``T_base_link``
      (n + 1, 4, 4) every link frame in the base frame.
    * ``rms_px``: RMS reprojection error per corner coordinate over the markers used (as
      :class:`~robosight.markers.MarkerPose`); ``per_marker_rms_px`` the same per marker id.
    * ``n_markers``, ``marker_ids``: the arm markers used; ``rejected_ids``: arm markers observed but set
      aside (:func:`screen_observations`: non-finite, far outside the image or degenerate corners);
      ``nfev``: residual evaluations; ``warm_started``: began from the previous frame (else from method
      (a) and PnP).
    """

    q: NDArray[np.float64]
    q_cov: NDArray[np.float64]
    q_std: NDArray[np.float64]
    observable: NDArray[np.bool_]
    T_cam_base: Transform
    T_cam_end: Transform
    T_base_link: NDArray[np.float64]
    rms_px: float
    per_marker_rms_px: dict[int, float]
    n_markers: int
    marker_ids: tuple[int, ...]
    nfev: int
    success: bool
    warm_started: bool
    link_names: tuple[str, ...] = field(default=())
    rejected_ids: tuple[int, ...] = field(default=())

    @property
    def held(self) -> NDArray[np.bool_]:
        """(n,) the joints this fit did not solve for (``~observable``): their ``q`` is held."""
        return ~self.observable

    def T_cam_link(self, name: str) -> Transform:
        """Pose of link ``name`` in the camera frame."""
        if name not in self.link_names:
            raise InputError(f"no link '{name}' (links: {', '.join(self.link_names)})")
        m = self.T_cam_base.matrix @ self.T_base_link[self.link_names.index(name)]
        return Transform.of_rigid(m, "cam", name)


class ArmFitter:
    """Method (b): fits joints and camera pose to marker corners, frame after frame (a thin class: its state
    is the last solution, used as the next frame's start).

    ``T_cam_base_fixed``: a known, fixed camera pose (then only joints are fitted and joint 1 is observable
    without base markers). ``loss`` / ``f_scale_px``: SciPy's robust loss and its scale in pixels.
    ``reinit_rms_px``: a warm-started fit worse than this is redone from scratch (and the better kept).
    """

    def __init__(
        self,
        arm: ArmDescription,
        camera: CameraModel,
        T_cam_base_fixed: Transform | None = None,
        loss: str = "soft_l1",
        f_scale_px: float = 1.5,
        max_nfev: int = 50,
        reinit_rms_px: float = 4.0,
    ) -> None:
        if not isinstance(arm, ArmDescription):
            raise InputError("ArmFitter needs an ArmDescription")
        if not isinstance(camera, CameraModel):
            raise InputError("ArmFitter needs a CameraModel")
        if loss not in ("linear", "soft_l1", "huber", "cauchy", "arctan"):
            raise InputError(f"loss must be one of linear, soft_l1, huber, cauchy, arctan; got {loss!r}")
        if not f_scale_px > 0:
            raise InputError(f"f_scale_px must be positive, got {f_scale_px}")
        self.arm = arm
        self.camera = camera
        self.T_cam_base_fixed = T_cam_base_fixed
        self.loss = loss
        self.f_scale_px = float(f_scale_px)
        self.max_nfev = int(max_nfev)
        self.reinit_rms_px = float(reinit_rms_px)
        self._last: ArmFit | None = None

    @property
    def last(self) -> ArmFit | None:
        """The previous frame's fit (the warm start), or None."""
        return self._last

    def reset(self) -> None:
        """Forget the previous frame: the next fit starts from scratch."""
        self._last = None

    # ----- public --------------------------------------------------------------------------------
    def fit(
        self,
        observations: Mapping[int, ArrayLike],
        q0: ArrayLike | None = None,
        T_cam_base0: Transform | None = None,
    ) -> ArmFit:
        """Fit joints (and the camera pose) to ``observations`` ``{marker_id: corners (4, 2) px}``.

        Start: ``q0`` / ``T_cam_base0`` when given, else the previous frame's solution, else method (a)
        on per-marker IPPE poses and the camera pose from the best-seen link (several starts, best kept).
        Joints the markers do not constrain are held at ``q0`` or the previous solution (see
        :class:`ArmFit`). Ids not on the arm are ignored; arm markers with unusable corners (not finite,
        far outside the image, collinear) are set aside and listed in ``ArmFit.rejected_ids``.

        Raises :class:`ArmNotVisibleError` when no usable arm marker is observed or no start pose can be
        found from them (the previous solution is kept for the next frame), and :class:`InputError` on
        corners that are not 4 (u, v) points or a ``q0`` that is not ``n`` finite numbers.
        """
        obs, rejected = screen_observations(self.arm, self.camera, observations)
        if not obs:
            why = f" ({len(rejected)} set aside: {next(iter(rejected.values()))})" if rejected else ""
            raise ArmNotVisibleError(f"no usable marker of arm '{self.arm.name}' is among the observations{why}")
        ids = np.array(sorted(obs), dtype=np.int64)
        uv = np.concatenate([obs[int(i)] for i in ids])  # (4M, 2)
        rows = np.array([self.arm.marker_row(int(i)) for i in ids], dtype=np.intp)
        n = self.arm.n_joints
        fixed = self.T_cam_base_fixed
        starts: list[tuple[NDArray[np.float64], Transform]] = []
        warm = False
        if q0 is not None or T_cam_base0 is not None or self._last is not None:
            last = self._last
            qs = np.asarray(q0, dtype=np.float64).reshape(-1) if q0 is not None else (
                last.q if last is not None else None)
            Ts = T_cam_base0 if T_cam_base0 is not None else (
                fixed if fixed is not None else (last.T_cam_base if last is not None else None))
            if qs is not None and (qs.shape != (n,) or not np.all(np.isfinite(qs))):
                raise InputError(f"q0 must be {n} finite joint values, got {qs.tolist()}")
            if qs is not None and Ts is not None:
                starts.append((qs, Ts))
                warm = last is not None and q0 is None and T_cam_base0 is None
        # What a held joint keeps: the caller's q0, else the previous solution (never a fresh guess, so a
        # joint hidden for a while stays where it was last seen).
        q_prev = np.asarray(q0, dtype=np.float64).reshape(-1) if q0 is not None else (
            self._last.q if self._last is not None else None)
        best = None
        if starts:
            best = self._solve(starts[0][0], starts[0][1], ids, rows, uv, q_prev=q_prev)
            if best is not None:
                best = dataclasses.replace(best, warm_started=warm) if best.warm_started != warm else best
        if best is None or best.rms_px > self.reinit_rms_px:
            for qs, Ts in self._cold_starts(obs, q0, T_cam_base0):
                cand = self._solve(qs, Ts, ids, rows, uv, q_prev=q_prev)
                if cand is not None and (best is None or cand.rms_px < best.rms_px):
                    best = cand
                if best is not None and best.rms_px < 0.5 * self.reinit_rms_px:
                    break
        if best is None:
            raise ArmNotVisibleError("could not find a start pose from the observed markers")
        if rejected:
            best = dataclasses.replace(best, rejected_ids=tuple(sorted(rejected)))
        self._last = best
        return best

    # ----- internals -----------------------------------------------------------------------------
    def _cold_starts(self, obs: dict[int, NDArray[np.float64]], q0: ArrayLike | None,
                     T_cam_base0: Transform | None) -> list[tuple[NDArray[np.float64], Transform]]:
        arm = self.arm
        links = link_poses_from_markers(arm, marker_poses_from_observations(arm, self.camera, obs))
        fixed = self.T_cam_base_fixed if self.T_cam_base_fixed is not None else T_cam_base0
        est = joints_from_link_poses(arm, links, fixed)
        if q0 is not None:
            q_default = np.asarray(q0, dtype=np.float64).reshape(-1)
        elif self._last is not None:
            q_default = self._last.q
        else:
            q_default = arm.chain.clip(np.zeros(arm.n_joints))
        q_init = np.where(est.valid, est.q, q_default)
        q_init = arm.chain.clip(q_init)
        if fixed is not None:
            return [(q_init, fixed)]
        T = arm.fk(q_init)
        counts = {name: len([m for m in obs if arm.link_of(m) == name]) for name in links}
        order = sorted(links, key=lambda nm: (-counts[nm], arm.link_names.index(nm)))
        starts = []
        for name in order[:3]:
            li = arm.link_names.index(name)
            m = links[name].matrix @ np.linalg.inv(T[li])
            starts.append((q_init, Transform.from_rt(m[:3, :3], m[:3, 3], "cam", BASE_LINK)))
        return starts

    def _solve(self, q_start: NDArray[np.float64], T_start: Transform, ids: NDArray[np.int64],  # noqa: C901
               rows: NDArray[np.intp], uv_obs: NDArray[np.float64],
               hold: NDArray[np.bool_] | None = None, q_prev: NDArray[np.float64] | None = None) -> ArmFit | None:
        """One fit from ``(q_start, T_start)``; joints in ``hold`` (and the unobservable ones) are held at
        ``q_prev`` where it is finite, else at ``q_start``. ``None`` when the model is not finite at the
        start (a start pose that puts corners on the camera plane): the caller tries another start."""
        arm, cam = self.arm, self.camera
        n = arm.n_joints
        chain = arm.chain
        link_idx = arm.marker_link_indices[rows]  # (M,)
        corners = arm.marker_corners_link[rows]  # (M, 4, 3)
        pt_link = np.repeat(link_idx, 4)  # (N,)
        fix_pose = self.T_cam_base_fixed is not None
        # Structural observability: a joint needs a visible marker on a link it moves and (free camera)
        # one on a link it does not move.
        joints = np.arange(1, n + 1)
        after = np.array([np.any(link_idx >= j) for j in joints])
        before = np.array([fix_pose or np.any(link_idx < j) for j in joints])
        observable = after & before
        if hold is not None:
            observable &= ~hold
        q_start = chain.clip(np.asarray(q_start, dtype=np.float64))
        keep = None if q_prev is None else chain.clip(np.asarray(q_prev, dtype=np.float64))

        def held_values(observable: NDArray[np.bool_]) -> NDArray[np.float64]:
            if keep is None:
                return q_start.copy()
            return np.where(observable | ~np.isfinite(keep), q_start, keep)

        q_hold = held_values(observable)
        rvec0, t0 = T_start.as_rvec_tvec()
        target = uv_obs.reshape(-1)

        def unpack(x: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
            q = q_hold.copy()
            q[free] = x[:k]
            if fix_pose:
                return q, rvec0, t0
            return q, x[k:k + 3], x[k + 3:k + 6]

        def model(x: NDArray[np.float64], want_jac: bool):
            q, rvec, tvec = unpack(x)
            T = arm.fk(q)
            Tm = T[link_idx]
            P = (np.einsum("mij,mkj->mki", Tm[:, :3, :3], corners) + Tm[:, None, :3, 3]).reshape(-1, 3)
            uv, Jp = project_with_jacobian(cam, P, rvec, tvec, want_jac)
            r = uv.reshape(-1) - target
            if not want_jac:
                return r, None
            assert Jp is not None
            o, z = chain.axes_from_fk(T)  # (n, 3) each
            R = cv2.Rodrigues(rvec)[0]
            Jt = Jp[:, 3:6].reshape(-1, 2, 3)  # d uv / d p_cam per point
            zf, of = z[free], o[free]
            dP = _cross(zf[None], P[:, None, :] - of[None])
            if prismatic_free.any():
                dP[:, prismatic_free] = zf[prismatic_free]
            dP = dP * (pt_link[:, None] >= joints[free][None, :])[..., None]  # (N, k, 3)
            # reshape(-1, 0) cannot infer the row count: with no free joint (only base markers seen) the
            # joint block is spelled out as empty.
            Jq = np.einsum("nij,nkj->nik", Jt, dP @ R.T).reshape(-1, k) if k else np.zeros((r.size, 0))
            J = Jq if fix_pose else np.hstack([Jq, Jp])
            return r, J

        # Numerical observability at the start: a joint whose pixel Jacobian vanishes is held.
        cache: dict[bytes, tuple[NDArray[np.float64], NDArray[np.float64]]] = {}
        free = np.flatnonzero(observable)
        prismatic_free = chain.prismatic[free]
        k = len(free)
        x0 = np.concatenate([q_hold[free]] + ([] if fix_pose else [rvec0, t0]))
        r0, J0 = model(x0, True)
        assert J0 is not None
        if not (np.all(np.isfinite(r0)) and np.all(np.isfinite(J0))):
            return None
        weak = np.linalg.norm(J0[:, :k], axis=0) < MIN_JACOBIAN_PX
        if weak.any():
            observable[free[weak]] = False
            q_hold = held_values(observable)
            free = np.flatnonzero(observable)
            prismatic_free = chain.prismatic[free]
            k = len(free)
            x0 = np.concatenate([q_hold[free]] + ([] if fix_pose else [rvec0, t0]))
        else:
            cache[x0.tobytes()] = (r0, J0)

        def both(x: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
            key = x.tobytes()
            hit = cache.get(key)
            if hit is None:
                r, J = model(x, True)
                assert J is not None
                cache.clear()
                cache[key] = hit = (r, J)
            return hit

        nfev = 0
        if x0.size:
            lb = np.concatenate([chain.q_min[free]] + ([] if fix_pose else [np.full(6, -np.inf)]))
            ub = np.concatenate([chain.q_max[free]] + ([] if fix_pose else [np.full(6, np.inf)]))
            x0 = np.clip(x0, lb, ub)
            # Plain least squares first (Gauss-Newton converges in a few steps from a warm start); the
            # robust loss only when some corner is off by more than OUTLIER_FACTOR * f_scale: it slows the
            # first steps (all residuals look like outliers far from the solution) and changes nothing on
            # clean data.
            x, nfev, success = x0, 0, True
            for loss in ("linear", self.loss):
                res = least_squares(
                    lambda x: both(x)[0], x, jac=lambda x: both(x)[1], bounds=(lb, ub), method="trf",
                    loss=loss, f_scale=self.f_scale_px, max_nfev=self.max_nfev, x_scale=1.0,
                    ftol=1e-5, xtol=1e-6, gtol=1e-8,
                )
                x, nfev, success = res.x, nfev + int(res.nfev), bool(res.status > 0)
                if loss == self.loss or np.abs(both(x)[0]).max() <= OUTLIER_FACTOR * self.f_scale_px:
                    break
        else:
            x, success = x0, True
        r, J = both(x)
        q, rvec, tvec = unpack(x)
        m, p = r.size, x.size
        ss = float(r @ r)
        sigma2 = max(ss / max(m - p, 1), COVARIANCE_SIGMA_FLOOR_PX ** 2)
        q_cov = np.full((n, n), np.nan)
        if k:
            cov = sigma2 * np.linalg.pinv(J.T @ J)
            std = np.sqrt(np.abs(np.diag(cov)[:k]))
            if std.max() > MAX_JOINT_STD_RAD:  # each pass holds one more joint, so this ends
                held = ~observable
                held[free[int(np.argmax(std))]] = True
                return self._solve(q_start, T_start, ids, rows, uv_obs, hold=held, q_prev=q_prev)
            q_cov[np.ix_(free, free)] = cov[:k, :k]
        q_std = np.sqrt(np.where(np.isnan(np.diag(q_cov)), np.nan, np.abs(np.diag(q_cov))))
        T_base_link = arm.fk(q)
        T_cam_base = Transform.from_rvec_tvec(rvec, tvec, "cam", BASE_LINK)
        T_end = T_cam_base.matrix @ arm.fk_end(q)
        per = np.sqrt(np.mean(r.reshape(-1, 8) ** 2, axis=1))
        return ArmFit(
            q=q, q_cov=q_cov, q_std=q_std, observable=observable, T_cam_base=T_cam_base,
            T_cam_end=Transform.of_rigid(T_end, "cam", "end"), T_base_link=T_base_link,
            rms_px=float(np.sqrt(ss / m)), per_marker_rms_px={int(i): float(e) for i, e in zip(ids, per)},
            n_markers=len(ids), marker_ids=tuple(int(i) for i in ids), nfev=nfev, success=success,
            warm_started=False, link_names=arm.link_names,
        )


def _cross(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """``np.cross`` over the last axis (3), broadcasting, without its per-call overhead."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


__all__ = [
    "COVARIANCE_SIGMA_FLOOR_PX",
    "MAX_JOINT_STD_RAD",
    "MAX_OUTSIDE_IMAGE",
    "MIN_JACOBIAN_PX",
    "MIN_QUAD_AREA_PX2",
    "OUTLIER_FACTOR",
    "ArmFit",
    "ArmFitter",
    "ArmNotVisibleError",
    "JointEstimate",
    "joint_from_relative_pose",
    "joints_from_link_poses",
    "link_poses_from_markers",
    "marker_poses_from_observations",
    "observations_from_detections",
    "project_arm_markers",
    "project_with_jacobian",
    "quad_problem",
    "screen_observations",
]
