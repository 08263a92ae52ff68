"""ByteTrack (Zhang et al. 2022): high-score detections are matched first (IoU times detection score),
then low-score detections to the tracks still unmatched; tentative tracks get one more chance against the
leftover high-score detections; new tracks start only from confident detections. Defaults are the
reference implementation's."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from robosight.track.association import iou_matrix, linear_assignment
from robosight.track.core import OutputBox, TrackerConfig, _BaseTracker


@dataclass(frozen=True)
class ByteTrackConfig(TrackerConfig):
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

    max_age: int = 30
    min_hits: int = 2
    output_box: OutputBox = "filtered"
    high_threshold: float = 0.5
    low_threshold: float = 0.1
    new_track_threshold: float = 0.6
    match_threshold: float = 0.2
    second_match_threshold: float = 0.5
    tentative_match_threshold: float = 0.3
    fuse_score: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in (
            "high_threshold", "low_threshold", "new_track_threshold", "match_threshold",
            "second_match_threshold", "tentative_match_threshold",
        ):
            self._check_unit(name, getattr(self, name))


class ByteTrack(_BaseTracker):
    """ByteTrack multi-object tracker; one instance per video stream. ``update`` has the contract of
    :class:`robosight.track.SORT` (confirmed tracks matched in this frame, ``tracker_id``,
    ``data["input_index"]``; input not modified)."""

    config: ByteTrackConfig

    def __init__(self, config: ByteTrackConfig | None = None) -> None:
        super().__init__(config or ByteTrackConfig())

    def _associate(
        self, boxes: NDArray[np.float64], scores: NDArray[np.float32], classes: NDArray[np.int32]
    ) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]]:
        cfg = self.config
        t = self._t
        high = np.flatnonzero(scores >= cfg.high_threshold)
        low = np.flatnonzero((scores >= cfg.low_threshold) & (scores < cfg.high_threshold))
        pred = self._predicted_boxes()
        pool = np.flatnonzero(t.confirmed)
        tentative = np.flatnonzero(~t.confirmed)
        det_parts: list[NDArray[np.intp]] = []
        trk_parts: list[NDArray[np.intp]] = []

        # 1: confident detections against confirmed (tracked and lost) tracks.
        sim = iou_matrix(boxes[high], pred[pool])
        if cfg.fuse_score:
            sim *= scores[high, None]
        same = self._same_class(classes[high], pool)
        if same is not None:
            sim *= same
        d, k, free_d, free_k = linear_assignment(sim, cfg.match_threshold)
        det_parts.append(high[d])
        trk_parts.append(pool[k])
        high_left = high[free_d]
        pool_left = pool[free_k]

        # 2: weak detections against tracks that were tracked until the last frame (not lost ones).
        recent = pool_left[t.last_frame[pool_left] == self._frame - 1]
        if low.size and recent.size:
            sim = iou_matrix(boxes[low], pred[recent])
            same = self._same_class(classes[low], recent)
            if same is not None:
                sim *= same
            d, k, _, _ = linear_assignment(sim, cfg.second_match_threshold)
            det_parts.append(low[d])
            trk_parts.append(recent[k])

        # 3: tentative tracks get the confident detections left over.
        if tentative.size and high_left.size:
            sim = iou_matrix(boxes[high_left], pred[tentative])
            if cfg.fuse_score:
                sim *= scores[high_left, None]
            same = self._same_class(classes[high_left], tentative)
            if same is not None:
                sim *= same
            d, k, free_d, _ = linear_assignment(sim, cfg.tentative_match_threshold)
            det_parts.append(high_left[d])
            trk_parts.append(tentative[k])
            high_left = high_left[free_d]

        new = high_left[scores[high_left] >= cfg.new_track_threshold]
        return np.concatenate(det_parts), np.concatenate(trk_parts), new

    def _dead_mask(self) -> NDArray[np.bool_]:
        t = self._t
        missed = self._frame - t.last_frame
        return (missed > self.config.max_age) | (~t.confirmed & (missed > 0))
