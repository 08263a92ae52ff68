"""Corners of blurred markers by fitting the whole decoded marker, blur included.

Edge-line refinement (:mod:`robosight.markers.refine`) finds each side at the peak of the dark-to-bright
gradient. Under motion blur of a cell or more (3-9 px on a 30 px marker) the step across a side is
wider than the search window and mixes with the neighbouring bits, and the fitted lines move. Once a
marker is decoded its printed pattern is known, so the image can be explained as a whole:

    image(p) ~ a + g . (p - p0) + b * (k_C * S)(p)

``S`` is the pattern (black square, bits, one cell of white quiet zone) seen through the homography of
the four corners and area-sampled on the pixel grid; ``k_C`` is a blur kernel in the image, a straight
motion streak convolved with a Gaussian, parameterised by its 2x2 covariance ``C`` (so that "no
streak" is a smooth point of the model, where a length and an angle would not be); ``a, g, b`` are the
lighting. Gauss-Newton adjusts the eight corner coordinates, ``C`` and the lighting, using only pixels
whose blurred value depends on the known pattern (not on the unknown background beyond the quiet zone).
A symmetric kernel leaves the pose at mid-exposure where it is, so the corners are those of that pose.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any, cast

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.camera import CameraModel
from robosight.markers.decode import square_to_quads

#: Cells wider than this (pixels) are fitted in a shrunk image (see :func:`align_markers`).
MAX_CELL_PX = 6.0
_SS = 2  # supersampling of the rendered pattern per pixel and axis
_TEXELS = 8  # texels per cell of the high-resolution pattern


def motion_blur_kernel(length_px: float, angle_rad: float, samples_per_px: int = 16) -> NDArray[np.float32]:
    """The point-spread function of a straight motion streak ``length_px`` long at ``angle_rad``
    (0 = +u, image pixels), as an odd-sized ``(k, k)`` float32 kernel that sums to 1 and is exactly
    point-symmetric about its centre pixel (``kernel[::-1, ::-1] == kernel``).

    The streak is sampled at ``samples_per_px`` points per pixel, placed symmetrically about 0, and each
    point is splatted bilinearly onto the pixel grid: the box along the streak applied to the linearly
    interpolated image, so sub-pixel lengths and any direction are antialiased. Length 0 gives the 1x1
    identity kernel. Raises ``ValueError`` on a negative or non-finite length.
    """
    if not (np.isfinite(length_px) and length_px >= 0):
        raise ValueError(f"motion blur length must be a finite number >= 0 px, got {length_px!r}")
    if length_px == 0:
        return np.ones((1, 1), np.float32)
    half = int(np.ceil(length_px / 2)) + 1
    size = 2 * half + 1
    n = max(2, int(np.ceil(length_px * samples_per_px)))
    s = ((np.arange(n) + 0.5) / n - 0.5) * length_px  # symmetric about 0: s[k] = -s[n-1-k]
    u = half + s * np.cos(angle_rad)
    v = half + s * np.sin(angle_rad)
    u0, v0 = np.floor(u).astype(np.intp), np.floor(v).astype(np.intp)
    fu, fv = u - u0, v - v0
    idx = np.concatenate([v0 * size + u0, v0 * size + u0 + 1, (v0 + 1) * size + u0, (v0 + 1) * size + u0 + 1])
    wgt = np.concatenate([(1 - fu) * (1 - fv), fu * (1 - fv), (1 - fu) * fv, fu * fv])
    k = np.bincount(idx, wgt, size * size).reshape(size, size)
    k = 0.5 * (k + k[::-1, ::-1])  # floor() rounding can break the mirror symmetry by ~1e-16
    return (k / k.sum()).astype(np.float32)


def blur_kernel_from_covariance(C: NDArray[np.float64]) -> NDArray[np.float32]:
    """A motion streak plus Gaussian with covariance ``C`` (2x2, px^2): the streak lies along the major
    axis with length ``sqrt(12 (l1 - l2))`` (a box of length L has variance L^2 / 12), the Gaussian has
    variance ``l2`` (at least 0.05 px^2)."""
    a, b, d = float(C[0, 0]), 0.5 * float(C[0, 1] + C[1, 0]), float(C[1, 1])
    mean, diff = 0.5 * (a + d), float(np.hypot(0.5 * (a - d), b))
    l1, l2 = max(mean + diff, 0.05), max(mean - diff, 0.05)
    angle = 0.5 * float(np.arctan2(2.0 * b, a - d))  # direction of the major axis
    k = motion_blur_kernel(float(np.sqrt(12.0 * max(l1 - l2, 0.0))), angle)
    sigma = float(np.sqrt(l2))
    r = int(np.ceil(3 * sigma))
    pad = cv2.copyMakeBorder(k, r, r, r, r, cv2.BORDER_CONSTANT, value=0.0)
    return cast(NDArray[np.float32],
                cv2.GaussianBlur(pad, (2 * r + 1, 2 * r + 1), sigma, borderType=cv2.BORDER_CONSTANT))


@lru_cache(maxsize=256)
def _pattern(bits: bytes, cells: int) -> NDArray[np.float32]:
    """The pattern at ``_TEXELS`` per cell with one white quiet-zone cell and two more cells of padding."""
    img = np.frombuffer(bits, np.uint8).reshape(cells, cells).astype(np.float32) / 255.0
    pat = np.pad(img, 3, constant_values=1.0)  # quiet zone (1 cell) + 2 cells of padding
    return cast(NDArray[np.float32], np.kron(pat, np.ones((_TEXELS, _TEXELS), np.float32)))


@dataclass(frozen=True)
class AlignResult:
    """Per marker: fitted corners (N, 4, 2), blur covariance (N, 2, 2) px^2, residual RMS (N,) as a
    fraction of the pattern's black-to-white contrast, and whether the fit was accepted (N,)."""

    corners: NDArray[np.float64]
    blur_cov: NDArray[np.float64]
    rms: NDArray[np.float64]
    ok: NDArray[np.bool_]


def align_markers(
    gray: NDArray[Any],
    corners_px: NDArray[np.float64],
    ids: NDArray[Any],
    dictionary: cv2.aruco.Dictionary,
    camera: CameraModel | None = None,
    iterations: int = 8,
    max_shift_px: float = 4.0,
    max_residual: float = 0.15,
) -> AlignResult:
    """Fit each decoded marker (corners (N, 4, 2) TL, TR, BR, BL in distorted pixels, ``ids`` (N,)) to
    the image as described in the module docstring. A marker whose fit fails, leaves the image, moves a
    corner more than ``max_shift_px`` or leaves a residual RMS above ``max_residual`` of its contrast
    (the pattern does not explain the image: another id, an occlusion) keeps its input corners (``ok``
    False). On renders, fits of the right pattern leave 0.02-0.035 of the contrast, sharp or blurred,
    and the pattern of another id 0.5.

    With ``camera`` (and lens distortion), the pattern's homography is one of the ideal pinhole image
    and every pixel is looked up through the lens: a homography of the raw pixels would bend the
    marker's sides by a fraction of a pixel, enough to tip the balance between the two poses a square
    allows (:class:`~robosight.markers.ambiguity.AmbiguityResolver`). A marker whose cells are wider
    than ``MAX_CELL_PX`` is fitted in an image shrunk by a power of two (area averaging) until they are
    not: the cost grows with the marker's area, the precision with the cell size does not, and the
    blur shrinks by the same factor."""
    c = np.asarray(corners_px, np.float64).reshape(-1, 4, 2)
    n = len(c)
    out = c.copy()
    cov = np.zeros((n, 2, 2))
    rms = np.full(n, np.nan)
    ok = np.zeros(n, bool)
    levels = {1: np.ascontiguousarray(gray, dtype=np.float32)}
    cells = int(dictionary.markerSize) + 2
    lens = camera if camera is not None and camera.has_distortion else None
    if lens is not None and (lens.width, lens.height) != (gray.shape[1], gray.shape[0]):
        lens = None  # another size: the caller's problem (the detector checks it), fit raw pixels
    ideal = c if lens is None else lens.ideal_pixels_fast(c.reshape(-1, 2)).reshape(c.shape)
    side = np.linalg.norm(c - np.roll(c, -1, axis=1), axis=2).mean(axis=1)
    for k in range(n):
        s = 1
        while side[k] / (cells * s) > MAX_CELL_PX and min(levels[s].shape) >= 128:
            if 2 * s not in levels:
                h, w = levels[s].shape
                levels[2 * s] = cast(NDArray[np.float32],
                                     cv2.resize(levels[s], (w // 2, h // 2), interpolation=cv2.INTER_AREA))
            s *= 2
        bits = cv2.aruco.generateImageMarker(dictionary, int(ids[k]), cells)
        fit = _fit_one(levels[s], s, c[k], ideal[k], lens, _pattern(bits.tobytes(), cells), cells, iterations)
        if fit is None:
            continue
        q_ideal, C, r = fit
        q = q_ideal if lens is None else lens.distort_ideal_pixels(q_ideal)
        if np.all(np.isfinite(q)) and np.linalg.norm(q - c[k], axis=1).max() <= max_shift_px * s and r <= max_residual:
            out[k], cov[k], rms[k], ok[k] = q, C * s * s, r, True
    return AlignResult(out, cov, rms, ok)


def _fit_one(img, s, quad_px, quad_ideal, lens, tex, cells, iterations, blur_iterations=2):
    """Gauss-Newton on one marker in image ``img`` (the frame shrunk by ``s``). ``quad_ideal``: the
    corners in full-resolution ideal pixels (= raw pixels without ``lens``), which the fit moves; the
    patch of ``img`` around ``quad_px`` is looked up through the lens once. Returns the fitted ideal
    corners, the blur covariance (pixels of ``img``) and the relative residual, or None."""
    h, w = img.shape
    q = quad_ideal.copy()
    C = np.eye(2)
    side = float(np.linalg.norm(quad_px - np.roll(quad_px, -1, axis=0), axis=1).mean()) / s
    # One patch for every iteration: the quiet zone's outline plus room for the longest streak (15 px).
    H = square_to_quads(q[None])[0] @ np.diag([1.0 / cells, 1.0 / cells, 1.0])  # pattern cells -> ideal px
    outline_ideal = _apply(H, _QUIET_OUTLINE * (cells + 2) - 1.0)
    outline = outline_ideal if lens is None else lens.distort_ideal_pixels(outline_ideal)
    outline = (outline - 0.5 * (s - 1)) / s  # pixels of img: full = s * shrunk + (s - 1) / 2
    u0, v0 = int(np.floor(outline[:, 0].min())) - 10, int(np.floor(outline[:, 1].min())) - 10
    u1, v1 = int(np.ceil(outline[:, 0].max())) + 11, int(np.ceil(outline[:, 1].max())) + 11
    if u0 < 0 or v0 < 0 or u1 > w or v1 > h or (u1 - u0) * (v1 - v0) > 250_000:
        return None
    pw, ph = u1 - u0, v1 - v0
    patch = img[v0:v1, u0:u1].ravel().astype(np.float64)
    # Full-resolution ideal coordinates of every pixel centre and of every supersample of the patch.
    ss = _SS
    jj, ii = np.meshgrid(np.arange(pw * ss), np.arange(ph * ss))
    sub = np.column_stack([(u0 + (jj.ravel() + 0.5) / ss - 0.5), (v0 + (ii.ravel() + 0.5) / ss - 0.5)])
    jj, ii = np.meshgrid(np.arange(pw), np.arange(ph))
    centres = np.column_stack([u0 + jj.ravel(), v0 + ii.ravel()]).astype(np.float64)
    sub_ideal, px_ideal = (_to_ideal(lens, s * p + 0.5 * (s - 1)) for p in (sub, centres))
    sub_h = np.vstack([sub_ideal.T, np.ones(len(sub_ideal))])
    px_h = np.vstack([px_ideal.T, np.ones(len(px_ideal))])
    r_now, b = float("nan"), 0.0
    for it in range(iterations):
        if it:
            H = square_to_quads(q[None])[0] @ np.diag([1.0 / cells, 1.0 / cells, 1.0])
        Hinv = np.linalg.inv(H)
        kern = blur_kernel_from_covariance(C)
        S = _render(tex, Hinv, sub_h, pw, ph)
        B = cv2.filter2D(S, -1, kern, borderType=cv2.BORDER_REPLICATE)
        fit_blur = it < blur_iterations
        # Pixels whose blurred value depends only on the pattern: the kernel, centred there, lies inside
        # the quiet zone's outline (less half a pixel for the pixel's own footprint).
        X = Hinv @ px_h
        X = X[:2] / X[2]  # pattern coordinates (cells) of each pixel centre
        inset = 0.5 * s * cells / max(side * s, 1e-9)  # half a pixel, in cells
        known = ((X > -1.0 + inset) & (X < cells + 1.0 - inset)).all(axis=0).reshape(ph, pw).astype(np.uint8)
        support = (kern > 1e-3 * kern.max()).astype(np.uint8)  # erosion by the kernel's footprint
        m = cv2.erode(known, support, borderType=cv2.BORDER_CONSTANT, borderValue=0).ravel().astype(bool)
        if m.sum() < 8 * cells * cells:
            return None
        obs = patch[m]
        b_flat = B.ravel()[m].astype(np.float64)
        pu, pv = centres[m, 0], centres[m, 1]
        du, dv = (pu - pu.mean()) / side, (pv - pv.mean()) / side
        # Lighting by linear least squares on the current geometry (a, gu, gv, b).
        A = np.column_stack([np.ones_like(b_flat), du, dv, b_flat])
        light, *_ = np.linalg.lstsq(A, obs, rcond=None)
        resid = obs - A @ light
        b = float(light[3])
        if b < 5.0:  # no contrast between the pattern's black and white: not this marker
            return None
        r_now = float(np.sqrt(np.mean(resid**2)))
        # d(model)/d(corner): the point at fixed pattern coordinates moves by dH(x)/dq in the ideal
        # image, and (to first order, which is all Gauss-Newton's steps need) by that over s in img.
        gy_, gx_ = np.gradient(B)
        gx, gy = gx_.ravel()[m].astype(np.float64), gy_.ravel()[m].astype(np.float64)
        Xm = np.vstack([X[:, m], np.ones(int(m.sum()))])
        eps = 0.05
        Hs = square_to_quads(q[None] + eps * _UNIT_MOVES) @ np.diag([1.0 / cells, 1.0 / cells, 1.0])
        P = Hs @ Xm  # (8, 3, M)
        p0 = px_ideal[m]
        dpu = (P[:, 0] / P[:, 2] - p0[:, 0]) / (eps * s)
        dpv = (P[:, 1] / P[:, 2] - p0[:, 1]) / (eps * s)
        nb = 3 if fit_blur else 0
        J = np.empty((len(obs), 8 + nb + 4))
        J[:, :8] = (-b * (gx * dpu + gy * dpv)).T
        # d(model)/d(C) by finite differences of the blurred pattern (the first iterations only: the
        # blur settles fast, the corners then need a few cheaper steps).
        for j, (a_, b_) in enumerate(((0, 0), (0, 1), (1, 1))[:nb]):
            dC = np.zeros((2, 2))
            dC[a_, b_] = dC[b_, a_] = 0.5
            # Odd-sized kernels are centred by filter2D whatever their size: no padding to match.
            Bj = cv2.filter2D(S, -1, blur_kernel_from_covariance(C + dC), borderType=cv2.BORDER_REPLICATE)
            J[:, 8 + j] = b * (Bj.ravel()[m] - b_flat) / 0.5
        J[:, 8 + nb:] = A
        JtJ = J.T @ J
        step = np.linalg.solve(JtJ + 1e-3 * np.diag(np.diag(JtJ) + 1e-9), J.T @ resid)
        if not np.all(np.isfinite(step)):
            return None
        dq = np.clip(step[:8].reshape(4, 2), -1.5 * s, 1.5 * s)  # full-resolution pixels, like q
        q = q + dq
        if fit_blur:
            C = C + np.array([[step[8], step[9]], [step[9], step[10]]])
            # Keep C a valid covariance (eigenvalues 0.05 .. (length 15 px)^2 / 12).
            lam, e = np.linalg.eigh(0.5 * (C + C.T))
            C = (e * np.clip(lam, 0.05, 18.0)) @ e.T
        elif np.abs(dq).max() < 0.005 * s:
            break
    return q, C, r_now / max(b, 1e-9)


def _to_ideal(lens: CameraModel | None, uv: NDArray[np.float64]) -> NDArray[np.float64]:
    return uv if lens is None else lens.ideal_pixels_fast(uv)


_UNIT_MOVES = np.eye(8).reshape(8, 4, 2)  # each corner coordinate moved alone
_QUIET_OUTLINE = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])


def _apply(H: NDArray[np.float64], x: NDArray[np.float64]) -> NDArray[np.float64]:
    p = H @ np.vstack([x.T, np.ones(len(x))])
    return (p[:2] / p[2]).T


def _render(tex, Hinv, sub_h, pw, ph):
    """The pattern area-sampled on a (ph, pw) patch: ``sub_h`` (3, ph * SS * pw * SS) holds the ideal
    coordinates (homogeneous) of every supersample, row by row; ``Hinv`` maps them to pattern cells;
    pattern coordinate x (cells) is texel x * TEXELS + 3 * TEXELS - 0.5 of the padded pattern."""
    X = Hinv @ sub_h
    tx = (X[0] / X[2] * _TEXELS + 3 * _TEXELS - 0.5).astype(np.float32).reshape(ph * _SS, pw * _SS)
    ty = (X[1] / X[2] * _TEXELS + 3 * _TEXELS - 0.5).astype(np.float32).reshape(ph * _SS, pw * _SS)
    hi = cv2.remap(tex, tx, ty, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=1.0)
    return cv2.resize(hi, (pw, ph), interpolation=cv2.INTER_AREA)
