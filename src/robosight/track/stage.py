"""Pipeline stage for tracking: gives the frame's detections persistent track ids.

Reads ``result.detections`` (from :class:`robosight.detect.stage.DetectStage`), runs the tracker on them
with the frame's image (used only for camera-motion compensation) and writes the tracked rows back to
``result.detections`` (a new :class:`~robosight.detect.Detections` with ``tracker_id``); the untracked
detections stay available as ``result.detections_raw``.
"""

from __future__ import annotations

from typing import Any, Protocol

from robosight.detect.detections import Detections
from robosight.errors import FrameError
from robosight.frames import Frame, Result


class _Tracker(Protocol):
    def update(self, detections: Detections, frame: Any = None) -> Detections: ...


class TrackStage:
    """Runs ``tracker.update(detections, frame=image)`` on each frame's detections (one tracker, so one
    stream: build a stage per video). A frame without ``result.detections`` (no detection stage
    ran before) raises :class:`FrameError`, so the runner skips and counts it."""

    name = "track"

    def __init__(self, tracker: _Tracker) -> None:
        self.tracker = tracker

    def __call__(self, frame: Frame, result: Result) -> None:
        det = result.detections
        if det is None:
            raise FrameError("no detections to track (put a detection stage before the track stage)")
        result.detections_raw = det
        result.detections = self.tracker.update(det, frame=frame.image)
