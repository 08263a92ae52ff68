"""Single-object tracking: OpenCV's trackers behind one interface, with re-detection and smoothing.

The classic loop for following one object: a fast appearance tracker (CSRT, KCF, ...) runs every frame,
and a detector (any :class:`~robosight.detect.Detector`, e.g. a YOLO model) runs every N frames or when
the tracker reports a loss, to correct drift and to re-acquire the target. Optionally the output box is
smoothed by the constant-velocity :class:`robosight.track.kalman.BoxKalman`.

Boxes are ``xyxy`` float pixels in :class:`~robosight.detect.Detections`' convention ((0, 0) = top-left
image corner); OpenCV's ``(x, y, w, h)`` rectangles are the same corner convention.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from robosight.detect.base import Detector
from robosight.detect.detections import Detections, box_iou
from robosight.errors import InputError, require_int

SotSource = Literal["tracker", "detector", "lost"]

# kind -> OpenCV classes to try, in order of preference (the maintained API first, then cv2.legacy).
# DaSiamRPN, Nano and ViT need ONNX model files and are not offered here; legacy Boosting is left out
# because it crashes the process (segfault in update) in OpenCV 5.1 when the target nears the border.
_KINDS: dict[str, tuple[str, ...]] = {
    "csrt": ("TrackerCSRT", "legacy.TrackerCSRT"),
    "kcf": ("TrackerKCF", "legacy.TrackerKCF"),
    "mil": ("TrackerMIL", "legacy.TrackerMIL"),
    "mosse": ("legacy.TrackerMOSSE",),
    "medianflow": ("legacy.TrackerMedianFlow",),
    "tld": ("legacy.TrackerTLD",),
}


def _factory(kind: str) -> tuple[Any, bool, Any] | None:
    """(create function, is_legacy, Params class or None) for a kind, or None when this OpenCV build
    lacks it."""
    for path in _KINDS[kind]:
        obj: Any = cv2
        for part in path.split("."):
            obj = getattr(obj, part, None)
            if obj is None:
                break
        create = getattr(obj, "create", None) if obj is not None else None
        if create is not None:
            legacy = path.startswith("legacy.")
            return create, legacy, None if legacy else getattr(cv2, f"{path}_Params", None)
    return None


def _make_params(kind: str, params_class: Any, params: dict[str, Any]) -> Any:
    if params_class is None:
        raise InputError(f"tracker kind '{kind}' takes no params in this OpenCV (a cv2.legacy tracker)")
    p = params_class()
    known = sorted(a for a in dir(p) if not a.startswith("_"))
    for name, value in params.items():
        if name not in known:
            raise InputError(f"unknown {kind} tracker parameter '{name}'; known: {', '.join(known)}")
        try:
            setattr(p, name, value)
        except (TypeError, cv2.error) as exc:
            raise InputError(f"{kind} tracker parameter '{name}': cannot set {value!r} ({exc})") from exc
    return p


def available_kinds() -> tuple[str, ...]:
    """The tracker kinds the installed OpenCV provides (a subset of csrt, kcf, mil, mosse, medianflow,
    tld)."""
    return tuple(k for k in _KINDS if _factory(k) is not None)


@dataclass(frozen=True)
class SotResult:
    """One frame's answer: ``xyxy`` (4,) float32 pixels; ``ok`` whether the target is believed found;
    ``source``: ``"tracker"`` (the appearance tracker's box), ``"detector"`` (re-initialized on a
    detection this frame) or ``"lost"`` (``xyxy`` is then the last known box, or the smoother's
    prediction); ``confidence`` the detection's score when ``source == "detector"``, else NaN."""

    xyxy: NDArray[np.float32]
    ok: bool
    source: SotSource
    confidence: float = float("nan")


def _as_box(xyxy: ArrayLike) -> NDArray[np.float64]:
    b = np.asarray(xyxy, dtype=np.float64).reshape(-1)
    if b.shape != (4,) or not np.all(np.isfinite(b)) or b[2] <= b[0] or b[3] <= b[1]:
        raise InputError(f"box must be a finite xyxy (4,) with x2 > x1 and y2 > y1, got {np.asarray(xyxy).tolist()}")
    return b


class SingleObjectTracker:
    """Follows one object: an OpenCV tracker of ``kind`` (see :func:`available_kinds`), re-detection by
    an optional ``detector``, optional Kalman smoothing.

    - ``redetect_every``: run the detector every N frames (None: only when the tracker reports a loss).
      A detection overlapping the tracker's box by IoU >= ``confirm_iou`` confirms it and re-initializes
      the tracker there (correcting drift). If detections of the target's class exist but none overlaps,
      the tracker is taken to have drifted onto something else and is re-initialized on the detection that
      best matches the last box. If the detector finds nothing ``lost_after_misses`` checks in a row, the
      target is reported lost.
    - On a loss (the tracker says so, or its box leaves the image or changes area more than
      ``max_area_change`` times in a frame), the detector runs every frame until it finds a candidate.
      Without a detector the tracker keeps being asked, and the target is lost until it recovers.
    - Matching a detection to the last box: the largest IoU if any is >= 0.1, else the smallest centre
      distance (in units of the last box's diagonal) plus the absolute log area ratio; candidates farther
      than ``max_jump`` diagonals (None: any distance) are ignored. Only detections with confidence >=
      ``min_confidence`` count, and only of the target's class once it is known (given to :meth:`init`, or
      taken from the first confirming detection).
    - ``smooth``: the reported box is the estimate of a constant-velocity Kalman filter fed with the
      tracker's and detector's boxes; while lost it coasts on the prediction.

    - ``params``: fields of OpenCV's ``Tracker<Kind>_Params`` (not for the ``cv2.legacy`` kinds mosse,
      medianflow, tld). CSRT with OpenCV's default ``psr_threshold`` (0.035) seldom reports a loss, even
      when the target has vanished; ``params={"psr_threshold": 0.06}`` makes it report one (at the risk
      of false losses on hard footage; with a detector a loss only triggers re-detection). KCF, MOSSE
      and MedianFlow report vanished targets with their defaults.

    Raises :class:`InputError` for a kind the installed OpenCV lacks (listing the available ones), bad
    parameters, or :meth:`update` before :meth:`init`.
    """

    def __init__(
        self,
        kind: str = "csrt",
        *,
        redetect_every: int | None = None,
        detector: Detector | None = None,
        smooth: bool = False,
        min_confidence: float = 0.3,
        confirm_iou: float = 0.3,
        max_jump: float | None = None,
        lost_after_misses: int = 2,
        max_area_change: float = 4.0,
        params: dict[str, Any] | None = None,
    ) -> None:
        kind = str(kind).lower()
        if kind not in _KINDS or _factory(kind) is None:
            raise InputError(
                f"unknown or unavailable tracker kind '{kind}'; this OpenCV ({cv2.__version__}) provides: "
                + ", ".join(available_kinds())
            )
        if redetect_every is not None:
            redetect_every = require_int("redetect_every", redetect_every, 1)
        if detector is not None and not callable(detector):
            raise InputError("detector must be callable: detector(image_bgr) -> Detections")
        if max_area_change <= 1:
            raise InputError(f"max_area_change must be > 1, got {max_area_change}")
        self.kind = kind
        self.redetect_every = redetect_every
        self.detector = detector
        self.smooth = bool(smooth)
        self.min_confidence = float(min_confidence)
        self.confirm_iou = float(confirm_iou)
        self.max_jump = None if max_jump is None else float(max_jump)
        self.lost_after_misses = require_int("lost_after_misses", lost_after_misses, 1)
        self.max_area_change = float(max_area_change)
        self.params = dict(params or {})
        fac = _factory(kind)
        assert fac is not None
        self._create, self._legacy, params_class = fac
        self._cv_params = _make_params(kind, params_class, self.params) if self.params else None
        self._tracker: Any = None
        self._box: NDArray[np.float64] | None = None
        self._lost = False
        self._class_id: int | None = None
        self._since_detect = 0
        self._misses = 0
        self._kf: Any = None
        self._kf_state: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
        self.frames = 0
        self.detector_calls = 0

    # --- public ---------------------------------------------------------------------------------------

    @property
    def lost(self) -> bool:
        """Whether the target is currently lost."""
        return self._lost

    def init(self, image: NDArray[np.uint8], xyxy: ArrayLike, class_id: int | None = None) -> None:
        """Start tracking the object in box ``xyxy`` of ``image``; ``class_id`` restricts re-detection to
        that class (else it is learnt from the first confirming detection)."""
        box = _as_box(xyxy)
        self._check_image(image)
        self._start_tracker(image, box)
        self._class_id = None if class_id is None else int(class_id)
        self._lost = False
        self._since_detect = 0
        self._misses = 0
        self.frames = 0
        if self.smooth:
            self._kf_init(box)

    def update(self, image: NDArray[np.uint8]) -> SotResult:
        """Track into the next ``image``; see the class docstring for the re-detection policy."""
        if self._tracker is None or self._box is None:
            raise InputError("SingleObjectTracker.update() called before init()")
        self._check_image(image)
        self.frames += 1
        self._since_detect += 1
        h, w = image.shape[:2]
        if self.smooth:
            self._kf_predict()
        ref = self._reference()

        box: NDArray[np.float64] | None = None
        if not (self._lost and self.detector is not None):
            box = self._run_tracker(image, (w, h))
        due = self.detector is not None and (
            box is None or (self.redetect_every is not None and self._since_detect >= self.redetect_every)
        )
        if due:
            found = self._redetect(image, box if box is not None else ref, tracker_ok=box is not None)
            if found is not None:
                det_box, conf, cls = found
                if self._class_id is None:
                    self._class_id = cls
                self._start_tracker(image, det_box)
                self._lost = False
                return self._report(det_box, "detector", conf, reset_smoother=box is None)
            if self._misses >= self.lost_after_misses:
                box = None
        if box is None:
            self._lost = True
            return self._lost_result()
        self._lost = False
        self._box = box
        return self._report(box, "tracker")

    # --- internals ------------------------------------------------------------------------------------

    @staticmethod
    def _check_image(image: NDArray[np.uint8]) -> None:
        img = np.asarray(image)
        if img.dtype != np.uint8 or img.ndim not in (2, 3):
            raise InputError(f"tracking needs an 8-bit BGR or grey image, got {img.dtype} {img.shape}")

    def _start_tracker(self, image: NDArray[np.uint8], box: NDArray[np.float64]) -> None:
        tracker = self._create() if self._cv_params is None else self._create(self._cv_params)
        x, y, bw, bh = box[0], box[1], box[2] - box[0], box[3] - box[1]
        rect: tuple[float, ...]
        if self._legacy:
            rect = (float(x), float(y), float(bw), float(bh))
        else:
            rect = (int(round(x)), int(round(y)), max(1, int(round(bw))), max(1, int(round(bh))))
        tracker.init(image, rect)
        self._tracker = tracker
        self._box = box.copy()

    def _run_tracker(self, image: NDArray[np.uint8], size: tuple[int, int]) -> NDArray[np.float64] | None:
        """The tracker's box, or None when it reports a loss or an implausible box."""
        try:
            ok, rect = self._tracker.update(image)
        except cv2.error:
            return None
        if not ok:
            return None
        x, y, bw, bh = (float(v) for v in rect)
        box = np.array([x, y, x + bw, y + bh])
        w, h = size
        if not np.all(np.isfinite(box)) or bw < 1 or bh < 1:
            return None
        if box[2] <= 0 or box[3] <= 0 or box[0] >= w or box[1] >= h:
            return None
        assert self._box is not None
        prev_area = (self._box[2] - self._box[0]) * (self._box[3] - self._box[1])
        ratio = bw * bh / max(prev_area, 1e-9)
        if not 1 / self.max_area_change <= ratio <= self.max_area_change:
            return None
        return box

    def _candidates(self, dets: Detections) -> Detections:
        keep = dets.confidence >= np.float32(self.min_confidence)
        if self._class_id is not None:
            keep &= dets.class_id == self._class_id
        return dets[keep]

    def _best_match(self, cands: Detections, ref: NDArray[np.float64]) -> int | None:
        if len(cands) == 0:
            return None
        iou = box_iou(ref[None], cands.xyxy)[0]
        if iou.max() >= 0.1:
            return int(np.argmax(iou))
        diag = float(np.hypot(ref[2] - ref[0], ref[3] - ref[1]))
        c_ref = (ref[:2] + ref[2:]) / 2
        dist = np.linalg.norm(cands.centre.astype(np.float64) - c_ref, axis=1) / max(diag, 1e-9)
        area_ref = (ref[2] - ref[0]) * (ref[3] - ref[1])
        log_ratio = np.abs(np.log(np.maximum(cands.box_area.astype(np.float64), 1e-9) / max(area_ref, 1e-9)))
        cost = dist + log_ratio
        if self.max_jump is not None:
            cost = np.where(dist <= self.max_jump, cost, np.inf)
        best = int(np.argmin(cost))
        return best if np.isfinite(cost[best]) else None

    def _redetect(
        self, image: NDArray[np.uint8], ref: NDArray[np.float64], tracker_ok: bool
    ) -> tuple[NDArray[np.float64], float, int] | None:
        """A detection to re-initialize on, or None (keep the tracker's box / stay lost)."""
        assert self.detector is not None
        self.detector_calls += 1
        self._since_detect = 0
        dets = self.detector(image)
        if not isinstance(dets, Detections):
            raise InputError(f"detector returned {type(dets).__name__}, expected Detections")
        cands = self._candidates(dets)
        if len(cands) == 0:
            self._misses += 1
            return None
        self._misses = 0
        if tracker_ok:
            iou = box_iou(ref[None], cands.xyxy)[0]
            if iou.max() >= self.confirm_iou:
                i = int(np.argmax(iou))
                return cands.xyxy[i].astype(np.float64), float(cands.confidence[i]), int(cands.class_id[i])
        i_best = self._best_match(cands, ref)
        if i_best is None:
            return None
        return (
            cands.xyxy[i_best].astype(np.float64),
            float(cands.confidence[i_best]),
            int(cands.class_id[i_best]),
        )

    def _reference(self) -> NDArray[np.float64]:
        """The box re-detection matches against: the smoother's prediction, else the last box."""
        if self.smooth and self._kf_state is not None:
            return np.asarray(self._kf.to_xyxy(self._kf_state[0])[0], dtype=np.float64)
        assert self._box is not None
        return self._box

    def _report(self, box: NDArray[np.float64], source: SotSource, conf: float = float("nan"),
                reset_smoother: bool = False) -> SotResult:
        self._box = box.copy()
        out = box
        if self.smooth:
            if reset_smoother or self._kf_state is None:
                self._kf_init(box)
            else:
                ref = self._reference()
                if box_iou(ref[None], box[None])[0, 0] < 0.1:  # a jump: restart rather than drag
                    self._kf_init(box)
                else:
                    mean, cov = self._kf_state
                    self._kf_state = self._kf.update(mean, cov, box[None])
            out = self._reference()
        return SotResult(out.astype(np.float32), True, source, conf)

    def _lost_result(self) -> SotResult:
        return SotResult(self._reference().astype(np.float32), False, "lost")

    def _kf_init(self, box: NDArray[np.float64]) -> None:
        if self._kf is None:
            from robosight.track.kalman import BoxKalman  # lazy: only smoothing needs it

            self._kf = BoxKalman("xyah")
        self._kf_state = self._kf.initiate(box[None])

    def _kf_predict(self) -> None:
        if self._kf_state is not None:
            self._kf_state = self._kf.predict(*self._kf_state)
