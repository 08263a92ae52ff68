"""Frame sources. Each is an iterable of :class:`~robosight.frames.Frame` with ``close()``.

A frame that cannot be decoded is yielded with ``image=None`` (the runner skips and counts it) rather
than ending the stream, unless the source has clearly ended.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.camera import CameraModel
from robosight.checks import as_bgr
from robosight.cvlog import opencv_quiet
from robosight.errors import FrameError, InputError
from robosight.files import is_regular_file
from robosight.frames import Frame
from robosight.imagefile import IMAGE_SUFFIXES, VIDEO_SUFFIXES, read_image


def _to_bgr(image: Any) -> NDArray[np.uint8] | None:
    """A captured frame as BGR (grey and BGRA converted, :func:`~robosight.checks.as_bgr`); None (a bad
    frame, which the runner skips and counts) for a frame that is not an 8-bit image."""
    if image is None:
        return None
    try:
        return as_bgr(image, "frame")
    except InputError:
        return None


class _CaptureSource:
    """Shared reading loop over a cv2.VideoCapture."""

    max_consecutive_failures = 5

    def __init__(self, capture: cv2.VideoCapture, name: str, camera: CameraModel | None) -> None:
        self._cap = capture
        self.name = name
        self.camera = camera
        fps = float(capture.get(cv2.CAP_PROP_FPS) or 0.0)
        self.fps = fps if fps > 0 else 0.0
        n = int(capture.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
        self.frame_count = n if n > 0 else None

    def _timestamp(self, index: int) -> float:
        return index / self.fps if self.fps else float(index)

    def __iter__(self) -> Iterator[Frame]:
        index = 0
        failures = 0
        while True:
            ok, image = self._cap.read()
            if not ok or image is None:
                # A failed read before the known end is a bad frame; after it (or repeated) the end.
                if self.frame_count is not None and index < self.frame_count and failures < self.max_consecutive_failures:
                    failures += 1
                    yield Frame(None, self._timestamp(index), index, self.camera, source=self.name)
                    index += 1
                    continue
                return
            failures = 0
            yield Frame(_to_bgr(image), self._timestamp(index), index, self.camera, source=self.name)
            index += 1

    def close(self) -> None:
        self._cap.release()

    def __len__(self) -> int:
        return self.frame_count or 0


class VideoSource(_CaptureSource):
    """Frames of a video file; ``t`` = index / the file's frame rate."""

    def __init__(self, path: str | Path, camera: CameraModel | None = None) -> None:
        p = Path(path)
        if not p.is_file():
            raise InputError(f"video file not found: {p}")
        with opencv_quiet():  # FFmpeg's own "[ERROR] cap_ffmpeg_impl" lines: the reason is ours to give
            cap = cv2.VideoCapture(str(p))
        if not cap.isOpened():
            raise InputError(f"cannot open video file {p} (unsupported or corrupt)")
        super().__init__(cap, str(p), camera)


class CameraSource(_CaptureSource):
    """A live camera by index (``0``) or device/URL string, via OpenCV; ``t`` from a monotonic clock.

    Tested here with a video file standing in for the device (no camera on this machine).
    """

    def __init__(
        self,
        device: int | str = 0,
        camera: CameraModel | None = None,
        width: int | None = None,
        height: int | None = None,
        fps: float | None = None,
    ) -> None:
        with opencv_quiet():  # V4L2's and FFmpeg's "can't open camera by index" warnings: ours says why
            cap = cv2.VideoCapture(device)
        if not cap.isOpened():
            raise InputError(f"cannot open camera {device!r}: is it connected and not in use?")
        if width:
            cap.set(cv2.CAP_PROP_FRAME_WIDTH, width)
        if height:
            cap.set(cv2.CAP_PROP_FRAME_HEIGHT, height)
        if fps:
            cap.set(cv2.CAP_PROP_FPS, fps)
        super().__init__(cap, f"camera:{device}", camera)
        self.frame_count = None  # live: no known end
        self._t0: float | None = None

    def _timestamp(self, index: int) -> float:
        now = time.monotonic()
        if self._t0 is None:
            self._t0 = now
        return now - self._t0


class ImageFolderSource:
    """Images of a folder in name order; ``t`` = index / ``fps``. Files are read with
    :func:`robosight.imagefile.read_image`: a truncated, corrupt or 16-bit file, or one that is not a
    regular file (a FIFO named ``b.jpg``), becomes a bad frame whose ``error`` says why (the runner
    skips and counts it)."""

    def __init__(self, folder: str | Path, fps: float = 1.0, camera: CameraModel | None = None) -> None:
        d = Path(folder)
        if not d.is_dir():
            raise InputError(f"image folder not found: {d}")
        # Image suffixes only; anything that is not a regular file still becomes a counted bad frame.
        self._init(sorted(p for p in d.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and not p.is_dir()),
                   fps, camera, str(d))

    def _init(self, paths: list[Path], fps: float, camera: CameraModel | None, name: str) -> None:
        if not paths:
            raise InputError(f"no images ({', '.join(IMAGE_SUFFIXES)}) in {name}")
        if not fps > 0:
            raise InputError("fps must be positive")
        self.paths = paths
        self.fps = float(fps)
        self.camera = camera
        self.name = name

    @classmethod
    def from_files(cls, files: list[str | Path], fps: float = 1.0, camera: CameraModel | None = None) -> ImageFolderSource:
        """A source over the given image files, in the order given."""
        paths = [Path(f) for f in files]
        for p in paths:
            if not is_regular_file(p):
                raise InputError(f"image file not found: {p}" if not p.exists() else f"{p} is not a regular file")
        src = cls.__new__(cls)
        src._init(paths, fps, camera, ", ".join(str(p) for p in paths))
        return src

    def __len__(self) -> int:
        return len(self.paths)

    def __iter__(self) -> Iterator[Frame]:
        for i, p in enumerate(self.paths):
            try:
                image, error = read_image(p), ""
            except (FrameError, InputError) as exc:
                # The reason without the file name, so that the runner counts bad files by kind.
                image, error = None, str(exc).replace(f"{p}: ", "").replace(str(p), "").strip() or "unreadable image"
            yield Frame(image, i / self.fps, i, self.camera, source=str(p), error=error)

    def close(self) -> None:
        pass


class SyntheticSource:
    """Frames rendered from a synthetic scene (see :mod:`robosight.synth`), with ground truth in
    ``Frame.truth`` (a tuple of :class:`~robosight.synth.TargetTruth`)."""

    def __init__(self, scene, n_frames: int | None = None) -> None:
        self.scene = scene
        self.camera = scene.camera
        self.fps = float(scene.fps)
        self.n_frames = scene.n_frames if n_frames is None else int(n_frames)
        self.name = "synthetic"
        self.render_time_s = 0.0

    def __len__(self) -> int:
        return self.n_frames

    def __iter__(self) -> Iterator[Frame]:
        for i in range(self.n_frames):
            t0 = time.perf_counter()
            t, res = self.scene.frame(i)
            self.render_time_s += time.perf_counter() - t0
            yield Frame(res.image, t, i, self.camera, truth=res.truth, source=self.name)

    def close(self) -> None:
        pass




def open_source(path: str | Path, camera: CameraModel | None = None) -> VideoSource | ImageFolderSource:
    """A source for ``path``: a folder of images, a video file (by suffix) or a single image."""
    p = Path(path)
    if not p.exists():
        raise InputError(f"input not found: {p}")
    if p.is_dir():
        return ImageFolderSource(p, camera=camera)
    if p.suffix.lower() in VIDEO_SUFFIXES:
        return VideoSource(p, camera=camera)
    return ImageFolderSource.from_files([p], camera=camera)
