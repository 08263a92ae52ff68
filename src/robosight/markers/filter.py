"""SE(3) pose smoothing for video that does not lag behind real motion.

:class:`PoseFilter` is an alpha-beta filter on SE(3): it predicts each pose with a constant twist
(angular and linear velocity in the camera frame), blends the measurement into the prediction on the
manifold (rotation vector and translation), and updates the twist. A measurement whose innovation
exceeds ``gate`` times the running innovation RMS (and a floor) is a step — a real jump, a re-detection,
a flipped solution corrected — and replaces the state at once, so a step lags by zero frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from robosight.errors import InputError
from robosight.geometry import Transform


@dataclass
class _State:
    R: Rotation
    t: NDArray[np.float64]
    w: NDArray[np.float64]  # angular velocity, rad/s (camera frame)
    v: NDArray[np.float64]  # linear velocity, m/s
    stamp: float
    ms_rot: float  # running mean square of the rotation innovation, rad^2
    ms_trans: float  # ... of the translation innovation, m^2


class PoseFilter:
    """Smooths a stream of poses of one object (``update(T, t) -> T_smoothed``).

    ``alpha`` (0-1]: share of the innovation taken into the pose (1 = no smoothing). ``beta``: share
    taken into the velocity (default: the critically damped ``alpha**2 / (2 - alpha)``). ``gate``: a
    step is an innovation above ``gate`` x its running RMS and above ``step_floor_m`` /
    ``step_floor_rad``. A gap longer than ``max_gap_s`` restarts the filter.
    """

    def __init__(
        self,
        alpha: float = 0.5,
        beta: float | None = None,
        gate: float = 4.0,
        step_floor_m: float = 0.005,
        step_floor_rad: float = np.radians(3.0),
        max_gap_s: float = 0.5,
    ) -> None:
        if not 0 < alpha <= 1:
            raise InputError("alpha must be in (0, 1]")
        self.alpha = float(alpha)
        self.beta = float(alpha**2 / (2 - alpha) if beta is None else beta)
        self.gate = float(gate)
        self.step_floor_m = float(step_floor_m)
        self.step_floor_rad = float(step_floor_rad)
        self.max_gap_s = float(max_gap_s)
        self._s: _State | None = None
        self.steps = 0

    def reset(self) -> None:
        self._s = None

    def update(self, T_meas: Transform, stamp: float) -> Transform:
        """Fold in the measurement ``T_meas`` taken at ``stamp`` (seconds); return the smoothed pose
        (same frame names)."""
        R_m = Rotation.from_matrix(T_meas.rotation)
        t_m = np.asarray(T_meas.translation, dtype=np.float64)
        s = self._s
        if s is None or not 0 < stamp - s.stamp <= self.max_gap_s:
            self._s = _State(R_m, t_m.copy(), np.zeros(3), np.zeros(3), stamp,
                             self.step_floor_rad**2 / self.gate**2, self.step_floor_m**2 / self.gate**2)
            return T_meas
        dt = stamp - s.stamp
        R_p = Rotation.from_rotvec(s.w * dt) * s.R
        t_p = s.t + s.v * dt
        e_rot = (R_m * R_p.inv()).as_rotvec()
        e_t = t_m - t_p
        n_rot, n_t = float(np.linalg.norm(e_rot)), float(np.linalg.norm(e_t))
        step = (n_rot > max(self.gate * np.sqrt(s.ms_rot), self.step_floor_rad)
                or n_t > max(self.gate * np.sqrt(s.ms_trans), self.step_floor_m))
        if step:
            self.steps += 1
            s.R, s.t, s.w, s.v = R_m, t_m.copy(), np.zeros(3), np.zeros(3)
        else:
            s.R = Rotation.from_rotvec(self.alpha * e_rot) * R_p
            s.t = t_p + self.alpha * e_t
            s.w = s.w + self.beta * e_rot / dt
            s.v = s.v + self.beta * e_t / dt
            s.ms_rot = 0.9 * s.ms_rot + 0.1 * n_rot**2
            s.ms_trans = 0.9 * s.ms_trans + 0.1 * n_t**2
        s.stamp = stamp
        return Transform.from_rt(s.R.as_matrix(), s.t, T_meas.to_frame, T_meas.from_frame)


class PoseFilterBank:
    """One :class:`PoseFilter` per key (one physical marker, e.g. ``(marker_id, track_id)``, or a body
    name), created on first sight with the same settings."""

    def __init__(self, **settings: float) -> None:
        self._settings = settings
        self._filters: dict[object, PoseFilter] = {}

    def __len__(self) -> int:
        return len(self._filters)

    def update(self, key: object, T_meas: Transform, stamp: float) -> Transform:
        f = self._filters.get(key)
        if f is None:
            f = self._filters[key] = PoseFilter(**self._settings)  # type: ignore[arg-type]
        return f.update(T_meas, stamp)

    def forget_before(self, stamp: float) -> None:
        """Drop the filters last updated more than their ``max_gap_s`` before ``stamp`` (they would
        restart anyway), so that memory stays bounded when keys keep changing (new track ids)."""
        stale = [k for k, f in self._filters.items()
                 if f._s is None or stamp - f._s.stamp > f.max_gap_s]
        for k in stale:
            del self._filters[k]
