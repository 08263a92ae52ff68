"""SORT (Bewley et al. 2016): Kalman prediction, one IoU assignment, tracks output after ``min_hits``
consecutive matches. The defaults are the reference implementation's (``max_age=1``, ``min_hits=3``,
IoU 0.3, the Kalman estimate as output box); the filter is :class:`BoxKalman` (DeepSORT's noise model)
rather than the reference's hand-set one."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from robosight.track.association import NO_ROWS, iou_matrix, matched_pairs, unmatched
from robosight.track.core import BaseTracker, FrameDetections, OutputBox, TrackerConfig


@dataclass(frozen=True)
class SORTConfig(TrackerConfig):
    """:class:`TrackerConfig` plus ``iou_threshold`` (least IoU of a match) and ``min_confidence``
    (detections below it are ignored)."""

    max_age: int = 1
    min_hits: int = 3
    output_box: OutputBox = "filtered"
    iou_threshold: float = 0.3
    min_confidence: float = 0.0

    UNIT_FIELDS: ClassVar[tuple[str, ...]] = ("iou_threshold", "min_confidence")


class SORT(BaseTracker):
    """SORT multi-object tracker; one instance per video stream.

    ``update(detections, frame=None) -> Detections`` returns the tracks matched in this frame that have
    ``min_hits`` consecutive matches (any matched track in the first ``min_hits`` frames), with
    ``tracker_id`` (positive, counted by this instance, never reused) and ``data["input_index"]`` (their
    row in ``detections``, whose confidence, class, mask and data they carry). The input is not modified.

    Two objects moving right by 2-3 px a frame keep their ids, in whatever order the detector lists them:

    >>> from robosight.detect import Detections
    >>> def boxes(*x1):
    ...     return Detections([[x, 10, x + 20, 50] for x in x1], np.full(len(x1), 0.9), np.zeros(len(x1)))
    >>> tracker = SORT()
    >>> tracker.update(boxes(0, 100)).tracker_id.tolist()
    [1, 2]
    >>> out = tracker.update(boxes(103, 2))  # the second frame lists them the other way round
    >>> out.tracker_id.tolist(), out.data["input_index"].tolist()
    ([1, 2], [1, 0])
    """

    config: SORTConfig
    _uses_streak = True
    _keeps_box = False
    _update_hooks = False

    def __init__(self, config: SORTConfig | None = None) -> None:
        cfg = config or SORTConfig()
        self._columns_ok = cfg.iou_threshold > 0  # see BaseTracker._columns_ok
        self._iou_min = np.array(cfg.iou_threshold, np.float32)  # see linear_assignment's threshold
        super().__init__(cfg)

    def _associate(self, dets: FrameDetections) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]]:
        cfg = self.config
        scores = dets.scores
        det32 = self._det_xyxy32
        if cfg.min_confidence > 0:
            cand = (scores >= cfg.min_confidence).nonzero()[0]
            det32 = det32.take(cand, 0)
        else:
            cand = np.arange(scores.shape[0])
        if self._t.track_id.shape[0] == 0 or cand.size == 0:
            return NO_ROWS, NO_ROWS, cand
        # Every candidate against every track: the IoU of the float32 boxes, which iou_matrix would cast
        # the float64 ones to.
        sim = iou_matrix(det32, self._kalman_xyxy32())
        sim = self._gate_class(sim, dets.classes[cand], slice(None))
        d, trk = matched_pairs(sim, self._iou_min)  # the tracks left over are not needed
        return cand[d], trk, cand[unmatched(d, cand.shape[0])]

    def _output_mask(self, matched: NDArray[np.bool_]) -> NDArray[np.bool_]:
        # SORT's rule: after a missed frame a track needs min_hits consecutive matches again.
        t = self._t
        if self._frame <= self.config.min_hits:
            return matched
        return matched & (t.streak >= self._min_hits)
