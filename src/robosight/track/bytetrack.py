"""ByteTrack (Zhang et al. 2022): high-score detections are matched first (IoU times detection score),
then low-score detections to the tracks still unmatched; tentative tracks get one more chance against the
leftover high-score detections; new tracks start only from confident detections. Defaults are the
reference implementation's."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from robosight.track.core import OutputBox, _BaseTracker, _FrameDetections, _ScoreSplitConfig


@dataclass(frozen=True)
class ByteTrackConfig(_ScoreSplitConfig):
    """:class:`TrackerConfig` plus:

    - ``high_threshold``: detections at or above it are matched first (ByteTrack's ``track_thresh``);
    - ``low_threshold``: detections between it and ``high_threshold`` are matched second;
    - ``new_track_threshold``: least confidence that starts a track;
    - ``match_threshold``: least IoU × confidence of a first-stage match (1 - ByteTrack's
      ``match_thresh`` cost), ``second_match_threshold`` least IoU of a second-stage match,
      ``tentative_match_threshold`` for matching tentative tracks;
    - ``fuse_score``: weigh first-stage IoUs by detection confidence.

    A tentative track (fewer than ``min_hits`` matches) that misses a frame is deleted.
    """

    min_hits: int = 2
    output_box: OutputBox = "filtered"
    high_threshold: float = 0.5
    new_track_threshold: float = 0.6
    match_threshold: float = 0.2
    second_match_threshold: float = 0.5
    tentative_match_threshold: float = 0.3
    fuse_score: bool = True

    _UNIT_FIELDS: ClassVar[tuple[str, ...]] = (
        *_ScoreSplitConfig._UNIT_FIELDS,
        "new_track_threshold", "match_threshold", "second_match_threshold", "tentative_match_threshold",
    )


class ByteTrack(_BaseTracker):
    """ByteTrack multi-object tracker; one instance per video stream. ``update`` has the contract of
    :class:`robosight.track.SORT` (confirmed tracks matched in this frame, ``tracker_id``,
    ``data["input_index"]``; input not modified)."""

    config: ByteTrackConfig

    def __init__(self, config: ByteTrackConfig | None = None) -> None:
        super().__init__(config or ByteTrackConfig())

    def _associate(self, dets: _FrameDetections) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]]:
        cfg = self.config
        t = self._t
        scores = dets.scores
        high = np.flatnonzero(scores >= cfg.high_threshold)
        low = np.flatnonzero((scores >= cfg.low_threshold) & (scores < cfg.high_threshold))
        pred = self._predicted_boxes()
        pool = np.flatnonzero(t.confirmed)
        tentative = np.flatnonzero(~t.confirmed)

        # 1: confident detections against confirmed (tracked and lost) tracks.
        d, k, high_left, pool_left = self._match_iou(dets, high, pred, pool, cfg.match_threshold, cfg.fuse_score)
        det_parts = [d]
        trk_parts = [k]

        # 2: weak detections against tracks that were tracked until the last frame (not lost ones).
        recent = pool_left[t.last_frame[pool_left] == self._frame - 1]
        if low.size and recent.size:
            d, k, _, _ = self._match_iou(dets, low, pred, recent, cfg.second_match_threshold)
            det_parts.append(d)
            trk_parts.append(k)

        # 3: tentative tracks get the confident detections left over.
        if tentative.size and high_left.size:
            d, k, high_left, _ = self._match_iou(
                dets, high_left, pred, tentative, cfg.tentative_match_threshold, cfg.fuse_score
            )
            det_parts.append(d)
            trk_parts.append(k)

        new = high_left[scores[high_left] >= cfg.new_track_threshold]
        return np.concatenate(det_parts), np.concatenate(trk_parts), new

    def _dead_mask(self) -> NDArray[np.bool_]:
        t = self._t
        missed = self._frame - t.last_frame
        return (missed > self.config.max_age) | (~t.confirmed & (missed > 0))
