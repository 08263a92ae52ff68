"""Reading views: :func:`load_views` yields ``(name, grey image)`` from image files, folders, videos and
live cameras; :func:`to_gray` turns any supported image into the 8-bit grey image detection needs."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.errors import FrameError, InputError, require_int
from robosight.imagefile import IMAGE_SUFFIXES, VIDEO_SUFFIXES, read_image_gray

IMAGE_EXTENSIONS = IMAGE_SUFFIXES  # one list for the whole project (robosight.imagefile)
VIDEO_EXTENSIONS = VIDEO_SUFFIXES


# ====================================================================================================
# Views
# ====================================================================================================
def to_gray(image: NDArray) -> NDArray[np.uint8]:
    """``image`` (grey, BGR or BGRA; uint8 or uint16) as a contiguous uint8 grey image; :class:`InputError`
    for any other shape or dtype."""
    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[:, :, 0]
    if img.ndim == 3:
        code = cv2.COLOR_BGRA2GRAY if img.shape[2] == 4 else cv2.COLOR_BGR2GRAY
        img = cv2.cvtColor(img, code)
    if img.ndim != 2:
        raise InputError(f"expected a grey or BGR image, got shape {img.shape}")
    if img.dtype != np.uint8:
        if img.dtype == np.uint16:
            img = (img >> 8).astype(np.uint8)
        else:
            raise InputError(f"expected a uint8 image, got {img.dtype}")
    return np.ascontiguousarray(img)


#: How many frames a live camera input ("camera:N") is read for.
LIVE_FRAMES = 600


def load_views(
    inputs: str | Path | Sequence[str | Path],
    every: int = 1,
    skipped: list[tuple[str, str]] | None = None,
) -> Iterator[tuple[str, NDArray[np.uint8]]]:
    """Yield ``(name, grey image)`` from image files, folders of images (sorted by name), video files
    (every ``every``-th frame, named ``video.mp4#frame``) and live cameras given as ``"camera:N"``
    (OpenCV device N; every ``every``-th of the first :data:`LIVE_FRAMES` frames, or until Ctrl-C).

    Unreadable or corrupt images are skipped; when ``skipped`` is a list, ``(name, reason)`` is appended
    to it for each. A path that does not exist, an empty folder or ``every < 1`` raise
    :class:`InputError` before anything is yielded.
    """
    every = require_int("every", every, 1)
    items = [inputs] if isinstance(inputs, (str, Path)) else list(inputs)
    if not items:
        raise InputError("no input images given")
    files: list[Path | int] = []
    for item in items:
        if isinstance(item, str) and item.startswith("camera:"):
            try:
                files.append(int(item.split(":", 1)[1]))
            except ValueError:
                raise InputError(f"live camera inputs look like camera:0, got '{item}'") from None
            continue
        p = Path(item)
        if p.is_dir():
            found = sorted(q for q in p.iterdir()
                           if not q.is_dir() and q.suffix.lower() in IMAGE_EXTENSIONS + VIDEO_EXTENSIONS)
            if not found:
                raise InputError(f"folder {p} holds no images ({', '.join(IMAGE_EXTENSIONS)}) or videos")
            files.extend(found)
        elif p.is_file():
            files.append(p)
        else:
            raise InputError(f"input not found: {p}")
    return _iter_views(files, every, skipped)


def _iter_live(device: int, every: int, skip) -> Iterator[tuple[str, NDArray[np.uint8]]]:
    """Frames of a live camera (not exercised here: this machine has no camera)."""
    cap = cv2.VideoCapture(device)
    if not cap.isOpened():
        raise InputError(f"cannot open camera {device}: is it connected and not in use?")
    try:
        for index in range(LIVE_FRAMES):
            ok, frame = cap.read()
            if not ok or frame is None:
                skip(f"camera{device}#{index:06d}", "camera returned no frame")
                break
            if index % every == 0:
                yield f"camera{device}#{index:06d}", to_gray(frame)
    except KeyboardInterrupt:  # stop collecting views; calibrate with what was seen
        return
    finally:
        cap.release()


def _iter_views(files: list[Path | int], every: int, skipped: list[tuple[str, str]] | None):
    def skip(name: str, reason: str) -> None:
        if skipped is not None:
            skipped.append((name, reason))

    for p in files:
        if isinstance(p, int):
            yield from _iter_live(p, every, skip)
            continue
        if p.suffix.lower() in VIDEO_EXTENSIONS:
            cap = cv2.VideoCapture(str(p))
            if not cap.isOpened():
                skip(p.name, "cannot open video")
                continue
            try:
                index = 0
                while True:
                    ok, frame = cap.read()
                    if not ok or frame is None:
                        break
                    if index % every == 0:
                        yield f"{p.name}#{index:06d}", to_gray(frame)
                    index += 1
                if index == 0:
                    skip(p.name, "video has no readable frames")
            finally:
                cap.release()
            continue
        try:
            gray = read_image_gray(p)  # the project's one reader: truncated, corrupt, 16-bit, FIFO refused
        except (FrameError, InputError) as exc:
            skip(p.name, str(exc).replace(f"{p}: ", ""))
            continue
        yield p.name, gray
