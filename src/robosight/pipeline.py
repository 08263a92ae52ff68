"""Run frames from a :class:`Source` through :class:`Stage` s into :class:`Sink` s.

The runner times every stage, skips and counts bad frames (no image, wrong shape, or a stage raising
:class:`~robosight.errors.FrameError`), shows a progress bar if asked, and shuts down cleanly on Ctrl-C:
the first SIGINT or SIGTERM finishes the current frame and stops; sinks and the source are always
closed, so files are complete. A second signal interrupts immediately (sinks are still closed).
:attr:`RunStats.signal` says which signal stopped the run (the CLI exits 128 + it: 130, 143).
"""

from __future__ import annotations

import signal
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from types import FrameType
from typing import Any

import numpy as np

from robosight.errors import FrameError
from robosight.frames import Frame, Result, Sink, Slots, Source, Stage

__all__ = ["Frame", "Result", "RunStats", "Sink", "Source", "Stage", "Terminated", "run_pipeline"]

#: The signals that stop a run politely (Ctrl-C; kill, timeout, systemd and container stop).
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Terminated(KeyboardInterrupt):
    """SIGTERM outside a run (see :func:`raise_on_sigterm`): unwinds like Ctrl-C, so every ``finally``
    closes its files; ``signum`` is the signal."""

    def __init__(self, signum: int = signal.SIGTERM) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def raise_on_sigterm() -> Any:
    """Make SIGTERM raise :class:`Terminated` in the main thread (as SIGINT raises KeyboardInterrupt);
    returns the previous handler. For programs (the CLI) that want SIGTERM to unwind cleanly."""

    def handler(signum: int, frame: FrameType | None) -> None:
        raise Terminated(signum)

    return signal.signal(signal.SIGTERM, handler)


@dataclass
class RunStats:
    """What a run did. Times in seconds."""

    frames_read: int = 0
    frames_processed: int = 0
    frames_skipped: int = 0
    skip_reasons: Counter = field(default_factory=Counter)
    stage_time_s: dict[str, float] = field(default_factory=dict)
    sink_time_s: float = 0.0
    wall_time_s: float = 0.0
    interrupted: bool = False
    signal: int | None = None  # the signal that interrupted the run (SIGINT or SIGTERM), if any

    @property
    def processing_time_s(self) -> float:
        """Time spent in stages only (what a robot pays per frame)."""
        return float(sum(self.stage_time_s.values()))

    @property
    def pipeline_fps(self) -> float:
        """Processed frames per second of stage time (excludes reading, rendering and sinks)."""
        t = self.processing_time_s
        return self.frames_processed / t if t > 0 else 0.0


def _check_image(frame: Frame) -> str | None:
    img = frame.image
    if img is None:
        return frame.error or "unreadable image"
    if not isinstance(img, np.ndarray) or img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
        return "not an HxWx3 uint8 image"
    if frame.camera is not None and img.shape[:2] != (frame.camera.height, frame.camera.width):
        return "size differs from the camera model"
    return None


class _StopFlag:
    """Turns the first SIGINT or SIGTERM into a polite stop request (main thread only); a second one
    raises (KeyboardInterrupt, or :class:`Terminated` for SIGTERM) to abort at once."""

    def __init__(self, on_stop: Callable[[], None] | None = None) -> None:
        self.requested = False
        self.signum: int | None = None
        self._previous: dict[int, Any] = {}
        self._on_stop = on_stop  # wakes a source waiting for a frame (its interrupt())

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        if self.requested:
            raise Terminated(signum) if signum == signal.SIGTERM else KeyboardInterrupt
        self.requested = True
        self.signum = signum
        if self._on_stop is not None:
            self._on_stop()

    def __enter__(self) -> _StopFlag:
        if threading.current_thread() is threading.main_thread():
            for sig in STOP_SIGNALS:
                self._previous[sig] = signal.signal(sig, self._handler)
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, previous in self._previous.items():
            signal.signal(sig, previous)
        self._previous.clear()


def run_pipeline(  # noqa: C901
    source: Source | Iterable[Frame],
    stages: Sequence[Stage],
    sinks: Sequence[Sink] = (),
    *,
    max_frames: int | None = None,
    progress: bool = False,
    description: str = "frames",
) -> RunStats:
    """Process every frame of ``source`` (at most ``max_frames``) and return :class:`RunStats`.

    Sinks receive processed frames only; skipped frames are counted in ``skip_reasons``. The source and
    all sinks are closed on return, on error and on Ctrl-C.
    """
    stats = RunStats(stage_time_s={s.name: 0.0 for s in stages})
    declared = {name for s in stages for name in getattr(s, "slots", ())}  # what sinks may read
    total = max_frames
    if total is None:
        try:
            total = len(source)  # type: ignore[arg-type]
        except TypeError:
            total = None
    bar = None
    if progress:
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        bar = Progress(
            TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
            transient=False,
        )
    t_start = time.perf_counter()
    try:
        with _StopFlag(getattr(source, "interrupt", None)) as stop:
            if bar is not None:
                bar.start()
                task = bar.add_task(description, total=total)
            for frame in source:
                if max_frames is not None and stats.frames_read >= max_frames:
                    break
                stats.frames_read += 1
                reason = _check_image(frame)
                result = Result(slots=Slots(declared))
                if reason is None:
                    for stage in stages:
                        t0 = time.perf_counter()
                        try:
                            stage(frame, result)
                        except FrameError as exc:
                            reason = f"{stage.name}: {exc}"
                            break
                        finally:
                            stats.stage_time_s[stage.name] += time.perf_counter() - t0
                if reason is not None:
                    stats.frames_skipped += 1
                    stats.skip_reasons[reason] += 1
                else:
                    t0 = time.perf_counter()
                    for sink in sinks:
                        sink.write(frame, result)
                    stats.sink_time_s += time.perf_counter() - t0
                    stats.frames_processed += 1
                if bar is not None:
                    bar.advance(task)
                if stop.requested:
                    break
            if stop.requested:  # after a frame, or a live source the signal woke while it waited for one
                stats.interrupted = True
                stats.signal = stop.signum
    except KeyboardInterrupt as exc:
        stats.interrupted = True
        stats.signal = getattr(exc, "signum", signal.SIGINT)
    finally:
        if bar is not None:
            bar.stop()
        errors = []
        for closable in [*sinks, source]:
            close = getattr(closable, "close", None)
            if close is None:
                continue
            try:
                close()
            except Exception as exc:  # keep closing the others; report after
                errors.append(exc)
        stats.wall_time_s = time.perf_counter() - t_start
        if errors:
            raise errors[0]
    return stats
