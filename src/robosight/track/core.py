"""What every multi-object tracker here shares: the track table (one array per field, one row per track,
no per-track objects), the Kalman step, camera-motion compensation, births, deaths and the output rows.

A tracker subclass implements :meth:`BaseTracker._associate` only. Frames are counted from 1 by each
tracker instance; track IDs are positive, counted by the instance, given when a track is confirmed and
never reused.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, Callable, ClassVar, Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray

from robosight.detect.detections import Detections
from robosight.errors import InputError, ParameterError
from robosight.track.association import NO_ROWS, Match, iou_matrix, matched_pairs, unmatched
from robosight.track.kalman import COV_BLOCKS, BoxKalman, Parametrization, nsa_noise_scale
from robosight.track.table import TrackTable, table_subset

_NO_BOXES = np.zeros((0, 4))
_ONE = np.array(1, np.int64)  # a 0-d array: NumPy adds it without converting a Python int on every call

Similarity = Callable[[NDArray[np.intp], NDArray[np.intp]], NDArray[np.float32]]
"""A matching stage's scores: ``similarity(det, trk)`` is a (len(det), len(trk)) float32 array (higher is
better) of detection rows ``det`` against track rows ``trk`` (each ascending and distinct); it may be a
matrix the stages share, so it is read, never written into."""


def iou_of_boxes(det_boxes: NDArray[np.float64], track_boxes: NDArray[np.float64]) -> Similarity:
    """:data:`Similarity` of the IoU between ``det_boxes`` (one per detection row) and ``track_boxes``
    (one per track row), computed for the stage's rows only."""
    return lambda det, trk: iou_matrix(det_boxes[det], track_boxes[trk])


def rows_of(matrix: NDArray[np.float32]) -> Similarity:
    """:data:`Similarity` taken from ``matrix`` (every detection × every track row, e.g. the frame's IoU
    computed once): its rows ``det`` and columns ``trk``. IoU is elementwise, so for IoU it is
    :func:`iou_of_boxes`'s matrix bit for bit."""
    n, m = matrix.shape

    def take(det: NDArray[np.intp], trk: NDArray[np.intp]) -> NDArray[np.float32]:
        # All the rows (or columns), ascending and distinct, are the matrix itself: no copy (half of
        # MOT15's first stages take all of both). Two take() calls: the same entries as
        # matrix[det[:, None], trk] at a third of its cost.
        rows = matrix if det.shape[0] == n else matrix.take(det, 0)
        return rows if trk.shape[0] == m else rows.take(trk, 1)

    return take

TENTATIVE = 0
CONFIRMED = 1
LOST = 2
"""Track states reported by :meth:`BaseTracker.track_states`: ``TENTATIVE`` (not yet ``min_hits``
matches), ``CONFIRMED`` (matched this frame), ``LOST`` (confirmed, but unmatched for a frame or more;
deleted after ``max_age`` frames unmatched)."""

OutputBox = Literal["detection", "filtered"]


class FrameDetections(NamedTuple):
    """One frame's detections as the trackers match them: ``boxes`` (N, 4) xyxy float64 pixels,
    ``scores`` (N,) confidences, ``classes`` (N,) class ids."""

    boxes: NDArray[np.float64]
    scores: NDArray[np.float32]
    classes: NDArray[np.int32]


@dataclass(frozen=True)
class TrackerConfig:
    """Settings shared by the trackers (each tracker's config dataclass extends this).

    - ``max_age``: frames a track may go unmatched before it is deleted;
    - ``min_hits``: matches a track needs before it is confirmed, gets an ID and is output (tracks born in
      the first ``min_hits`` frames of a stream are confirmed at once, as SORT does);
    - ``output_box``: ``"detection"`` outputs the matched detection's box, ``"filtered"`` the Kalman
      estimate after the update;
    - ``class_aware``: only match detections to tracks of the same class;
    - ``parametrization``, ``std_weight_position``, ``std_weight_velocity``: the :class:`BoxKalman`;
    - ``cmc``: camera-motion compensation method for
      :class:`robosight.track.cmc.CameraMotionEstimator` (e.g. ``"sparse_flow"``), used when
      ``update`` is given the frame; ``None`` for none;
    - ``nsa_kalman``: scale each matched detection's measurement noise by its confidence
      (:func:`robosight.track.kalman.nsa_noise_scale`, StrongSORT's NSA Kalman), so confident boxes pull
      the track harder.

    A subclass lists its fields that must lie in [0, 1] in ``UNIT_FIELDS``.
    """

    UNIT_FIELDS: ClassVar[tuple[str, ...]] = ()

    max_age: int = 30
    min_hits: int = 3
    output_box: OutputBox = "detection"
    class_aware: bool = False
    parametrization: Parametrization = "xyah"
    std_weight_position: float = 1.0 / 20
    std_weight_velocity: float = 1.0 / 160
    cmc: str | None = None
    nsa_kalman: bool = False

    def __post_init__(self) -> None:
        if isinstance(self.max_age, bool) or not isinstance(self.max_age, int) or self.max_age < 0:
            raise ParameterError("max_age", f"must be an integer >= 0, got {self.max_age!r}")
        if isinstance(self.min_hits, bool) or not isinstance(self.min_hits, int) or self.min_hits < 1:
            raise ParameterError("min_hits", f"must be an integer >= 1, got {self.min_hits!r}")
        if self.output_box not in ("detection", "filtered"):
            raise ParameterError("output_box", f"must be 'detection' or 'filtered', got {self.output_box!r}")
        if self.parametrization not in ("xyah", "xywh"):
            raise ParameterError("parametrization", f"must be 'xyah' or 'xywh', got {self.parametrization!r}")
        for name in self.UNIT_FIELDS:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= float(value) <= 1.0:
                raise ParameterError(name, f"must be a number in [0, 1], got {value!r}")
        if not isinstance(self.nsa_kalman, bool):
            raise ParameterError("nsa_kalman", f"must be True or False, got {self.nsa_kalman!r}")
        if self.cmc is not None and self.cmc not in ("sparse_flow", "orb"):
            raise ParameterError("cmc", f"must be None, 'sparse_flow' or 'orb', got {self.cmc!r}")


@dataclass(frozen=True)
class ScoreSplitConfig(TrackerConfig):
    """:class:`TrackerConfig` plus the confidence split of the trackers with BYTE's two stages:

    - ``high_threshold``: detections at or above it are matched first;
    - ``low_threshold``: detections between it and ``high_threshold`` are matched in the second (BYTE)
      stage; below it they are ignored.
    """

    high_threshold: float = 0.6
    low_threshold: float = 0.1

    UNIT_FIELDS: ClassVar[tuple[str, ...]] = ("high_threshold", "low_threshold")


def _filled(k: int, value: int) -> NDArray[np.int64]:
    """``np.full(k, value, np.int64)`` at half the cost for the few rows of one frame's births."""
    a = np.empty(k, np.int64)
    a.fill(value)
    return a


class BaseTracker(ABC):
    """Shared machinery; see :class:`robosight.track.SORT` for the public contract."""

    _table_type: type[TrackTable] = TrackTable
    _uses_streak: ClassVar[bool] = False
    """Whether the tracker reads ``streak`` (consecutive matches); the table only has the field if so."""
    _keeps_box: bool = True
    """Whether the tracker reads ``box`` (the last matched box); the table only has the field if so."""
    _keeps_score: bool = False
    """Whether the tracker reads ``score`` (the last matched confidence); the table only has the field if
    so. (``class_id``, the last matched class, is there only with ``class_aware``, the one reader.)"""
    _update_hooks: bool = True
    """Whether :meth:`_before_update` and :meth:`_after_update` do anything (they are only called if so)."""
    _columns_ok: bool = False
    """Whether the tracker's states may be kept in :class:`BoxKalman`'s column form (a subclass sets it
    before ``__init__``): its hooks must not need full covariances, and no match threshold may be 0
    (a zero-area track could then be matched and turn NaN, and NaN spreads differently through the
    full form's matrix product than through the blocks)."""

    def __init__(self, config: TrackerConfig) -> None:
        self.config = config
        self._kf = BoxKalman(config.parametrization, config.std_weight_position, config.std_weight_velocity)
        self._cmc: Any = None
        # The column form (states one column per track, covariances as their 2×2 blocks) gives the same
        # bits with about 40 % less time in the filter, where NumPy's per-call overhead is the whole cost
        # (MOT15's ~10 tracks). Camera-motion warps fill the rest of the covariance: never with cmc.
        self._columns = self._columns_ok and config.cmc is None
        # Only the fields this configuration reads: every field costs a NumPy call or two on each match,
        # birth and deletion (the default BoT-SORT reads 7 of the 11).
        optional = {"streak": self._uses_streak, "box": self._keeps_box, "score": self._keeps_score,
                    "class_id": config.class_aware}
        drop = frozenset(name for name, used in optional.items() if not used)
        if drop or self._columns:
            self._table_type = table_subset(self._table_type, drop, self._columns)
        self._reads_boxes = self._keeps_box or self._update_hooks or not self._columns
        self._copies_fields = bool({"box", "score", "class_id"} - drop)  # see _detection_fields
        # Per-frame comparisons take 0-d arrays: the same comparison as with the Python number, without
        # NumPy converting it on every call (half the cost of the call on these small arrays).
        self._min_hits = np.array(config.min_hits, np.int64)
        # Likewise the frame numbers compared with last_frame, set in place at the start of every frame: this
        # frame, the previous one, and the oldest last match a track outlives (frame - max_age).
        self._now, self._previous, self._oldest_alive = (np.zeros((), np.int64) for _ in range(3))
        self.reset()

    def reset(self) -> None:
        """Forget all tracks and restart frame and ID counting (a new video)."""
        self._t = self._table_type()
        self._det_xyxy32: NDArray[np.float32] = np.zeros((0, 4), np.float32)  # this frame's boxes, float32
        self._det_z: NDArray[np.float64] = np.zeros((4, 0))  # column form: their measurements (4, N)
        self._frame = 0
        self._next_id = 1
        self._cmc = None

    # --- inspection -----------------------------------------------------------------------------------

    @property
    def frame_index(self) -> int:
        """Frames seen so far (the last ``update`` was frame ``frame_index``, counted from 1)."""
        return self._frame

    @property
    def camera_motion(self) -> Any:
        """The :class:`~robosight.track.cmc.CameraMotionEstimator` in use (its ``frames``, ``failures`` and
        ``cpu_seconds``), or None: without ``cmc``, or before the first frame given with an image."""
        return self._cmc

    def track_states(self) -> dict[str, NDArray[Any]]:
        """A copy of every live track (tentative ones included): ``tracker_id`` (-1 while tentative),
        ``state`` (TENTATIVE / CONFIRMED / LOST), ``xyxy`` (Kalman estimate), ``mean`` (T, 8), ``cov``
        (T, 8, 8), ``hits``, ``frames_since_update``."""
        t = self._t
        tsu = self._frame - t.last_frame
        state = np.where(t.confirmed, np.where(tsu == 0, CONFIRMED, LOST), TENTATIVE)
        cov = t.cov
        if self._columns:  # the blocks of the column form, as full covariances
            full = np.zeros((cov.shape[0], 64))
            full[:, COV_BLOCKS] = cov
            cov = full.reshape(-1, 8, 8)
        return {
            "tracker_id": t.track_id.copy(),
            "state": state.astype(np.int8),
            "xyxy": self._kf.to_xyxy(t.mean),
            "mean": t.mean.copy(),
            "cov": cov.copy(),
            "hits": t.hits.copy(),
            "frames_since_update": tsu,
        }

    # --- the frame step -------------------------------------------------------------------------------

    def update(self, detections: Detections, frame: NDArray[np.uint8] | None = None) -> Detections:
        """Track one frame's detections. Returns a new :class:`Detections`: one row per confirmed track
        matched to a detection in this frame, with ``tracker_id``, ``data["input_index"]`` (the matched
        row of ``detections``; the row's confidence, class, mask and data columns are carried over) and
        the box chosen by ``output_box``. Tracks that are coasting (unmatched) are not output.
        ``frame`` (H×W×3 BGR) is only used for camera-motion compensation. ``detections`` is not
        modified."""
        if not isinstance(detections, Detections):
            raise InputError(f"update() takes a Detections, got {type(detections).__name__}")
        self._frame += 1
        self._now[...] = self._frame
        self._previous[...] = self._frame - 1
        self._oldest_alive[...] = self._frame - self.config.max_age
        t = self._t
        self._det_xyxy32 = detections.xyxy  # float32; dets.boxes below is the same in float64
        if self._columns:
            if t.track_id.shape[0]:
                mean_c, blocks_c = self._kf.predict_columns(t.mean.T, t.cov.T)
                t.mean, t.cov = mean_c.T, blocks_c.T
        elif t.track_id.shape[0]:
            mean, cov = self._kf.predict(t.mean, t.cov)
            if self.config.cmc is not None and frame is not None:
                mean, cov = self._compensate(mean, cov, frame, detections.xyxy)
            t.mean, t.cov = mean, cov
        elif self.config.cmc is not None and frame is not None:
            self._compensate(t.mean, t.cov, frame, detections.xyxy)  # keeps the estimator's previous frame
        if self._columns:
            # One conversion, straight to the (4, N) float64 columns the filter measures; the (N, 4) boxes
            # are their transposed view (the same values, read only where a box is needed).
            boxes_c = detections.xyxy.T.astype(np.float64, order="C")
            boxes = boxes_c.T
            if boxes_c.shape[1]:
                self._det_z = self._kf.measure_columns(boxes_c)  # for the updates and births
        else:
            boxes = detections.xyxy.astype(np.float64)
        dets = FrameDetections(boxes, detections.confidence, detections.class_id)
        det_rows, trk_rows, new_rows = self._associate(dets)
        if det_rows.size:
            self._apply_matches(trk_rows, det_rows, dets)
        if new_rows.size:
            self._birth(new_rows, dets)
        return self._output(detections, self._finish_frame())

    @abstractmethod
    def _associate(self, dets: FrameDetections) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]]:
        """(matched detection rows, their track rows, detection rows that start tracks)."""

    def _compensate(
        self,
        mean: NDArray[np.float64],
        cov: NDArray[np.float64],
        frame: NDArray[np.uint8],
        foreground_xyxy: NDArray[np.float32],
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Predicted states moved by the camera's motion since the previous frame (the detections' boxes
        are left out of the motion estimate, as BoT-SORT does)."""
        if self._cmc is None:
            from robosight.track.cmc import CameraMotionEstimator

            self._cmc = CameraMotionEstimator(method=self.config.cmc)  # type: ignore[arg-type]
        from robosight.track.cmc import warp_kalman_states

        affine = self._cmc(frame, exclude_xyxy=foreground_xyxy)
        self._camera_moved(affine)
        if mean.shape[0] == 0:
            return mean, cov
        return warp_kalman_states(mean, cov, affine, self.config.parametrization)  # type: ignore[no-any-return]

    def _camera_moved(self, affine: NDArray[np.float64]) -> None:
        """Hook: this frame's camera motion (2x3, previous frame's pixels to this one's), for subclasses
        that keep states of their own to move with it; nothing to move here."""
        return None

    # --- helpers for subclasses -------------------------------------------------------------------------

    def _predicted_boxes(self) -> NDArray[np.float64]:
        return self._kf.to_xyxy(self._t.mean)

    def _kalman_xyxy32(self, rows: NDArray[np.intp] | None = None) -> NDArray[np.float32]:
        """The Kalman estimates of the table ``rows`` (every track if ``None``, then not always contiguous)
        as (len, 4) float32 boxes: :meth:`BoxKalman.to_xyxy` computed in float64 and rounded once."""
        t = self._t
        if self._columns:
            # Every track's boxes, then the rows' (a take() makes them contiguous): one call fewer than
            # taking the rows' states first and copying their boxes into rows.
            boxes = self._kf.to_xyxy_columns(t.mean.T)
            return boxes if rows is None else boxes.take(rows, 0)
        mean = t.mean if rows is None else t.mean[rows]
        return self._kf.to_xyxy(mean, out=np.empty((mean.shape[0], 4), np.float32))

    def _gate_class(
        self, sim: NDArray[np.float32], classes: NDArray[np.int32], trk: NDArray[np.intp] | slice
    ) -> NDArray[np.float32]:
        """With ``class_aware``, ``sim`` (detections of ``classes`` × tracks ``trk``) with zeros where the
        classes differ, a new array; else ``sim`` itself."""
        if self.config.class_aware:
            return sim * (classes[:, None] == self._t.class_id[trk][None, :])
        return sim

    def _match(
        self,
        dets: FrameDetections,
        det: NDArray[np.intp],
        trk: NDArray[np.intp],
        similarity: Similarity,
        threshold: float | NDArray[np.float32],
        fuse_score: bool = False,
        *,
        unmatched_detections: bool = True,
        unmatched_tracks: bool = True,
    ) -> Match:
        """One assignment stage: the detection rows ``det`` against the track rows ``trk``, scored by
        ``similarity(det, trk)`` (see :func:`iou_of_boxes`, :func:`rows_of`), weighed by confidence if
        ``fuse_score``, class-gated, least score ``threshold``. Returns (matched detection rows, their
        track rows, unmatched detection rows, unmatched track rows), all as rows of the full detection
        and track tables; the unmatched ones are only worked out where asked for (else empty): a stage
        whose leftovers go nowhere saves the NumPy calls."""
        if det.size == 0 or trk.size == 0:
            return NO_ROWS, NO_ROWS, det, trk
        sim = similarity(det, trk)
        if fuse_score:
            sim = sim * dets.scores[det, None]
        if self.config.class_aware:
            sim = self._gate_class(sim, dets.classes[det], trk)
        d, k = matched_pairs(sim, threshold)
        free_d = det[unmatched(d, det.shape[0])] if unmatched_detections else NO_ROWS
        free_k = trk[unmatched(k, trk.shape[0])] if unmatched_tracks else NO_ROWS
        return det[d], trk[k], free_d, free_k

    def _apply_matches(self, trk: NDArray[np.intp], det: NDArray[np.intp], dets: FrameDetections) -> None:
        t = self._t
        # The matched boxes, where anything reads them (the row-form filter, the hooks, the box field).
        b = dets.boxes.take(det, 0) if self._reads_boxes else _NO_BOXES
        if self._update_hooks:
            self._before_update(trk, b)
        cov = t.cov
        scale = nsa_noise_scale(dets.scores[det]) if self.config.nsa_kalman else None
        if self._columns:
            mean_c, blocks_c = t.mean.T, t.cov.T  # views of the table's storage: written in place
            mean_c[:, trk], blocks_c[:, trk] = self._kf.update_columns(
                mean_c.take(trk, 1), blocks_c.take(trk, 1), self._det_z.take(det, 1), scale
            )
        elif self.config.cmc is None and cov.flags.c_contiguous:
            # Without camera-motion warps every covariance is zero outside its 2×2 blocks: update those
            # entries only (BoxKalman.update's block form: the same bits, a third of the NumPy calls).
            flat = cov.reshape(-1, 64)  # a view (contiguous)
            at = (trk[:, None], COV_BLOCKS)
            t.mean[trk], flat[at] = self._kf.update(t.mean[trk], flat[at], b, scale, check=False)
        else:
            t.mean[trk], cov[trk] = self._kf.update(t.mean[trk], cov[trk], b, scale, check=False)
        if self._uses_streak:
            consecutive = t.last_frame[trk] == self._previous
            t.streak[trk] = np.where(consecutive, t.streak[trk] + _ONE, _ONE)
        t.hits[trk] += _ONE
        t.last_frame[trk] = self._now
        t.det_row[trk] = det
        if self._copies_fields:
            for name, value in self._detection_fields(dets, det, b).items():
                getattr(t, name)[trk] = value
        if self._update_hooks:
            self._after_update(trk, b)

    # Optional hooks, deliberately concrete no-ops (not abstract): most trackers do not override them.
    def _before_update(self, trk: NDArray[np.intp], boxes: NDArray[np.float64]) -> None:  # noqa: B027
        """Hook run on the matched tracks before their Kalman update (OC-SORT's re-update, velocity)."""

    def _after_update(self, trk: NDArray[np.intp], boxes: NDArray[np.float64]) -> None:  # noqa: B027
        """Hook run on the matched tracks after their update, with their new boxes (OC-SORT's history)."""

    def _birth_fields(
        self, boxes: NDArray[np.float64], mean: NDArray[np.float64], cov: NDArray[np.float64]
    ) -> dict[str, NDArray[Any]]:
        """A subclass's own fields for new tracks (``mean`` (K, 8) and ``cov`` in the table's form: (K, 8, 8),
        or the (K, 16) blocks of the column form)."""
        return {}

    def _detection_fields(
        self, dets: FrameDetections, rows: NDArray[np.intp], boxes: NDArray[np.float64]
    ) -> dict[str, NDArray[Any]]:
        """The optional fields the table has that come from the detections ``rows`` (whose boxes are
        ``boxes``): ``box``, ``score``, ``class_id``; see ``_keeps_box``, ``_keeps_score``."""
        fields: dict[str, NDArray[Any]] = {}
        if self._keeps_box:
            fields["box"] = boxes
        if self._keeps_score:
            fields["score"] = dets.scores[rows]
        if self.config.class_aware:
            fields["class_id"] = dets.classes[rows]
        return fields

    def _birth(self, rows: NDArray[np.intp], dets: FrameDetections) -> None:
        boxes = dets.boxes.take(rows, 0)
        k = boxes.shape[0]
        if self._columns:
            mean_c, blocks_c = self._kf.initiate_columns(self._det_z.take(rows, 1))
            mean, cov = mean_c.T, blocks_c.T
        else:
            mean, cov = self._kf.initiate(boxes, check=False)
        fields = self._detection_fields(dets, rows, boxes)
        if self._uses_streak:
            fields["streak"] = _filled(k, 1)
        self._t.append(
            mean=mean,
            cov=cov,
            track_id=_filled(k, -1),
            hits=_filled(k, 1),
            last_frame=_filled(k, self._frame),
            det_row=rows.astype(np.int64),
            **fields,
            **self._birth_fields(boxes, mean, cov),
        )

    def _finish_frame(self) -> NDArray[np.intp]:
        """Confirms tracks, deletes expired ones; returns the table rows to output."""
        t = self._t
        if t.track_id.shape[0] == 0:
            return np.zeros(0, np.intp)
        matched = t.last_frame == self._now
        if self._confirms_none():
            out = matched & t.confirmed  # the output rule comes down to this: one NumPy call, none to confirm
        else:
            out = self._output_mask(matched)
            # out > confirmed is out & ~confirmed (False < True) in one NumPy call instead of two; and
            # nonzero()[0].size rather than .any(): a fifth of the cost on arrays this small.
            idx = (out > t.confirmed).nonzero()[0]
            if idx.size:
                t.confirmed[idx] = True
                t.track_id[idx] = np.arange(self._next_id, self._next_id + idx.size)
                self._next_id += idx.size
        out_rows = out.nonzero()[0]
        dead = self._dead_mask(matched)
        if dead.nonzero()[0].size:
            alive = (~dead).nonzero()[0]
            # Output rows were matched this frame, so none of them is deleted: they are out's rows among
            # the survivors.
            out_rows = out.take(alive).nonzero()[0]
            t.keep(alive)
        return out_rows

    def _confirms_none(self) -> bool:
        """Whether this frame's association leaves no track to become confirmed, so that the tracks to
        output are the confirmed ones matched (a subclass that knows it says so; the base never does)."""
        return False

    def _output_mask(self, matched: NDArray[np.bool_]) -> NDArray[np.bool_]:
        """Tracks matched this frame (``matched``) that are (or now become) confirmed."""
        t = self._t
        if self._frame <= self.config.min_hits:
            return matched
        return matched & (t.confirmed | (t.hits >= self._min_hits))

    def _dead_mask(self, matched: NDArray[np.bool_]) -> NDArray[np.bool_]:
        """Tracks to delete (``matched``: those matched this frame); run after confirmation."""
        return self._t.last_frame < self._oldest_alive  # unmatched for over max_age frames

    def _output(self, detections: Detections, rows: NDArray[np.intp]) -> Detections:
        t = self._t
        idx = t.det_row[rows]
        if self.config.output_box == "filtered":
            xyxy = self._kalman_xyxy32(rows)
        else:
            xyxy = detections.xyxy[idx]
        data = {k: v[idx] for k, v in detections.data.items()}
        data["input_index"] = idx
        # Every array is a row selection of the validated input (or the clipped, always valid Kalman
        # boxes), so the output skips validation.
        return Detections.unchecked(
            xyxy,
            detections.confidence[idx],
            detections.class_id[idx],
            t.track_id[rows],
            None if detections.mask is None else detections.mask[idx],
            data,
            detections.class_names,
        )


def check_tracked(det: Any, where: str) -> NDArray[np.int64] | None:
    """The tracker ids of ``det``, one frame of a tracker's output (None for an empty frame);
    :class:`InputError` starting with ``where`` ("frame 3") for something that is not a
    :class:`Detections`, rows without ``tracker_id``, a negative id (an untracked row) or an id twice."""
    if not isinstance(det, Detections):
        raise InputError(f"{where}: expected Detections, got {type(det).__name__}")
    if len(det) == 0:
        return None
    if det.tracker_id is None:
        raise InputError(f"{where}: Detections without tracker_id are not tracks (give a tracker's output)")
    ids = np.asarray(det.tracker_id, np.int64)
    if ids.min() < 0:
        raise InputError(f"{where}: tracker id {int(ids.min())} < 0 (untracked rows must be dropped first)")
    u, counts = np.unique(ids, return_counts=True)
    if counts.max() > 1:
        raise InputError(f"{where}: tracker id {int(u[counts > 1][0])} appears twice")
    return ids
