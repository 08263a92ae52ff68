"""OC-SORT's observation-centric re-update (ORU), in both of :class:`~robosight.track.kalman.BoxKalman`'s
layouts: a track found again after a gap has its filter re-run from its last observation along the straight
line to the new box, so the velocity it drifted on while unobserved is replaced (``OCSORT``, and
``ByteTrackConfig.reupdate``)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from robosight.track.kalman import BoxKalman


def reupdate_states(
    kf: BoxKalman,
    mean: NDArray[np.float64],
    cov: NDArray[np.float64],
    last_box: NDArray[np.float64],
    new_box: NDArray[np.float64],
    gap: NDArray[np.int64],
    *,
    columns: bool = False,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The re-update of tracks found again after ``gap`` > 1 frames: from each track's state
    ``mean`` (K, 8) / ``cov`` (K, 8, 8) fixed right after its last observation
    ``last_box`` (K, 4) xyxy, predict and update along the straight line to ``new_box`` through the missed
    frames. Returns the states predicted to the current frame, ready for the update with ``new_box`` itself.
    The inputs are not written into.

    ``columns``: the states are in the column form instead (``mean`` (8, K), ``cov`` the (16, K) blocks; the
    boxes (K, 4) as above), a tracker's layout without camera-motion warps: the same floating-point
    operations on every entry, so the same bits. The virtual measurements of every missed frame are then
    made at once, and the tracks ordered by gap so that each step's tracks are the first columns (views,
    not gathers)."""
    return (_reupdate_columns if columns else _reupdate_rows)(kf, mean, cov, last_box, new_box, gap)


def reupdate_table_rows(
    kf: BoxKalman, table: Any, rows: NDArray[np.intp], new_box: NDArray[np.float64], gap: NDArray[np.int64],
    columns: bool,
) -> None:
    """:func:`reupdate_states` of a tracker's table ``rows`` (found again after ``gap`` frames at
    ``new_box``), from their ``fixed_mean`` / ``fixed_cov`` snapshots and last ``box``, written into their
    ``mean`` / ``cov`` in place; ``columns``: the table keeps its Kalman states in the column form."""
    t = table
    if columns:
        t.mean.T[:, rows], t.cov.T[:, rows] = reupdate_states(
            kf, t.fixed_mean.T.take(rows, 1), t.fixed_cov.T.take(rows, 1), t.box[rows], new_box, gap, columns=True
        )
    else:
        t.mean[rows], t.cov[rows] = reupdate_states(kf, t.fixed_mean[rows], t.fixed_cov[rows], t.box[rows], new_box, gap)


def _reupdate_rows(kf: BoxKalman, mean: Any, cov: Any, last_box: Any, new_box: Any, gap: Any) -> tuple[Any, Any]:
    mean, cov = kf.predict(mean, cov)
    z0 = cxcywh(last_box)
    step = (cxcywh(new_box) - z0) / gap[:, None]
    for s in range(1, int(gap.max())):
        active = np.flatnonzero(gap > s)
        virtual = cxcywh_to_xyxy(z0[active] + s * step[active])
        m, c = kf.update(mean[active], cov[active], virtual, check=False)
        m, c = kf.predict(m, c)
        mean[active] = m
        cov[active] = c
    return mean, cov


def _reupdate_columns(kf: BoxKalman, mean_c: Any, blocks_c: Any, last_box: Any, new_box: Any, gap: Any) -> tuple[Any, Any]:
    mean_c, blocks_c = kf.predict_columns(mean_c, blocks_c)
    n_steps = int(gap.max()) - 1
    if n_steps <= 0:
        return mean_c, blocks_c
    k = gap.shape[0]
    order = np.argsort(-gap, kind="stable") if k > 1 else None
    if order is not None:
        gap, last_box, new_box = gap[order], last_box[order], new_box[order]
        mean_c, blocks_c = mean_c.take(order, 1), blocks_c.take(order, 1)
    z0 = cxcywh(last_box)
    step = (cxcywh(new_box) - z0) / gap[:, None]
    s = np.arange(1, n_steps + 1, dtype=np.float64)
    virtual = cxcywh_to_xyxy((z0 + s[:, None, None] * step).reshape(-1, 4))  # step by step, track by track
    z_all = kf.measure_columns(np.ascontiguousarray(virtual.T)).reshape(4, n_steps, k)
    active = (gap > s[:, None]).sum(axis=1).tolist()  # tracks still in their gap at each step: a prefix
    for i, n in enumerate(active):
        if n == k:
            mean_c, blocks_c = kf.predict_columns(*kf.update_columns(mean_c, blocks_c, z_all[:, i]))
        else:
            mean_c[:, :n], blocks_c[:, :n] = kf.predict_columns(
                *kf.update_columns(mean_c[:, :n], blocks_c[:, :n], z_all[:, i, :n])
            )
    if order is None:
        return mean_c, blocks_c
    inverse = np.empty_like(order)
    inverse[order] = np.arange(k)
    return mean_c.take(inverse, 1), blocks_c.take(inverse, 1)


def cxcywh(b: NDArray[np.float64]) -> NDArray[np.float64]:
    """xyxy boxes (N, 4) as (centre x, centre y, width, height)."""
    return np.stack([(b[:, 0] + b[:, 2]) * 0.5, (b[:, 1] + b[:, 3]) * 0.5, b[:, 2] - b[:, 0], b[:, 3] - b[:, 1]], axis=1)


def cxcywh_to_xyxy(z: NDArray[np.float64]) -> NDArray[np.float64]:
    """(centre x, centre y, width, height) boxes (N, 4) as xyxy."""
    half = z[:, 2:] * 0.5
    return np.concatenate([z[:, :2] - half, z[:, :2] + half], axis=1)
