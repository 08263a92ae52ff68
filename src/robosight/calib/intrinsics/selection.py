"""Coverage, tilt and view selection: :func:`coverage_fraction`, :func:`tilt_deg` and :func:`select_views`
(blur rejection, then greedy coverage and tilt selection)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.calib.intrinsics.detect import Observation
from robosight.errors import require_int
from robosight.geometry import Transform

#: Coverage grid over the image (columns, rows): a cell is covered when a detected corner falls in it.
COVERAGE_GRID = (8, 6)


# ====================================================================================================
# Coverage, tilt and view selection
# ====================================================================================================
def _cells(uv: NDArray[np.float64], image_size: tuple[int, int], grid=COVERAGE_GRID) -> set[int]:
    w, h = image_size
    gc, gr = grid
    c = np.clip(((uv[:, 0] + 0.5) / w * gc).astype(int), 0, gc - 1)
    r = np.clip(((uv[:, 1] + 0.5) / h * gr).astype(int), 0, gr - 1)
    return set((r * gc + c).tolist())


def coverage_fraction(observations: Sequence[Observation], image_size: tuple[int, int]) -> float:
    """Share of the :data:`COVERAGE_GRID` cells of the image that hold at least one detected corner."""
    cells: set[int] = set()
    for o in observations:
        cells |= _cells(o.image_points, image_size)
    return len(cells) / (COVERAGE_GRID[0] * COVERAGE_GRID[1])


def tilt_deg(T_cam_board: Transform) -> float:
    """Angle between the board's normal and the line of sight to the board origin, degrees."""
    n = T_cam_board.rotation[:, 2]
    t = T_cam_board.translation
    c = abs(float(n @ t)) / max(float(np.linalg.norm(t)), 1e-12)
    return float(np.degrees(np.arccos(np.clip(c, 0.0, 1.0))))


def _tilt_vector_deg(rvec: NDArray, tvec: NDArray) -> tuple[float, float]:
    """(tilt angle, azimuth of the tilt axis) in degrees, for tilt-variety bookkeeping."""
    R = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64))[0]
    n = R[:, 2] * (1.0 if R[2, 2] < 0 else -1.0)  # normal pointing at the camera
    t = np.asarray(tvec, dtype=np.float64).reshape(3)
    los = -t / max(float(np.linalg.norm(t)), 1e-12)
    angle = float(np.degrees(np.arccos(np.clip(n @ los, -1.0, 1.0))))
    d = n - (n @ los) * los
    return angle, float(np.degrees(np.arctan2(d[1], d[0])))


def _initial_poses(observations: Sequence[Observation], image_size: tuple[int, int]):
    """A rough K from homographies (``cv2.initCameraMatrix2D``) and a solvePnP pose per view, or None."""
    sample = list(observations)
    if len(sample) > 40:
        sample = [sample[i] for i in np.linspace(0, len(sample) - 1, 40).astype(int)]
    try:
        K = cv2.initCameraMatrix2D([o.object_points.astype(np.float32) for o in sample],
                                   [o.image_points.astype(np.float32) for o in sample], image_size)
    except cv2.error:
        K = None
    if K is None or not np.all(np.isfinite(K)) or K[0, 0] <= 0:
        w, h = image_size
        K = np.array([[max(w, h), 0, (w - 1) / 2], [0, max(w, h), (h - 1) / 2], [0, 0, 1.0]])
    poses = []
    for o in observations:
        ok, rvec, tvec = cv2.solvePnP(o.object_points, o.image_points, K, None, flags=cv2.SOLVEPNP_IPPE)
        poses.append((rvec, tvec) if ok else None)
    return K, poses


@dataclass(frozen=True)
class ViewDecision:
    name: str
    kept: bool
    reason: str


@dataclass(frozen=True)
class ViewSelection:
    """What :func:`select_views` kept and why. ``blur_threshold`` is in Laplacian-variance units."""

    kept: tuple[Observation, ...]
    decisions: tuple[ViewDecision, ...]
    blur_threshold: float
    median_sharpness: float

    def as_tuples(self) -> list[tuple[str, bool, str]]:
        return [(d.name, d.kept, d.reason) for d in self.decisions]


def select_views(
    observations: Sequence[Observation],
    max_views: int = 40,
    blur_ratio: float = 0.5,
    min_new_cells: int = 1,
    tilt_bin_deg: float = 10.0,
) -> ViewSelection:
    """Pick views for calibration: reject blurred ones, then greedily keep the views that add coverage.

    1. Blur: a view whose sharpness (variance of the Laplacian inside the pattern's bounding box) is
       below ``blur_ratio`` x the median sharpness of all detected views is rejected.
    2. Greedy: repeatedly keep the view that adds the most new image cells (:data:`COVERAGE_GRID`) plus
       3 x the new (tilt magnitude, tilt direction) bins it fills (tilts from a rough solvePnP, bins of
       ``tilt_bin_deg`` and 45 degrees of azimuth); stop when no view adds anything or ``max_views`` are
       kept. Ties go to the sharper view.
    """
    max_views = require_int("max_views", max_views, 1)
    obs = list(observations)
    if not obs:
        return ViewSelection((), (), float("nan"), float("nan"))
    size = obs[0].image_size
    sharp = np.array([o.sharpness for o in obs])
    med = float(np.median(sharp))
    thr = blur_ratio * med
    reasons: dict[int, tuple[bool, str]] = {}
    candidates = []
    for i, s in enumerate(sharp):
        if s < thr:
            reasons[i] = (False, f"blurred: sharpness {s:.0f} < {thr:.0f} ({blur_ratio:g} x median {med:.0f})")
        else:
            candidates.append(i)
    _, poses = _initial_poses([obs[i] for i in candidates], size)
    cells = {i: _cells(obs[i].image_points, size) for i in candidates}
    tilt_bins: dict[int, set[tuple[int, int]]] = {}
    for i, pose in zip(candidates, poses):
        if pose is None:
            tilt_bins[i] = set()
            continue
        a, az = _tilt_vector_deg(*pose)
        mag = int(a // tilt_bin_deg)
        tilt_bins[i] = {(0, 0)} if mag == 0 else {(mag, int(((az + 180.0) % 360.0) // 45.0))}
    covered: set[int] = set()
    tilts: set[tuple[int, int]] = set()
    remaining = list(candidates)
    kept: list[int] = []
    while remaining and len(kept) < max_views:
        gains = [(len(cells[i] - covered) + 3 * len(tilt_bins[i] - tilts), sharp[i], i) for i in remaining]
        gain, _, best = max(gains)
        if gain < min_new_cells:
            break
        new_c, new_t = len(cells[best] - covered), len(tilt_bins[best] - tilts)
        covered |= cells[best]
        tilts |= tilt_bins[best]
        kept.append(best)
        remaining.remove(best)
        reasons[best] = (True, f"adds {new_c} image cells, {new_t} tilt bins")
    for i in remaining:
        if len(kept) >= max_views:
            reasons[i] = (False, f"max_views={max_views} reached")
        else:
            reasons[i] = (False, "adds no new image cells or tilt")
    decisions = tuple(ViewDecision(o.name, *reasons[i]) for i, o in enumerate(obs))
    kept_sorted = sorted(kept)
    return ViewSelection(tuple(obs[i] for i in kept_sorted), decisions, thr, med)
