"""Native noise kept off the terminal around calls whose failure robosight reports itself, so that the
command line keeps its one error line.

* :func:`opencv_quiet`: OpenCV's own log lines (``[ WARN:0@0.6] global cap.cpp:212 ...``, ``[ERROR:0@0.6]
  ... Not enough informative motions``), which go through OpenCV's logger and its level.
* :func:`imdecode_quiet`: ``cv2.imdecode`` with libjpeg's warnings (``Corrupt JPEG data: bad Huffman
  code``, ``Premature end of JPEG file``) captured instead of printed. libjpeg writes them itself, with
  ``fprintf(stderr, ...)`` on file descriptor 2 (OpenCV replaces only libjpeg's fatal-error handler), so
  neither OpenCV's log level nor Python's ``sys.stderr`` reaches them: fd 2 is pointed at a private file
  for the decode (:func:`native_stderr_captured`). The warnings that mean made-up pixels become the
  caller's reason to refuse the image (:func:`libjpeg_damage`); the others are dropped.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import re
import tempfile
import threading
from collections.abc import Iterator
from typing import IO, Any

import cv2
import numpy as np
from numpy.typing import NDArray

__all__ = ["imdecode_quiet", "libjpeg_damage", "native_stderr_captured", "opencv_quiet"]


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


# Every warning libjpeg(-turbo) emits while decoding (jerror.h, JWRN_*), as its output_message prints it.
_LIBJPEG_LINE = re.compile(
    r"(Corrupt JPEG data: .*|Premature end of JPEG file|Warning: unknown JFIF revision number .*"
    r"|Invalid SOS parameters for sequential JPEG|Unknown Adobe color transform code .*"
    r"|Inconsistent progression sequence for component .*|Application transferred too many scanlines)"
)
_EXTRANEOUS = re.compile(r"Corrupt JPEG data: (\d+) extraneous bytes before marker 0x[0-9a-fA-F]{2}")
#: Unused bytes before a marker up to this share of the JPEG are an encoder's or camera's slack (stray
#: bytes between segments, a few bytes of padding after the scan: webcams' well-known "1 extraneous
#: bytes before marker 0xd9"); more means the scan did not describe the image it decoded to.
EXTRANEOUS_SHARE = 1 / 8

class _Capture:
    """One process's capture state: its lock, its capture file (made on first use) and, while a capture
    is open, the descriptor that fd 2 was before."""

    def __init__(self) -> None:
        self.pid = os.getpid()
        self.lock = threading.Lock()
        self.sink: IO[bytes] | None = None
        self.saved: int | None = None

    def sink_file(self) -> IO[bytes]:
        if self.sink is None:
            self.sink = tempfile.TemporaryFile()
            _register_hooks()
        return self.sink


_capture = _Capture()
_hooks: list[bool] = []  # registered once per process tree (a fork inherits them)


def _register_hooks() -> None:
    """On first use, not at import: the exit hook, and a fork hook (a child forked while another thread
    captures gets its fd 2 back at once, instead of writing into the parent's capture file)."""
    if not _hooks:
        atexit.register(_restore_at_exit)
        if hasattr(os, "register_at_fork"):
            os.register_at_fork(after_in_child=_restore_in_child)
        _hooks.append(True)


def _restore_in_child() -> None:
    saved = _capture.saved
    if saved is not None:
        try:
            os.dup2(saved, 2)
        except OSError:
            pass


def _restore_at_exit() -> None:
    """A capture still open at interpreter exit (a daemon thread decoding while the main thread printed
    its last line and returned) gives fd 2 back and passes on what others wrote, so that line is not lost."""
    state = _capture
    saved = state.saved
    if saved is None or state.pid != os.getpid():
        return
    try:
        os.dup2(saved, 2)
        if state.sink is not None:
            _split_libjpeg(_drain(state.sink), saved)
    except OSError:  # the capturing thread closed it meanwhile: fd 2 is back already
        pass


def _process_capture() -> _Capture:
    """This process's state; a forked child gets fresh ones (the parent's lock may have been held at the
    fork, and the file would be shared with the parent)."""
    global _capture
    if _capture.pid != os.getpid():
        _capture = _Capture()
    return _capture


def _drain(sink: IO[bytes]) -> bytes:
    """What was written to ``sink`` since the last drain; the file is emptied."""
    fd = sink.fileno()
    size = os.fstat(fd).st_size
    if size == 0:
        return b""
    os.lseek(fd, 0, os.SEEK_SET)
    data = os.read(fd, size)
    os.ftruncate(fd, 0)
    os.lseek(fd, 0, os.SEEK_SET)
    return data


def _split_libjpeg(data: bytes, saved_fd: int) -> list[str]:
    """libjpeg's lines in ``data``; every other byte (another thread's output) is written to ``saved_fd``."""
    ours, others = [], []
    for line in data.splitlines(keepends=True):
        text = line.decode("utf-8", "replace").rstrip("\r\n")
        if _LIBJPEG_LINE.fullmatch(text):
            ours.append(text)
        else:
            others.append(line)
    rest = memoryview(b"".join(others))
    while rest:  # a pipe may take part of a large write
        rest = rest[os.write(saved_fd, rest):]
    return ours


@contextlib.contextmanager
def native_stderr_captured() -> Iterator[list[str]]:
    """File descriptor 2 (where C libraries print) pointed at a private file for the ``with`` block and
    then put back; the yielded list holds, after the block, the lines libjpeg wrote meanwhile. Anything
    else written to fd 2 meanwhile (another thread's output) is written to the real fd 2 after the block,
    so it is delayed, never lost. One capture at a time per process (a lock: blocks that decode in
    several threads take turns); not reentrant.

    >>> import os
    >>> with native_stderr_captured() as lines:
    ...     _ = os.write(2, b"Corrupt JPEG data: bad Huffman code\\n")
    >>> lines
    ['Corrupt JPEG data: bad Huffman code']
    """
    captured: list[str] = []
    state = _process_capture()
    with state.lock:
        sink = state.sink_file()
        saved = state.saved = os.dup(2)
        try:
            os.dup2(sink.fileno(), 2)
            try:
                yield captured
            finally:
                os.dup2(saved, 2)
                captured.extend(_split_libjpeg(_drain(sink), saved))
        finally:
            state.saved = None
            os.close(saved)


def libjpeg_damage(lines: list[str], size: int) -> str:
    """Why libjpeg's warning ``lines`` (from decoding a JPEG of ``size`` bytes) mean made-up pixels, as
    ``"corrupt JPEG data (...)"`` (its first such line, without libjpeg's prefix), or "" when none does.

    Damage: a bad Huffman or arithmetic code, data that end early (libjpeg fills the rest), a missing
    restart marker, an inconsistent progression, and more extraneous bytes than
    :data:`EXTRANEOUS_SHARE` of the file. Harmless: a few extraneous bytes, an unknown JFIF revision, an
    Adobe transform code, a bad ICC marker (the pixels are decoded as stored).

    >>> libjpeg_damage(["Corrupt JPEG data: 2 extraneous bytes before marker 0xd9"], 40_000)
    ''
    >>> libjpeg_damage(["Corrupt JPEG data: premature end of data segment"], 40_000)
    'corrupt JPEG data (premature end of data segment)'
    """
    for line in lines:
        extraneous = _EXTRANEOUS.fullmatch(line)
        if extraneous is not None and int(extraneous.group(1)) <= EXTRANEOUS_SHARE * size:
            continue
        if line.startswith("Corrupt JPEG data: ") and "bad ICC marker" not in line:
            return f"corrupt JPEG data ({line.removeprefix('Corrupt JPEG data: ')})"
        if line.startswith(("Premature end of JPEG file", "Inconsistent progression sequence")):
            return f"corrupt JPEG data ({line[0].lower()}{line[1:]})"
    return ""


def imdecode_quiet(data: bytes | memoryview | NDArray[np.uint8], flags: int) -> tuple[NDArray[Any] | None, str]:
    """``cv2.imdecode(data, flags)`` with nothing printed by libjpeg: ``(image, "")``; ``(None, "")`` where
    imdecode returns nothing; ``(None, "corrupt JPEG data (...)")`` for a JPEG whose decode libjpeg
    warned made up pixels (see :func:`libjpeg_damage`). Data that do not start with a JPEG's SOI marker
    are decoded directly (no capture). ``cv2.error`` (e.g. too many pixels) propagates.

    >>> import cv2, numpy as np
    >>> jpeg = cv2.imencode(".jpg", np.full((8, 8, 3), 200, np.uint8))[1].tobytes()
    >>> image, problem = imdecode_quiet(jpeg, cv2.IMREAD_COLOR)
    >>> image.shape, problem
    ((8, 8, 3), '')
    """
    buf = np.frombuffer(data, np.uint8) if not isinstance(data, np.ndarray) else data.reshape(-1)
    if buf.size < 2 or buf[0] != 0xFF or buf[1] != 0xD8:
        return cv2.imdecode(buf, flags), ""
    with native_stderr_captured() as lines:
        image = cv2.imdecode(buf, flags)
    damage = libjpeg_damage(lines, int(buf.size))
    return (None, damage) if damage else (image, "")
