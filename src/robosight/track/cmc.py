"""Camera-motion compensation (CMC) for a moving camera: the frame-to-frame image motion, and how to
apply it to boxes and Kalman track states.

A tracker on a robot or drone sees every object move whenever the camera moves. Estimating the global
image motion between consecutive frames and warping the predicted track states by it (BoT-SORT's "GMC")
keeps predictions on their objects through pans and turns.

Coordinates: every affine here maps **previous-frame** pixel coordinates to **current-frame** ones,
``p_cur = A[:, :2] @ p_prev + A[:, 2]``, in the coordinates :class:`~robosight.detect.Detections` boxes use
(x right, y down, (0, 0) the top-left *corner* of the image), so it applies directly to ``xyxy`` boxes and
to Kalman states built from them. (For robosight's pixel-centre coordinates conjugate by the 0.5 px shift;
the difference is ``0.5 (I - A[:, :2])``, below 0.01 px for rotations under 1 degree.)
"""

from __future__ import annotations

import time
from typing import Any, Literal

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from robosight.checks import as_gray, require_float, require_int
from robosight.errors import InputError

CmcMethod = Literal["sparse_flow", "orb", "none"]
CmcModel = Literal["similarity", "affine"]
Parametrization = Literal["xyah", "xywh"]

_METHODS = ("sparse_flow", "orb", "none")
_MODELS = ("similarity", "affine")


def _identity() -> NDArray[np.float64]:
    return np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def _check_affine(affine: ArrayLike) -> NDArray[np.float64]:
    a = np.asarray(affine, dtype=np.float64)
    if a.shape != (2, 3) or not np.all(np.isfinite(a)):
        raise InputError(f"affine must be a finite (2, 3) array, got shape {a.shape}")
    return a


class CameraMotionEstimator:
    """Estimates the global image motion between consecutive frames of one video stream.

    ``estimator(image_bgr, exclude_xyxy=None)`` returns the (2, 3) float64 affine mapping the previous
    frame's pixel coordinates to this frame's (see the module docstring for the coordinate convention).
    It returns the identity on the first frame and whenever estimation fails (too few features or
    matches, a degenerate fit); :attr:`failures` counts those failures (the first frame is not one),
    :attr:`frames` counts calls and :attr:`cpu_seconds` sums their CPU time (this process, all threads).

    Methods:

    - ``"sparse_flow"`` (default; about 1-2 ms per 640x480 frame): Shi-Tomasi corners on a grey frame
      downscaled by ``downscale``, tracked into the next frame by pyramidal Lucas-Kanade. Tracked features
      are reused from frame to frame; corners are detected afresh only when fewer than
      ``refresh_ratio * max_features`` survive, so most frames cost one LK pass and one fit.
    - ``"orb"``: ORB features matched by Hamming distance (cross-checked) to the previous frame's. Slower
      (several ms) but copes with larger jumps than LK's pyramid can bridge.
    - ``"none"``: always the identity (a switch for configurations).

    ``model`` selects the fitted motion, both returned as a 2x3 affine: ``"similarity"`` (rotation,
    uniform scale, translation: 4 DoF, :func:`cv2.estimateAffinePartial2D`) is the default, because a
    camera's frame-to-frame motion is close to that and the fit is better conditioned; ``"affine"`` (6 DoF,
    :func:`cv2.estimateAffine2D`) also fits shear and anisotropic scale. A homography is not offered: the
    Kalman state warp (:func:`warp_kalman_states`) needs a linear map. Both fits use RANSAC with
    ``ransac_threshold_px`` (full-resolution pixels) followed by a least-squares refinement on the inliers.

    ``exclude_xyxy`` (M, 4) are boxes in the *current* frame (typically this frame's detections) whose
    contents move on their own: features inside them are not used, and new corners are not detected there.

    Raises :class:`InputError` for an unknown method or model, bad parameters, or an image whose size
    changes mid-stream (call :meth:`reset` between streams).
    """

    def __init__(
        self,
        method: CmcMethod = "sparse_flow",
        *,
        downscale: int = 2,
        model: CmcModel = "similarity",
        max_features: int = 200,
        refresh_ratio: float = 0.6,
        min_matches: int = 12,
        ransac_threshold_px: float = 2.0,
        quality_level: float = 0.01,
        min_distance_px: float = 8.0,
        lk_window_px: int = 15,
        lk_levels: int = 3,
    ) -> None:
        if method not in _METHODS:
            raise InputError(f"unknown CMC method '{method}'; choose one of: {', '.join(_METHODS)}")
        if model not in _MODELS:
            raise InputError(f"unknown CMC model '{model}'; choose one of: {', '.join(_MODELS)}")
        self.method: CmcMethod = method
        self.model: CmcModel = model
        self.downscale = require_int("downscale", downscale, 1)
        self.max_features = require_int("max_features", max_features, 8)
        self.min_matches = require_int("min_matches", min_matches, 3)
        self.refresh_ratio = require_float("refresh_ratio", refresh_ratio, 0.0, 1.0)
        self.ransac_threshold_px = require_float("ransac_threshold_px", ransac_threshold_px, above=0.0)
        self.quality_level = float(quality_level)
        self.min_distance_px = float(min_distance_px)
        lk_window = require_int("lk_window_px", lk_window_px, 3)
        self._lk_params: dict[str, Any] = dict(
            winSize=(lk_window, lk_window),
            maxLevel=require_int("lk_levels", lk_levels, 0),
            criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 20, 0.03),
        )
        self._orb: Any = cv2.ORB.create(nfeatures=2 * self.max_features) if method == "orb" else None
        self._matcher: Any = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True) if method == "orb" else None
        self.frames = 0
        self.failures = 0
        self.last_inliers = 0
        self.cpu_seconds = 0.0
        self.reset()

    def reset(self) -> None:
        """Forget the previous frame (the next call returns the identity); counters are kept."""
        self._prev_grey: NDArray[np.uint8] | None = None
        self._prev_pts: NDArray[np.float32] | None = None  # (P, 1, 2) small-image pixel-centre coords
        self._prev_desc: NDArray[np.uint8] | None = None
        self._full_size: tuple[int, int] | None = None
        self._scale = np.ones(2)  # full-resolution corner coords per small-image corner coord (x, y)

    # --- public ---------------------------------------------------------------------------------------

    def __call__(self, image: NDArray[np.uint8], exclude_xyxy: ArrayLike | None = None) -> NDArray[np.float64]:
        """The (2, 3) affine from the previous frame's pixels to this ``image``'s (see the class doc)."""
        self.frames += 1
        if self.method == "none":
            return _identity()
        t0 = time.process_time()
        try:
            grey = self._prepare(image)
            boxes = self._boxes_small(exclude_xyxy)
            return self._step_orb(grey, boxes) if self.method == "orb" else self._step_flow(grey, boxes)
        finally:
            self.cpu_seconds += time.process_time() - t0

    # --- internals ------------------------------------------------------------------------------------

    def _prepare(self, image: NDArray[np.uint8]) -> NDArray[np.uint8]:
        grey = as_gray(image, "the CMC image")
        h, w = grey.shape
        if self._full_size is None:
            self._full_size = (w, h)
            sw, sh = max(1, w // self.downscale), max(1, h // self.downscale)
            self._small_size = (sw, sh)
            self._scale = np.array([w / sw, h / sh])
        elif self._full_size != (w, h):
            raise InputError(
                f"image size changed from {self._full_size[0]}x{self._full_size[1]} to {w}x{h}; "
                "call reset() between streams"
            )
        if self.downscale > 1:
            grey = np.asarray(cv2.resize(grey, self._small_size, interpolation=cv2.INTER_AREA), dtype=np.uint8)
        return np.ascontiguousarray(grey)

    def _boxes_small(self, exclude_xyxy: ArrayLike | None) -> NDArray[np.float64] | None:
        if exclude_xyxy is None:
            return None
        b = np.asarray(exclude_xyxy, dtype=np.float64).reshape(-1, 4)
        if len(b) == 0:
            return None
        # corner coords scale exactly; then to the small image's pixel-centre coords (-0.5)
        return b / np.tile(self._scale, 2) - 0.5

    def _mask(self, boxes: NDArray[np.float64] | None) -> NDArray[np.uint8] | None:
        if boxes is None:
            return None
        sw, sh = self._small_size
        mask = np.full((sh, sw), 255, np.uint8)
        ib = np.round(boxes).astype(int)
        ib[:, 0::2] = np.clip(ib[:, 0::2], 0, sw)
        ib[:, 1::2] = np.clip(ib[:, 1::2], 0, sh)
        for x1, y1, x2, y2 in ib:
            mask[y1 : y2 + 1, x1 : x2 + 1] = 0
        return mask

    def _outside(self, pts: NDArray[np.float32], boxes: NDArray[np.float64] | None) -> NDArray[np.bool_]:
        """(P,) True for points (P, 2) small pixel-centre coords outside every box."""
        if boxes is None or len(pts) == 0:
            return np.ones(len(pts), dtype=bool)
        x, y = pts[:, 0:1], pts[:, 1:2]
        inside = (x >= boxes[:, 0]) & (x <= boxes[:, 2]) & (y >= boxes[:, 1]) & (y <= boxes[:, 3])
        return np.asarray(~inside.any(axis=1))

    def _detect_corners(self, grey: NDArray[np.uint8], boxes: NDArray[np.float64] | None) -> NDArray[np.float32]:
        pts = cv2.goodFeaturesToTrack(
            grey,
            maxCorners=self.max_features,
            qualityLevel=self.quality_level,
            minDistance=self.min_distance_px,
            mask=self._mask(boxes),
            blockSize=3,
        )
        if pts is None:
            return np.zeros((0, 1, 2), np.float32)
        return np.asarray(pts, dtype=np.float32).reshape(-1, 1, 2)

    def _to_full(self, pts: NDArray[np.float32]) -> NDArray[np.float64]:
        """Small-image pixel-centre coords (P, 2) -> full-resolution corner coords."""
        return (pts.astype(np.float64) + 0.5) * self._scale

    def _fit(self, src: NDArray[np.float64], dst: NDArray[np.float64]) -> tuple[NDArray[np.float64] | None, NDArray[np.bool_]]:
        if len(src) < self.min_matches:
            return None, np.zeros(len(src), dtype=bool)
        fit = cv2.estimateAffinePartial2D if self.model == "similarity" else cv2.estimateAffine2D
        affine, inliers = fit(
            src.reshape(-1, 1, 2),
            dst.reshape(-1, 1, 2),
            method=cv2.RANSAC,
            ransacReprojThreshold=self.ransac_threshold_px,
            maxIters=500,
            confidence=0.995,
            refineIters=10,
        )
        if affine is None or inliers is None or not np.all(np.isfinite(affine)):
            return None, np.zeros(len(src), dtype=bool)
        keep = inliers.reshape(-1).astype(bool)
        if int(keep.sum()) < self.min_matches:
            return None, keep
        return np.asarray(affine, dtype=np.float64), keep

    def _fail(self) -> NDArray[np.float64]:
        self.failures += 1
        self.last_inliers = 0
        return _identity()

    def _step_flow(self, grey: NDArray[np.uint8], boxes: NDArray[np.float64] | None) -> NDArray[np.float64]:
        prev, prev_pts = self._prev_grey, self._prev_pts
        self._prev_grey = grey
        if prev is None or prev_pts is None:
            self._prev_pts = self._detect_corners(grey, boxes)
            return _identity()
        if len(prev_pts) < self.min_matches:
            self._prev_pts = self._detect_corners(grey, boxes)
            return self._fail()
        cur_pts, status, _ = cv2.calcOpticalFlowPyrLK(prev, grey, prev_pts, None, **self._lk_params)
        ok = status.reshape(-1).astype(bool)
        cur = np.asarray(cur_pts, dtype=np.float32).reshape(-1, 2)
        sw, sh = self._small_size
        ok &= (cur[:, 0] >= 0) & (cur[:, 0] <= sw - 1) & (cur[:, 1] >= 0) & (cur[:, 1] <= sh - 1)
        ok &= self._outside(cur, boxes)
        src, dst = prev_pts.reshape(-1, 2)[ok], cur[ok]
        affine, inliers = self._fit(self._to_full(src), self._to_full(dst))
        survivors = dst[inliers] if affine is not None else dst
        if len(survivors) < self.refresh_ratio * self.max_features:
            self._prev_pts = self._detect_corners(grey, boxes)
        else:
            self._prev_pts = np.ascontiguousarray(survivors.reshape(-1, 1, 2))
        if affine is None:
            return self._fail()
        self.last_inliers = int(inliers.sum())
        return affine

    def _step_orb(self, grey: NDArray[np.uint8], boxes: NDArray[np.float64] | None) -> NDArray[np.float64]:
        kps, desc = self._orb.detectAndCompute(grey, self._mask(boxes))
        pts = np.array([k.pt for k in kps], dtype=np.float32).reshape(-1, 2)
        prev_pts, prev_desc = self._prev_pts, self._prev_desc
        self._prev_pts, self._prev_desc = pts.reshape(-1, 1, 2), desc
        if self._prev_grey is None:
            self._prev_grey = grey
            return _identity()
        self._prev_grey = grey
        if prev_desc is None or desc is None or prev_pts is None or len(pts) < self.min_matches:
            return self._fail()
        matches = self._matcher.match(prev_desc, desc)
        if len(matches) < self.min_matches:
            return self._fail()
        qi = np.array([m.queryIdx for m in matches])
        ti = np.array([m.trainIdx for m in matches])
        affine, inliers = self._fit(self._to_full(prev_pts.reshape(-1, 2)[qi]), self._to_full(pts[ti]))
        if affine is None:
            return self._fail()
        self.last_inliers = int(inliers.sum())
        return affine


# --- applying a motion ------------------------------------------------------------------------------------


def _axis_scales(affine: NDArray[np.float64]) -> tuple[float, float]:
    """How much the affine stretches the x and y axes (column norms of its linear part)."""
    lin = affine[:, :2]
    return float(np.hypot(lin[0, 0], lin[1, 0])), float(np.hypot(lin[0, 1], lin[1, 1]))


def warp_boxes(xyxy: ArrayLike, affine: ArrayLike, *, enclose: bool = False) -> NDArray[np.float32]:
    """Boxes (N, 4) xyxy moved by ``affine`` (2, 3) (previous -> current frame pixels), as (N, 4) float32.

    By default each box keeps its axis-aligned shape: its centre is mapped by the affine and its width and
    height are scaled by the affine's x and y axis scales (for a rotation, unchanged). That is the warp
    :func:`warp_kalman_states` applies to a track's state, so the two agree; it does not grow boxes when
    applied frame after frame under small camera rolls. ``enclose=True`` instead returns the axis-aligned
    box enclosing the four mapped corners (larger under rotation).
    """
    a = _check_affine(affine)
    b = np.asarray(xyxy, dtype=np.float64).reshape(-1, 4)
    if enclose:
        corners = b[:, [[0, 1], [2, 1], [2, 3], [0, 3]]]  # (N, 4, 2)
        mapped = corners @ a[:, :2].T + a[:, 2]
        out = np.concatenate([mapped.min(axis=1), mapped.max(axis=1)], axis=1)
        return out.astype(np.float32)
    centre = (b[:, :2] + b[:, 2:]) * 0.5 @ a[:, :2].T + a[:, 2]
    sx, sy = _axis_scales(a)
    half = (b[:, 2:] - b[:, :2]) * 0.5 * np.array([sx, sy])
    return np.concatenate([centre - half, centre + half], axis=1).astype(np.float32)


def state_warp_matrix(affine: ArrayLike, parametrization: Parametrization = "xyah") -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The linear map ``x' = F x + b`` (F (8, 8), b (8,)) that :func:`warp_kalman_states` applies to a
    box state ``[cx, cy, a|w, h, vcx, vcy, va|vw, vh]``."""
    a = _check_affine(affine)
    if parametrization not in ("xyah", "xywh"):
        raise InputError(f"parametrization must be 'xyah' or 'xywh', got '{parametrization}'")
    lin = a[:, :2]
    sx, sy = _axis_scales(a)
    size = np.diag([sx / sy, sy]) if parametrization == "xyah" else np.diag([sx, sy])
    f = np.zeros((8, 8))
    f[0:2, 0:2] = lin
    f[2:4, 2:4] = size
    f[4:6, 4:6] = lin
    f[6:8, 6:8] = size
    b = np.zeros(8)
    b[0:2] = a[:, 2]
    return f, b


def warp_kalman_states(
    mean: ArrayLike,
    cov: ArrayLike,
    affine: ArrayLike,
    parametrization: Parametrization = "xyah",
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Kalman box states moved from the previous frame's pixels into the current frame's (BoT-SORT GMC).

    ``mean`` (T, 8) and ``cov`` (T, 8, 8) are states ``[cx, cy, a|w, h, vcx, vcy, va|vw, vh]`` of
    :class:`robosight.track.kalman.BoxKalman` (``a = w / h`` for ``"xyah"``); ``affine`` (2, 3) maps previous
    to current pixels (:class:`CameraMotionEstimator`). The centre is mapped by the full affine; the centre
    velocity by its linear part (a velocity has no translation); width/height and their rates are scaled by
    the affine's axis scales, and the aspect ``a`` by ``sx / sy`` (so a rotation or a similarity keeps the
    aspect). Unlike BoT-SORT, which also rotates the (w, h) pair, sizes stay positive and unrotated, as in
    :func:`warp_boxes`. The covariance is transformed consistently, ``F P F^T``. Returns new float64 arrays;
    the inputs are not modified. Raises :class:`InputError` on wrong shapes.
    """
    m = np.asarray(mean, dtype=np.float64)
    p = np.asarray(cov, dtype=np.float64)
    if m.ndim != 2 or m.shape[1] != 8:
        raise InputError(f"mean must have shape (T, 8), got {m.shape}")
    if p.shape != (m.shape[0], 8, 8):
        raise InputError(f"cov must have shape ({m.shape[0]}, 8, 8), got {p.shape}")
    f, b = state_warp_matrix(affine, parametrization)
    return m @ f.T + b, f @ p @ f.T
