"""Sub-pixel marker corners from edge lines: each side of the quad is located along its normal at the
peak of the dark-to-bright image gradient, fitted as a straight line in the *undistorted* image, and
adjacent lines are intersected. OpenCV's unrefined corners sit about 0.5 px inside the true edges (its
contours run through the centres of the dark boundary pixels); this removes that bias and most noise.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.camera import CameraModel

# Sample positions along each side (away from the corners) and across it (scaled by the half-window).
# 16 along from 0.12 to 0.88: corner RMSE on the video-speed scenes 0.065/0.058 px against 0.068/0.062
# with 12 (seeds 1 and 2; the bench reports seed 0); more lines average more pixel noise. Not nearer the
# corners: from 0.08 the lines there reach the adjacent side's edge, a bias that repeats from frame to
# frame and that tripled the demo's mirrored poses (52 -> 142-159, also with 20 or 24 lines). 21 across
# are needed: with 11 the centroid's sampling phase biases the corners of slowly moving markers
# consistently from frame to frame (demo: 175 mirrored poses instead of 52).
_ALONG = np.linspace(0.12, 0.88, 16)
_ACROSS = np.linspace(-1.0, 1.0, 21)
_MID = (0.5 * (_ACROSS[1:] + _ACROSS[:-1])).astype(np.float32)  # positions of the derivative samples
_NEXT = [1, 2, 3, 0]  # corner k+1 (the end of side k)
_PREV = [3, 0, 1, 2]  # corner k-1
_MIN_LINES = 5  # usable sample lines a side needs

_KERNELS: list[Any] = []  # [module or None], filled on first use


def compiled_kernels() -> Any:
    """The numba kernels of :mod:`robosight.markers.edge_kernels` (the ``fast`` extra), or None where
    numba is not installed (the NumPy path gives the same corners, 3-4x slower for a few markers)."""
    if not _KERNELS:
        try:
            from robosight.markers import edge_kernels
        except ImportError:
            edge_kernels = None  # type: ignore[assignment]
        _KERNELS.append(edge_kernels)
    return _KERNELS[0]


def refine_corners_edges(
    gray: NDArray[Any],
    corners_px: NDArray[np.float64],
    cells_per_side: int,
    camera: CameraModel | None = None,
    iterations: int = 2,
    max_shift_px: float = 3.0,
    initial_offset_px: float = 0.5,
    compiled: bool = True,
) -> NDArray[np.float64]:
    """Refine (N, 4, 2) marker corners (distorted pixels, TL, TR, BR, BL) in grey image ``gray``.

    ``cells_per_side``: marker bits plus the two border cells (8 for 6x6). With ``camera``, sides are
    fitted as straight lines after undistortion (exact for a lens with distortion); without, in raw
    pixels. The search window across each
    side is 0.4 cell (clipped to 0.75-3 px) so that it never reaches the next bit edge. A marker whose fit
    fails or moves a corner more than ``max_shift_px`` keeps its input corners.

    ``initial_offset_px`` first moves every side outwards by that much: OpenCV's contour corners sit
    ~0.5 px inside the true edges, and starting the search window centred on the edge removes the
    truncation bias of the gradient centroid in few iterations. Pass 0 for corners from other sources.

    ``compiled``: use the numba kernels where the ``fast`` extra is installed (same corners to float
    rounding; False forces the NumPy path).
    """
    c = np.asarray(corners_px, dtype=np.float64).reshape(-1, 4, 2)
    if len(c) == 0:
        return c.copy()
    img = np.ascontiguousarray(gray)  # uint8: remap's 8-bit rounding is far below sensor noise
    lens = camera if camera is not None and camera.has_distortion else None
    field = lens.ideal_correction_field() if lens is not None else None
    k = compiled_kernels() if compiled else None
    if k is not None:
        z = k.to_complex(c, float(initial_offset_px))
        ok = np.ones(len(c), dtype=bool)
        for _ in range(iterations):
            corner, valid = _one_pass_compiled(k, img, z, lens, field, cells_per_side)
            k.accept(z, corner, valid, ok)
        return k.finish(c, z, ok, float(max_shift_px))
    out = c.copy()
    start = offset_sides(c, initial_offset_px) if initial_offset_px else c
    # Points as complex numbers u + iv: half the array operations of separate coordinates, which is
    # what a pass costs for the few markers of a video frame.
    z = start[..., 0] + 1j * start[..., 1]
    ok = np.ones(len(c), dtype=bool)
    for _ in range(iterations):
        new, valid = _one_pass(img, z, lens, field, cells_per_side)
        ok &= valid
        z = np.where(valid[:, None], new, z)
    cur = np.stack([z.real, z.imag], axis=-1)
    shift = np.linalg.norm(cur - c, axis=2).max(axis=1)
    ok &= shift <= max_shift_px
    out[ok] = cur[ok]
    return out


def offset_sides(c: NDArray[np.float64], d: float) -> NDArray[np.float64]:
    """Move every side of each (N, 4, 2) quad (TL, TR, BR, BL, y down) outwards by ``d`` px (inwards for
    ``d`` < 0); corners move along the bisectors."""
    e = c[:, _NEXT] - c
    e /= np.maximum(np.linalg.norm(e, axis=2, keepdims=True), 1e-9)
    n_next = np.stack([e[..., 1], -e[..., 0]], axis=-1)  # outward normal of the side leaving corner k
    n_prev = n_next[:, _PREV]  # ... of the side arriving at corner k
    denom = 1.0 + (n_prev * n_next).sum(axis=-1, keepdims=True)
    return c + d * (n_prev + n_next) / np.maximum(denom, 1e-3)


def _sides(z):
    """Sides of quads ``z`` (N, 4) complex: ``edge`` k from corner k to k+1, its length, and its
    outward unit normal (the edge turned by -90 deg, image y down)."""
    edge = z[:, _NEXT] - z
    length = np.abs(edge)
    return edge, length, -1j * edge / np.maximum(length, 1e-9)


def _sample_across(img, z, edge, step, along, across):
    """Grey levels on lines across every side: at fractions ``along`` (A,) of each side, at ``across``
    (K,) times ``step`` (N, 4) complex, the normal scaled to the half-window. Returns the points on the
    sides (N, 4, A) complex and the samples (N, 4, A, K) float32 (bilinear)."""
    n = len(z)
    base = z[:, :, None] + along * edge[:, :, None]
    pts = base[..., None] + step[:, :, None, None] * across
    # remap wants maps under 32767 in each dimension: one row per side, its samples along the columns.
    vals = cv2.remap(img, pts.real.astype(np.float32).reshape(n * 4, -1), pts.imag.astype(np.float32).reshape(n * 4, -1),
                     cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return base, vals.reshape(n, 4, len(along), len(across)).astype(np.float32)


def _one_pass(img, z, camera, field, cells_per_side):
    """One pass of the edge fit on quads ``z`` (N, 4) complex (u + iv). ``camera``: a lens with
    distortion (sides are fitted in its ideal pinhole image, through its correction ``field``), or None."""
    n = len(z)
    edge, length, nrm = _sides(z)
    half = np.minimum(np.maximum(length.mean(axis=1) * (0.4 / cells_per_side), 0.75), 3.0)  # (N,) px
    base, vals = _sample_across(img, z, edge, half[:, None] * nrm, _ALONG, _ACROSS)
    d = vals[..., 1:] - vals[..., :-1]  # derivative outward, (N,4,A,K-1)
    w = np.maximum(d, 0.0)
    w *= w
    wsum = w.sum(axis=-1)
    good = (wsum > 0) & (vals[..., -1] - vals[..., 0] > 10.0)
    shift = np.where(good, (w @ _MID) / np.where(good, wsum, 1.0), 0.0) * half[:, None, None]
    e = base + shift * nrm[:, :, None]  # (N,4,A) edge points
    # Straight lines live in the undistorted image; fit there (in pixels of the ideal pinhole camera).
    if field is not None:
        # Outside the image the correction is unknown here: NaN, and that marker keeps its corners.
        fix = cv2.remap(field, e.real.astype(np.float32).reshape(n * 4, -1),
                        e.imag.astype(np.float32).reshape(n * 4, -1), cv2.INTER_LINEAR,
                        borderMode=cv2.BORDER_CONSTANT, borderValue=(np.nan, np.nan))
        e = e + (fix[..., 0] + 1j * fix[..., 1]).reshape(e.shape)
    wts = np.sqrt(wsum) * good
    wn = wts.sum(axis=-1)
    valid = (good.sum(axis=-1) >= _MIN_LINES).all(axis=1)
    mean = (wts * e).sum(axis=-1) / np.where(wn > 0, wn, 1.0)  # weighted centroid of each side (N,4)
    dz = e - mean[..., None]
    s2 = (wts * dz * dz).sum(axis=-1)  # sum w (dx + i dy)^2: its half-angle is the side's direction
    u = np.sqrt(s2 / np.maximum(np.abs(s2), 1e-30))  # unit direction (either sign: a line)
    # Corner k: where side k-1 (mean m1, direction u1) meets side k: m1 + t1 u1 = m + t u.
    m1, u1 = mean[:, _PREV], u[:, _PREV]
    den = (np.conj(u) * u1).imag  # cross(u, u1)
    valid &= (np.abs(den) > 1e-3).all(axis=1)
    t = (np.conj(m1 - mean) * u1).imag / np.where(np.abs(den) > 1e-3, den, 1.0)
    corner = mean + t * u
    valid &= np.isfinite(corner).all(axis=1)
    return _back_to_image(z, corner, valid, camera)


def _one_pass_compiled(k, img, z, camera, field, cells_per_side):
    """:func:`_one_pass` through the compiled kernels ``k``: the same quantities, one call per step.
    Returns the corners in image pixels (N, 4) complex and their validity (N,)."""
    half = k.fit_half_window(z, float(cells_per_side))
    mx, my, base, nrm = k.sample_points(z, _ALONG, _ACROSS, half)
    vals = cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    e, wts, count = k.edge_points(vals, base, nrm, half, _MID64)
    if field is not None:
        ex, ey = k.to_maps(e)
        fix = cv2.remap(field, ex, ey, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=(np.nan, np.nan))
        e = k.add_correction(e, fix)
    corner, valid = k.intersect_sides(e, wts, count, _MIN_LINES)
    if camera is None or not valid.any():
        return corner, valid
    dist = camera.dist
    if camera.model != "fisheye" and dist.size <= 12 and camera.K[0, 1] == 0:
        return k.distort_pinhole(corner, camera.fx, camera.fy, camera.cx, camera.cy, _padded(dist)), valid
    return _back_to_image(corner, corner, valid, camera)


def _padded(dist):
    out = np.zeros(12)
    out[: dist.size] = dist.ravel()
    return out


def _back_to_image(z, corner, valid, camera):
    """Quads ``z`` with the valid ones replaced by ``corner`` (ideal pixels where ``camera`` has a
    lens: distorted back to the image)."""
    out = z.copy()
    if not valid.any():
        return out, valid
    if camera is None:
        out[valid] = corner[valid]
        return out, valid
    cv_ = corner[valid].ravel()
    uv = camera.distort_ideal_pixels(np.column_stack([cv_.real, cv_.imag]))
    out[valid] = (uv[:, 0] + 1j * uv[:, 1]).reshape(-1, 4)
    return out, valid


_MID64 = _MID.astype(np.float64)
_W_ALONG = np.linspace(0.2, 0.8, 5)
_W_ACROSS = np.linspace(-1.0, 1.0, 21)


def edge_width_px(gray: NDArray[Any], corners_px: NDArray[np.float64], cells_per_side: int,
                  compiled: bool = True) -> NDArray[np.float64]:
    """The widest of the four sides' edge widths of each (N, 4, 2) quad, pixels (N,).

    A side's width is the dark-to-bright step across it divided by its steepest slope (the length of a
    linear ramp with the same step and slope): ~1.5-2.5 px for a sharp, slightly defocused edge, about
    the streak length for a side across the direction of motion blur. Sampled over one cell (at least
    5 px) on either side of the edge, at 5 places along each side; the median over places is kept."""
    c = np.asarray(corners_px, dtype=np.float64).reshape(-1, 4, 2)
    n = len(c)
    if n == 0:
        return np.zeros(0)
    z = c[..., 0] + 1j * c[..., 1]
    edge, length, nrm = _sides(z)
    half = np.maximum(length.mean(axis=1) / cells_per_side, 5.0)
    k = compiled_kernels() if compiled else None
    if k is not None:
        mx, my, _, _ = k.sample_points(z, _W_ALONG, _W_ACROSS, half)
        vals32 = cv2.remap(np.ascontiguousarray(gray), mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return k.edge_widths(vals32, n, len(_W_ALONG), len(_W_ACROSS), half * (_W_ACROSS[1] - _W_ACROSS[0]))
    _, vals = _sample_across(np.ascontiguousarray(gray), z, edge, half[:, None] * nrm, _W_ALONG, _W_ACROSS)
    d = np.maximum(vals[..., 1:] - vals[..., :-1], 0.0)
    width = d.sum(axis=-1) / np.maximum(d.max(axis=-1), 1e-6) * (half * (_W_ACROSS[1] - _W_ACROSS[0]))[:, None, None]
    return np.median(width, axis=2).max(axis=1)
