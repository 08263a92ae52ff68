"""A constant-velocity Kalman filter over image boxes, batched over all tracks at once.

State (8,) per track, in pixels and pixels per frame: ``[cx, cy, a|w, h, vcx, vcy, va|vw, vh]`` where
``cx, cy`` is the box centre and the third entry is the aspect ratio ``a = w / h`` (``"xyah"``, the
DeepSORT / ByteTrack filter) or the width ``w`` (``"xywh"``, the BoT-SORT filter). Process and measurement
noise scale with the box size (``std_weight_position``, ``std_weight_velocity`` times the height, or the
width for the x/w entries in ``"xywh"``), so one setting serves near and far objects.

Every method takes and returns stacked arrays, ``mean`` (T, 8) and ``cov`` (T, 8, 8), float64, and never
writes into its inputs; there is no per-track Python loop. Time is in frames: ``predict`` advances one
frame.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robosight.errors import InputError

Parametrization = Literal["xyah", "xywh"]

_F = np.eye(8)
_F[:4, 4:] = np.eye(4)
_FT = np.ascontiguousarray(_F.T)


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
        wp, wv = self.std_weight_position, self.std_weight_velocity
        self._w_predict = np.array([wp] * 4 + [wv] * 4)
        self._w_initiate = np.array([2 * wp] * 4 + [10 * wv] * 4)
        self._w_measure = np.array([wp] * 4)
        self._aspect_var = (1e-2**2, 1e-5**2)

    def __repr__(self) -> str:
        return (
            f"BoxKalman({self.parametrization!r}, std_weight_position={self.std_weight_position:g}, "
            f"std_weight_velocity={self.std_weight_velocity:g})"
        )

    # --- conversions ----------------------------------------------------------------------------------

    def to_measurement(self, boxes_xyxy: ArrayLike) -> NDArray[np.float64]:
        """xyxy boxes (K, 4) as measurements (K, 4): ``[cx, cy, a|w, h]``."""
        b = _boxes(boxes_xyxy)
        z = np.empty_like(b)
        w = b[:, 2] - b[:, 0]
        h = b[:, 3] - b[:, 1]
        z[:, 0] = b[:, 0] + 0.5 * w
        z[:, 1] = b[:, 1] + 0.5 * h
        if self._xyah:
            with np.errstate(divide="ignore", invalid="ignore"):
                z[:, 2] = np.where(h > 0, w / np.maximum(h, 1e-12), 0.0)
        else:
            z[:, 2] = w
        z[:, 3] = h
        return z

    def to_xyxy(self, mean: ArrayLike) -> NDArray[np.float64]:
        """Boxes (T, 4) xyxy of states (T, 8) (or measurements (T, 4)); widths and heights below 0 are
        clipped to 0 so the boxes are always valid."""
        m = np.asarray(mean, dtype=np.float64)
        half = np.maximum(m[:, 2:4], 0.0) * 0.5
        if self._xyah:
            half[:, 0] *= np.maximum(m[:, 3], 0.0)
        centre = m[:, :2]
        return np.concatenate([centre - half, centre + half], axis=1)

    # --- noise ----------------------------------------------------------------------------------------

    def _variances(self, m: NDArray[np.float64], weights: NDArray[np.float64]) -> NDArray[np.float64]:
        """Noise variances (T, len(weights)): ``(weight * size)²`` with size the height for every entry
        (xyah; the aspect entries get fixed values) or width for x/w and height for y/h (xywh)."""
        size = m[:, self._size_index[: weights.shape[0]]]
        var = size * weights
        var *= var
        if self._xyah:
            var[:, 2] = self._aspect_var[0]
            if weights.shape[0] == 8:
                var[:, 6] = self._aspect_var[1]
        return var

    # --- filter steps ---------------------------------------------------------------------------------

    def initiate(self, boxes_xyxy: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """New tracks from boxes (K, 4) xyxy: ``mean`` (K, 8) with zero velocity and ``cov`` (K, 8, 8)
        diagonal (twice the position noise, ten times the velocity noise)."""
        z = self.to_measurement(boxes_xyxy)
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
        if shrink.any():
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
        z = m[:, :4].copy()
        return z, self._innovation_cov(m, p)

    def _innovation_cov(self, m: NDArray[np.float64], p: NDArray[np.float64]) -> NDArray[np.float64]:
        s = p[:, :4, :4].copy()
        var = self._variances(m, self._w_measure)
        if self._xyah:
            var[:, 2] = 1e-1**2
        s.reshape(-1, 16)[:, ::5] += var
        return s

    def update(
        self, mean: ArrayLike, cov: ArrayLike, boxes_xyxy: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """States (T, 8), (T, 8, 8) corrected by one measured box (T, 4) xyxy per track."""
        m = np.asarray(mean, dtype=np.float64)
        p = np.asarray(cov, dtype=np.float64)
        z = self.to_measurement(boxes_xyxy)
        if z.shape[0] != m.shape[0]:
            raise InputError(f"update needs one box per track: {m.shape[0]} tracks, {z.shape[0]} boxes")
        if m.shape[0] == 0:
            return m.reshape(0, 8).copy(), p.reshape(0, 8, 8).copy()
        return self._update_z(m, p, z)

    def _update_z(
        self, m: NDArray[np.float64], p: NDArray[np.float64], z: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        # The measurement noise is diagonal, so the update equals four scalar updates, one per measured
        # entry (exact, not an approximation). That needs no 4x4 inverse: numpy's batched inverse costs
        # about 1 µs per track, twice this whole update at 200 tracks.
        var = self._variances(m, self._w_measure)
        if self._xyah:
            var[:, 2] = 1e-1**2
        m = m.copy()
        p = p.copy()
        for i in range(4):
            col = p[:, :, i].copy()  # P H_i^T (T, 8); by symmetry also H_i P
            gain = col / (col[:, i] + var[:, i])[:, None]
            m += gain * (z[:, i] - m[:, i])[:, None]
            p -= gain[:, :, None] * col[:, None, :]
        return m, 0.5 * (p + p.transpose(0, 2, 1))
