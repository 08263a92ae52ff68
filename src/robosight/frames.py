"""The data that flows through a pipeline: :class:`Frame` in, :class:`Result` filled by stages, and the
:class:`Source` / :class:`Stage` / :class:`Sink` protocols. The runner lives in :mod:`robosight.pipeline`.

These types sit low in the import graph (beside :mod:`robosight.errors`) so that sources in ``io`` and
stages in ``markers``/``detect``/``track`` can use them without importing the runner.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from robosight.camera import CameraModel
    from robosight.markers.body_pose import BodyPose
    from robosight.markers.detect import MarkerDetections
    from robosight.markers.pose import MarkerPose


@dataclass
class Frame:
    """One image from a source.

    ``image``: (H, W, 3) ``uint8`` BGR, or ``None`` when the source could not decode it (the runner skips
    and counts such frames). ``t``: seconds on the source's clock. ``index``: 0-based position in the
    source. ``camera``: the source's camera model if known. ``truth``: ground truth for synthetic sources.
    ``source``: the file, video or stream it came from. ``error``: why ``image`` is ``None`` (counted by
    the runner as the skip reason).
    """

    image: NDArray[np.uint8] | None
    t: float
    index: int
    camera: CameraModel | None = None
    truth: Any = None
    source: str = ""
    error: str = ""


@dataclass
class Result:
    """What the stages found in one frame. Each stage fills the fields it owns."""

    markers: MarkerDetections | None = None
    marker_poses: list[MarkerPose] = field(default_factory=list)
    body_poses: list[BodyPose] = field(default_factory=list)
    extras: dict[str, Any] = field(default_factory=dict)


@runtime_checkable
class Source(Protocol):
    """An iterable of frames that must be closed. ``camera`` may be ``None``; ``fps`` may be 0 if unknown."""

    camera: CameraModel | None
    fps: float

    def __iter__(self) -> Iterator[Frame]: ...

    def close(self) -> None: ...


@runtime_checkable
class Stage(Protocol):
    """A processing step. ``__call__`` reads the frame and fills ``result`` in place.

    Raise :class:`robosight.errors.FrameError` to have this frame skipped and counted.
    """

    name: str

    def __call__(self, frame: Frame, result: Result) -> None: ...


@runtime_checkable
class Sink(Protocol):
    """Receives every processed frame with its result; ``close`` flushes and releases files."""

    def write(self, frame: Frame, result: Result) -> None: ...

    def close(self) -> None: ...
