"""OC-SORT (Cao et al. 2023), batched: SORT plus

- observation-centric momentum (OCM): the association score adds how well the direction from a track's
  observation ``delta_t`` frames ago to a detection agrees with the track's observed direction of motion;
- observation-centric recovery (OCR): detections left unmatched are tried against the *last observed* box
  of the tracks left unmatched (a track that stopped or was occluded is found where it was seen);
- observation-centric re-update (ORU): when a track is found again after a gap, its filter is re-run from
  its last observation along a straight virtual trajectory to the new one, so the velocity it drifted on
  while unobserved is replaced;

and BYTE's second stage (weak detections against the tracks still unmatched), as OC-SORT's ``use_byte``.
Confirmed tracks stay confirmed through a gap (OC-SORT asks for ``min_hits`` consecutive matches again).
Defaults follow the OC-SORT paper (``use_byte`` off, last observation as output box).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from robosight.errors import ParameterError
from robosight.track.association import (
    iou_matrix,
    linear_assignment,
    momentum_terms,
    observed_direction,
    previous_observation,
)
from robosight.track.core import (
    BaseTracker,
    FrameDetections,
    ScoreSplitConfig,
    iou_of_boxes,
)
from robosight.track.reupdate import reupdate_table_rows
from robosight.track.table import TrackTable


@dataclass(frozen=True)
class OCSORTConfig(ScoreSplitConfig):
    """:class:`TrackerConfig` plus:

    - ``high_threshold``: detections at or above it are matched first and can start tracks;
    - ``low_threshold``: detections between it and ``high_threshold`` are matched in the BYTE stage
      (``use_byte``);
    - ``iou_threshold``: least IoU of any match;
    - ``delta_t``: frames back to the observation a track's direction is measured from;
    - ``inertia``: weight of the direction term (OC-SORT's ``vdc_weight``), scaled by detection
      confidence;
    - ``fuse_score``: weigh first-stage IoUs by detection confidence (BoT-SORT's fused score).
    """

    iou_threshold: float = 0.3
    delta_t: int = 3
    inertia: float = 0.2
    use_byte: bool = False
    fuse_score: bool = False

    UNIT_FIELDS: ClassVar[tuple[str, ...]] = (*ScoreSplitConfig.UNIT_FIELDS, "iou_threshold")

    def __post_init__(self) -> None:
        super().__post_init__()
        if isinstance(self.delta_t, bool) or not isinstance(self.delta_t, int) or self.delta_t < 1:
            raise ParameterError("delta_t", f"must be an integer >= 1, got {self.delta_t!r}")
        if self.inertia < 0:
            raise ParameterError("inertia", f"must be >= 0, got {self.inertia!r}")


class _OCTable(TrackTable):
    velocity: NDArray[np.float64]  # unit direction (dx, dy) of observed motion, 0 until known
    fixed_mean: NDArray[np.float64]  # filter state right after the last matched update (for ORU)
    fixed_cov: NDArray[np.float64]
    hist_box: NDArray[np.float64]  # ring of the last delta_t observations, slot = frame % delta_t
    hist_frame: NDArray[np.int64]

    SPEC = {
        **TrackTable.SPEC,
        "velocity": ((2,), np.float64),
        "fixed_mean": ((8,), np.float64),
        "fixed_cov": ((8, 8), np.float64),
    }


class OCSORT(BaseTracker):
    """OC-SORT multi-object tracker (with BYTE's low-score stage); one instance per video stream.
    ``update`` has the contract of :class:`robosight.track.SORT` (confirmed tracks matched in this frame,
    ``tracker_id``, ``data["input_index"]``; input not modified)."""

    config: OCSORTConfig
    _t: _OCTable

    def __init__(self, config: OCSORTConfig | None = None) -> None:
        cfg = config or OCSORTConfig()
        if cfg.cmc is not None:
            # Its observation history (last boxes, re-update snapshots) would stay in old-frame pixels.
            raise ParameterError("cmc", "OC-SORT does not support camera-motion compensation; use BoTSORT")
        d = cfg.delta_t

        class Table(_OCTable):
            SPEC = {**_OCTable.SPEC, "hist_box": ((d, 4), np.float64), "hist_frame": ((d,), np.int64)}
            KALMAN_STATES = (("mean", "cov"), ("fixed_mean", "fixed_cov"))

        self._table_type = Table
        # States in the column form (see BaseTracker._columns_ok), the re-update's snapshots too.
        self._columns_ok = cfg.iou_threshold > 0
        super().__init__(cfg)

    def _previous_observation(self) -> NDArray[np.float64]:
        t = self._t
        return previous_observation(t.hist_box, t.hist_frame, t.box, self._frame)

    def _associate(self, dets: FrameDetections) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]]:
        cfg = self.config
        t = self._t
        boxes, scores, classes = dets
        high = np.flatnonzero(scores >= cfg.high_threshold)
        n_trk = len(t)
        if n_trk == 0:
            self._prev = np.zeros((0, 4))
            return np.zeros(0, np.intp), np.zeros(0, np.intp), high
        pred = self._predicted_boxes()
        self._prev = prev = self._previous_observation()
        det_parts: list[NDArray[np.intp]] = []
        trk_parts: list[NDArray[np.intp]] = []

        # 1: confident detections, IoU with the prediction plus the direction term.
        hb = boxes[high]
        iou = iou_matrix(hb, pred)
        iou = self._gate_class(iou, classes[high], slice(None))
        score = iou * scores[high, None] if cfg.fuse_score else iou.copy()
        if cfg.inertia > 0 and high.size:
            di, ti, term = momentum_terms(iou >= cfg.iou_threshold, t.velocity, prev, hb, scores[high], cfg.inertia)
            score[di, ti] += term
        d, k, free_d, free_k = linear_assignment(score, cfg.iou_threshold, gate=iou)
        det_parts.append(high[d])
        trk_parts.append(k)
        high_left = high[free_d]
        trk_left = free_k

        # 2 (BYTE): weak detections against the predictions of the tracks left.
        if cfg.use_byte and trk_left.size:
            low = np.flatnonzero((scores >= cfg.low_threshold) & (scores < cfg.high_threshold))
            if low.size:
                d, k, _, trk_left = self._match(dets, low, trk_left, iou_of_boxes(boxes, pred), cfg.iou_threshold)
                det_parts.append(d)
                trk_parts.append(k)

        # 3 (OCR): confident detections left against the last observed boxes of the tracks left.
        if high_left.size and trk_left.size:
            d, k, high_left, _ = self._match(dets, high_left, trk_left, iou_of_boxes(boxes, t.box), cfg.iou_threshold)
            det_parts.append(d)
            trk_parts.append(k)
        return np.concatenate(det_parts), np.concatenate(trk_parts), high_left

    def _before_update(self, trk: NDArray[np.intp], boxes: NDArray[np.float64]) -> None:
        t = self._t
        # OCM: direction of motion from the delta_t-back observation to this one.
        t.velocity[trk] = observed_direction(self._prev[trk], boxes)
        gap = self._frame - t.last_frame[trk]
        refound = gap > 1
        if refound.any():
            self._reupdate(trk[refound], gap[refound], boxes[refound])

    def _reupdate(self, rows: NDArray[np.intp], gap: NDArray[np.int64], boxes: NDArray[np.float64]) -> None:
        """ORU: from the state fixed at the last observation, predict and update along the straight line
        to the new box through the missed frames; the caller then updates with the new box itself."""
        reupdate_table_rows(self._kf, self._t, rows, boxes, gap, self._columns)

    def _after_update(self, trk: NDArray[np.intp], boxes: NDArray[np.float64]) -> None:
        t = self._t
        t.fixed_mean[trk] = t.mean[trk]
        t.fixed_cov[trk] = t.cov[trk]
        slot = self._frame % self.config.delta_t
        t.hist_box[trk, slot] = boxes
        t.hist_frame[trk, slot] = self._frame

    def _birth_fields(
        self, boxes: NDArray[np.float64], mean: NDArray[np.float64], cov: NDArray[np.float64]
    ) -> dict[str, NDArray[Any]]:
        k = boxes.shape[0]
        d = self.config.delta_t
        hist_box = np.zeros((k, d, 4))
        hist_frame = np.full((k, d), -1, np.int64)
        slot = self._frame % d
        hist_box[:, slot] = boxes
        hist_frame[:, slot] = self._frame
        return {"fixed_mean": mean, "fixed_cov": cov, "hist_box": hist_box, "hist_frame": hist_frame}

