"""Pixels <-> rays for an ideal pinhole ``K`` (no distortion; see :class:`robosight.camera.CameraModel`
for lenses), and depth images -> 3-D points. Pixel convention: (0, 0) is the centre of the top-left pixel."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robosight.checks import require_shape
from robosight.errors import InputError


def _check_k(K: ArrayLike) -> NDArray[np.float64]:
    k = np.asarray(K, dtype=np.float64)
    if k.shape != (3, 3) or not np.all(np.isfinite(k)) or not (k[0, 0] > 0 and k[1, 1] > 0):
        raise InputError(
            f"K must be a finite 3x3 intrinsic matrix with positive focal lengths, got shape {k.shape}"
        )
    # pixels_to_rays reads fx, s, cx, fy, cy only while rays_to_pixels multiplies by all of K, so any other
    # bottom row (e.g. a K scaled whole for a resized image) would make the two silently disagree.
    if k[1, 0] != 0 or np.any(k[2] != [0.0, 0.0, 1.0]):
        raise InputError(f"K must have the form [[fx, s, cx], [0, fy, cy], [0, 0, 1]], got {k.tolist()}")
    return k


def pixels_to_rays(uv: ArrayLike, K: ArrayLike) -> NDArray[np.float64]:
    """Pixels (N, 2) -> camera-frame rays (N, 3) with z = 1 (not unit length), through pinhole ``K``.

    ``K^-1 [u, v, 1]`` written out (``y = (v - cy) / fy``, ``x = (u - cx - s y) / fx``), so the result is
    exactly rounded rather than the last bits of a matrix inverse. The one place the library does this:
    :meth:`robosight.camera.CameraModel.pixel_rays` calls it (and handles lenses).
    """
    k = _check_k(K)
    q = np.asarray(uv, dtype=np.float64)
    require_shape("uv", q, ("N", 2))
    y = (q[:, 1] - k[1, 2]) / k[1, 1]
    x = (q[:, 0] - k[0, 2] - k[0, 1] * y) / k[0, 0]
    return np.column_stack([x, y, np.ones(len(q))])


def rays_to_pixels(points_cam: ArrayLike, K: ArrayLike) -> NDArray[np.float64]:
    """Camera-frame points or rays (N, 3) with z > 0 -> pixels (N, 2) through pinhole ``K``."""
    k = _check_k(K)
    p = np.asarray(points_cam, dtype=np.float64)
    require_shape("points", p, ("N", 3))
    if not np.all(p[:, 2] > 0):  # written so that NaN z fails too
        raise InputError("points must be in front of the camera (z > 0, not NaN)")
    h = p @ k.T
    return h[:, :2] / h[:, 2:3]


def depth_to_points(
    depth: NDArray, K: ArrayLike, organized: bool = False
) -> NDArray[np.float64]:
    """Depth image (H, W) float metres along z -> camera-frame points.

    Pixels with depth 0, negative or NaN are "no reading". Returns (M, 3) for the valid pixels in row-major
    order, or with ``organized=True`` an (H, W, 3) array with NaN where there is no reading.
    """
    k = _check_k(K)
    d = np.asarray(depth, dtype=np.float64)
    if d.ndim != 2:
        raise InputError(f"depth must be a 2-D (H, W) image, got shape {d.shape}")
    h, w = d.shape
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    valid = np.isfinite(d) & (d > 0)
    pts = pixels_to_rays(np.column_stack([u.ravel(), v.ravel()]), k).reshape(h, w, 3) * d[..., None]
    if organized:
        pts[~valid] = np.nan
        return pts
    return pts[valid]
