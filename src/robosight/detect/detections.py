"""The one vectorized container for object detections: parallel arrays of length N, never lists of dicts.

Boxes are ``xyxy`` float32 pixels of the image they were found in, written as every detector and data set
writes them: x right, y down, (0, 0) the top-left *corner* of the image, so a box covering pixel columns
10..19 is ``x1 = 10, x2 = 20``. In robosight's continuous pixel coordinates ((0, 0) = the *centre* of the
top-left pixel, used by cameras and geometry) that box spans 9.5..19.5: subtract 0.5 before
back-projecting a box point (:attr:`Detections.centre_uv` does). Every array
is validated at construction; a :class:`Detections` is immutable in spirit: methods return new objects
and never write into the caller's arrays.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robosight.checks import require_finite, require_shape
from robosight.errors import InputError


def _vector(value: ArrayLike, n: int, dtype: type, name: str) -> NDArray[Any]:
    arr = require_shape(f"Detections.{name}", value, (n,))
    return np.ascontiguousarray(arr, dtype=dtype)


def as_xyxy(xyxy: ArrayLike, dtype: Any = np.float32, name: str = "xyxy") -> NDArray[Any]:
    """``xyxy`` as an (N, 4) array of ``dtype`` (an empty input becomes (0, 4)); :class:`InputError`
    naming ``name`` on another shape or a non-finite value."""
    b = np.asarray(xyxy, dtype=dtype)
    if b.size == 0:
        b = b.reshape(0, 4)
    require_shape(name, b, ("N", 4))
    return require_finite(name, b)


@dataclass(frozen=True, eq=False)
class Detections:
    """N detections in one image.

    - ``xyxy`` (N, 4) float32 pixels, ``x1 <= x2`` and ``y1 <= y2``;
    - ``confidence`` (N,) float32 in [0, 1];
    - ``class_id`` (N,) int32, indexing ``class_names`` when names are known;
    - ``tracker_id`` (N,) int64 or None (set by a tracker);
    - ``mask`` (N, H, W) bool or None (instance masks at the image's size);
    - ``data``: extra per-row arrays, each of length N (e.g. ``position_cam`` (N, 3) metres);
    - ``class_names``: the model's names, indexed by class id (metadata shared by all rows).

    Raises :class:`InputError` on wrong shapes, non-finite boxes or inverted boxes.

    >>> dets = Detections(np.array([[0, 0, 10, 20], [5, 5, 15, 15]]), np.array([0.9, 0.4]), np.array([0, 1]),
    ...                   class_names=("cup", "ball"))
    >>> dets, dets.names, dets.box_area.tolist(), dets.centre.tolist()
    (Detections(n=2), ['cup', 'ball'], [200.0, 100.0], [[5.0, 10.0], [10.0, 10.0]])
    >>> dets.filter(min_confidence=0.5).names, dets.filter(classes=["ball"]).xyxy.tolist()
    (['cup'], [[5.0, 5.0, 15.0, 15.0]])
    >>> dets[dets.confidence < 0.1], len(dets[dets.confidence < 0.1])
    (Detections(n=0), 0)
    """

    xyxy: NDArray[np.float32]
    confidence: NDArray[np.float32]
    class_id: NDArray[np.int32]
    tracker_id: NDArray[np.int64] | None = None
    mask: NDArray[np.bool_] | None = None
    data: dict[str, NDArray[Any]] = field(default_factory=dict)
    class_names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        xyxy = as_xyxy(self.xyxy, np.float32, "Detections.xyxy")
        if np.any(xyxy[:, 2] < xyxy[:, 0]) or np.any(xyxy[:, 3] < xyxy[:, 1]):
            raise InputError("Detections.xyxy must have x1 <= x2 and y1 <= y2")
        n = xyxy.shape[0]
        set_ = object.__setattr__
        set_(self, "xyxy", np.ascontiguousarray(xyxy))
        set_(self, "confidence", _vector(self.confidence, n, np.float32, "confidence"))
        set_(self, "class_id", _vector(self.class_id, n, np.int32, "class_id"))
        if self.tracker_id is not None:
            set_(self, "tracker_id", _vector(self.tracker_id, n, np.int64, "tracker_id"))
        if self.mask is not None:
            m = require_shape("Detections.mask", self.mask, (n, "H", "W"))
            set_(self, "mask", m.astype(bool, copy=False))
        data = {}
        for key, value in dict(self.data).items():
            arr = np.asarray(value)
            if arr.ndim == 0 or arr.shape[0] != n:
                raise InputError(
                    f"Detections.data['{key}'] must have length {n} (one row per detection), "
                    f"got shape {arr.shape}"
                )
            data[str(key)] = arr
        set_(self, "data", data)
        set_(self, "class_names", tuple(str(c) for c in self.class_names))

    # --- construction -------------------------------------------------------------------------------

    @classmethod
    def unchecked(
        cls,
        xyxy: NDArray[np.float32],
        confidence: NDArray[np.float32],
        class_id: NDArray[np.int32],
        tracker_id: NDArray[np.int64] | None,
        mask: NDArray[np.bool_] | None,
        data: dict[str, NDArray[Any]],
        class_names: tuple[str, ...],
    ) -> Detections:
        """A container built **without validation**, for hot loops that make their arrays from an already
        validated :class:`Detections` (a tracker's output rows, one call per frame): contiguous (N, 4)
        float32 ``xyxy`` with x1 <= x2 and y1 <= y2, (N,) float32 / int32 / int64 vectors, bool ``mask``,
        a fresh ``data`` dict of length-N arrays with ``str`` keys and a tuple of ``str`` ``class_names``.
        The caller guarantees all of that; nothing is checked or copied, and a broken promise shows up
        later as wrong results, not as an error here. Everything else should call the constructor, which
        validates every field."""
        obj = object.__new__(cls)
        set_ = object.__setattr__
        set_(obj, "xyxy", xyxy)
        set_(obj, "confidence", confidence)
        set_(obj, "class_id", class_id)
        set_(obj, "tracker_id", tracker_id)
        set_(obj, "mask", mask)
        set_(obj, "data", data)
        set_(obj, "class_names", class_names)
        return obj

    @classmethod
    def empty(cls, class_names: Sequence[str] = ()) -> Detections:
        """No detections (every array of length 0).

        >>> none = Detections.empty(("cup",))
        >>> len(none), none.xyxy.shape, none.class_names, none.filter(classes=["cup"]).names
        (0, (0, 4), ('cup',), [])
        """
        return cls(
            xyxy=np.zeros((0, 4), np.float32),
            confidence=np.zeros(0, np.float32),
            class_id=np.zeros(0, np.int32),
            class_names=tuple(class_names),
        )

    @classmethod
    def concatenate(cls, items: Iterable[Detections]) -> Detections:
        """All rows of ``items`` in order. Optional fields must be present in all or none (else
        :class:`InputError`); ``data`` keys must agree; class names are taken from the first non-empty
        list and must agree where given."""
        parts = list(items)
        if not parts:
            return cls.empty()
        names = next((p.class_names for p in parts if p.class_names), ())
        for p in parts:
            if p.class_names and p.class_names != names:
                raise InputError("cannot concatenate Detections with different class_names")
        for attr in ("tracker_id", "mask"):
            present = [getattr(p, attr) is not None for p in parts]
            if any(present) and not all(present):
                raise InputError(f"cannot concatenate Detections where only some have {attr}")
        keys = set(parts[0].data)
        if any(set(p.data) != keys for p in parts):
            raise InputError("cannot concatenate Detections with different data keys")
        masks = None
        if parts[0].mask is not None:
            shapes = {p.mask.shape[1:] for p in parts if p.mask is not None}
            if len(shapes) != 1:
                raise InputError(f"cannot concatenate masks of different sizes {sorted(shapes)}")
            masks = np.concatenate([p.mask for p in parts if p.mask is not None])
        tracker = (
            np.concatenate([p.tracker_id for p in parts if p.tracker_id is not None])
            if parts[0].tracker_id is not None
            else None
        )
        return cls(
            xyxy=np.concatenate([p.xyxy for p in parts]),
            confidence=np.concatenate([p.confidence for p in parts]),
            class_id=np.concatenate([p.class_id for p in parts]),
            tracker_id=tracker,
            mask=masks,
            data={k: np.concatenate([p.data[k] for p in parts]) for k in keys},
            class_names=names,
        )

    # --- indexing -------------------------------------------------------------------------------------

    def __len__(self) -> int:
        return int(self.xyxy.shape[0])

    def __getitem__(self, index: int | slice | ArrayLike) -> Detections:
        """Rows selected by an int (gives one row, still a Detections), a slice, an int array or a
        boolean array of length N."""
        if isinstance(index, (int, np.integer)):
            n = len(self)
            if not -n <= int(index) < n:
                raise IndexError(f"detection index {int(index)} out of range for {n} detections")
            idx: Any = [int(index)]
        elif isinstance(index, slice):
            idx = index
        else:
            idx = np.asarray(index)
            if idx.dtype == bool:
                require_shape("boolean index", idx, (len(self),))
            elif idx.size == 0:
                idx = idx.astype(np.intp)
            elif not np.issubdtype(idx.dtype, np.integer):
                raise InputError(f"Detections index must be int, slice, int or bool array; got {idx.dtype}")
        return Detections(
            xyxy=self.xyxy[idx],
            confidence=self.confidence[idx],
            class_id=self.class_id[idx],
            tracker_id=None if self.tracker_id is None else self.tracker_id[idx],
            mask=None if self.mask is None else self.mask[idx],
            data={k: v[idx] for k, v in self.data.items()},
            class_names=self.class_names,
        )

    def with_fields(self, **changes: Any) -> Detections:
        """A copy with some fields replaced (validated again), e.g. ``with_fields(tracker_id=ids)``."""
        return replace(self, **changes)

    def with_data(self, **columns: ArrayLike) -> Detections:
        """A copy with extra per-row ``data`` columns added or replaced."""
        return replace(self, data={**self.data, **{k: np.asarray(v) for k, v in columns.items()}})

    # --- selection ------------------------------------------------------------------------------------

    def class_ids_for(self, classes: Iterable[int | str]) -> NDArray[np.int32]:
        """Class ids for a mix of ids and names (names looked up in ``class_names``; an unknown name is an
        :class:`InputError` that lists the known ones)."""
        ids: list[int] = []
        lookup = {name: i for i, name in enumerate(self.class_names)}
        for c in classes:
            if isinstance(c, (int, np.integer)) and not isinstance(c, bool):
                ids.append(self._known_id(int(c)))
                continue
            text = str(c).strip()
            if text.lstrip("-").isdigit():
                ids.append(self._known_id(int(text)))
            elif text in lookup:
                ids.append(lookup[text])
            else:
                known = ", ".join(self.class_names[:12]) + (" ..." if len(self.class_names) > 12 else "")
                raise InputError(
                    f"unknown class name '{text}'"
                    + (f"; this model's classes are: {known}" if known else "; the model has no class names")
                )
        return np.asarray(ids, dtype=np.int32)

    def _known_id(self, class_id: int) -> int:
        if class_id < 0 or (self.class_names and class_id >= len(self.class_names)):
            top = f"0..{len(self.class_names) - 1}" if self.class_names else ">= 0"
            raise InputError(f"class id {class_id} is out of range (this model's ids are {top})")
        return class_id

    def filter(
        self,
        min_confidence: float | None = None,
        classes: Iterable[int | str] | None = None,
    ) -> Detections:
        """Rows with ``confidence >= min_confidence`` and (when given) class in ``classes`` (ids or
        names)."""
        keep = np.ones(len(self), dtype=bool)
        if min_confidence is not None:
            keep &= self.confidence >= np.float32(min_confidence)
        if classes is not None:
            keep &= np.isin(self.class_id, self.class_ids_for(classes))
        return self[keep]

    # --- geometry -------------------------------------------------------------------------------------

    @property
    def names(self) -> list[str]:
        """The class name of every row (``str(class_id)`` where the model has no names)."""
        names = self.class_names
        return [names[c] if 0 <= c < len(names) else str(int(c)) for c in self.class_id]

    @property
    def box_area(self) -> NDArray[np.float32]:
        """Box areas (N,) in px²."""
        return box_area(self.xyxy)

    @property
    def area(self) -> NDArray[np.float32]:
        """Mask areas (pixel counts) when masks are present, else box areas (N,)."""
        if self.mask is not None:
            return self.mask.reshape(len(self), -1).sum(axis=1).astype(np.float32)
        return self.box_area

    @property
    def centre(self) -> NDArray[np.float32]:
        """Box centres (N, 2) in pixels."""
        return np.column_stack(
            [(self.xyxy[:, 0] + self.xyxy[:, 2]) * 0.5, (self.xyxy[:, 1] + self.xyxy[:, 3]) * 0.5]
        ).astype(np.float32)

    @property
    def centre_uv(self) -> NDArray[np.float64]:
        """Box centres (N, 2) in robosight's pixel coordinates ((0, 0) = centre of the top-left pixel), the
        ones :meth:`robosight.camera.CameraModel.unproject` takes: ``centre - 0.5``."""
        return self.centre.astype(np.float64) - 0.5

    def iou(self, other: Detections | ArrayLike) -> NDArray[np.float32]:
        """Box IoU matrix (N, M) against another Detections or an (M, 4) xyxy array."""
        b = other.xyxy if isinstance(other, Detections) else np.asarray(other, np.float32).reshape(-1, 4)
        return box_iou(self.xyxy, b)

    def __repr__(self) -> str:
        extra = [k for k in ("tracker_id", "mask") if getattr(self, k) is not None] + list(self.data)
        return f"Detections(n={len(self)}" + (f", with {', '.join(extra)}" if extra else "") + ")"


def box_area(xyxy: ArrayLike) -> NDArray[np.float32]:
    """Areas (N,) of xyxy boxes (N, 4)."""
    b = np.asarray(xyxy, dtype=np.float32).reshape(-1, 4)
    return ((b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])).astype(np.float32)


# Up to this many pairs :func:`box_iou` takes the few-calls path; above it the planar one (cache-friendly).
_SMALL_IOU = 1024
_TINY = np.float32(1e-12)


def box_iou(a: ArrayLike, b: ArrayLike) -> NDArray[np.float32]:
    """IoU matrix (N, M) between xyxy boxes ``a`` (N, 4) and ``b`` (M, 4); 0 where the union is 0.

    Computed in float32 (1e-3 px resolution at 10,000 px): at 200 × 200 boxes the float64 temporaries
    no longer fit in cache and the matrix takes three times as long.

    Two 10 x 10 boxes overlapping by half (intersection 50, union 150), and one apart:

    >>> box_iou([[0, 0, 10, 10]], [[5, 0, 15, 10], [20, 20, 30, 30]]).astype(float).round(4).tolist()
    [[0.3333, 0.0]]
    """
    a32 = np.asarray(a, dtype=np.float32).reshape(-1, 4)
    b32 = np.asarray(b, dtype=np.float32).reshape(-1, 4)
    if a32.shape[0] * b32.shape[0] <= _SMALL_IOU:
        return _iou_small(a32, b32)
    at = np.array(a32.T)
    bt = np.array(b32.T)
    ax1, ay1, ax2, ay2 = at[0][:, None], at[1][:, None], at[2][:, None], at[3][:, None]
    bx1, by1, bx2, by2 = bt
    iw = np.minimum(ax2, bx2)
    iw -= np.maximum(ax1, bx1)
    np.maximum(iw, 0.0, out=iw)
    ih = np.minimum(ay2, by2)
    ih -= np.maximum(ay1, by1)
    np.maximum(ih, 0.0, out=ih)
    iw *= ih
    union = (ax2 - ax1) * (ay2 - ay1) + (bx2 - bx1) * (by2 - by1)
    union -= iw
    np.maximum(union, _TINY, out=union)
    iw /= union
    return iw


def _iou_small(a32: NDArray[np.float32], b32: NDArray[np.float32]) -> NDArray[np.float32]:
    """:func:`box_iou` of float32 (N, 4), (M, 4) boxes with x and y handled together: fewer NumPy calls
    (what small matrices cost), the same float32 operations in the same order, so the same bits."""
    wh = np.minimum(a32[:, None, 2:], b32[None, :, 2:])
    wh -= np.maximum(a32[:, None, :2], b32[None, :, :2])
    np.maximum(wh, 0.0, out=wh)
    inter = wh[..., 0] * wh[..., 1]
    sa = a32[:, 2:] - a32[:, :2]
    sb = b32[:, 2:] - b32[:, :2]
    union = (sa[:, 0] * sa[:, 1])[:, None] + sb[:, 0] * sb[:, 1]
    union -= inter
    np.maximum(union, _TINY, out=union)
    inter /= union
    return inter
