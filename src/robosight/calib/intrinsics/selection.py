"""Coverage, tilt and view selection: :func:`coverage_fraction`, :func:`tilt_deg` and :func:`select_views`
(blur rejection, then greedy coverage and tilt selection)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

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


#: What a :class:`ViewDecision` says about its view: kept, or why it was dropped.
DecisionKind = Literal["kept", "blurred", "redundant", "max_views"]


@dataclass(frozen=True)
class ViewDecision:
    """One view's fate in :func:`select_views`: ``kept``, a ``reason`` in words and its ``kind``
    (``"kept"``; or why it was dropped: ``"blurred"``, ``"redundant"`` (adds no image cell or tilt),
    ``"max_views"`` (the cap was reached)). Reasons name options as the library spells them
    (``max_views=6``); see :func:`robosight.calib.report.spell_options` for a caller's own names."""

    name: str
    kept: bool
    reason: str
    kind: DecisionKind = "kept"


@dataclass(frozen=True)
class ViewSelection:
    """What :func:`select_views` kept and why, one decision per observation in input order.
    ``blur_threshold`` (Laplacian-variance units) is the sharpness below which a view was rejected as
    blurred; ``median_sharpness`` and ``sharpness_spread`` (robust standard deviation of the natural log
    of the sharpness) describe the set it was derived from; ``max_views`` is the cap (None: none)."""

    kept: tuple[Observation, ...]
    decisions: tuple[ViewDecision, ...]
    blur_threshold: float
    median_sharpness: float
    sharpness_spread: float = float("nan")
    max_views: int | None = None

    @property
    def dropped(self) -> tuple[ViewDecision, ...]:
        """The decisions of the views that were not kept, in input order."""
        return tuple(d for d in self.decisions if not d.kept)

    def as_tuples(self) -> list[tuple[str, bool, str]]:
        return [(d.name, d.kept, d.reason) for d in self.decisions]


def blur_threshold(sharpness: ArrayLike, blur_ratio: float = 0.5, blur_z: float = 3.0) -> tuple[float, float, float]:
    """``(threshold, median, spread)``: the sharpness below which :func:`select_views` calls a view blurred.

    A view is blurred only when it is *both* below ``blur_ratio`` x the median sharpness *and* a clear
    low outlier of the set: more than ``blur_z`` robust standard deviations (1.4826 x the median absolute
    deviation, ``spread``) below the median on a log scale. The variance of the Laplacian changes several
    fold with the board's size in the image and the light, so a ratio alone always rejects the least
    sharp of a set of sharp stills (the real chessboard set spans 291-1009); a defocused or shaken view
    falls far below that natural spread. Non-finite values (no sharpness measured) are ignored; with none
    left the threshold is NaN and nothing is called blurred."""
    s = np.asarray(sharpness, dtype=np.float64)
    s = s[np.isfinite(s)]
    if s.size == 0:
        return float("nan"), float("nan"), float("nan")
    med = float(np.median(s))
    logs = np.log(np.maximum(s, 1e-9))
    spread = 1.4826 * float(np.median(np.abs(logs - np.median(logs))))
    thr = med * min(blur_ratio, float(np.exp(-blur_z * spread)))
    return thr, med, spread


def select_views(
    observations: Sequence[Observation],
    max_views: int | None = 40,
    blur_ratio: float = 0.5,
    min_new_cells: int = 1,
    tilt_bin_deg: float = 10.0,
    blur_z: float = 3.0,
    drop_redundant: bool = True,
) -> ViewSelection:
    """Pick views for calibration: reject blurred ones, then greedily keep the views that add coverage.

    1. Blur: a view whose sharpness (variance of the Laplacian inside the pattern's bounding box) is a
       clear low outlier of the set is rejected (see :func:`blur_threshold` for the rule).
    2. Greedy: repeatedly keep the view that adds the most new image cells (:data:`COVERAGE_GRID`) plus
       3 x the new (tilt magnitude, tilt direction) bins it fills (tilts from a rough solvePnP, bins of
       ``tilt_bin_deg`` and 45 degrees of azimuth), until ``max_views`` (None: no cap) are kept. Ties go
       to the sharper view.
    3. Views that add nothing: with ``drop_redundant`` (video frames, where consecutive frames are
       near-duplicates) they are dropped; without it (still images, each a deliberate view) they are kept,
       sharpest first, up to ``max_views``. So stills with ``max_views`` at least the number found keep
       every view that is not blurred.
    """
    if max_views is not None:
        max_views = require_int("max_views", max_views, 1)
    obs = list(observations)
    cap = max_views if max_views is not None else len(obs)
    if not obs:
        return ViewSelection((), (), float("nan"), float("nan"), float("nan"), max_views)
    size = obs[0].image_size
    sharp = np.array([o.sharpness for o in obs])
    thr, med, spread = blur_threshold(sharp, blur_ratio, blur_z)
    reasons: dict[int, tuple[bool, str, DecisionKind]] = {}
    candidates = []
    for i, s in enumerate(sharp):
        if s < thr:
            reasons[i] = (False, f"blurred: sharpness {s:.0f} < {thr:.0f} (median {med:.0f})", "blurred")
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
    while remaining and len(kept) < cap:
        gains = [(len(cells[i] - covered) + 3 * len(tilt_bins[i] - tilts), sharp[i], i) for i in remaining]
        gain, _, best = max(gains)
        if gain < min_new_cells:
            break
        new_c, new_t = len(cells[best] - covered), len(tilt_bins[best] - tilts)
        covered |= cells[best]
        tilts |= tilt_bins[best]
        kept.append(best)
        remaining.remove(best)
        reasons[best] = (True, f"adds {new_c} image cells, {new_t} tilt bins", "kept")
    if not drop_redundant:  # stills: a view that adds no new cell still adds corners; only the cap drops it
        for i in sorted(remaining, key=lambda i: -sharp[i]):
            if len(kept) >= cap:
                break
            kept.append(i)
            remaining.remove(i)
            reasons[i] = (True, "adds no new image cells or tilt; kept (still images are not dropped as redundant)",
                          "kept")
    for i in remaining:
        if len(kept) >= cap:
            reasons[i] = (False, f"max_views={max_views} reached", "max_views")
        else:
            reasons[i] = (False, "adds no new image cells or tilt", "redundant")
    decisions = tuple(ViewDecision(o.name, *reasons[i]) for i, o in enumerate(obs))
    kept_sorted = sorted(kept)
    return ViewSelection(tuple(obs[i] for i in kept_sorted), decisions, thr, med, spread, max_views)
