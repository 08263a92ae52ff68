"""ByteTrack (Zhang et al. 2022): high-score detections are matched first (IoU times detection score),
then low-score detections to the tracks still unmatched; tentative tracks get one more chance against the
leftover high-score detections; new tracks start only from confident detections. Defaults are the
reference implementation's."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from robosight.errors import ParameterError
from robosight.track.association import (
    NO_ROWS,
    buffered_boxes,
    height_iou_pairs,
    iou_matrix,
    linear_assignment,
    momentum_terms,
    nonzero_pairs,
    observed_direction,
    previous_observation,
)
from robosight.track.core import (
    BaseTracker,
    FrameDetections,
    OutputBox,
    ScoreSplitConfig,
    rows_of,
)
from robosight.track.reupdate import reupdate_table_rows
from robosight.track.table import TrackTable


@dataclass(frozen=True)
class ByteTrackConfig(ScoreSplitConfig):
    """:class:`TrackerConfig` plus:

    - ``high_threshold``: detections at or above it are matched first (ByteTrack's ``track_thresh``);
    - ``low_threshold``: detections between it and ``high_threshold`` are matched second;
    - ``new_track_threshold``: least confidence that starts a track;
    - ``match_threshold``: least IoU × confidence of a first-stage match (1 - ByteTrack's
      ``match_thresh`` cost), ``second_match_threshold`` least IoU of a second-stage match,
      ``tentative_match_threshold`` for matching tentative tracks;
    - ``fuse_score``: weigh first-stage IoUs by detection confidence.

    A tentative track (fewer than ``min_hits`` matches) that misses a frame is deleted.

    Switches, each off by default (measured in ``docs/bench/track.md``, "Ablation, cross-validated"):

    - ``buffer_ratio``: buffered IoU (C-BIoU): every detection and predicted box is widened by this
      fraction of its width on the left and on the right, and of its height above and below, before the
      IoU of every stage (0: plain IoU); small or fast boxes that do not overlap their prediction can
      still match;
    - ``height_iou``: height-modulated IoU (Hybrid-SORT's HMIoU): every stage's IoU times the IoU of the
      two boxes' vertical extents, so boxes of different heights (a near and a far person) match less;
    - ``second_stage_lost``: let the second (low-score) stage match lost tracks too, not only the tracks
      matched in the previous frame;
    - ``confirm_threshold``: a track matched to a detection at least this confident is confirmed at once
      (else after ``min_hits`` matches); ``None`` for off;
    - ``max_age_confidence_power``: a lost track is deleted after ``max_age × c ** p`` unmatched frames,
      ``c`` its mean matched confidence and ``p`` this power (0: ``max_age`` for every track);
    - ``reupdate``: OC-SORT's observation-centric re-update: a track found again after a gap has its
      filter re-run from its last observation along the straight line to the new box;
    - ``momentum``: OC-SORT's observation-centric momentum (its ``inertia``, 0.2 there; 0: off): the
      first stage scores IoU × confidence plus ``momentum`` × confidence × how well the direction from
      the track's observation ``momentum_delta_t`` frames ago to the detection agrees with the track's
      observed direction of motion (:func:`~robosight.track.association.direction_consistency`, in
      [-0.5, 0.5]); a pair is still allowed only if IoU × confidence reaches ``match_threshold``.
    """

    min_hits: int = 2
    output_box: OutputBox = "filtered"
    high_threshold: float = 0.5
    new_track_threshold: float = 0.6
    match_threshold: float = 0.2
    second_match_threshold: float = 0.5
    tentative_match_threshold: float = 0.3
    fuse_score: bool = True
    buffer_ratio: float = 0.0
    height_iou: bool = False
    second_stage_lost: bool = False
    confirm_threshold: float | None = None
    max_age_confidence_power: float = 0.0
    reupdate: bool = False
    momentum: float = 0.0
    momentum_delta_t: int = 3

    UNIT_FIELDS: ClassVar[tuple[str, ...]] = (
        *ScoreSplitConfig.UNIT_FIELDS,
        "new_track_threshold", "match_threshold", "second_match_threshold", "tentative_match_threshold",
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        d = self.momentum_delta_t
        if isinstance(d, bool) or not isinstance(d, int) or d < 1:
            raise ParameterError("momentum_delta_t", f"must be an integer >= 1, got {d!r}")
        for name in ("buffer_ratio", "max_age_confidence_power", "momentum"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= float(value) < float("inf"):
                raise ParameterError(name, f"must be a finite number >= 0, got {value!r}")
        for name in ("height_iou", "second_stage_lost", "reupdate"):
            if not isinstance(getattr(self, name), bool):
                raise ParameterError(name, f"must be True or False, got {getattr(self, name)!r}")
        c = self.confirm_threshold
        if c is not None and (isinstance(c, bool) or not isinstance(c, (int, float)) or not 0.0 <= float(c) <= 1.0):
            raise ParameterError("confirm_threshold", f"must be None or a number in [0, 1], got {c!r}")


class _ByteTable(TrackTable):
    score_sum: NDArray[np.float64]  # summed matched confidences (max_age_confidence_power)
    fixed_mean: NDArray[np.float64]  # filter state right after the last matched update (reupdate)
    fixed_cov: NDArray[np.float64]
    velocity: NDArray[np.float64]  # unit direction of observed motion, 0 until known (momentum)
    hist_box: NDArray[np.float64]  # ring of the last momentum_delta_t observations, slot = frame % d
    hist_frame: NDArray[np.int64]


class ByteTrack(BaseTracker):
    """ByteTrack multi-object tracker; one instance per video stream. ``update`` has the contract of
    :class:`robosight.track.SORT` (confirmed tracks matched in this frame, ``tracker_id``,
    ``data["input_index"]``; input not modified)."""

    config: ByteTrackConfig
    _t: _ByteTable  # score_sum, fixed_mean/fixed_cov, velocity/hist_* exist only while their switch is on

    def __init__(self, config: ByteTrackConfig | None = None) -> None:
        cfg = config or ByteTrackConfig()
        extra: dict[str, tuple[tuple[int, ...], Any]] = {}
        if cfg.max_age_confidence_power > 0:
            extra["score_sum"] = ((), np.float64)
        if cfg.reupdate:
            extra.update(fixed_mean=((8,), np.float64), fixed_cov=((8, 8), np.float64))
        if cfg.momentum > 0:
            d = cfg.momentum_delta_t
            extra.update(velocity=((2,), np.float64), hist_box=((d, 4), np.float64), hist_frame=((d,), np.int64))
        self._prev = np.zeros((0, 4))
        if extra:
            # The switches' own fields only when they are on: the default table stays as small as it was.
            class Table(_ByteTable):
                SPEC = {**TrackTable.SPEC, **extra}
                KALMAN_STATES = (("mean", "cov"), ("fixed_mean", "fixed_cov")) if cfg.reupdate else (("mean", "cov"),)

            self._table_type = Table
        # The re-update's own states (fixed_mean, fixed_cov) take the column form with the others.
        thresholds = (cfg.match_threshold, cfg.second_match_threshold, cfg.tentative_match_threshold)
        self._columns_ok = min(thresholds) > 0
        self._keeps_box = cfg.reupdate or cfg.momentum > 0
        self._keeps_score = cfg.confirm_threshold is not None or cfg.max_age_confidence_power > 0
        self._update_hooks = self._keeps_box or cfg.max_age_confidence_power > 0
        # The score and match thresholds as 0-d float32 arrays: the float32 comparison NumPy makes of the
        # Python floats with the float32 scores and similarities, without converting them on every call.
        self._high, self._low, self._new = (
            np.array(x, np.float32) for x in (cfg.high_threshold, cfg.low_threshold, cfg.new_track_threshold)
        )
        self._match_min, self._second_min, self._tentative_min = (np.array(x, np.float32) for x in thresholds)
        # What the frame's end needs of this frame's association: whether it matched every tentative
        # track (_dead_mask), and whether it matched none (_confirms_none).
        self._tentatives_matched = self._no_tentative_matched = True
        super().__init__(cfg)

    def _associate(self, dets: FrameDetections) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]]:
        cfg = self.config
        t = self._t
        scores = dets.scores
        is_high = scores >= self._high
        high = is_high.nonzero()[0]
        n_trk = t.track_id.shape[0]
        if n_trk == 0:
            self._tentatives_matched = self._no_tentative_matched = True
            return NO_ROWS, NO_ROWS, high[scores[high] >= self._new]
        # (scores < high) as ~is_high: the same for every score, NaN included (it fails the first test);
        # a > b on booleans is a & ~b in one call.
        low = ((scores >= self._low) > is_high).nonzero()[0]
        # One IoU matrix for the frame (every detection × every track); each stage takes its rows and columns.
        # In float32 from the start (the detections' own boxes, the predictions cast once): the same
        # values iou_matrix would cast them to.
        pred = self._kalman_xyxy32()
        det32 = self._det_xyxy32
        if cfg.buffer_ratio > 0:
            sim = iou_matrix(buffered_boxes(det32, cfg.buffer_ratio), buffered_boxes(pred, cfg.buffer_ratio))
        else:
            sim = iou_matrix(det32, pred)
        if cfg.height_iou:
            # Only where the boxes overlap: elsewhere the IoU is 0 and stays 0.
            di, ti = nonzero_pairs(sim > 0)
            if di.size:
                sim[di, ti] *= height_iou_pairs(det32[di], pred[ti])
        iou = rows_of(sim)
        # The first and third stages' IoU × confidence, for the whole matrix at once (elementwise: the
        # same products as weighing each stage's rows).
        fused = rows_of(sim * scores[:, None]) if cfg.fuse_score else iou
        confirmed = t.confirmed
        pool = confirmed.nonzero()[0]

        # 1: confident detections against confirmed (tracked and lost) tracks.
        if cfg.momentum > 0:
            self._prev = previous_observation(t.hist_box, t.hist_frame, t.box, self._frame)
            d1, k1, high_left, pool_left = self._momentum_match(dets, high, pool, fused)
        else:
            # The tracks left over only go on to the second stage, which needs weak detections.
            d1, k1, high_left, pool_left = self._match(
                dets, high, pool, fused, self._match_min, unmatched_tracks=low.size > 0
            )

        # 2: weak detections against tracks that were tracked until the last frame (not lost ones).
        d2 = k2 = NO_ROWS
        if low.size and pool_left.size:
            recent = pool_left if cfg.second_stage_lost else pool_left[t.last_frame[pool_left] == self._previous]
            d2, k2, _, _ = self._match(
                dets, low, recent, iou, self._second_min, unmatched_detections=False, unmatched_tracks=False
            )

        # 3: tentative tracks get the confident detections left over.
        d3 = k3 = NO_ROWS
        if high_left.size and pool.size < n_trk:
            tentative = (~confirmed).nonzero()[0]
            d3, k3, high_left, _ = self._match(
                dets, high_left, tentative, fused, self._tentative_min, unmatched_tracks=False
            )

        # Only the third stage matches tentative tracks, each to its own detection.
        self._tentatives_matched = d3.size == n_trk - pool.size
        self._no_tentative_matched = d3.size == 0
        # Usually every confident detection found a track: then no NumPy calls for the births.
        new = high_left[scores[high_left] >= self._new] if high_left.size else NO_ROWS
        if d2.size == 0 and d3.size == 0:
            return d1, k1, new
        return np.concatenate((d1, d2, d3)), np.concatenate((k1, k2, k3)), new

    def _momentum_match(
        self, dets: FrameDetections, det: NDArray[np.intp], trk: NDArray[np.intp], fused: Any
    ) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]]:
        """The first stage with OC-SORT's momentum term (see ``ByteTrackConfig.momentum``); ``fused`` is
        the first stage's :data:`~robosight.track.core.Similarity` (IoU, times confidence if
        ``fuse_score``)."""
        cfg = self.config
        if det.size == 0 or trk.size == 0:
            return NO_ROWS, NO_ROWS, det, trk
        gate = fused(det, trk)
        if cfg.class_aware:
            gate = self._gate_class(gate, dets.classes[det], trk)
        di, ti, term = momentum_terms(gate >= self._match_min, self._t.velocity[trk], self._prev[trk],
                                      dets.boxes[det], dets.scores[det], cfg.momentum)
        if di.size == 0:
            return NO_ROWS, NO_ROWS, det, trk
        score = np.zeros(gate.shape)
        score[di, ti] = gate[di, ti] + term
        d, k, free_d, free_k = linear_assignment(score, self._match_min, gate=gate)
        return det[d], trk[k], det[free_d], trk[free_k]

    def _confirms_none(self) -> bool:
        # The only unconfirmed tracks matched were born this frame (no tentative track was), and one hit
        # confirms none of them (after the first min_hits frames): four frames in five on MOT15.
        cfg = self.config
        return cfg.confirm_threshold is None and self._no_tentative_matched and self._frame > cfg.min_hits > 1

    def _output_mask(self, matched: NDArray[np.bool_]) -> NDArray[np.bool_]:
        out = super()._output_mask(matched)
        c = self.config.confirm_threshold
        if c is not None:
            out = out | (matched & (self._t.score >= c))
        return out

    def _dead_mask(self, matched: NDArray[np.bool_]) -> NDArray[np.bool_]:
        t = self._t
        cfg = self.config
        if cfg.max_age_confidence_power > 0:
            mean_conf = t.score_sum / t.hits
            age = cfg.max_age * mean_conf ** cfg.max_age_confidence_power
            return (self._frame - t.last_frame > age) | ~(t.confirmed | matched)
        old = t.last_frame < self._oldest_alive  # unmatched for over max_age frames
        if self._tentatives_matched:
            return old  # no track is tentative and unmatched (five frames in six on MOT15): only age kills
        # ... or tentative and unmatched in this frame (a >= b on booleans is a | ~b in one call).
        return old >= (t.confirmed | matched)

    def _birth(self, rows: NDArray[np.intp], dets: FrameDetections) -> None:
        super()._birth(rows, dets)
        cfg = self.config
        if cfg.max_age_confidence_power > 0 or cfg.reupdate or cfg.momentum > 0:
            t = self._t
            new = slice(len(t) - rows.shape[0], None)
            if cfg.max_age_confidence_power > 0:
                t.score_sum[new] = dets.scores[rows]
            if cfg.reupdate:
                t.fixed_mean[new] = t.mean[new]
                t.fixed_cov[new] = t.cov[new]
            if cfg.momentum > 0:
                t.hist_frame[new] = -1
                t.hist_frame[new, self._frame % cfg.momentum_delta_t] = self._frame
                t.hist_box[new, self._frame % cfg.momentum_delta_t] = dets.boxes[rows]

    def _before_update(self, trk: NDArray[np.intp], boxes: NDArray[np.float64]) -> None:
        t = self._t
        if self.config.momentum > 0:
            # The direction of motion from the delta_t-back observation to this one: self._prev holds
            # every track's, looked up this frame before the first stage (the history changes only after
            # the updates).
            t.velocity[trk] = observed_direction(self._prev.take(trk, 0), boxes)
        if not self.config.reupdate:
            return
        gap = self._frame - t.last_frame[trk]
        refound = (gap > 1).nonzero()[0]
        if refound.size:
            reupdate_table_rows(self._kf, t, trk[refound], boxes[refound], gap[refound], self._columns)

    def _after_update(self, trk: NDArray[np.intp], boxes: NDArray[np.float64]) -> None:
        cfg = self.config
        t = self._t
        if cfg.max_age_confidence_power > 0:
            t.score_sum[trk] += t.score[trk]
        if cfg.reupdate:
            t.fixed_mean[trk] = t.mean[trk]
            t.fixed_cov[trk] = t.cov[trk]
        if cfg.momentum > 0:
            slot = self._frame % cfg.momentum_delta_t
            t.hist_box[trk, slot] = boxes
            t.hist_frame[trk, slot] = self._frame

    def _camera_moved(self, affine: NDArray[np.float64]) -> None:
        t = self._t
        if self.config.reupdate and len(t):
            # The re-update's starting point (last observation, state fixed there) moves with the camera too.
            from robosight.track.cmc import warp_boxes, warp_kalman_states

            t.fixed_mean, t.fixed_cov = warp_kalman_states(t.fixed_mean, t.fixed_cov, affine, self.config.parametrization)
            t.box = warp_boxes(t.box, affine).astype(np.float64)
        if self.config.momentum > 0 and len(t):
            from robosight.track.cmc import warp_boxes

            n, d = t.hist_frame.shape
            t.hist_box = warp_boxes(t.hist_box.reshape(-1, 4), affine).astype(np.float64).reshape(n, d, 4)
            if not self.config.reupdate:
                t.box = warp_boxes(t.box, affine).astype(np.float64)
