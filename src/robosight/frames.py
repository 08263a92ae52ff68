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

from robosight.errors import RobosightError

if TYPE_CHECKING:
    from robosight.camera import CameraModel
    from robosight.detect.detections import Detections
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


class UndeclaredSlotError(RobosightError, KeyError):
    """A stage or sink read a :class:`Result` slot that no stage of the pipeline declares (a typo, or a
    stage missing from the pipeline)."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class Slots:
    """Named values a stage adds beside the typed fields of :class:`Result` (``detect_times_ms``,
    ``depth_missing``). A stage declares the slots it may write in its ``slots`` attribute; the runner
    declares them all before the first frame. Reading a declared slot that this frame did not fill gives
    None; reading a name nobody declared is an :class:`UndeclaredSlotError` (never a silent None).
    Writing declares the name (so stages also work when called outside a runner)."""

    def __init__(self, declared: Any = ()) -> None:
        self._declared: set[str] = set(declared)
        self._values: dict[str, Any] = {}

    def declare(self, *names: str) -> None:
        self._declared.update(names)

    @property
    def declared(self) -> frozenset[str]:
        return frozenset(self._declared)

    def _check(self, name: str) -> None:
        if name not in self._declared:
            known = ", ".join(sorted(self._declared)) or "none"
            raise UndeclaredSlotError(f"no stage of this pipeline declares the result slot {name!r} (declared: {known})")

    def __setitem__(self, name: str, value: Any) -> None:
        self._declared.add(name)
        self._values[name] = value

    def __getitem__(self, name: str) -> Any:
        self._check(name)
        return self._values.get(name)

    def get(self, name: str, default: Any = None) -> Any:
        self._check(name)
        return self._values.get(name, default)

    def __contains__(self, name: object) -> bool:
        return name in self._values

    def __repr__(self) -> str:
        return f"Slots({self._values!r})"


@dataclass
class Result:
    """What the stages found in one frame, in typed fields; each stage fills the ones it owns.

    ``markers`` (:class:`~robosight.markers.detect.MarkerDetections`), ``marker_poses``, ``body_poses``;
    ``detections`` (:class:`~robosight.detect.Detections`: the detector's boxes, with ``tracker_id``
    after a track stage, with 3-D data columns after a locate stage) and ``detections_raw`` (the
    detections before tracking); ``arm`` (an :class:`robosight.apps.arm.ArmFrameResult`); ``slots`` for
    anything else a stage declares (see :class:`Slots`)."""

    markers: MarkerDetections | None = None
    marker_poses: list[MarkerPose] = field(default_factory=list)
    body_poses: list[BodyPose] = field(default_factory=list)
    detections: Detections | None = None
    detections_raw: Detections | None = None
    arm: Any = None
    slots: Slots = field(default_factory=Slots)


@runtime_checkable
class Source(Protocol):
    """An iterable of frames that must be closed. ``camera`` may be ``None``; ``fps`` may be 0 if unknown.

    A live source whose iteration can wait for a frame that never comes (a silent stream) also has
    ``interrupt()``: end iteration soon. :func:`robosight.pipeline.run_pipeline` calls it from its signal
    handler on the first Ctrl-C / SIGTERM, so it only sets an event."""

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
