"""Calibration views from files and cameras, through the io sources: :func:`read_views` yields
``(name, BGR image)`` pairs, the input :func:`robosight.calib.run_calibration` and
:func:`robosight.calib.detect_views` take (the calib package opens no files itself)."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from robosight.errors import InputError, require_int
from robosight.imagefile import IMAGE_SUFFIXES, VIDEO_SUFFIXES
from robosight.io.sources import CameraSource, open_source

#: How many frames a live camera input ("camera:N") is read for.
LIVE_FRAMES = 600


def is_video_input(item: str | Path) -> bool:
    """True for a path whose suffix is one of :data:`robosight.imagefile.VIDEO_SUFFIXES` (what
    :func:`~robosight.io.open_source` opens as a video)."""
    return Path(item).suffix.lower() in VIDEO_SUFFIXES


def read_views(
    inputs: str | Path | Sequence[str | Path],
    every: int = 1,
    skipped: list[tuple[str, str]] | None = None,
) -> Iterator[tuple[str, NDArray[np.uint8]]]:
    """Yield ``(name, BGR image)`` from image files (named by file name), folders (their images and
    videos, sorted by name), video files (every ``every``-th frame, named ``video.mp4#000010``) and
    live cameras given as ``"camera:N"`` (every ``every``-th of the first :data:`LIVE_FRAMES` frames,
    or until Ctrl-C; named ``cameraN#000010``). Files are opened with :func:`~robosight.io.open_source`
    (so a suffix means the same here as everywhere), cameras with :class:`~robosight.io.CameraSource`.

    Unreadable or corrupt images and videos are skipped; when ``skipped`` is a list, ``(name, reason)``
    is appended to it for each. A path that does not exist, an empty folder, no inputs or ``every < 1``
    raise :class:`InputError` when iteration starts, before anything is yielded (so a consumer such as
    :func:`robosight.calib.run_calibration` checks its own arguments and outputs first).
    """
    every = require_int("every", every, 1)
    items = [inputs] if isinstance(inputs, (str, Path)) else list(inputs)
    if not items:
        raise InputError("no input images given")
    entries: list[Path | int] = []
    for item in items:
        if isinstance(item, str) and item.startswith("camera:"):
            try:
                entries.append(int(item.split(":", 1)[1]))
            except ValueError:
                raise InputError(f"live camera inputs look like camera:0, got '{item}'") from None
            continue
        p = Path(item)
        if p.is_dir():
            found = sorted(q for q in p.iterdir()
                           if not q.is_dir() and q.suffix.lower() in IMAGE_SUFFIXES + VIDEO_SUFFIXES)
            if not found:
                raise InputError(f"folder {p} holds no images ({', '.join(IMAGE_SUFFIXES)}) or videos")
            entries.extend(found)
        elif p.is_file():
            entries.append(p)
        else:
            raise InputError(f"input not found: {p}")
    yield from _iter_views(entries, every, skipped)


def _iter_views(entries: list[Path | int], every: int, skipped: list[tuple[str, str]] | None):
    def skip(name: str, reason: str) -> None:
        if skipped is not None:
            skipped.append((name, reason))

    for entry in entries:
        if isinstance(entry, int):
            yield from _iter_live(entry, every, skip)
            continue
        video = is_video_input(entry)
        try:
            source = open_source(entry)
        except InputError as exc:
            skip(entry.name, "cannot open video" if video else str(exc).replace(f"{entry}: ", ""))
            continue
        try:
            good = 0
            for frame in source:
                if frame.image is None:
                    if video and frame.index % every == 0:
                        skip(f"{entry.name}#{frame.index:06d}", frame.error or "unreadable video frame")
                    elif not video:
                        skip(entry.name, frame.error or "unreadable image")
                    continue
                good += 1
                if not video:
                    yield entry.name, frame.image
                elif frame.index % every == 0:
                    yield f"{entry.name}#{frame.index:06d}", frame.image
            if video and good == 0:
                skip(entry.name, "video has no readable frames")
        finally:
            source.close()


def _iter_live(device: int, every: int, skip) -> Iterator[tuple[str, NDArray[np.uint8]]]:
    """Frames of a live camera (not exercised here: this machine has no camera)."""
    source = CameraSource(device)
    index = 0
    try:
        for frame in source:
            if index >= LIVE_FRAMES:
                return
            if frame.image is not None and index % every == 0:
                yield f"camera{device}#{index:06d}", frame.image
            index += 1
        skip(f"camera{device}#{index:06d}", "camera returned no frame")
    except KeyboardInterrupt:  # stop collecting views; calibrate with what was seen
        return
    finally:
        source.close()
