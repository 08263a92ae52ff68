"""Compiled kernels of the edge fit (:mod:`robosight.markers.refine`), for the ``fast`` extra (numba).

The edge fit of the few markers of a video frame is a few thousand numbers: as NumPy it is ~80 array
operations per pass whose fixed cost, not the arithmetic, is the time (~0.3 ms per pass). These loops
compute the same quantities in one call each; the image samples still come from ``cv2.remap`` (the
same bilinear samples as the NumPy path), so both paths agree to float rounding (tested).

Import this module only through :func:`robosight.markers.refine.compiled_kernels`, which returns None
where numba is not installed. Compiled on first use and cached beside this file.
"""

from __future__ import annotations

import math

import numba
import numpy as np

_NEXT = (1, 2, 3, 0)
_PREV = (3, 0, 1, 2)


@numba.njit(cache=True, nogil=True)
def sample_points(z, along, across, half):  # pragma: no cover - compiled
    """Sample positions across every side of quads ``z`` (N, 4) complex: at fractions ``along`` (A,)
    of each side and ``across`` (K,) times ``half`` (N,) px along its outward normal. Returns the maps
    for ``cv2.remap`` (N*4, A*K) float32 (x, y), the points on the sides (N, 4, A) complex and the
    outward unit normals (N, 4) complex."""
    n, na, nk = z.shape[0], along.shape[0], across.shape[0]
    mx = np.empty((n * 4, na * nk), np.float32)
    my = np.empty((n * 4, na * nk), np.float32)
    base = np.empty((n, 4, na), np.complex128)
    nrm = np.empty((n, 4), np.complex128)
    for i in range(n):
        for s in range(4):
            e = z[i, _NEXT[s]] - z[i, s]
            ln = max(abs(e), 1e-9)
            nv = -1j * e / ln
            nrm[i, s] = nv
            st = half[i] * nv
            for a in range(na):
                b = z[i, s] + along[a] * e
                base[i, s, a] = b
                for k in range(nk):
                    p = b + across[k] * st
                    mx[i * 4 + s, a * nk + k] = p.real
                    my[i * 4 + s, a * nk + k] = p.imag
    return mx, my, base, nrm


@numba.njit(cache=True, nogil=True)
def fit_half_window(z, cells_per_side):  # pragma: no cover - compiled
    """Half-window across the sides of each quad: 0.4 cell, clipped to 0.75-3 px (N,)."""
    n = z.shape[0]
    half = np.empty(n)
    for i in range(n):
        m = 0.0
        for s in range(4):
            m += abs(z[i, _NEXT[s]] - z[i, s])
        half[i] = min(max(0.25 * m * (0.4 / cells_per_side), 0.75), 3.0)
    return half


@numba.njit(cache=True, nogil=True)
def edge_points(vals, base, nrm, half, mid):  # pragma: no cover - compiled
    """Edge points at the centroid of the squared positive derivative across each sample line.

    ``vals`` (N*4, A*K) float32 samples; returns the points (N, 4, A) complex, their weights (N, 4, A)
    (sqrt of the summed squared derivative; 0 where the line shows no dark-to-bright step of more than
    10 DN) and the number of usable lines per side (N, 4)."""
    n, na = base.shape[0], base.shape[2]
    nk = mid.shape[0] + 1
    pts = np.empty((n, 4, na), np.complex128)
    wts = np.zeros((n, 4, na))
    count = np.zeros((n, 4), np.int64)
    for i in range(n):
        for s in range(4):
            row = i * 4 + s
            for a in range(na):
                o = a * nk
                wsum = 0.0
                wmid = 0.0
                for k in range(nk - 1):
                    d = max(float(vals[row, o + k + 1]) - float(vals[row, o + k]), 0.0)
                    w = d * d
                    wsum += w
                    wmid += w * mid[k]
                good = wsum > 0 and float(vals[row, o + nk - 1]) - float(vals[row, o]) > 10.0
                shift = wmid / wsum * half[i] if good else 0.0
                pts[i, s, a] = base[i, s, a] + shift * nrm[i, s]
                if good:
                    wts[i, s, a] = math.sqrt(wsum)
                    count[i, s] += 1
    return pts, wts, count


@numba.njit(cache=True, nogil=True)
def intersect_sides(pts, wts, count, min_lines):  # pragma: no cover - compiled
    """Fit each side's weighted line through its edge points (the half-angle of sum w dz^2 is its
    direction) and intersect adjacent sides. Returns corners (N, 4) complex and validity (N,): at
    least ``min_lines`` usable lines on every side, sides not parallel, corners finite."""
    n, na = pts.shape[0], pts.shape[2]
    mean = np.empty((n, 4), np.complex128)
    u = np.empty((n, 4), np.complex128)
    corner = np.empty((n, 4), np.complex128)
    valid = np.ones(n, np.bool_)
    for i in range(n):
        for s in range(4):
            if count[i, s] < min_lines:
                valid[i] = False
            wn = 0.0
            acc = 0j
            for a in range(na):
                wn += wts[i, s, a]
                acc += wts[i, s, a] * pts[i, s, a]
            m = acc / (wn if wn > 0 else 1.0)
            s2 = 0j
            for a in range(na):
                dz = pts[i, s, a] - m
                s2 += wts[i, s, a] * dz * dz
            mean[i, s] = m
            u[i, s] = np.sqrt(s2 / max(abs(s2), 1e-30))
        for s in range(4):
            p = _PREV[s]
            den = (np.conj(u[i, s]) * u[i, p]).imag
            if not abs(den) > 1e-3:
                valid[i] = False
                den = 1.0
            t = (np.conj(mean[i, p] - mean[i, s]) * u[i, p]).imag / den
            c = mean[i, s] + t * u[i, s]
            if not (math.isfinite(c.real) and math.isfinite(c.imag)):
                valid[i] = False
            corner[i, s] = c
    return corner, valid


@numba.njit(cache=True, nogil=True)
def edge_widths(vals, n, na, nk, step):  # pragma: no cover - compiled
    """Widest side's median edge width of each quad (see :func:`robosight.markers.refine.edge_width_px`)
    from samples ``vals`` (N*4, A*K) float32; ``step`` (N,) px between samples."""
    out = np.zeros(n)
    widths = np.empty(na)
    for i in range(n):
        best = -np.inf
        for s in range(4):
            row = i * 4 + s
            for a in range(na):
                o = a * nk
                tot = 0.0
                peak = 0.0
                for k in range(nk - 1):
                    d = max(float(vals[row, o + k + 1]) - float(vals[row, o + k]), 0.0)
                    tot += d
                    peak = max(peak, d)
                widths[a] = tot / max(peak, 1e-6) * step[i]
            best = max(best, np.median(widths))
        out[i] = best
    return out


@numba.njit(cache=True, nogil=True)
def to_complex(c, offset):  # pragma: no cover - compiled
    """Quads (N, 4, 2) as (N, 4) complex, every side moved outwards by ``offset`` px (corners along
    the bisectors, as :func:`robosight.markers.refine.offset_sides`)."""
    n = c.shape[0]
    z = np.empty((n, 4), np.complex128)
    for i in range(n):
        for s in range(4):
            z[i, s] = complex(c[i, s, 0], c[i, s, 1])
    if offset == 0.0:
        return z
    out = np.empty_like(z)
    for i in range(n):
        for s in range(4):
            en = z[i, _NEXT[s]] - z[i, s]
            ep = z[i, s] - z[i, _PREV[s]]
            en = en / max(abs(en), 1e-9)
            ep = ep / max(abs(ep), 1e-9)
            n_next = complex(en.imag, -en.real)  # outward normal of the side leaving corner s
            n_prev = complex(ep.imag, -ep.real)
            denom = 1.0 + n_prev.real * n_next.real + n_prev.imag * n_next.imag
            out[i, s] = z[i, s] + offset * (n_prev + n_next) / max(denom, 1e-3)
    return out


@numba.njit(cache=True, nogil=True)
def to_maps(e):  # pragma: no cover - compiled
    """Points (N, 4, A) complex as ``cv2.remap`` maps (N*4, A) float32 (x, y)."""
    n, na = e.shape[0], e.shape[2]
    mx = np.empty((n * 4, na), np.float32)
    my = np.empty((n * 4, na), np.float32)
    for i in range(n):
        for s in range(4):
            for a in range(na):
                mx[i * 4 + s, a] = e[i, s, a].real
                my[i * 4 + s, a] = e[i, s, a].imag
    return mx, my


@numba.njit(cache=True, nogil=True)
def add_correction(e, fix):  # pragma: no cover - compiled
    """Points ``e`` (N, 4, A) complex plus the correction ``fix`` (N*4, A, 2) read at them."""
    n, na = e.shape[0], e.shape[2]
    out = np.empty_like(e)
    for i in range(n):
        for s in range(4):
            for a in range(na):
                out[i, s, a] = e[i, s, a] + complex(fix[i * 4 + s, a, 0], fix[i * 4 + s, a, 1])
    return out


@numba.njit(cache=True, nogil=True)
def distort_pinhole(corner, fx, fy, cx, cy, dist):  # pragma: no cover - compiled
    """Pixels of the ideal pinhole camera (N, 4) complex to distorted pixels, OpenCV's model
    (``dist`` k1 k2 p1 p2 k3 k4 k5 k6 s1 s2 s3 s4, zero-padded; no tilt), as ``cv2.projectPoints``
    computes it (fx, fy, cx, cy; no skew). Skew-free ``K`` only: the caller checks."""
    k1, k2, p1, p2, k3, k4, k5, k6 = dist[0], dist[1], dist[2], dist[3], dist[4], dist[5], dist[6], dist[7]
    s1, s2, s3, s4 = dist[8], dist[9], dist[10], dist[11]
    out = np.empty_like(corner)
    for i in range(corner.shape[0]):
        for s in range(4):
            x = (corner[i, s].real - cx) / fx
            y = (corner[i, s].imag - cy) / fy
            r2 = x * x + y * y
            r4 = r2 * r2
            r6 = r4 * r2
            radial = (1.0 + k1 * r2 + k2 * r4 + k3 * r6) / (1.0 + k4 * r2 + k5 * r4 + k6 * r6)
            xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x) + s1 * r2 + s2 * r4
            yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y + s3 * r2 + s4 * r4
            out[i, s] = complex(fx * xd + cx, fy * yd + cy)
    return out


@numba.njit(cache=True, nogil=True)
def accept(z, corner, valid, ok):  # pragma: no cover - compiled
    """In place: quads ``z`` take ``corner`` where ``valid``; ``ok`` &= ``valid``."""
    for i in range(z.shape[0]):
        if valid[i]:
            for s in range(4):
                z[i, s] = corner[i, s]
        else:
            ok[i] = False


@numba.njit(cache=True, nogil=True)
def finish(c, z, ok, max_shift):  # pragma: no cover - compiled
    """Input quads ``c`` (N, 4, 2) with the refined ``z`` (N, 4) complex where ``ok`` and no corner
    moved more than ``max_shift`` px."""
    out = c.copy()
    for i in range(c.shape[0]):
        if not ok[i]:
            continue
        far = False
        for s in range(4):
            if not abs(z[i, s] - complex(c[i, s, 0], c[i, s, 1])) <= max_shift:
                far = True
        if not far:
            for s in range(4):
                out[i, s, 0] = z[i, s].real
                out[i, s, 1] = z[i, s].imag
    return out
