"""From 2-D detections to metric 3-D: detections + a depth image -> positions, a mask + depth -> a grasp
axis, and a known object width -> distance for robots without depth. Pure functions.

Frames and units: camera frame x right, y down, z forward, metres; ``position_base`` is
``T_base_cam.apply(position_cam)``. Depth images are registered to the colour camera (same size as the
``camera`` the detections were made in); ``float`` depth is metres, ``uint16`` depth is units of
``depth_scale`` metres (default 0.001: millimetres, as RealSense and Kinect write it); ``0``, negative
and ``NaN`` are "no reading". Boxes follow :class:`~robosight.detect.Detections` (pixel edges), so the
centre of box ``xyxy`` is pixel ``((x1 + x2) / 2 - 0.5, (y1 + y2) / 2 - 0.5)`` in the library's
pixel-centre convention.

**What is located.** :func:`locate_in_depth` returns the point where the ray through the box centre meets
the detected object's visible surface: it back-projects the box-centre pixel (through the lens, with
:meth:`CameraModel.unproject`) to the depth of that surface at the centre. The depth is found in two
robust steps:

1. *Which surface* - among the valid depths of the object's pixels (its mask, or the central part of its
   box), the **nearest significant depth cluster**: a histogram of ``log z`` in bins of ``bin_rel``
   (default 1 %: wider than typical RGB-D noise at working range, narrower than the gap between an
   object and what lies behind it), dense bins (>= 0.5 % of the samples, at least 2) joined into runs
   across single sparse bins, and the nearest run that holds at least ``min_share`` of the samples. This
   rejects the background and table showing through a box or a loose mask, flying pixels between object
   and background (they are spread thin over the gap), and stray near outliers (too few to be dense).
2. *How deep at the centre* - the median depth of the ``centre_samples`` pixels of that cluster nearest
   to the centre pixel. A median over a symmetric neighbourhood is unbiased on a plane however slanted,
   and holes only thin the neighbourhood out; where an edge or corner of the object runs through the
   centre, the bias is about ``radius * slope / (2 f)`` of the distance (radius ~3 px for 25 samples:
   0.25 % for 45-degree faces at f = 600 px).

In box mode a nearer object occluding more than ``min_share`` of the box centre wins (a box cannot tell
them apart); pass masks where objects overlap.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robosight.camera import CameraModel
from robosight.detect.detections import Detections
from robosight.errors import InputError, require_float, require_int
from robosight.geometry import Transform

#: A histogram bin is "dense" when it holds at least this share of the samples (and at least 2).
_DENSE_SHARE = 0.005


# ------------------------------------------------------------------------------------------------------
# helpers


def _check_camera(camera: object) -> CameraModel:
    if not isinstance(camera, CameraModel):
        raise InputError(f"camera must be a robosight CameraModel, got {type(camera).__name__}")
    return camera


def _check_transform(T: object, name: str) -> Transform | None:
    if T is not None and not isinstance(T, Transform):
        raise InputError(f"{name} must be a robosight Transform (T_base_cam) or None, got {type(T).__name__}")
    return T


def _depth_metres(depth: ArrayLike, camera: CameraModel, depth_scale: float | None) -> NDArray[np.float64]:
    """``depth`` as float64 metres, NaN where there is no reading; validated against the camera size."""
    d = np.asarray(depth)
    if d.ndim != 2:
        raise InputError(f"depth must be a 2-D (H, W) image, got shape {d.shape}")
    if d.shape != (camera.height, camera.width):
        raise InputError(
            f"depth image is {d.shape[1]}x{d.shape[0]} but the camera is {camera.width}x{camera.height}; "
            "register or resize the depth to the colour camera first"
        )
    if depth_scale is not None and not (
        isinstance(depth_scale, numbers.Real) and np.isfinite(depth_scale) and depth_scale > 0
    ):
        raise InputError(
            f"depth_scale must be a positive number of metres per depth unit, got {depth_scale!r}"
        )
    if d.dtype == bool or not (np.issubdtype(d.dtype, np.floating) or np.issubdtype(d.dtype, np.integer)):
        raise InputError(
            f"depth must be a float (metres) or integer (e.g. uint16 mm) image, got dtype {d.dtype}"
        )
    if np.issubdtype(d.dtype, np.floating):
        scale = 1.0 if depth_scale is None else float(depth_scale)
    elif depth_scale is not None:
        scale = float(depth_scale)
    elif d.dtype == np.uint16:
        scale = 0.001
    else:
        raise InputError(
            f"integer depth of dtype {d.dtype} needs depth_scale (metres per unit); uint16 defaults to 0.001"
        )
    out = d.astype(np.float64) * scale
    out[~(np.isfinite(out) & (out > 0))] = np.nan
    return out


def _box_centres(xyxy: NDArray[np.float32]) -> NDArray[np.float64]:
    """Box centres (N, 2) in pixel-centre coordinates (boxes are in pixel-edge coordinates)."""
    b = xyxy.astype(np.float64)
    return np.column_stack([(b[:, 0] + b[:, 2]) / 2 - 0.5, (b[:, 1] + b[:, 3]) / 2 - 0.5])


def _box_pixels(
    box: NDArray[np.float32], shrink: float, w: int, h: int
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """(rows, cols) of the pixels whose centres lie in the central ``shrink`` part of ``box`` (at least the
    pixel under the centre), clipped to the image."""
    x1, y1, x2, y2 = (float(v) for v in box)
    cx, cy = (x1 + x2) / 2, (y1 + y2) / 2
    hw, hh = shrink * (x2 - x1) / 2, shrink * (y2 - y1) / 2
    # Pixel j covers edges [j, j + 1]; its centre j + 0.5 must lie within [cx - hw, cx + hw].
    c0, c1 = int(np.ceil(cx - hw - 0.5)), int(np.floor(cx + hw - 0.5))
    r0, r1 = int(np.ceil(cy - hh - 0.5)), int(np.floor(cy + hh - 0.5))
    if c1 < c0:
        c0 = c1 = int(np.floor(cx))
    if r1 < r0:
        r0 = r1 = int(np.floor(cy))
    c0, c1 = max(c0, 0), min(c1, w - 1)
    r0, r1 = max(r0, 0), min(r1, h - 1)
    if c1 < c0 or r1 < r0:
        empty = np.zeros(0, dtype=np.intp)
        return empty, empty
    rr, cc = np.mgrid[r0 : r1 + 1, c0 : c1 + 1]
    return rr.ravel(), cc.ravel()


def nearest_surface(z: ArrayLike, *, bin_rel: float = 0.01, min_share: float = 0.15) -> NDArray[np.bool_]:
    """Which of the depths ``z`` (M,) (positive, finite, metres) belong to the nearest significant surface.

    Histogram of ``log z`` in bins of ``bin_rel``; bins with at least 0.5 % of the samples (and at least
    2) are dense; dense bins are joined into clusters across single sparse bins; the nearest cluster with
    at least ``min_share`` of the samples is chosen (the largest one if none has), widened by one bin on
    each side for the noise tails. Returns a boolean mask (M,); all True when no bin is dense.
    """
    d = np.asarray(z, dtype=np.float64).reshape(-1)
    n = len(d)
    if n == 0:
        return np.zeros(0, dtype=bool)
    if not (np.all(np.isfinite(d)) and np.all(d > 0)):
        raise InputError("nearest_surface needs finite, positive depths (drop the no-reading pixels first)")
    if not (0 < bin_rel < 1) or not (0 < min_share <= 1):
        raise InputError(f"bin_rel must be in (0, 1) and min_share in (0, 1], got {bin_rel!r}, {min_share!r}")
    logz = np.log(d)
    b = np.floor((logz - logz.min()) / bin_rel).astype(np.intp)
    counts = np.bincount(b)
    dense = counts >= max(2, int(np.ceil(_DENSE_SHARE * n)))
    if not dense.any():
        return np.ones(n, dtype=bool)
    joined = dense.copy()
    joined[1:-1] |= dense[:-2] & dense[2:]
    step = np.diff(np.concatenate([[0], joined.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(step == 1), np.flatnonzero(step == -1)  # runs [start, end)
    shares = np.array([counts[s:e].sum() for s, e in zip(starts, ends)]) / n
    big = np.flatnonzero(shares >= min_share)
    k = int(big[0]) if len(big) else int(np.argmax(shares))
    return (b >= starts[k] - 1) & (b <= ends[k])


# ------------------------------------------------------------------------------------------------------
# detections + depth


def locate_in_depth(
    detections: Detections,
    depth: ArrayLike,
    camera: CameraModel,
    *,
    use_mask: bool = True,
    T_base_cam: Transform | None = None,
    depth_scale: float | None = None,
    box_shrink: float = 0.5,
    min_valid: int = 10,
    centre_samples: int = 25,
    bin_rel: float = 0.01,
    min_share: float = 0.15,
) -> Detections:
    """3-D positions of ``detections`` from a depth image registered to ``camera`` (see the module notes
    for the method). Returns a new :class:`Detections` (the input is not modified) with data columns

    - ``position_cam`` (N, 3) float64 metres, camera frame: the box-centre ray at the depth of the
      object's nearest surface there; a NaN row when fewer than ``min_valid`` pixels have a reading;
    - ``depth_valid_fraction`` (N,) float64: share of the object's pixels (mask or shrunk box) with a
      reading;
    - ``position_base`` (N, 3) float64 metres, when ``T_base_cam`` (a :class:`Transform` mapping camera
      coordinates into the robot base frame) is given.

    ``use_mask``: use the instance masks where the detections carry them (else, or with ``False``, the
    central ``box_shrink`` part of each box, 0.5 = the inner half of width and height). ``depth``: float
    metres, or integer units of ``depth_scale`` metres (uint16 defaults to millimetres); it and the masks
    must have the camera's size. Raises :class:`InputError` on a wrong size, dtype or parameter.
    """
    if not isinstance(detections, Detections):
        raise InputError(f"detections must be a robosight Detections, got {type(detections).__name__}")
    cam = _check_camera(camera)
    _check_transform(T_base_cam, "T_base_cam")
    require_float("box_shrink", box_shrink, above=0, maximum=1)
    require_int("min_valid", min_valid, 1)
    require_int("centre_samples", centre_samples, 1)
    d = _depth_metres(depth, cam, depth_scale)
    h, w = d.shape
    masks = detections.mask if use_mask else None
    if masks is not None and masks.shape[1:] != (h, w):
        raise InputError(
            f"masks are {masks.shape[2]}x{masks.shape[1]} but the depth image is {w}x{h}; they must match"
        )

    n = len(detections)
    centres = _box_centres(detections.xyxy)
    z_at = np.full(n, np.nan)
    valid_fraction = np.zeros(n)
    for i in range(n):
        if masks is not None:
            rows, cols = np.nonzero(masks[i])
        else:
            rows, cols = _box_pixels(detections.xyxy[i], float(box_shrink), w, h)
        if len(rows) == 0:
            continue
        z = d[rows, cols]
        ok = ~np.isnan(z)
        valid_fraction[i] = float(ok.mean())
        if int(ok.sum()) < min_valid:
            continue
        rows, cols, z = rows[ok], cols[ok], z[ok]
        keep = nearest_surface(z, bin_rel=bin_rel, min_share=min_share)
        rows, cols, z = rows[keep], cols[keep], z[keep]
        d2 = (cols - centres[i, 0]) ** 2 + (rows - centres[i, 1]) ** 2
        if len(z) > centre_samples:
            z = z[np.argpartition(d2, centre_samples - 1)[:centre_samples]]
        z_at[i] = float(np.median(z))

    position = np.full((n, 3), np.nan)
    found = np.isfinite(z_at)
    if found.any():
        position[found] = cam.unproject(centres[found], z_at[found])
    columns: dict[str, Any] = {"position_cam": position, "depth_valid_fraction": valid_fraction}
    if T_base_cam is not None:
        columns["position_base"] = T_base_cam.apply(position) if n else np.zeros((0, 3))
    return detections.with_data(**columns)


# ------------------------------------------------------------------------------------------------------
# grasp axis


@dataclass(frozen=True)
class GraspAxis:
    """Principal direction of an object's visible surface, camera frame, metres.

    - ``centroid_cam`` (3,): mean of the inlier surface points (of the *visible* surface, not the solid);
    - ``axis_cam`` (3,): unit principal direction, signed to point to +x (right in the image); when
      perpendicular to x, to +y (down), then +z;
    - ``extent_m``: length of the inlier points along the axis (max - min of their projections);
    - ``eigenvalues_m2`` (3,): covariance eigenvalues of all inlier points, largest first;
    - ``n_points``: inlier count.
    """

    centroid_cam: NDArray[np.float64]
    axis_cam: NDArray[np.float64]
    extent_m: float
    eigenvalues_m2: NDArray[np.float64]
    n_points: int

    @property
    def ratio(self) -> float:
        """Second / first eigenvalue: 0 for a line, near 1 when there is no preferred direction."""
        lam = self.eigenvalues_m2
        return float(lam[1] / lam[0]) if lam[0] > 0 else 1.0


def grasp_axis(
    mask: ArrayLike,
    depth: ArrayLike,
    camera: CameraModel,
    *,
    depth_scale: float | None = None,
    min_points: int = 10,
    outlier_factor: float = 5.0,
    core_share: float = 0.7,
    bin_rel: float = 0.01,
    min_share: float = 0.15,
) -> GraspAxis:
    """The long axis of the object under ``mask`` (H, W) bool, from ``depth`` registered to ``camera``.

    The masked pixels with a reading become camera-frame points (through the lens); background showing
    through the mask is dropped by :func:`nearest_surface` on their depths, then points farther from the
    component-wise median point than ``outlier_factor`` times the median such distance (a uniformly
    sampled bar or plate has max / median = 2; a bar seen end-on at 70-80 degrees crowds its pixels at the
    near end and reaches 4-6, hence the default 5). PCA of the rest
    gives a first axis, refined (three times) by PCA of the points whose projections on it lie in the
    central ``core_share`` of their length (1st to 99th percentile): visible surfaces at the ends that face
    along the axis (a box's end caps) would otherwise tilt it by several degrees. See :class:`GraspAxis`
    for the sign. Raises :class:`InputError` on wrong shapes or when fewer than ``min_points`` remain.
    """
    cam = _check_camera(camera)
    d = _depth_metres(depth, cam, depth_scale)
    m = np.asarray(mask)
    if m.shape != d.shape:
        raise InputError(f"mask must have the depth image's shape {d.shape}, got {m.shape}")
    require_int("min_points", min_points, 3)
    require_float("outlier_factor", outlier_factor, above=0)
    require_float("core_share", core_share, above=0, maximum=1)
    rows, cols = np.nonzero(m.astype(bool) & ~np.isnan(d))
    if len(rows) < min_points:
        raise InputError(
            f"mask has {len(rows)} pixels with a depth reading; grasp_axis needs at least {min_points}"
        )
    z = d[rows, cols]
    keep = nearest_surface(z, bin_rel=bin_rel, min_share=min_share)
    xy = cam.pixel_centre_xy(rows[keep], cols[keep])
    zk = z[keep]
    pts = np.column_stack([xy[:, 0] * zk, xy[:, 1] * zk, zk])
    r = np.linalg.norm(pts - np.median(pts, axis=0), axis=1)
    pts = pts[r <= outlier_factor * np.median(r)]
    if len(pts) < min_points:
        raise InputError(
            f"only {len(pts)} points left after outlier rejection; grasp_axis needs at least {min_points}"
        )
    centroid = pts.mean(axis=0)
    q = pts - centroid
    lam, vec = np.linalg.eigh(q.T @ q / len(q))
    lam = lam[::-1]
    axis = vec[:, -1]
    # Refine on the core: surfaces at the ends that face along the axis (a box's end caps) tilt the
    # axis of the visible surface by several degrees; the central part of the length has none of them.
    for _ in range(3):
        proj = q @ axis
        lo, hi = np.percentile(proj, [1.0, 99.0])
        core = np.abs(proj - (lo + hi) / 2) <= core_share * (hi - lo) / 2
        if int(core.sum()) < min_points:
            break
        qc = pts[core] - pts[core].mean(axis=0)
        axis = np.linalg.eigh(qc.T @ qc)[1][:, -1]
    axis = axis / np.linalg.norm(axis)
    for c in range(3):
        if abs(axis[c]) > 1e-6:
            if axis[c] < 0:
                axis = -axis
            break
    proj = q @ axis
    return GraspAxis(
        centroid_cam=centroid,
        axis_cam=axis,
        extent_m=float(proj.max() - proj.min()),
        eigenvalues_m2=np.clip(lam, 0.0, None),
        n_points=int(len(pts)),
    )


# ------------------------------------------------------------------------------------------------------
# monocular


def distance_from_width(width_px: ArrayLike, object_width_m: ArrayLike, focal_px: ArrayLike) -> Any:
    """Pinhole distance ``z = focal_px * object_width_m / width_px`` (metres along the optical axis).

    Holds for an object of width ``object_width_m`` facing the camera (its width parallel to the image
    plane). Arguments broadcast; a float for scalar inputs, else an array. Raises :class:`InputError`
    unless all are finite and positive.
    """
    try:
        w = np.asarray(width_px, dtype=np.float64)
        W = np.asarray(object_width_m, dtype=np.float64)
        f = np.asarray(focal_px, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"distance_from_width needs numbers: {exc}") from None
    for name, v in (("width_px", w), ("object_width_m", W), ("focal_px", f)):
        if not (np.all(np.isfinite(v)) and np.all(v > 0)):
            raise InputError(f"{name} must be finite and > 0")
    try:
        z = f * W / w
    except ValueError as exc:
        raise InputError(f"width_px, object_width_m and focal_px do not broadcast: {exc}") from None
    return float(z) if z.ndim == 0 else z


def locate_from_width(
    detections: Detections,
    camera: CameraModel,
    object_width_m: ArrayLike,
    *,
    T_base_cam: Transform | None = None,
) -> Detections:
    """Positions of ``detections`` without depth, from the real width of the objects.

    ``object_width_m``: one width for all rows or one per row (N,), metres. The box's width is measured
    between the midpoints of its left and right edges, undistorted through the lens, so ``z =
    object_width_m / (x_right - x_left)`` in normalised coordinates (= ``f * W / w`` for a pinhole
    camera). This is the **z distance, valid for objects facing the camera**; a turned object looks
    narrower and is placed too far. The box centre is back-projected at that z.

    Returns a new :class:`Detections` with ``position_cam`` (N, 3) metres (NaN rows for zero-width
    boxes) and, given ``T_base_cam``, ``position_base``. Raises :class:`InputError` on bad inputs.
    """
    if not isinstance(detections, Detections):
        raise InputError(f"detections must be a robosight Detections, got {type(detections).__name__}")
    cam = _check_camera(camera)
    _check_transform(T_base_cam, "T_base_cam")
    n = len(detections)
    try:
        W = np.broadcast_to(np.asarray(object_width_m, dtype=np.float64), (n,))
    except (TypeError, ValueError):
        raise InputError(
            f"object_width_m must be one width or one per detection ({n}), got {object_width_m!r}"
        ) from None
    if not (np.all(np.isfinite(W)) and np.all(W > 0)):
        raise InputError("object_width_m must be finite and > 0 metres")
    centres = _box_centres(detections.xyxy)
    b = detections.xyxy.astype(np.float64)
    position = np.full((n, 3), np.nan)
    if n:
        left = cam.normalize(np.column_stack([b[:, 0] - 0.5, centres[:, 1]]))
        right = cam.normalize(np.column_stack([b[:, 2] - 0.5, centres[:, 1]]))
        span = right[:, 0] - left[:, 0]
        ok = span > 0
        if ok.any():
            position[ok] = cam.unproject(centres[ok], W[ok] / span[ok])
    columns: dict[str, Any] = {"position_cam": position}
    if T_base_cam is not None:
        columns["position_base"] = T_base_cam.apply(position) if n else np.zeros((0, 3))
    return detections.with_data(**columns)
