"""Offline tracking of recorded data (``track`` stage with ``offline: true``): two passes over the source.

1. Detect and track every frame as online, keeping only each frame's tracked
   :class:`~robosight.detect.Detections` (no sink writes anything yet).
2. Fill each track's gaps (and smooth it, StrongSORT's GSI) with
   :func:`robosight.track.offline.interpolate_tracks`, then read the source again and hand each frame with
   its final tracks to the sinks (records, annotated video or images).

Detection runs once; the source is decoded twice. A live camera cannot be read twice, so offline mode
needs a video or an image folder. Interrupted during the first pass, nothing is written (the outputs need
the whole recording); during the second, the sinks keep what they got, as in any run.
"""

from __future__ import annotations

import functools
import time
from typing import Any

from robosight.apps.compose.config import PipelineConfig, TrackStageConfig
from robosight.detect.detections import Detections
from robosight.frames import Frame, Result


class TrackCollector:
    """A sink keeping each processed frame's tracked detections by frame index (pass 1)."""

    def __init__(self) -> None:
        self.by_index: dict[int, Detections] = {}
        self.class_names: tuple[str, ...] = ()

    def write(self, frame: Frame, result: Result) -> None:
        det = result.detections
        if det is not None:
            self.by_index[int(frame.index)] = det
            self.class_names = tuple(det.class_names) or self.class_names

    def close(self) -> None:
        pass

    def sequence(self) -> list[Detections]:
        """One Detections per frame index 0..last (frames skipped in pass 1 are empty)."""
        n = max(self.by_index, default=-1) + 1
        empty = Detections.empty(self.class_names)
        return [self.by_index.get(i, empty) for i in range(n)]


class ReplayTracksStage:
    """Pass 2: gives each frame the final (gap-filled) tracks of its index; a frame pass 1 did not
    process gets none (the runner counts it as skipped again)."""

    name = "offline"

    def __init__(self, tracks: list[Detections]) -> None:
        self.tracks = tracks

    def __call__(self, frame: Frame, result: Result) -> None:
        from robosight.errors import FrameError

        if not 0 <= frame.index < len(self.tracks):
            raise FrameError("frame not seen by the tracking pass")
        result.detections = self.tracks[frame.index]


def offline_track_stage(config: PipelineConfig) -> TrackStageConfig | None:
    """The config's track stage when it asks for offline mode, else None."""
    return next((s for s in config.stages if isinstance(s, TrackStageConfig) and s.offline), None)


def run_offline(config: PipelineConfig, track: TrackStageConfig, progress: bool, description: str,
                on_ready: Any = None) -> Any:
    """Run ``config`` in two passes (see the module docstring); a :class:`RunSummary` whose stats are the
    second pass's, with the first pass's stage times and an ``interpolate`` time added."""
    from robosight.apps.compose.build import (
        RunSummary,
        build_pipeline,
        limited,
        open_config_source,
    )
    from robosight.pipeline import run_pipeline
    from robosight.track.offline import GSI_TAU, offline_postprocess

    # PipelineConfig refused a live source: the recording is read twice.
    pipe = build_pipeline(config)  # checks every output before anything runs
    collector = TrackCollector()
    try:
        if on_ready is not None:
            on_ready(pipe)
        first = run_pipeline(limited(pipe.source, config.source.duration_s), pipe.stages, [collector],
                             max_frames=config.source.max_frames, progress=progress,
                             description=f"{description} (tracking)")
    except BaseException:
        pipe.close()
        raise
    if first.interrupted or not collector.by_index:
        pipe.close()  # nothing is written: the outputs need the whole recording
        return RunSummary(first, pipe)
    t0 = time.perf_counter()
    fill = functools.partial(offline_postprocess, max_gap=track.max_gap,
                             smooth=GSI_TAU if track.smooth == "gsi" else None, link=track.link)
    tracks = fill(collector.sequence())
    interpolate_s = time.perf_counter() - t0
    source, _, _ = open_config_source(config.source)
    try:
        stats = run_pipeline(limited(source, config.source.duration_s), [ReplayTracksStage(tracks)],
                             [*pipe.sinks, pipe.tally], max_frames=len(tracks), progress=progress,
                             description=f"{description} (writing)")
    except BaseException:
        source.close()
        raise
    stats.stage_time_s = {**first.stage_time_s, "interpolate": interpolate_s}
    stats.skip_reasons = first.skip_reasons
    stats.frames_skipped = first.frames_skipped
    return RunSummary(stats, pipe)
