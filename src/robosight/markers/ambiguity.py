"""Resolving the two-fold ambiguity of a single square marker over time.

IPPE returns two poses for a square: the true one and its mirror image about the line of sight. When the
marker is small or seen nearly face-on their reprojection errors differ by less than the corner noise, so
one frame cannot choose reliably (OpenCV's error ratio picks wrong in ~20 % of frames for a 5 cm marker at
1.5 m). Over a video the evidence adds up: :class:`AmbiguityResolver` follows both solutions as two
chains (each frame's solutions are assigned to the chains by rotational proximity), accumulates each chain's
log-likelihood under Gaussian corner noise with a forgetting factor, and reports the better chain.
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from robosight.errors import InputError
from robosight.geometry import Transform
from robosight.markers.pose import MarkerPose


@dataclass
class _Chains:
    poses: list[Transform]  # the two chains' latest poses
    scores: list[float]  # accumulated log-likelihoods
    frame: int


def _angle(a: Transform, b: Transform) -> float:
    return a.distance_to(b)[1]


class AmbiguityResolver:
    """Chooses between the two IPPE solutions of each marker using the history of one video stream.

    History is kept per key (one physical marker; the marker id by default, see :meth:`update`).

    ``corner_noise_px``: the assumed RMS corner noise (robosight's refined corners: ~0.1-0.15 px).
    ``forgetting``: per-frame decay of old evidence (0.95 keeps ~20 frames). ``decisive``: the
    log-likelihood margin above which a pose is no longer reported ``ambiguous``. A marker unseen for more
    than ``max_gap`` frames starts over.
    """

    def __init__(self, corner_noise_px: float = 0.15, forgetting: float = 0.95, decisive: float = 3.0,
                 max_gap: int = 5) -> None:
        if not corner_noise_px > 0 or not 0 < forgetting <= 1:
            raise InputError("corner_noise_px must be > 0 and forgetting in (0, 1]")
        self.sigma = float(corner_noise_px)
        self.forgetting = float(forgetting)
        self.decisive = float(decisive)
        self.max_gap = int(max_gap)
        self._chains: dict[Hashable, _Chains] = {}

    def _loglik(self, rms_px: float) -> float:
        # RMS over 4 corners: 8 residual components.
        return -8.0 * rms_px**2 / (2.0 * self.sigma**2)

    def update(self, poses: list[MarkerPose], frame_index: int,
               keys: Sequence[Hashable | None] | None = None) -> list[MarkerPose]:
        """Return ``poses`` (same order) with ``T_cam_marker`` set to the better chain's pose and
        ``ambiguous`` recomputed from the accumulated evidence.

        ``keys``: one per pose, naming the physical marker whose history it continues (default: the
        marker ids, right while each id is printed once; an id seen more than once in the frame then gets
        no history; with several copies of one id pass e.g. ``(marker_id, track_id)``, see
        :func:`robosight.markers.stage.physical_keys`). A key of ``None`` keeps no history: that pose is
        returned as it is. Raises :class:`InputError` if ``keys`` and ``poses`` differ in length or a
        given key repeats within the frame."""
        if keys is None:
            ids = [p.marker_id for p in poses]
            keys = [i if ids.count(i) == 1 else None for i in ids]
        elif len(keys) != len(poses):
            raise InputError(f"{len(poses)} poses but {len(keys)} keys")
        given = [k for k in keys if k is not None]
        if len(set(given)) != len(given):
            raise InputError("keys must name each physical marker once per frame (a key repeats)")
        out = []
        for p, key in zip(poses, keys):
            if key is None:
                out.append(p)
                continue
            if p.alternative is None or not np.isfinite(p.alternative_error_px):
                self._chains.pop(key, None)
                out.append(p)
                continue
            sols = [p.T_cam_marker, p.alternative]
            errs = [p.reprojection_error_px, p.alternative_error_px]
            ch = self._chains.get(key)
            if ch is None or frame_index - ch.frame > self.max_gap:
                ch = _Chains(list(sols), [0.0, 0.0], frame_index)
                order = [0, 1]
            else:
                keep = _angle(sols[0], ch.poses[0]) + _angle(sols[1], ch.poses[1])
                swap = _angle(sols[0], ch.poses[1]) + _angle(sols[1], ch.poses[0])
                order = [0, 1] if keep <= swap else [1, 0]  # order[k]: solution that continues chain k
            decay = self.forgetting ** max(frame_index - ch.frame, 1) if ch.frame != frame_index else 1.0
            for k in range(2):
                ch.scores[k] = decay * ch.scores[k] + self._loglik(errs[order[k]])
                ch.poses[k] = sols[order[k]]
            ch.frame = frame_index
            self._chains[key] = ch
            best = 0 if ch.scores[0] >= ch.scores[1] else 1
            other = 1 - best
            margin = ch.scores[best] - ch.scores[other]
            chosen, rival = order[best], order[other]
            out.append(replace(
                p,
                T_cam_marker=sols[chosen],
                reprojection_error_px=errs[chosen],
                alternative=sols[rival],
                alternative_error_px=errs[rival],
                ambiguous=bool(margin < self.decisive),
            ))
        # Forget markers unseen for longer than max_gap (they would start over anyway): bounded memory
        # when track ids keep coming.
        for stale in [s for s, ch in self._chains.items() if frame_index - ch.frame > self.max_gap]:
            del self._chains[stale]
        return out
