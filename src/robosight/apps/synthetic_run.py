"""What every demo on a rendered scene reports about its run: speed, skips, interruption, machine.

:class:`SyntheticRunFigures` holds the fields (a base of the demos' summaries), :func:`run_figures` fills
them from a run's :class:`~robosight.pipeline.RunStats` and the source's render time, and
:func:`speed_lines` writes them as the last lines of a summary's Markdown.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from robosight.environment import environment, environment_line
from robosight.pipeline import RunStats


@dataclass(kw_only=True)
class SyntheticRunFigures:
    """Speed and state of one run on a synthetic source. ``pipeline_*``: stage time only (what a robot
    pays per frame); ``render_ms_per_frame``: the renderer's time, which a camera would not cost."""

    pipeline_fps: float
    pipeline_ms_per_frame: float
    render_ms_per_frame: float
    wall_time_s: float
    frames_skipped: int
    interrupted: bool
    signal: int | None = None  # SIGINT or SIGTERM when interrupted
    environment: dict[str, str] = field(default_factory=dict)


def run_figures(stats: RunStats, render_time_s: float) -> dict[str, Any]:
    """The fields of :class:`SyntheticRunFigures` for a run (keyword arguments of a summary)."""
    return {
        "pipeline_fps": stats.pipeline_fps,
        "pipeline_ms_per_frame": 1000.0 * stats.processing_time_s / max(stats.frames_processed, 1),
        "render_ms_per_frame": 1000.0 * render_time_s / max(stats.frames_read, 1),
        "wall_time_s": stats.wall_time_s,
        "frames_skipped": stats.frames_skipped,
        "interrupted": stats.interrupted,
        "signal": stats.signal,
        "environment": environment(),
    }


def speed_lines(figures: SyntheticRunFigures, what: str) -> list[str]:
    """Two Markdown list items: the speed of ``what`` (the stages timed) and rendering, and the machine."""
    return [
        f"- {what}: {figures.pipeline_ms_per_frame:.1f} ms/frame = {figures.pipeline_fps:.0f} frames/s; "
        f"rendering {figures.render_ms_per_frame:.1f} ms/frame; wall {figures.wall_time_s:.1f} s",
        environment_line(figures.environment),
    ]
