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
    marker_id: int
    corners: NDArray[np.float64]  # (4, 2) at the last sighting
    velocity: NDArray[np.float64]  # (4, 2) px per frame
    frame: int


class MarkerTracker:
    """Stateful wrapper of a :class:`MarkerDetector` for one video stream (one instance per stream).

    Each physical marker is a track with its own ``track_id`` (counted per tracker, from 0), so printed
    copies of one id are followed separately; the returned detections carry ``track_ids``. A detection
    continues the track of the same id whose predicted quad is nearest (within one side length).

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
        self._next_id = 0
        self._frame = -1
        self._last_full = -(10**9)
        self.full_frames = 0
        self.roi_frames = 0

    def reset(self) -> None:
        self._tracks.clear()
        self._last_full = -(10**9)

    def _predicted(self) -> tuple[list[int], NDArray[np.float64]]:
        """Track ids and their predicted (T, 4, 2) quads in the current frame."""
        tids = list(self._tracks)
        if not tids:
            return tids, np.zeros((0, 4, 2))
        return tids, np.stack([tr.corners + tr.velocity * (self._frame - tr.frame) for tr in self._tracks.values()])

    def _rois(self, quads: NDArray[np.float64]) -> list[tuple[int, int, int, int]]:
        rois = []
        for q, tr in zip(quads, self._tracks.values()):
            lo, hi = q.min(axis=0), q.max(axis=0)
            pad = self.margin * (hi - lo).max() + self.margin_px + np.abs(tr.velocity).max()
            rois.append((int(np.floor(lo[0] - pad)), int(np.floor(lo[1] - pad)),
                         int(np.ceil(hi[0] + pad)) + 1, int(np.ceil(hi[1] + pad)) + 1))
        return _merge_boxes(rois)

    def __call__(self, image: NDArray[np.uint8], camera: CameraModel | None = None) -> MarkerDetections:
        """Detect markers in the next frame of the stream; the result carries ``track_ids``."""
        self._frame += 1
        due = self._frame - self._last_full >= self.full_frame_every
        det = assigned = None
        if self._tracks and not due:
            tids, predicted = self._predicted()
            rois = self._rois(predicted)
            # Known markers are normally found by OpenCV itself; decode rejected candidates only if not.
            det = self.detector(image, camera, rois=rois, second_chance=False)
            assigned = self._assign(det, tids, predicted)
            if len(set(tids) - set(assigned.tolist())):
                det = self.detector(image, camera, rois=rois)
                assigned = self._assign(det, tids, predicted)
            if len(set(tids) - set(assigned.tolist())):
                det = None  # a known marker went missing: look everywhere
            else:
                self.roi_frames += 1
        if det is None or assigned is None:
            det = self.detector(image, camera)
            tids, predicted = self._predicted()
            assigned = self._assign(det, tids, predicted)
            self._last_full = self._frame
            self.full_frames += 1
        track_ids = self._update(det, assigned)
        return MarkerDetections(det.ids, det.corners, det.undecoded, track_ids)

    def _assign(self, det: MarkerDetections, tids: list[int], predicted: NDArray[np.float64]) -> NDArray[np.int64]:
        """For each detection the track it continues (-1: none): same id, centres within one side of the
        prediction, nearest first, each track at most once."""
        out = np.full(len(det), -1, np.int64)
        if not len(det) or not tids:
            return out
        track_ids = np.array([self._tracks[t].marker_id for t in tids])
        cd, cp = det.corners.mean(axis=1), predicted.mean(axis=1)
        dist = np.linalg.norm(cd[:, None] - cp[None], axis=2)
        side = np.linalg.norm(predicted - np.roll(predicted, -1, axis=1), axis=2).mean(axis=1)
        ok = (det.ids[:, None] == track_ids[None]) & (dist < np.maximum(side, 4.0)[None])
        dist = np.where(ok, dist, np.inf)
        for k in np.argsort(dist, axis=None):
            i, j = divmod(int(k), len(tids))
            if not np.isfinite(dist[i, j]):
                break
            if out[i] < 0 and tids[j] not in out:
                out[i] = tids[j]
        return out

    def _update(self, det: MarkerDetections, assigned: NDArray[np.int64]) -> NDArray[np.int64]:
        tracks: dict[int, _Track] = {}
        out = assigned.copy()
        for k, (mid, c) in enumerate(zip(det.ids.tolist(), det.corners)):
            old = self._tracks.get(int(assigned[k])) if assigned[k] >= 0 else None
            if old is None:
                out[k] = self._next_id
                self._next_id += 1
            vel = c - old.corners if old is not None and old.frame == self._frame - 1 else np.zeros((4, 2))
            tracks[int(out[k])] = _Track(int(mid), c.copy(), vel, self._frame)
        self._tracks = tracks  # markers not found this frame (even full-frame) are forgotten
        return out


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
