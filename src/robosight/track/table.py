"""The track table the multi-object trackers share: one array per field, one row per live track (no
per-track objects), so each frame's step is a few NumPy calls over all tracks at once."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray


class TrackTable:
    """Struct of arrays, one row per live track. A subclass adds fields by extending ``SPEC`` (and
    annotating them). A field named in ``COLUMNS`` (shape ``(k,)`` per track) is stored one column per
    track: the attribute is still (T, k), the transposed view of a contiguous (k, T) array, so that
    ``field.T`` is :class:`BoxKalman`'s column form at no cost."""

    COLUMNS: ClassVar[frozenset[str]] = frozenset()
    KALMAN_STATES: ClassVar[tuple[tuple[str, str], ...]] = (("mean", "cov"),)
    """The (mean, covariance) field pairs that :func:`table_subset` puts in the column form."""

    mean: NDArray[np.float64]
    cov: NDArray[np.float64]
    track_id: NDArray[np.int64]
    confirmed: NDArray[np.bool_]
    hits: NDArray[np.int64]
    streak: NDArray[np.int64]
    last_frame: NDArray[np.int64]
    box: NDArray[np.float64]
    score: NDArray[np.float32]
    class_id: NDArray[np.int32]
    det_row: NDArray[np.int64]

    SPEC: dict[str, tuple[tuple[int, ...], Any]] = {
        "mean": ((8,), np.float64),
        "cov": ((8, 8), np.float64),
        "track_id": ((), np.int64),
        "confirmed": ((), np.bool_),
        "hits": ((), np.int64),
        "streak": ((), np.int64),
        "last_frame": ((), np.int64),
        "box": ((4,), np.float64),
        "score": ((), np.float32),
        "class_id": ((), np.int32),
        "det_row": ((), np.int64),  # the detection row matched in the track's last matched frame
    }

    def __init__(self) -> None:
        self.names = tuple(self.SPEC)
        for name, (shape, dtype) in self.SPEC.items():
            if name in self.COLUMNS:
                setattr(self, name, np.zeros((*shape, 0), dtype=dtype).T)
            else:
                setattr(self, name, np.zeros((0, *shape), dtype=dtype))

    def __len__(self) -> int:
        return int(self.track_id.shape[0])

    def append(self, **rows: NDArray[Any]) -> None:
        k = next(iter(rows.values())).shape[0]
        for name in self.names:
            old = getattr(self, name)
            new = rows.get(name)
            if new is None:
                shape, dtype = self.SPEC[name]
                new = np.zeros((k, *shape), dtype=dtype)
            if name in self.COLUMNS:
                setattr(self, name, np.concatenate((old.T, new.T), axis=1).T)
            else:
                setattr(self, name, np.concatenate((old, new)))

    def keep(self, rows: NDArray[np.intp]) -> None:
        """Keep the tracks ``rows`` (ascending), in order. Plain row takes: take() costs a quarter of
        a[rows] on these small 2-D arrays."""
        for name in self.names:
            a = getattr(self, name)
            setattr(self, name, a.T.take(rows, 1).T if name in self.COLUMNS else a.take(rows, 0))


def table_subset(base: type[TrackTable], drop: frozenset[str], columns: bool) -> type[TrackTable]:
    """``base`` without the fields ``drop``, and, if ``columns``, with the Kalman states (each pair of
    ``base.KALMAN_STATES``) in :class:`BoxKalman`'s column form: ``mean`` (T, 8) and ``cov`` as its 2×2
    blocks (T, 16) (``cov.reshape(-1, 64)[:, COV_BLOCKS]``), both stored one column per track."""
    spec = {name: v for name, v in base.SPEC.items() if name not in drop}
    states = frozenset(name for pair in base.KALMAN_STATES for name in pair if name in spec)
    if columns:
        for _, cov in base.KALMAN_STATES:
            if cov in spec:
                spec[cov] = ((16,), np.float64)

    class Table(base):  # type: ignore[valid-type,misc]
        SPEC = spec
        COLUMNS = states if columns else base.COLUMNS

    return Table
