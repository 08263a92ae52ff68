"""A constant-velocity Kalman filter over image boxes, batched over all tracks at once.

State (8,) per track, in pixels and pixels per frame: ``[cx, cy, a|w, h, vcx, vcy, va|vw, vh]`` where
``cx, cy`` is the box centre and the third entry is the aspect ratio ``a = w / h`` (``"xyah"``, the
DeepSORT / ByteTrack filter) or the width ``w`` (``"xywh"``, the BoT-SORT filter). Process and measurement
noise scale with the box size (``std_weight_position``, ``std_weight_velocity`` times the height, or the
width for the x/w entries in ``"xywh"``), so one setting serves near and far objects.

Every method takes and returns stacked arrays, ``mean`` (T, 8) and ``cov`` (T, 8, 8), float64, and never
writes into its inputs; there is no per-track Python loop. Time is in frames: ``predict`` advances one
frame. The ``*_columns`` methods are the same filter in the trackers' transposed layout (one column per
track, covariances as their 2×2 blocks), unchecked, bit for bit the same numbers.
"""

from __future__ import annotations

from typing import Any, Literal, TypeVar, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robosight.errors import InputError

Parametrization = Literal["xyah", "xywh"]
_Out = TypeVar("_Out", bound="NDArray[Any]")

_F = np.eye(8)
_F[:4, 4:] = np.eye(4)
_FT = np.ascontiguousarray(_F.T)
COV_BLOCKS = np.array([9 * i + k for k in (0, 4, 32, 36) for i in range(4)])
"""Flat indices, into a row of ``cov.reshape(-1, 64)``, of the four 2×2 blocks that couple each measured
entry ``i`` (0..3) with its velocity ``i + 4``, as 4 × 4 entries: ``(i, i)``, ``(i, i + 4)``,
``(i + 4, i)``, ``(i + 4, i + 4)`` for ``i`` = 0..3. A covariance that is zero outside these blocks stays so
under :meth:`BoxKalman.initiate`, ``predict`` and ``update`` (the model moves every entry only with its own
velocity, and every noise is diagonal); camera-motion warps mix x and y and break it."""


_ASPECT_PROCESS_VAR = (1e-2**2, 1e-5**2)
"""``"xyah"``: the fixed process-noise variances of the aspect ratio and of its velocity (DeepSORT's
``1e-2``, ``1e-5`` standard deviations; the aspect ratio has no pixel size to scale with)."""
_ASPECT_MEASUREMENT_VAR = 1e-1**2
"""``"xyah"``: the fixed measurement-noise variance of the aspect ratio (DeepSORT's ``1e-1`` std)."""
_HALF = np.array(0.5)
_ZERO = np.array(0.0)
_MIN_HEIGHT = np.array(1e-12)  # the least height an aspect ratio divides by


def _boxes(boxes_xyxy: ArrayLike) -> NDArray[np.float64]:
    b = np.asarray(boxes_xyxy, dtype=np.float64)
    if b.size == 0:
        return b.reshape(0, 4)
    if b.ndim != 2 or b.shape[1] != 4:
        raise InputError(f"boxes must have shape (K, 4) xyxy, got {b.shape}")
    return b


class BoxKalman:
    """Constant-velocity box filter (stateless: the track states are the caller's arrays).

    ``parametrization`` is ``"xyah"`` (centre, aspect ratio w/h, height) or ``"xywh"`` (centre, width,
    height). ``std_weight_position`` and ``std_weight_velocity`` are the noise standard deviations per
    pixel of box size (the DeepSORT defaults 1/20 and 1/160).

    :meth:`initiate` and :meth:`update` take ``check=False`` for callers whose arguments are already what
    the checks would make of them (the trackers, once per frame): float64 arrays of the documented shapes,
    at least one row, ``noise_scale`` ``None`` or finite and > 0. Nothing is then checked or converted, and
    the floating-point warnings of garbage input are not silenced; the results are the same bits.
    """

    def __init__(
        self,
        parametrization: Parametrization = "xyah",
        std_weight_position: float = 1.0 / 20,
        std_weight_velocity: float = 1.0 / 160,
    ) -> None:
        if parametrization not in ("xyah", "xywh"):
            raise InputError(f"parametrization must be 'xyah' or 'xywh', got {parametrization!r}")
        if not (std_weight_position > 0 and std_weight_velocity > 0):
            raise InputError("std_weight_position and std_weight_velocity must be > 0")
        self.parametrization: Parametrization = parametrization
        self.std_weight_position = float(std_weight_position)
        self.std_weight_velocity = float(std_weight_velocity)
        self._xyah = parametrization == "xyah"
        # Which state entry scales each noise entry, and the per-entry weights (position, velocity).
        self._size_index = np.array([3, 3, 3, 3] * 2 if self._xyah else [2, 3, 2, 3] * 2)
        self._size_index4 = self._size_index[:4].copy()
        wp, wv = self.std_weight_position, self.std_weight_velocity
        self._w_predict = np.array([wp] * 4 + [wv] * 4)
        self._w_initiate = np.array([2 * wp] * 4 + [10 * wv] * 4)
        self._w_measure = np.array([wp] * 4)
        # The column form's weights as 0-d arrays: the same float64 factors, and NumPy multiplies by a 0-d
        # array in about half the time it takes to convert a Python float on every call.
        self._c_wp, self._c_wv = np.array(wp), np.array(wv)
        self._c_wp_initiate, self._c_wv_initiate = np.array(2 * wp), np.array(10 * wv)

    def __repr__(self) -> str:
        return (
            f"BoxKalman({self.parametrization!r}, std_weight_position={self.std_weight_position:g}, "
            f"std_weight_velocity={self.std_weight_velocity:g})"
        )

    # --- conversions ----------------------------------------------------------------------------------

    def to_measurement(self, boxes_xyxy: ArrayLike) -> NDArray[np.float64]:
        """xyxy boxes (K, 4) as measurements (K, 4): ``[cx, cy, a|w, h]``."""
        b = _boxes(boxes_xyxy)
        with np.errstate(divide="ignore", invalid="ignore"):
            return self._measure(b)

    def _measure(self, b: NDArray[np.float64]) -> NDArray[np.float64]:
        """:meth:`to_measurement` of boxes already (K, 4) float64 (no checks). Raises no floating-point
        warnings for finite boxes within float32's range (the trackers' boxes): the aspect ratio divides
        by at least 1e-12."""
        z = np.empty_like(b)
        wh = b[:, 2:] - b[:, :2]
        wh_half = 0.5 * wh
        np.add(b[:, :2], wh_half, out=z[:, :2])
        if self._xyah:
            w = wh[:, 0]
            h = wh[:, 1]
            z[:, 2] = np.where(h > 0, w / np.maximum(h, 1e-12), 0.0)
            z[:, 3] = h
        else:
            z[:, 2:] = wh
        return z

    @overload
    def to_xyxy(self, mean: ArrayLike, out: None = None) -> NDArray[np.float64]: ...
    @overload
    def to_xyxy(self, mean: ArrayLike, out: _Out) -> _Out: ...

    def to_xyxy(self, mean: ArrayLike, out: NDArray[Any] | None = None) -> NDArray[Any]:
        """Boxes (T, 4) xyxy of states (T, 8) (or measurements (T, 4)); widths and heights below 0 are
        clipped to 0 so the boxes are always valid. ``out`` (T, 4), if given, receives them and is
        returned: computed in float64 and cast to ``out``'s dtype, the same values as
        ``to_xyxy(mean).astype(out.dtype)`` without the float64 array (the trackers' float32 boxes)."""
        m = np.asarray(mean, dtype=np.float64)
        if out is None:
            out = np.empty((m.shape[0], 4))
        half = np.maximum(m[:, 2:4], 0.0)
        half *= 0.5
        if self._xyah:
            half[:, 0] *= np.maximum(m[:, 3], 0.0)
        centre = m[:, :2]
        np.subtract(centre, half, out=out[:, :2])
        np.add(centre, half, out=out[:, 2:])
        return out

    # --- noise ----------------------------------------------------------------------------------------

    def _variances(self, m: NDArray[np.float64], weights: NDArray[np.float64]) -> NDArray[np.float64]:
        """Noise variances (T, len(weights)): ``(weight * size)²`` with size the height for every entry
        (xyah; the aspect entries get fixed values) or width for x/w and height for y/h (xywh)."""
        full = weights.shape[0] == 8
        size = m[:, self._size_index if full else self._size_index4]
        var = size * weights
        var *= var
        if self._xyah:
            var[:, 2] = _ASPECT_PROCESS_VAR[0]
            if full:
                var[:, 6] = _ASPECT_PROCESS_VAR[1]
        return var

    def _measurement_variances(
        self, m: NDArray[np.float64], noise_scale: NDArray[np.float64] | None = None
    ) -> NDArray[np.float64]:
        """The measurement noise variances (T, 4) of states ``m`` (T, 8), times ``noise_scale`` (T,)."""
        var = self._variances(m, self._w_measure)
        if self._xyah:
            var[:, 2] = _ASPECT_MEASUREMENT_VAR
        if noise_scale is not None:
            var *= noise_scale[:, None]
        return var

    # --- filter steps ---------------------------------------------------------------------------------

    def initiate(
        self, boxes_xyxy: ArrayLike, *, check: bool = True
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """New tracks from boxes (K, 4) xyxy: ``mean`` (K, 8) with zero velocity and ``cov`` (K, 8, 8)
        diagonal (twice the position noise, ten times the velocity noise). ``check``: see the class."""
        z = self.to_measurement(boxes_xyxy) if check else self._measure(boxes_xyxy)  # type: ignore[arg-type]
        k = z.shape[0]
        mean = np.zeros((k, 8))
        mean[:, :4] = z
        cov = np.zeros((k, 64))
        cov[:, ::9] = self._variances(mean, self._w_initiate)
        return mean, cov.reshape(k, 8, 8)

    def predict(
        self, mean: ArrayLike, cov: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """States one frame later. A size velocity that would make the size (aspect/width, height) zero or
        negative is set to zero first (as SORT does), so predicted boxes stay valid."""
        m = np.array(mean, dtype=np.float64)
        p = np.asarray(cov, dtype=np.float64)
        if m.shape[0] == 0:
            return m.reshape(0, 8), p.reshape(0, 8, 8).copy()
        shrink = m[:, 2:4] + m[:, 6:8] <= 0
        if shrink.nonzero()[0].size:
            m[:, 6:8][shrink] = 0.0
        var = self._variances(m, self._w_predict)
        m[:, :4] += m[:, 4:]
        p = _F @ p @ _FT
        p.reshape(-1, 64)[:, ::9] += var
        return m, p

    def project(
        self, mean: ArrayLike, cov: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Predicted measurements ``z`` (T, 4) and their covariance ``S`` (T, 4, 4) (state covariance plus
        measurement noise)."""
        m = np.asarray(mean, dtype=np.float64)
        p = np.asarray(cov, dtype=np.float64)
        s = p[:, :4, :4].copy()
        s.reshape(-1, 16)[:, ::5] += self._measurement_variances(m)
        return m[:, :4].copy(), s

    def update(
        self, mean: ArrayLike, cov: ArrayLike, boxes_xyxy: ArrayLike, noise_scale: ArrayLike | None = None,
        *, check: bool = True,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """States ``mean`` (T, 8), ``cov`` corrected by one measured box (T, 4) xyxy per track; new arrays
        (the inputs are not written into). ``noise_scale`` (T,) > 0, if given, multiplies each box's
        measurement noise variance (e.g. ``1 - confidence``, :func:`nsa_noise_scale`: StrongSORT's NSA
        Kalman). ``check``: see the class.

        ``cov`` is either the full covariances (T, 8, 8) or, for covariances that are zero outside the
        :data:`COV_BLOCKS` (every tracker's without camera-motion warps), just those entries (T, 16),
        ``cov.reshape(-1, 64)[:, COV_BLOCKS]``. The updated covariance comes back in the form given; the
        block form is the fast path (a third of the NumPy calls) and gives the same bits as the full one,
        whose entries outside the blocks stay zero."""
        if not check:
            return self._update(mean, cov, self._measure(boxes_xyxy), noise_scale)  # type: ignore[arg-type]
        m = np.asarray(mean, dtype=np.float64)
        p = np.asarray(cov, dtype=np.float64)
        z = self.to_measurement(boxes_xyxy)
        if z.shape[0] != m.shape[0]:
            raise InputError(f"update needs one box per track: {m.shape[0]} tracks, {z.shape[0]} boxes")
        scale = None
        if noise_scale is not None:
            scale = np.asarray(noise_scale, dtype=np.float64).reshape(-1)
            if scale.shape[0] != m.shape[0] or not np.all(scale > 0) or not np.all(np.isfinite(scale)):
                raise InputError(f"noise_scale must be {m.shape[0]} finite numbers > 0")
        if m.shape[0] == 0:
            return m.reshape(0, 8).copy(), p.reshape((0, 16) if p.ndim == 2 else (0, 8, 8)).copy()
        if m.shape != (m.shape[0], 8) or p.shape not in ((m.shape[0], 8, 8), (m.shape[0], 16)):
            raise InputError(f"update needs mean (T, 8) and cov (T, 8, 8) or (T, 16), got {m.shape} and {p.shape}")
        return self._update(m, p, z, scale)

    def _update(
        self, m: NDArray[np.float64], p: NDArray[np.float64], z: NDArray[np.float64],
        noise_scale: NDArray[np.float64] | None,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """:meth:`update` of measurements ``z`` (T, 4), on either form of ``p``; writes into nothing.

        The measurement noise is diagonal, so the update equals four scalar updates, one per measured
        entry (exact, not an approximation), and needs no 4x4 inverse (numpy's batched inverse costs about
        1 µs per track, twice this whole update at 200 tracks)."""
        var = self._measurement_variances(m, noise_scale)
        if p.ndim == 2:
            return _update_blocks(m, p, z, var)
        for i in range(4):
            col = p[:, :, i]  # P H_i^T (T, 8); by symmetry also H_i P. A view: the outer product below
            # is evaluated in full before p is written.
            gain = col / (col[:, i] + var[:, i])[:, None]
            dm = gain * (z[:, i] - m[:, i])[:, None]
            dp = gain[:, :, None] * col[:, None, :]
            if i:
                m += dm
                p -= dp
            else:  # the first step makes the new arrays: the inputs are not written into
                m = m + dm
                p = p - dp
        return m, 0.5 * (p + p.transpose(0, 2, 1))

    # --- column form: the trackers' per-frame path ------------------------------------------------------
    # The trackers keep their states one column per track: ``mean_c`` (8, T) is ``mean.T`` and, for
    # covariances zero outside the COV_BLOCKS (no camera-motion warps), ``blocks_c`` (16, T) is the block
    # form ``cov.reshape(-1, 64)[:, COV_BLOCKS].T`` (rows 0-3 P_ii, 4-7 P_i,i+4, 8-11 P_i+4,i, 12-15
    # P_i+4,i+4 for i = 0..3). Every operation then runs on whole contiguous rows: at a few tracks NumPy's
    # per-call overhead is the entire cost, and it is two to four times higher on the strided columns of
    # (T, 8) arrays. Each method does the floating-point operations of its row-form counterpart, in the
    # same order, so the bits are the same (tests/track/test_kalman.py checks it). Nothing is checked.

    def measure_columns(self, boxes_c: NDArray[np.float64]) -> NDArray[np.float64]:
        """:meth:`to_measurement` in column form: xyxy boxes (4, K) float64 to measurements (4, K)."""
        wh = boxes_c[2:] - boxes_c[:2]
        centre = boxes_c[:2] + _HALF * wh
        if self._xyah:
            w, h = wh
            aspect = np.where(h > _ZERO, w / np.maximum(h, _MIN_HEIGHT), _ZERO)  # 0-d: as the floats, faster
            return np.concatenate((centre, aspect[None], h[None]))
        return np.concatenate((centre, wh))

    def initiate_columns(self, z_c: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """:meth:`initiate` in column form, from measurements ``z_c`` (4, K): ``mean_c`` (8, K) and
        ``blocks_c`` (16, K)."""
        k = z_c.shape[1]
        mean = np.zeros((8, k))
        mean[:4] = z_c
        size = z_c.take(self._size_index4, 0)  # the size that scales each entry's noise (_variances)
        blocks = np.zeros((16, k))
        var_p = np.multiply(size, self._c_wp_initiate, out=blocks[:4])
        var_p *= var_p
        var_v = np.multiply(size, self._c_wv_initiate, out=blocks[12:])
        var_v *= var_v
        if self._xyah:
            var_p[2] = _ASPECT_PROCESS_VAR[0]
            var_v[2] = _ASPECT_PROCESS_VAR[1]
        return mean, blocks

    def predict_columns(
        self, mean_c: NDArray[np.float64], blocks_c: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """:meth:`predict` in column form (new arrays). ``F P F^T`` within each 2×2 block
        ``[[a, b], [c, d]]`` is ``[[(a + c) + (b + d), b + d], [c + d, d]]``: the two-term sums the
        matrix product forms (its other terms are exact zeros)."""
        # In-place steps go through views bound to names: ``a[i] += x`` would also write a[i] back onto
        # itself, a call more.
        new = mean_c.copy()
        position = new[:4]
        position += mean_c[4:]
        if (new[2:4] <= _ZERO).nonzero()[0].size:
            # A size velocity that would make the size <= 0 (rare): zero it first, as predict does.
            m = mean_c.copy()
            m[6:8][m[2:4] + m[6:8] <= 0] = 0.0
            new = m.copy()
            new[:4] += m[4:]
        size = mean_c.take(self._size_index4, 0)  # positions only: the same before and after the zeroing
        var_p = size * self._c_wp
        var_p *= var_p
        var_v = size * self._c_wv
        var_v *= var_v
        if self._xyah:
            var_p[2] = _ASPECT_PROCESS_VAR[0]
            var_v[2] = _ASPECT_PROCESS_VAR[1]
        b = blocks_c.reshape(4, 4, -1)  # a, b, c, d: each (4, T)
        out = np.empty_like(blocks_c)
        o = out.reshape(4, 4, -1)
        np.add(b[1:3], b[3], out=o[1:3])
        o0 = np.add(b[0], b[2], out=o[0])
        o0 += o[1]
        o0 += var_p
        np.add(b[3], var_v, out=o[3])
        return new, out

    def update_columns(
        self, mean_c: NDArray[np.float64], blocks_c: NDArray[np.float64], z_c: NDArray[np.float64],
        noise_scale: NDArray[np.float64] | None = None,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """:meth:`update` of the block form in column form: ``mean_c`` (8, K), ``blocks_c`` (16, K)
        corrected by measurements ``z_c`` (4, K) (:meth:`measure_columns`), ``noise_scale`` (K,) or
        ``None``. New arrays; see :func:`_update_blocks` for why the four blocks are independent."""
        k = mean_c.shape[1]
        var = mean_c.take(self._size_index4, 0) * self._c_wp
        var *= var
        if self._xyah:
            var[2] = _ASPECT_MEASUREMENT_VAR
        if noise_scale is not None:
            var *= noise_scale
        b = blocks_c.reshape(4, 4, k)
        col = b[0::2]  # (P_ii, P_i+4,i): column i of P within its block
        gain = col / (b[0] + var)  # (2, 4, K): gain of entry i and of its velocity
        mean = mean_c + (gain * (z_c - mean_c[:4])).reshape(8, k)
        new = b - (gain[:, None] * col[None]).reshape(4, 4, k)
        off = new[1]  # symmetrized as 0.5 (P + P^T), in place; the diagonal entries are unchanged by it
        off += new[2]
        off *= _HALF
        new[2] = off
        return mean, new.reshape(16, k)

    def to_xyxy_columns(self, mean_c: NDArray[np.float64]) -> NDArray[np.float32]:
        """:meth:`to_xyxy` of states ``mean_c`` (8, T) in column form, as (T, 4) float32 boxes (computed in
        float64 and rounded once, as ``to_xyxy(mean, out=float32 array)``): the transposed view of a
        contiguous (4, T) array, not copied into rows (an IoU does not need them)."""
        half = np.maximum(mean_c[2:4], _ZERO)
        half *= _HALF
        if self._xyah:
            half_width = half[0]  # a view bound to a name: *= writes no copy back (see predict_columns)
            half_width *= np.maximum(mean_c[3], _ZERO)
        centre = mean_c[:2]
        return np.concatenate((centre - half, centre + half), dtype=np.float32).T


def _update_blocks(
    m: NDArray[np.float64], blocks: NDArray[np.float64], z: NDArray[np.float64], var: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """:meth:`BoxKalman.update` of the block form: ``blocks`` (T, 16) the covariance entries at
    :data:`COV_BLOCKS`, ``var`` (T, 4) the measurement noise variances. New arrays, same form.

    The same floating-point operations as the full update, so the same bits: there the scalar update of
    entry ``i`` adds exact zeros (gain 0) to everything outside block ``i``, so the four updates are
    independent and are done here at once, on (T, 4) arrays instead of (T, 8, 8) ones."""
    k = m.shape[0]
    b = blocks.reshape(k, 4, 4)  # [:, 0] = P_ii, [:, 1] = P_i,i+4, [:, 2] = P_i+4,i, [:, 3] = P_i+4,i+4
    col = b[:, 0::2]  # column i of P within its block: (P_ii, P_i+4,i)
    gain = col / (b[:, 0] + var)[:, None]  # (T, 2, 4): gain of entry i and of its velocity
    innovation = z - m[:, :4]
    m = m + (gain * innovation[:, None, :]).reshape(k, 8)
    # P -= gain col^T within each block: (g_i P_ii, g_i P_i+4,i, g_v P_ii, g_v P_i+4,i), in b's order.
    new = b - (gain[:, :, None, :] * col[:, None, :, :]).reshape(k, 4, 4)
    # Symmetrize as 0.5 (P + P^T): the diagonal entries are unchanged by it (0.5 (x + x) = x).
    off = new[:, 1] + new[:, 2]
    off *= 0.5
    new[:, 1] = off
    new[:, 2] = off
    return m, new.reshape(k, 16)


NSA_MIN_SCALE = 0.05
"""The least :func:`nsa_noise_scale`: a detection of confidence 1 still has a twentieth of the usual
measurement noise variance (zero noise would make the filter trust it absolutely)."""


def nsa_noise_scale(confidence: ArrayLike) -> NDArray[np.float64]:
    """StrongSORT's NSA Kalman measurement-noise factor for detections of ``confidence`` (K,): the noise
    variance times ``1 - confidence`` (Du et al. 2023, eq. 1), at least :data:`NSA_MIN_SCALE`."""
    c = np.asarray(confidence, dtype=np.float64)
    return np.maximum(1.0 - c, NSA_MIN_SCALE)
