"""ByteTrack (Zhang et al. 2022): high-score detections are matched first (IoU times detection score),
then low-score detections to the tracks still unmatched; tentative tracks get one more chance against the
leftover high-score detections; new tracks start only from confident detections. Defaults are the
reference implementation's."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from robosight.track.association import iou_matrix
from robosight.track.core import _EMPTY, OutputBox, _BaseTracker, _FrameDetections, _ScoreSplitConfig, rows_of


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
        is_high = scores >= cfg.high_threshold
        high = is_high.nonzero()[0]
        n_trk = t.track_id.shape[0]
        if n_trk == 0:
            return _EMPTY, _EMPTY, high[scores[high] >= cfg.new_track_threshold]
        # (scores < high) as ~is_high: the same for every score, NaN included (it fails the first test).
        low = ((scores >= cfg.low_threshold) & ~is_high).nonzero()[0]
        # One IoU matrix for the frame (every detection × every track); each stage takes its rows and columns.
        # In float32 from the start (the detections' own boxes, the predictions cast once): the same
        # values iou_matrix would cast them to.
        pred = self._kf.to_xyxy(t.mean, out=np.empty((n_trk, 4), np.float32))
        iou = rows_of(iou_matrix(self._det_xyxy32, pred))
        confirmed = t.confirmed
        pool = confirmed.nonzero()[0]

        # 1: confident detections against confirmed (tracked and lost) tracks.
        d1, k1, high_left, pool_left = self._match(dets, high, pool, iou, cfg.match_threshold, cfg.fuse_score)

        # 2: weak detections against tracks that were tracked until the last frame (not lost ones).
        d2 = k2 = _EMPTY
        if low.size and pool_left.size:
            recent = pool_left[t.last_frame[pool_left] == self._frame - 1]
            d2, k2, _, _ = self._match(dets, low, recent, iou, cfg.second_match_threshold)

        # 3: tentative tracks get the confident detections left over.
        d3 = k3 = _EMPTY
        if high_left.size and pool.size < n_trk:
            tentative = (~confirmed).nonzero()[0]
            d3, k3, high_left, _ = self._match(
                dets, high_left, tentative, iou, cfg.tentative_match_threshold, cfg.fuse_score
            )

        new = high_left[scores[high_left] >= cfg.new_track_threshold]
        if d2.size == 0 and d3.size == 0:
            return d1, k1, new
        return np.concatenate((d1, d2, d3)), np.concatenate((k1, k2, k3)), new

    def _dead_mask(self, matched: NDArray[np.bool_]) -> NDArray[np.bool_]:
        t = self._t
        # Unmatched for over max_age frames, or tentative and unmatched in this frame.
        return (t.last_frame < self._frame - self.config.max_age) | ~(t.confirmed | matched)
