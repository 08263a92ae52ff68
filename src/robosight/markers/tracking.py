"""Video mode: search where markers are predicted to be, and the full frame only every N frames.

On video most of a frame holds no marker; OpenCV's candidate search costs time in proportion to the
pixels it scans. :class:`MarkerTracker` predicts each known marker's quad from its last two sightings
(constant velocity in the image), searches padded boxes around the predictions, and falls back to the full
frame every ``full_frame_every`` frames, whenever a known marker is not found where predicted, and while
nothing is known. New markers are therefore found within ``full_frame_every`` frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from robosight.camera import CameraModel
from robosight.errors import InputError
from robosight.markers.detect import MarkerDetections, MarkerDetector


@dataclass
class _Track:
    corners: NDArray[np.float64]  # (4, 2) at the last sighting
    velocity: NDArray[np.float64]  # (4, 2) px per frame
    frame: int


class MarkerTracker:
    """Stateful wrapper of a :class:`MarkerDetector` for one video stream (one instance per stream).

    ``margin``: search-box padding as a fraction of the predicted quad's size, plus ``margin_px`` pixels.
    Counters ``full_frames`` and ``roi_frames`` tell how often each path ran.
    """

    def __init__(
        self,
        detector: MarkerDetector,
        full_frame_every: int = 10,
        margin: float = 0.25,
        margin_px: float = 8.0,
    ) -> None:
        if full_frame_every < 1:
            raise InputError("full_frame_every must be >= 1")
        self.detector = detector
        self.full_frame_every = int(full_frame_every)
        self.margin = float(margin)
        self.margin_px = float(margin_px)
        self._tracks: dict[int, _Track] = {}
        self._frame = -1
        self._last_full = -(10**9)
        self.full_frames = 0
        self.roi_frames = 0

    def reset(self) -> None:
        self._tracks.clear()
        self._last_full = -(10**9)

    def _predicted_rois(self) -> tuple[list[int], list[tuple[int, int, int, int]]]:
        ids, rois = [], []
        for mid, tr in self._tracks.items():
            q = tr.corners + tr.velocity * (self._frame - tr.frame)
            lo, hi = q.min(axis=0), q.max(axis=0)
            pad = self.margin * (hi - lo).max() + self.margin_px + np.abs(tr.velocity).max()
            rois.append((int(np.floor(lo[0] - pad)), int(np.floor(lo[1] - pad)),
                         int(np.ceil(hi[0] + pad)) + 1, int(np.ceil(hi[1] + pad)) + 1))
            ids.append(mid)
        return ids, _merge_boxes(rois)

    def __call__(self, image: NDArray[np.uint8], camera: CameraModel | None = None) -> MarkerDetections:
        self._frame += 1
        due = self._frame - self._last_full >= self.full_frame_every
        det = None
        if self._tracks and not due:
            expected, rois = self._predicted_rois()
            # Known markers are normally found by OpenCV itself; decode rejected candidates only if not.
            det = self.detector(image, camera, rois=rois, second_chance=False)
            if set(expected) - set(det.ids.tolist()):
                det = self.detector(image, camera, rois=rois)
            if set(expected) - set(det.ids.tolist()):
                det = None  # a known marker went missing: look everywhere
            else:
                self.roi_frames += 1
        if det is None:
            det = self.detector(image, camera)
            self._last_full = self._frame
            self.full_frames += 1
        self._update(det)
        return det

    def _update(self, det: MarkerDetections) -> None:
        seen = {}
        for mid, c in zip(det.ids.tolist(), det.corners):
            old = self._tracks.get(mid)
            if old is not None and old.frame == self._frame - 1:
                vel = c - old.corners
            else:
                vel = np.zeros((4, 2))
            seen[mid] = _Track(c.copy(), vel, self._frame)
        self._tracks = seen  # markers not found this frame (even full-frame) are forgotten


def _merge_boxes(boxes: list[tuple[int, int, int, int]]) -> list[tuple[int, int, int, int]]:
    """Merge overlapping boxes so that no pixel is searched twice and no marker is cut by a seam."""
    merged = [list(b) for b in boxes]
    changed = True
    while changed:
        changed = False
        out: list[list[int]] = []
        for b in merged:
            for o in out:
                if b[0] < o[2] and o[0] < b[2] and b[1] < o[3] and o[1] < b[3]:
                    o[0], o[1], o[2], o[3] = min(o[0], b[0]), min(o[1], b[1]), max(o[2], b[2]), max(o[3], b[3])
                    changed = True
                    break
            else:
                out.append(b)
        merged = out
    return [tuple(b) for b in merged]  # type: ignore[misc]
