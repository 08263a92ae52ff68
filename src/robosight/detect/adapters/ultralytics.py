"""Convert an ultralytics ``Results`` (one image's predictions) into :class:`~robosight.detect.Detections`.

Duck-typed: nothing here imports ultralytics or torch. The result object needs ``boxes`` (with ``xyxy``,
``conf``, ``cls`` and optionally ``id``), ``names`` (``{id: name}``) and ``orig_shape`` (H, W), and may have
``masks.data`` (N, h, w) and ``keypoints.data`` (N, K, 2|3). Each array may be a torch tensor (on any
device) or a NumPy array; tensors are moved to the CPU and converted.

Masks: ultralytics returns them at the original image size with ``retina_masks=True`` (what
:class:`~robosight.detect.ultralytics.UltralyticsDetector` asks for), and at the letterboxed network-input
size otherwise. Those are mapped back here the way ultralytics' ``ops.scale_masks`` does (crop the centred
letterbox padding, resize bilinearly to the original size, threshold at 0.5), so ``Detections.mask`` is
always (N, H, W) bool at the image's size.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.detect.adapters.scores import as_confidence
from robosight.detect.detections import Detections
from robosight.errors import FrameError, InputError

__all__ = ["class_names_from_mapping", "from_ultralytics"]


def _to_numpy(value: Any) -> NDArray[Any]:
    """A torch tensor (any device, any dtype) or array-like as a NumPy array."""
    if hasattr(value, "detach"):
        value = value.detach()
    if hasattr(value, "cpu"):
        value = value.cpu()
    if hasattr(value, "numpy") and not isinstance(value, np.ndarray):
        value = value.numpy()
    return np.asarray(value)


def class_names_from_mapping(names: Mapping[int, str] | Any) -> tuple[str, ...]:
    """Class names ordered by id from ultralytics' ``{id: name}`` dict (a list/tuple is taken as it is).
    Ids missing from 0..max are named by their number."""
    if names is None:
        return ()
    if isinstance(names, Mapping):
        if not names:
            return ()
        ids = {int(k): str(v) for k, v in names.items()}
        if min(ids) < 0:
            raise InputError(f"class ids in names must be >= 0, got {min(ids)}")
        return tuple(ids.get(i, str(i)) for i in range(max(ids) + 1))
    return tuple(str(v) for v in names)


def _unletterbox_masks(masks: NDArray[Any], orig_hw: tuple[int, int]) -> NDArray[np.bool_]:
    """(N, h, w) masks at a centred-letterbox network size -> (N, H, W) bool at the original size.

    Same crop arithmetic as ultralytics ``ops.scale_masks`` (ratio_pad=None): gain = min(h/H, w/W),
    content = round(H*gain) x round(W*gain), top/left padding = round(pad/2 - 0.1)."""
    n, h1, w1 = masks.shape
    h0, w0 = orig_hw
    if (h1, w1) == (h0, w0):
        return masks.astype(bool)
    if n == 0:
        return np.zeros((0, h0, w0), dtype=bool)
    gain = min(h1 / h0, w1 / w0)
    new_h, new_w = max(round(h0 * gain), 1), max(round(w0 * gain), 1)
    top, left = round((h1 - new_h) / 2 - 0.1), round((w1 - new_w) / 2 - 0.1)
    crop = masks[:, top : top + new_h, left : left + new_w].astype(np.float32)
    out = np.empty((n, h0, w0), dtype=bool)
    chunk = 256  # cv2.resize handles many channels at once (up to 512); (h, w, c) layout
    for start in range(0, n, chunk):
        block = np.ascontiguousarray(crop[start : start + chunk].transpose(1, 2, 0))
        resized = cv2.resize(block, (w0, h0), interpolation=cv2.INTER_LINEAR)
        if resized.ndim == 2:
            resized = resized[:, :, None]
        out[start : start + chunk] = resized.transpose(2, 0, 1) > 0.5
    return out


def from_ultralytics(result: Any) -> Detections:
    """One ultralytics ``Results`` as :class:`Detections` (boxes in original-image pixels).

    - ``xyxy`` float32, ``confidence`` float32, ``class_id`` int32 from ``result.boxes``;
    - ``tracker_id`` int64 when the boxes carry tracking ids (``model.track``);
    - ``mask`` (N, H, W) bool at ``result.orig_shape`` when the result has masks;
    - ``data["keypoints"]`` (N, K, 2|3) float32 for pose results;
    - ``class_names`` from ``result.names`` ordered by id.

    Raises :class:`InputError` for a result without axis-aligned boxes (classification ``probs`` or
    oriented ``obb`` results) and for masks or keypoints whose count does not match the boxes, and
    :class:`~robosight.errors.FrameError` for confidences outside [0, 1] or NaN (ultralytics' ``conf``
    is a sigmoid probability, so such a value means a broken model or result, never a logit to rescue)
    and for boxes that are not finite.
    """
    names = class_names_from_mapping(getattr(result, "names", None))
    boxes = getattr(result, "boxes", None)
    if boxes is None:
        kind = "oriented boxes (obb)" if getattr(result, "obb", None) is not None else "no boxes"
        raise InputError(
            f"this ultralytics result has {kind}; only detection, segmentation and pose results convert to "
            "Detections"
        )
    xyxy = _to_numpy(boxes.xyxy).astype(np.float32, copy=False).reshape(-1, 4)
    n = xyxy.shape[0]
    confidence = as_confidence(_to_numpy(boxes.conf).reshape(n), "probability", "ultralytics confidences")
    if not np.all(np.isfinite(xyxy)):
        raise FrameError("ultralytics result has boxes with non-finite coordinates")
    class_id = np.rint(_to_numpy(boxes.cls).astype(np.float64)).astype(np.int32).reshape(n)
    track = getattr(boxes, "id", None)
    tracker_id = None if track is None else np.rint(_to_numpy(track).astype(np.float64)).astype(np.int64)

    orig = getattr(result, "orig_shape", None)
    mask = None
    masks = getattr(result, "masks", None)
    if masks is not None:
        data = _to_numpy(masks.data)
        if data.ndim == 2:
            data = data[None]
        if data.shape[0] != n:
            raise InputError(f"ultralytics result has {data.shape[0]} masks for {n} boxes")
        target = tuple(int(v) for v in orig[:2]) if orig is not None else tuple(data.shape[1:])
        mask = _unletterbox_masks(data, target)  # type: ignore[arg-type]

    extra: dict[str, NDArray[Any]] = {}
    keypoints = getattr(result, "keypoints", None)
    if keypoints is not None:
        kp = _to_numpy(keypoints.data).astype(np.float32, copy=False)
        if kp.shape[0] != n:
            raise InputError(f"ultralytics result has keypoints for {kp.shape[0]} rows and {n} boxes")
        extra["keypoints"] = kp

    return Detections(
        xyxy=xyxy,
        confidence=confidence,
        class_id=class_id,
        tracker_id=tracker_id,
        mask=mask,
        data=extra,
        class_names=names,
    )
