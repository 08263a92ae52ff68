"""Offline post-processing of a recorded tracker output: joining tracks broken by a long occlusion
(tracklet linking by motion), filling the frames a track coasted through (linear gap interpolation) and
Gaussian smoothing of each track's boxes (StrongSORT's GSI, Du et al. 2023).

These work on the whole output of a tracker, a list with one :class:`~robosight.detect.Detections` per
frame (each with ``tracker_id``), so they need the future and are for recorded data only. They are pure:
the input is not modified, a new list is returned.

An online tracker outputs a track only in the frames where a detection was matched to it; when the track
is matched again after a few missed frames, those frames are holes in the track. Filling them back in
(with boxes on the straight line between the boxes either side) recovers detections the detector missed
(occlusions, blur), which raises detection recall and therefore HOTA and IDF1.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from robosight.detect.detections import Detections
from robosight.errors import ParameterError
from robosight.track.association import linear_assignment
from robosight.track.core import check_tracked


class _Rows(NamedTuple):
    """Rows of a tracker's output as flat arrays, one entry per row: ``frame`` (index from 0),
    ``tracker_id``, ``xyxy`` (K, 4) float64, ``confidence`` float64 and ``class_id``."""

    frame: NDArray[np.int64]
    tracker_id: NDArray[np.int64]
    xyxy: NDArray[np.float64]
    confidence: NDArray[np.float64]
    class_id: NDArray[np.int64]

    @staticmethod
    def empty() -> _Rows:
        z = np.zeros(0, np.int64)
        return _Rows(z, z, np.zeros((0, 4)), np.zeros(0), z)

    def take(self, rows: NDArray[np.intp]) -> _Rows:
        return _Rows(self.frame[rows], self.tracker_id[rows], self.xyxy[rows], self.confidence[rows],
                     self.class_id[rows])


GSI_TAU = 10.0
"""StrongSORT's ``tau`` for Gaussian-smoothed interpolation (the length-scale base, in frames)."""

GSI_NOISE = 1e-10
"""Noise variance of GSI's Gaussian process (relative to the kernel's unit variance): scikit-learn's
``GaussianProcessRegressor`` default ``alpha``, which StrongSORT keeps."""


def gsi_length_scale(n_frames: int, tau: float = GSI_TAU) -> float:
    """StrongSORT GSI's smoothing length scale (frames) for a track spanning ``n_frames`` frames:
    ``clip(tau * log(tau**3 / n_frames), 1 / tau, tau**2)``: short tracks are smoothed more, tracks of
    ``tau**3`` frames or more barely at all."""
    return float(np.clip(tau * np.log(tau**3 / max(n_frames, 1)), 1.0 / tau, tau**2))


def interpolate_tracks(
    frames_of_detections: Sequence[Detections],
    max_gap: int = 20,
    smooth: float | None = None,
) -> list[Detections]:
    """A tracker's per-frame output with the holes of each track filled, optionally smoothed.

    - ``frames_of_detections``: one :class:`Detections` per frame, in order, each with ``tracker_id``
      (one row per track id and frame at most), as a tracker's ``update`` returns them.
    - ``max_gap``: the longest hole filled, in missing frames (>= 0; 0 fills nothing). A track unseen for
      more than ``max_gap`` frames is left with its hole: no box is invented there, nor before a track's
      first or after its last frame.
    - ``smooth``: ``None`` for linear interpolation only; a number ``tau`` > 0 (StrongSORT uses 10, see
      :data:`GSI_TAU`) also smooths each track's boxes over time after the interpolation, as StrongSORT's
      GSI does: each box coordinate is replaced by a Gaussian-process regression's posterior mean over
      the track's frames (RBF kernel with GSI's length scale :func:`gsi_length_scale` of the track's
      length, noise :data:`GSI_NOISE`): wiggles faster than the length scale are removed, short tracks
      are smoothed more than long ones. The segments of a track split by an unfilled hole are smoothed
      separately.

    Returns a new list of the same length. Each frame has the input's rows first, in their order (their
    boxes smoothed if ``smooth``), then the filled-in rows in order of ``tracker_id``. Rows carry
    ``xyxy`` (float32), ``confidence`` (filled rows: interpolated between the two ends), ``class_id``
    (filled rows: the earlier end's), ``tracker_id``, ``data["input_index"]`` (the input's value for
    input rows when it has one, else the row's position in its input frame; -1 for filled rows) and
    ``data["interpolated"]`` (bool). Masks and other data columns are dropped (they cannot be
    interpolated); ``class_names`` are kept.

    Raises :class:`InputError` for a frame that is not a Detections, lacks ``tracker_id`` or has one id
    twice, and :class:`ParameterError` for a bad ``max_gap`` or ``smooth``.

    >>> import numpy as np
    >>> from robosight.detect import Detections
    >>> box = lambda x: Detections(np.array([[x, 0, x + 10, 20]], np.float32), np.ones(1, np.float32),
    ...                            np.zeros(1, np.int32), tracker_id=np.array([7]))
    >>> out = interpolate_tracks([box(0), Detections.empty(), box(20)], max_gap=5)
    >>> out[1].xyxy.tolist(), out[1].tracker_id.tolist()
    ([[10.0, 0.0, 20.0, 20.0]], [7])
    """
    if isinstance(max_gap, bool) or not isinstance(max_gap, (int, np.integer)) or max_gap < 0:
        raise ParameterError("max_gap", f"must be an integer >= 0, got {max_gap!r}")
    if smooth is not None and (isinstance(smooth, bool) or not isinstance(smooth, (int, float))
                               or not np.isfinite(smooth) or smooth <= 0):
        raise ParameterError("smooth", f"must be None or a number > 0, got {smooth!r}")
    frames = list(frames_of_detections)
    observed, in_index = _gather(frames)
    out_xyxy = observed.xyxy.copy()
    filled: list[_Rows] = []
    if observed.tracker_id.size:
        order = np.lexsort((observed.frame, observed.tracker_id))
        ids_s = observed.tracker_id[order]
        starts = np.flatnonzero(np.r_[True, ids_s[1:] != ids_s[:-1]])
        ends = np.r_[starts[1:], ids_s.size]
        for a, b in zip(starts.tolist(), ends.tolist()):
            rows = order[a:b]
            track = observed.take(rows)
            gaps = np.diff(track.frame) - 1
            new = _fill(track, gaps, (gaps >= 1) & (gaps <= max_gap))
            if smooth is not None:
                # The track's frames after filling, split into segments at the holes left open.
                seg_breaks = np.flatnonzero(gaps > max_gap) + 1
                out_xyxy[rows], smoothed = _smooth_track(track, new, seg_breaks, float(smooth))
                new = new._replace(xyxy=smoothed)
            if new.frame.size:
                filled.append(new)
    return _assemble(frames, observed._replace(xyxy=out_xyxy), in_index, filled)


def offline_postprocess(
    frames_of_detections: Sequence[Detections], max_gap: int = 20, smooth: float | None = GSI_TAU, link: bool = True,
) -> list[Detections]:
    """robosight's offline mode on a tracker's whole output: :func:`link_tracklets` (if ``link``, with its
    defaults), then :func:`interpolate_tracks` with ``max_gap`` and ``smooth``. What ``track run
    --offline``, the ``track`` stage with ``offline: true`` and ``track eval --offline`` apply."""
    frames = link_tracklets(frames_of_detections) if link else frames_of_detections
    return interpolate_tracks(frames, max_gap=max_gap, smooth=smooth)


LINK_WINDOW = 10
"""Frames at each end of a track that :func:`link_tracklets` fits its motion to."""


def link_tracklets(
    frames_of_detections: Sequence[Detections],
    max_gap: int = 80,
    max_distance: float = 0.5,
    max_height_ratio: float = 1.5,
    distinct: float | None = 0.5,
) -> list[Detections]:
    """A tracker's per-frame output with tracks that are one object under two ids joined (appearance-free
    tracklet linking, by motion alone).

    A track that ends and a track that starts ``1 .. max_gap + 1`` frames later (at most ``max_gap``
    missing frames between them) are the same object when both of their motions agree across the gap:
    the first track's constant-velocity motion (a straight line fitted to the centres of its last
    :data:`LINK_WINDOW` boxes) carried forward to the second's first frame, and the second's carried
    back to the first's last frame, land on average within ``max_distance`` box heights (the mean of the
    two end boxes') of the other end's centre, and the two end boxes' heights differ by at most
    ``max_height_ratio``. With ``distinct`` (a number in (0, 1]; ``None``: off) a pair is only linked when
    it is the nearest candidate of both tracks and every other candidate of either is at least
    1 / ``distinct`` times as far: where several tracks end and start close together (a crowd, a moving
    camera) no guess is made. Among the pairs left the links are a one-to-one assignment of ending to
    starting tracks with the least total distance (Hungarian), so chains form (A then B then C) but a
    track is never joined to two. The later track takes the earlier one's ``tracker_id``; boxes,
    confidences and data are unchanged. :func:`interpolate_tracks` then fills the holes of up to its own
    ``max_gap`` frames.

    The defaults (80 frames, half a box height, ``distinct`` 0.5) were chosen by leave-one-sequence-out
    cross-validation on MOT15-train (``robosight.bench.track_link``; ``docs/bench/track.md``).

    Returns a new list of the same length; the input is not modified. Raises :class:`InputError` for a
    frame that is not a tracker's output (see :func:`interpolate_tracks`) and :class:`ParameterError` for
    a bad parameter.

    >>> import numpy as np
    >>> from robosight.detect import Detections
    >>> box = lambda x, i: Detections(np.array([[x, 0, x + 10, 20]], np.float32), np.ones(1, np.float32),
    ...                               np.zeros(1, np.int32), tracker_id=np.array([i]))
    >>> frames = [box(2 * f, 1) for f in range(5)] + [Detections.empty()] * 5 + [box(2 * f, 2) for f in range(10, 15)]
    >>> linked = link_tracklets(frames, max_gap=10)
    >>> frames[10].tracker_id.tolist(), linked[10].tracker_id.tolist(), linked[14].tracker_id.tolist()
    ([2], [1], [1])
    """
    if isinstance(max_gap, bool) or not isinstance(max_gap, (int, np.integer)) or max_gap < 0:
        raise ParameterError("max_gap", f"must be an integer >= 0, got {max_gap!r}")
    for name, value, least in (("max_distance", max_distance, 0.0), ("max_height_ratio", max_height_ratio, 1.0)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or value < least:
            raise ParameterError(name, f"must be a finite number >= {least:g}, got {value!r}")
    frames = list(frames_of_detections)
    observed, _ = _gather(frames)
    if distinct is not None and (isinstance(distinct, bool) or not isinstance(distinct, (int, float))
                                 or not 0.0 < distinct <= 1.0):
        raise ParameterError("distinct", f"must be None or a number in (0, 1], got {distinct!r}")
    new_id = _linked_ids(observed, int(max_gap), float(max_distance), float(max_height_ratio),
                         None if distinct is None else float(distinct))
    if new_id is None:
        return [d.with_fields() for d in frames]
    old, new = new_id
    out = []
    for d in frames:
        if len(d) == 0:
            out.append(d.with_fields())
            continue
        tid = np.asarray(d.tracker_id, np.int64)
        out.append(d.with_fields(tracker_id=new[np.searchsorted(old, tid)]))
    return out


def _end_motion(f: NDArray[np.float64], c: NDArray[np.float64]) -> NDArray[np.float64]:
    """Velocity (2,) of centres ``c`` (K, 2) at frames ``f`` (K,): the least-squares line's slope (0 for
    one frame)."""
    if f.size < 2:
        return np.zeros(2)
    ft = f - f.mean()
    return (ft @ (c - c.mean(0))) / (ft @ ft)  # type: ignore[no-any-return]


def _unambiguous(dist: NDArray[np.float64], ratio: float) -> NDArray[np.bool_]:
    """Pairs that are the nearest of both their row and their column, with every other candidate of that
    row and column at least 1 / ``ratio`` times as far (``dist`` inf where not a candidate)."""
    n, m = dist.shape
    big = np.inf
    row2 = np.partition(dist, 1, axis=1)[:, 1] if m > 1 else np.full(n, big)
    col2 = np.partition(dist, 1, axis=0)[1] if n > 1 else np.full(m, big)
    best = (dist == dist.min(axis=1, keepdims=True)) & (dist == dist.min(axis=0, keepdims=True))
    return best & (dist <= ratio * row2[:, None]) & (dist <= ratio * col2[None, :]) & np.isfinite(dist)


def _linked_ids(
    rows: _Rows, max_gap: int, max_distance: float, max_height_ratio: float, distinct: float | None = None
) -> tuple[NDArray[np.int64], NDArray[np.int64]] | None:
    """(every tracker id, sorted; the id each one gets after linking), or None when nothing is linked."""
    if rows.tracker_id.size == 0:
        return None
    order = np.lexsort((rows.frame, rows.tracker_id))
    ids_s = rows.tracker_id[order]
    starts = np.flatnonzero(np.r_[True, ids_s[1:] != ids_s[:-1]])
    ends = np.r_[starts[1:], ids_s.size]
    n = starts.size
    first, last = np.empty(n, np.int64), np.empty(n, np.int64)
    c_first, c_last, v_first, v_last = (np.empty((n, 2)) for _ in range(4))
    h_first, h_last = np.empty(n), np.empty(n)
    for k, (a, b) in enumerate(zip(starts.tolist(), ends.tolist())):
        r = order[a:b]
        f = rows.frame[r].astype(np.float64)
        box = rows.xyxy[r]
        c = (box[:, :2] + box[:, 2:]) * 0.5
        h = box[:, 3] - box[:, 1]
        first[k], last[k] = rows.frame[r[0]], rows.frame[r[-1]]
        c_first[k], c_last[k], h_first[k], h_last[k] = c[0], c[-1], h[0], h[-1]
        w = min(LINK_WINDOW, r.size)
        v_first[k], v_last[k] = _end_motion(f[:w], c[:w]), _end_motion(f[-w:], c[-w:])
    dt = (first[None, :] - last[:, None]).astype(np.float64)  # ending track (row) to starting track (column)
    allowed = (dt >= 1) & (dt <= max_gap + 1)
    if not allowed.any():
        return None
    forward = c_last[:, None] + v_last[:, None] * dt[..., None] - c_first[None]
    backward = c_first[None] - v_first[None] * dt[..., None] - c_last[:, None]
    height = 0.5 * (h_last[:, None] + h_first[None])
    dist = 0.5 * (np.linalg.norm(forward, axis=2) + np.linalg.norm(backward, axis=2)) / np.maximum(height, 1e-6)
    ratio = np.maximum(h_last[:, None], h_first[None]) / np.maximum(np.minimum(h_last[:, None], h_first[None]), 1e-6)
    allowed &= (dist <= max_distance) & (ratio <= max_height_ratio)
    if distinct is not None and allowed.any():
        allowed &= _unambiguous(np.where(allowed, dist, np.inf), distinct)
    # The least total distance: maximise (max_distance - distance) over allowed pairs.
    gain = np.where(allowed, max_distance - dist, -1.0)
    src, dst, _, _ = linear_assignment(gain, 0.5, gate=allowed.astype(np.float64))
    if src.size == 0:
        return None
    parent = np.full(n, -1, np.intp)
    parent[dst] = src
    root = np.arange(n)
    for k in np.argsort(first, kind="stable").tolist():  # a parent starts before its child: roots first
        if parent[k] >= 0:
            root[k] = root[parent[k]]
    track_ids = ids_s[starts]  # ascending
    return track_ids, track_ids[root]


def _gather(frames: Sequence[Detections]) -> tuple[_Rows, NDArray[np.int64]]:
    """All rows of all frames, and each row's input index."""
    fi, ids, boxes, conf, cls, idx = [], [], [], [], [], []
    for i, d in enumerate(frames):
        tid = check_tracked(d, f"frame {i}")
        if tid is None:
            continue
        fi.append(np.full(len(d), i, np.int64))
        ids.append(tid)
        boxes.append(d.xyxy.astype(np.float64))
        conf.append(d.confidence.astype(np.float64))
        cls.append(d.class_id.astype(np.int64))
        given = d.data.get("input_index")
        idx.append(np.asarray(given, np.int64) if given is not None else np.arange(len(d), dtype=np.int64))
    if not fi:
        return _Rows.empty(), np.zeros(0, np.int64)
    rows = _Rows(np.concatenate(fi), np.concatenate(ids), np.concatenate(boxes), np.concatenate(conf),
                 np.concatenate(cls))
    return rows, np.concatenate(idx)


def _fill(track: _Rows, gaps: NDArray[np.int64], fill: NDArray[np.bool_]) -> _Rows:
    """Linear interpolation over the holes ``fill`` marks in one ``track`` (its rows in frame order, with
    the ``gaps`` between them): the filled rows (confidences interpolated, the earlier end's class)."""
    left = np.flatnonzero(fill)
    if left.size == 0:
        return _Rows.empty()
    f, box, conf = track.frame, track.xyxy, track.confidence
    counts = gaps[left]
    which = np.repeat(left, counts)  # the hole's left end, per filled frame
    step = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts) + 1  # 1..gap per hole
    span = (f[which + 1] - f[which]).astype(np.float64)
    w = (step / span)[:, None]
    boxes = box[which] * (1 - w) + box[which + 1] * w
    confs = conf[which] * (1 - w[:, 0]) + conf[which + 1] * w[:, 0]
    return _Rows(f[which] + step, track.tracker_id[which], boxes, confs, track.class_id[which])


def _smooth_track(
    track: _Rows, filled: _Rows, seg_breaks: NDArray[np.intp], tau: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """GSI of one track with its ``filled`` rows, each segment (the track split before its rows
    ``seg_breaks``) on its own: the smoothed boxes of the track's rows, then of the filled ones."""
    f = track.frame
    all_f = np.concatenate([f, filled.frame])
    all_box = np.concatenate([track.xyxy, filled.xyxy])
    srt = np.argsort(all_f, kind="stable")
    sm = np.empty_like(all_box)
    seg_of_obs = np.searchsorted(f[seg_breaks] if seg_breaks.size else np.zeros(0, f.dtype), all_f[srt], side="right")
    for s in np.unique(seg_of_obs).tolist():
        sel = srt[seg_of_obs == s]
        sm[sel] = _smooth_segment(all_f[sel].astype(np.float64), all_box[sel], tau)
    return sm[: f.size], sm[f.size:]


def _smooth_segment(t: NDArray[np.float64], box: NDArray[np.float64], tau: float) -> NDArray[np.float64]:
    """GSI's smoothing of one track segment: the posterior mean, at the frames ``t`` (K,), of a Gaussian
    process regression of ``box`` (K, 4) (each coordinate centred on its mean) with an RBF kernel of
    length :func:`gsi_length_scale` of the segment's span and noise variance :data:`GSI_NOISE` (the
    default of the scikit-learn regressor StrongSORT uses). Through the kernel's eigenvectors
    (``K (K + noise I)^-1 y``), so an ill-conditioned kernel is handled exactly: components of the track
    that vary faster than the length scale allows, those with eigenvalues far below the noise, are
    removed; the rest is kept."""
    k = t.size
    if k < 3:
        return box.copy()
    scale = gsi_length_scale(int(t[-1] - t[0] + 1), tau)
    if scale <= 0.5:
        # The kernel is diagonally dominant (its least eigenvalue above 0.7), so the posterior mean is the
        # data to within 1e-10 of it: skip the eigendecomposition (long tracks, up to thousands of frames).
        return box.copy()
    d = t[None, :] - t[:, None]
    kern = np.exp(-0.5 * (d / scale) ** 2)
    lam, vec = np.linalg.eigh(kern)
    lam = np.maximum(lam, 0.0)
    mean = box.mean(0)
    fit = vec @ ((lam / (lam + GSI_NOISE))[:, None] * (vec.T @ (box - mean))) + mean
    # Keep boxes valid (x2 >= x1, y2 >= y1) whatever the fit did.
    fit[:, 2] = np.maximum(fit[:, 2], fit[:, 0])
    fit[:, 3] = np.maximum(fit[:, 3], fit[:, 1])
    return fit


def _assemble(
    frames: Sequence[Detections], observed: _Rows, in_index: NDArray[np.int64], filled: list[_Rows]
) -> list[Detections]:
    """One Detections per frame: the ``observed`` rows (in their order), then the ``filled`` rows by id."""
    all_f, all_id, all_box, all_conf, all_cls = (np.concatenate(column) for column in zip(observed, *filled))
    n_observed = observed.frame.size
    n_filled = all_f.size - n_observed
    all_idx = np.concatenate([in_index, np.full(n_filled, -1, np.int64)])
    interp = np.concatenate([np.zeros(n_observed, bool), np.ones(n_filled, bool)])
    # Input rows keep their order (position in the flat array); filled rows follow, by id.
    key2 = np.where(interp, all_id, np.arange(all_f.size))
    order = np.lexsort((key2, interp, all_f))
    bounds = np.searchsorted(all_f[order], np.arange(len(frames) + 1))
    out: list[Detections] = []
    for i, frame in enumerate(frames):
        r = order[bounds[i]:bounds[i + 1]]
        out.append(Detections(
            xyxy=all_box[r].astype(np.float32),
            confidence=all_conf[r].astype(np.float32),
            class_id=all_cls[r].astype(np.int32),
            tracker_id=all_id[r],
            data={"input_index": all_idx[r], "interpolated": interp[r]},
            class_names=frame.class_names,
        ))
    return out
