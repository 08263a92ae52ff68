"""OpenCV's own log lines (``[ WARN:0@0.6] global cap.cpp:212 ...``, ``[ERROR:0@0.6] ... Not enough
informative motions``) silenced around a call whose failure robosight reports itself, so that the
command line keeps its one error line: :func:`opencv_quiet`."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import cv2

__all__ = ["opencv_quiet"]


@contextlib.contextmanager
def opencv_quiet() -> Iterator[None]:
    """OpenCV's log level set to silent for the ``with`` block, then put back (it is process-wide: other
    threads' OpenCV messages are silenced meanwhile too, which costs nothing but those lines).

    >>> with opencv_quiet():
    ...     cv2.utils.logging.getLogLevel() == cv2.utils.logging.LOG_LEVEL_SILENT
    True
    """
    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
    try:
        yield
    finally:
        cv2.utils.logging.setLogLevel(level)
