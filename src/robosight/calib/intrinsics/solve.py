"""The solve: :func:`calibrate` turns observations into a :class:`CalibrationResult` (camera, errors,
1-sigma uncertainties, correlations, outlier views, warnings).

Definitions of the reprojection RMS and the uncertainties: see the :mod:`robosight.calib.intrinsics`
package docstring.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.calib.intrinsics.detect import Observation
from robosight.calib.intrinsics.selection import (
    COVERAGE_GRID,
    ViewSelection,
    coverage_fraction,
    tilt_deg,
)
from robosight.camera import DISTORTION_LENGTHS, CameraModel
from robosight.errors import InputError
from robosight.geometry import Transform

ModelName = Literal["pinhole", "fisheye"]

#: Intrinsic parameter names in the order of OpenCV's ``stdDeviationsIntrinsics`` (pinhole).
PINHOLE_PARAM_NAMES = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6",
                       "s1", "s2", "s3", "s4", "tau_x", "tau_y")
#: Fisheye (Kannala-Brandt / OpenCV ``cv2.fisheye``) intrinsic names; skew is fixed at 0.
FISHEYE_PARAM_NAMES = ("fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4")

_CALIB_CRITERIA = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 100, 1e-12)


# ====================================================================================================
# Solve
# ====================================================================================================
@dataclass(frozen=True)
class ViewResult:
    """One view after calibration. ``used``: part of the final solve (False if rejected as an outlier;
    its pose and error are then from solvePnP with the final camera). ``rms_px``: RMS point distance."""

    name: str
    rms_px: float
    n_points: int
    T_cam_board: Transform
    tilt_deg: float
    outlier: bool
    used: bool


@dataclass(frozen=True)
class CalibrationResult:
    """A calibrated camera and everything needed to judge it.

    * ``camera``: the :class:`CameraModel`.
    * ``rms_px``: reprojection RMS point distance over every corner of the used views (OpenCV's
      definition); ``rms_per_coordinate_px`` is ``rms_px / sqrt(2)``.
    * ``views``: one :class:`ViewResult` per input observation (same order), outliers flagged.
    * ``std``: 1-sigma uncertainty of each free intrinsic, pixels (focal, centre) or dimensionless;
      ``covariance``/``correlation``: their Gauss-Newton covariance (our own computation, from the
      ``projectPoints`` Jacobians; its square-root diagonal agrees with OpenCV's
      ``stdDeviationsIntrinsics``) and correlation matrix, rows/columns named by ``param_names``.
    * ``warnings``: plain-language problems; ``ill_conditioned``: True when the data do not determine
      the intrinsics (large focal uncertainty, focal length trading off against distortion).
    * ``opencv_per_view_errors``, ``opencv_std``: OpenCV's ``perViewErrors`` and
      ``stdDeviationsIntrinsics`` of the final solve (pinhole), for reference only.
    * ``selection``: the :class:`ViewSelection` that chose ``views`` among the views where the pattern
      was found (set by :func:`~robosight.calib.run_calibration`; None when every view found was passed
      in): ``n_views_found`` and ``dropped`` account for every view found.
    * ``n_images``: images read (:func:`run_calibration`; None when not known); ``no_pattern``: the names
      of those in which the pattern was not found (they are no view, so ``n_views_found`` leaves them out).
    """

    camera: CameraModel
    rms_px: float
    views: tuple[ViewResult, ...]
    std: dict[str, float]
    param_names: tuple[str, ...]
    correlation: NDArray[np.float64]
    covariance: NDArray[np.float64]
    warnings: tuple[str, ...]
    ill_conditioned: bool
    coverage: float
    max_tilt_deg: float
    model: str
    n_dist: int
    flags: int
    removed: tuple[str, ...] = ()
    opencv_per_view_errors: NDArray[np.float64] | None = None
    opencv_std: dict[str, float] | None = None
    k3_check: dict[str, float] | None = None
    notes: tuple[str, ...] = field(default=())
    selection: ViewSelection | None = None
    n_images: int | None = None
    no_pattern: tuple[str, ...] = ()

    @property
    def rms_per_coordinate_px(self) -> float:
        return self.rms_px / np.sqrt(2.0)

    @property
    def per_view_rms_px(self) -> NDArray[np.float64]:
        return np.array([v.rms_px for v in self.views])

    @property
    def view_names(self) -> list[str]:
        return [v.name for v in self.views]

    @property
    def outliers(self) -> list[str]:
        return [v.name for v in self.views if v.outlier]

    @property
    def worst_view(self) -> str:
        """The view of the final solve with the largest RMS (a view removed as an outlier is not in it)."""
        return max((v for v in self.views if v.used), key=lambda v: v.rms_px).name

    @property
    def n_views_used(self) -> int:
        return sum(v.used for v in self.views)

    @property
    def n_views_found(self) -> int:
        """Views where the pattern was found: those the selection saw, else those passed to the solve."""
        return len(self.selection.decisions) if self.selection is not None else len(self.views)

    @property
    def dropped(self) -> tuple[tuple[str, str, str], ...]:
        """``(name, kind, reason)`` of every view found but not in the final solve, in input order: the
        selection's (kind ``"blurred"``, ``"redundant"``, ``"max_views"``), then the outliers removed
        (kind ``"outlier"``). Reasons name options as the library spells them (``max_views=6``)."""
        out = [(d.name, str(d.kind), d.reason) for d in (self.selection.dropped if self.selection else ())]
        out += [(v.name, "outlier", f"outlier: RMS {v.rms_px:.2f} px, removed and re-solved")
                for v in self.views if not v.used]
        return tuple(out)


_N_DIST_FLAGS = {
    0: cv2.CALIB_FIX_K1 | cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST,
    4: cv2.CALIB_FIX_K3,
    5: 0,
    8: cv2.CALIB_RATIONAL_MODEL,
    12: cv2.CALIB_RATIONAL_MODEL | cv2.CALIB_THIN_PRISM_MODEL,
    14: cv2.CALIB_RATIONAL_MODEL | cv2.CALIB_THIN_PRISM_MODEL | cv2.CALIB_TILTED_MODEL,
}


def _min_views(model: str, n_dist: int) -> int:
    if model == "fisheye":
        return 10
    return {0: 6, 4: 10, 5: 10, 8: 15, 12: 20, 14: 20}[n_dist]


def _solve(obs: Sequence[Observation], size, model: str, n_dist: int, flags: int):
    """One solve -> (rms, K, dist(n_dist), rvecs, tvecs, opencv std or None, opencv per-view or None)."""
    objs = [o.object_points.astype(np.float32).reshape(-1, 1, 3) for o in obs]
    imgs = [o.image_points.astype(np.float32).reshape(-1, 1, 2) for o in obs]
    try:
        if model == "fisheye":
            f = flags | cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW
            rms, K, D, rv, tv = cv2.fisheye.calibrate(  # type: ignore[call-overload]
                [x.astype(np.float64) for x in objs], [x.astype(np.float64) for x in imgs], size,
                None, None, flags=f, criteria=_CALIB_CRITERIA)
            return rms, K, D.reshape(-1)[:4], rv, tv, None, None
        f = flags | _N_DIST_FLAGS[n_dist]
        out = cv2.calibrateCameraExtended(  # type: ignore[call-overload]
            objs, imgs, size, None, None, flags=f, criteria=_CALIB_CRITERIA)
    except cv2.error as exc:
        raise InputError(f"calibration failed in OpenCV ({' '.join(str(exc).split())[-200:]}); "
                         "check the views (enough, sharp, tilted) and the pattern size") from None
    rms, K, D, rv, tv, std_int, _, per_view = out
    d = np.zeros(max(n_dist, 0)) if n_dist == 0 else np.asarray(D, dtype=np.float64).reshape(-1)[:n_dist]
    return rms, K, d, rv, tv, np.asarray(std_int).reshape(-1), np.asarray(per_view).reshape(-1)


def _project(obs: Observation, rvec, tvec, K, dist, model: str, jac: bool = False):
    if model == "fisheye":
        uv, J = cv2.fisheye.projectPoints(obs.object_points.reshape(-1, 1, 3), np.asarray(rvec, float),
                                          np.asarray(tvec, float), K, dist)
    else:
        uv, J = cv2.projectPoints(obs.object_points, np.asarray(rvec, float), np.asarray(tvec, float), K,
                                  dist if len(dist) else np.zeros(4))
    return (uv.reshape(-1, 2), J) if jac else uv.reshape(-1, 2)


def _view_rms(obs: Observation, rvec, tvec, K, dist, model: str) -> float:
    e = _project(obs, rvec, tvec, K, dist, model) - obs.image_points
    return float(np.sqrt(np.mean(np.sum(e**2, axis=1))))


def _free_params(model: str, n_dist: int, flags: int, std_cv: NDArray | None) -> list[int]:
    """Indices (into the model's parameter-name list) of the intrinsics the solve estimated."""
    if model == "fisheye":
        return list(range(8))
    if std_cv is not None and std_cv.size >= 4 + n_dist:
        return [i for i in range(4 + n_dist) if std_cv[i] > 0]
    return list(range(4 + n_dist))


def _covariance(obs, rvecs, tvecs, K, dist, model: str, free: list[int]):
    """Gauss-Newton covariance of the free intrinsics, extrinsics eliminated by the Schur complement.

    Returns (cov (p, p), sigma^2). Jacobian columns from ``projectPoints``: pinhole
    ``[r(3), t(3), fx, fy, cx, cy, dist(n)]``; fisheye ``[fx, fy, cx, cy, k1..k4, r(3), t(3), skew]``.
    """
    p = len(free)
    A = np.zeros((p, p))
    S = np.zeros((p, p))
    sse = 0.0
    n_res = 0
    for o, rv, tv in zip(obs, rvecs, tvecs):
        uv, J = _project(o, rv, tv, K, dist, model, jac=True)
        J = np.asarray(J, dtype=np.float64)
        if model == "fisheye":
            Ji = J[:, :8][:, free]
            Je = J[:, 8:14]
        else:
            Ji = J[:, 6:][:, free]
            Je = J[:, :6]
        sse += float(np.sum((uv - o.image_points) ** 2))
        n_res += 2 * o.n_points
        A += Ji.T @ Ji
        B = Ji.T @ Je
        C = Je.T @ Je
        S += B @ np.linalg.solve(C + 1e-12 * np.eye(6), B.T)
    dof = max(n_res - p - 6 * len(obs), 1)
    s2 = sse / dof
    info = A - S
    try:
        cov = np.linalg.inv(info) * s2
    except np.linalg.LinAlgError:
        cov = np.linalg.pinv(info) * s2
    return cov, s2


def _robust_outliers(rms: NDArray[np.float64], ratio: float, min_px: float, z: float) -> NDArray[np.bool_]:
    med = float(np.median(rms))
    mad = float(np.median(np.abs(rms - med))) * 1.4826
    big = rms > min_px
    by_ratio = rms > ratio * med
    by_z = (rms - med) / max(mad, 1e-9) > z
    return big & (by_ratio | by_z)


def calibrate(  # noqa: C901
    observations: Sequence[Observation],
    image_size: tuple[int, int] | None = None,
    model: ModelName = "pinhole",
    n_dist: int | None = None,
    flags: int = 0,
    reject_outliers: bool = False,
    outlier_ratio: float = 2.0,
    outlier_min_px: float = 0.5,
    outlier_z: float = 5.0,
    check_k3: bool = True,
) -> CalibrationResult:
    """Calibrate intrinsics from ``observations`` (at least 3 views).

    ``model``: ``"pinhole"`` (``cv2.calibrateCameraExtended``; ``n_dist`` 0, 4, 5 (default), 8, 12 or
    14 coefficients in OpenCV's order) or ``"fisheye"`` (``cv2.fisheye.calibrate``, 4 coefficients).
    ``flags``: extra OpenCV calibration flags (``cv2.CALIB_*`` / ``cv2.fisheye.CALIB_*``).

    A view is an *outlier* when its RMS exceeds ``outlier_min_px`` and either ``outlier_ratio`` x the
    median view RMS or a robust z-score (median/MAD) of ``outlier_z``. With ``reject_outliers`` the
    outliers are removed and the camera re-solved, repeatedly (at most 3 rounds, never below 3 views).

    Raises :class:`InputError` on too few views, an unknown model or distortion length, views of
    different sizes, or a solve that fails.
    """
    obs = list(observations)
    if model not in ("pinhole", "fisheye"):
        raise InputError(f"unknown camera model '{model}' (pinhole or fisheye)")
    if n_dist is None:
        n_dist = 5 if model == "pinhole" else 4
    if isinstance(n_dist, bool) or n_dist not in DISTORTION_LENGTHS[model]:
        raise InputError(f"n_dist={n_dist!r} is not valid for the {model} model "
                         f"(valid: {DISTORTION_LENGTHS[model]})")
    if len(obs) < 3:
        raise InputError(f"calibration needs at least 3 views with the pattern, got {len(obs)}")
    if image_size is None:
        image_size = obs[0].image_size
    size = (int(image_size[0]), int(image_size[1]))
    if size[0] <= 0 or size[1] <= 0:
        raise InputError(f"image_size must be positive (width, height), got {image_size!r}")
    for o in obs:
        if o.image_size != size:
            raise InputError(f"view {o.name} is {o.image_size[0]}x{o.image_size[1]}, expected {size[0]}x{size[1]}")
        if o.n_points < 4:
            raise InputError(f"view {o.name} has {o.n_points} corners; at least 4 are needed")

    active = list(range(len(obs)))
    removed: list[str] = []
    for _round in range(4):
        sub = [obs[i] for i in active]
        rms, K, dist, rvecs, tvecs, std_cv, per_view_cv = _solve(sub, size, model, n_dist, flags)
        view_rms = np.array([_view_rms(o, r, t, K, dist, model) for o, r, t in zip(sub, rvecs, tvecs)])
        out = _robust_outliers(view_rms, outlier_ratio, outlier_min_px, outlier_z)
        if not reject_outliers or not out.any() or _round == 3 or len(active) - out.sum() < 3:
            break
        removed.extend(obs[active[j]].name for j in np.flatnonzero(out))
        active = [a for a, o in zip(active, out) if not o]

    camera = CameraModel(np.asarray(K, dtype=np.float64), np.asarray(dist, dtype=np.float64),
                         size[0], size[1], model)
    names = FISHEYE_PARAM_NAMES if model == "fisheye" else PINHOLE_PARAM_NAMES
    free = _free_params(model, n_dist, flags, std_cv)
    cov, _ = _covariance(sub, rvecs, tvecs, camera.K, camera.dist, model, free)
    sig = np.sqrt(np.clip(np.diag(cov), 0, None))
    param_names = tuple(names[i] for i in free)
    # Our own figures, not OpenCV's stdDeviationsIntrinsics: they agree on well-posed data (tested), but
    # on a degenerate set (e.g. all views fronto-parallel) OpenCV's came out at 0.03 px for an fx that is
    # not determined at all, where the Schur-complement covariance says thousands of pixels.
    std = {n: float(s) for n, s in zip(param_names, sig)}
    opencv_std = {names[i]: float(std_cv[i]) for i in free} if std_cv is not None else None
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(sig, sig)

    # Per-view results for every input observation; rejected views get a pose from solvePnP.
    used = set(active)
    pose_of = {a: (rvecs[j], tvecs[j]) for j, a in enumerate(active)}
    views: list[ViewResult] = []
    rms_all = []
    for i, o in enumerate(obs):
        if i in pose_of:
            rv, tv = pose_of[i]
        else:
            rv, tv = _pnp(o, camera)
        r = _view_rms(o, rv, tv, camera.K, camera.dist, model)
        rms_all.append(r)
        T = Transform.from_rvec_tvec(np.asarray(rv).reshape(3), np.asarray(tv).reshape(3), "camera", "board")
        views.append(ViewResult(o.name, r, o.n_points, T, tilt_deg(T), False, i in used))
    rms_arr = np.array(rms_all)
    used_mask = np.array([v.used for v in views])
    med_used = float(np.median(rms_arr[used_mask]))
    mad = float(np.median(np.abs(rms_arr[used_mask] - med_used))) * 1.4826
    flag = (rms_arr > outlier_min_px) & (
        (rms_arr > outlier_ratio * med_used) | ((rms_arr - med_used) / max(mad, 1e-9) > outlier_z))
    views = [ViewResult(v.name, v.rms_px, v.n_points, v.T_cam_board, v.tilt_deg, bool(f), v.used)
             for v, f in zip(views, flag)]
    sse = sum(v.rms_px**2 * v.n_points for v in views if v.used)
    n_pts = sum(v.n_points for v in views if v.used)
    rms_px = float(np.sqrt(sse / n_pts))

    used_obs = [obs[i] for i in active]
    coverage = coverage_fraction(used_obs, size)
    max_tilt = max(v.tilt_deg for v in views if v.used)

    warnings: list[str] = []
    ill = False
    n_used = len(active)
    need = _min_views(model, n_dist)
    if n_used < need:
        warnings.append(f"too few views: {n_used} used, at least {need} recommended for the {model} "
                        f"model with {n_dist} distortion terms")
    if coverage < 0.5:
        warnings.append(f"poor coverage: corners fall in only {100 * coverage:.0f}% of the image "
                        f"({COVERAGE_GRID[0]}x{COVERAGE_GRID[1]} cells); move the board into the corners "
                        "and edges of the image")
    if max_tilt < 20.0:
        warnings.append(f"too little tilt: the board is never tilted more than {max_tilt:.0f} deg to the "
                        "line of sight; focal length and distance cannot be told apart; tilt it 30-45 deg")
    for p in ("fx", "fy"):
        if p in std:
            rel = std[p] / (camera.fx if p == "fx" else camera.fy)
            if rel > 0.01:
                ill = True
                warnings.append(f"{p} is poorly determined: 1-sigma {std[p]:.1f} px = {100 * rel:.1f}% "
                                f"of {p} (want < 1%)")
    # Focal length vs distortion trade-offs from the correlation matrix.
    idx = {n: i for i, n in enumerate(param_names)}
    for a in ("fx", "fy", "cx", "cy"):
        for b in ("k1", "k2", "k3"):
            if a in idx and b in idx:
                c = corr[idx[a], idx[b]]
                if np.isfinite(c) and abs(c) > 0.95:
                    ill = True
                    warnings.append(f"{a} and {b} trade off (correlation {c:+.3f}): the views do not "
                                    "separate them")
    k3 = None
    if (check_k3 and model == "pinhole" and n_dist >= 5 and "k3" in idx and not flags & cv2.CALIB_FIX_K3):
        rms3, K3, *_ = _solve(used_obs, size, model, n_dist, flags | cv2.CALIB_FIX_K3)
        dfx = (K3[0, 0] - camera.fx) / camera.fx
        drms = (rms3 - rms) / max(rms, 1e-12)
        k3 = {"fx_fixed_k3": float(K3[0, 0]), "fy_fixed_k3": float(K3[1, 1]), "rms_fixed_k3": float(rms3),
              "fx_change": float(dfx), "rms_change": float(drms)}
        if abs(dfx) > 0.02 and drms < 0.10:
            ill = True
            warnings.append(f"focal length trades off against k3: fixing k3 moves fx from {camera.fx:.1f} to "
                            f"{K3[0, 0]:.1f} px ({100 * dfx:+.1f}%) while the RMS changes only "
                            f"{100 * drms:+.1f}%; the data do not determine fx")
    bad = [v.name for v in views if v.outlier and v.used]
    if bad:
        warnings.append(f"outlier views (RMS > {outlier_ratio:g}x median and > {outlier_min_px:g} px): "
                        f"{', '.join(bad)}; consider reject_outliers=True")
    if removed:
        warnings.append(f"removed as outliers and re-solved without: {', '.join(removed)}")
    return CalibrationResult(
        camera=camera, rms_px=rms_px, views=tuple(views), std=std, param_names=param_names,
        correlation=corr, covariance=cov, warnings=tuple(warnings), ill_conditioned=ill, coverage=coverage,
        max_tilt_deg=max_tilt, model=model, n_dist=n_dist, flags=flags, removed=tuple(removed),
        opencv_per_view_errors=per_view_cv, opencv_std=opencv_std, k3_check=k3,
    )


def _pnp(o: Observation, camera: CameraModel):
    if camera.model == "fisheye":
        xy = camera.normalize(o.image_points)
        ok, rv, tv = cv2.solvePnP(o.object_points, xy, np.eye(3), None, flags=cv2.SOLVEPNP_IPPE)
    else:
        ok, rv, tv = cv2.solvePnP(o.object_points, o.image_points, camera.K, camera.dist_for_opencv(),
                                  flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        return np.zeros(3), np.array([0.0, 0.0, 1.0])
    return rv, tv
