"""Video files from BGR frames: H.264 through PyAV, which browsers play, or OpenCV's ``mp4v``.

One job: open a video file for frames of one size and rate, write BGR ``uint8`` frames, close (which
finalises the container). :func:`open_video_writer` picks the backend:

- ``"h264"`` (:class:`H264Writer`, needs ``av``, ``pip install 'robosight[video]'``): ``libx264``,
  ``yuv420p``, Constrained Baseline profile (codec string ``avc1.42C0xx``, e.g. ``avc1.42C01E`` for
  640x480 at 30 fps, which every browser plays), preset ``veryfast``, CRF 20, colours tagged BT.601
  limited range (the matrix both the encoder and OpenCV's reader use), and for MP4/MOV the ``moov``
  atom at the front (``movflags=+faststart``) so that a browser starts playing before the whole file
  has arrived. Written to ``.mp4``, ``.m4v``, ``.mov`` or ``.mkv`` files.
- ``"mp4v"`` (:class:`Mp4vWriter`): MPEG-4 part 2 through ``cv2.VideoWriter``; any suffix OpenCV
  knows. Plays in OpenCV, VLC and ffmpeg, not in browsers.
- ``"auto"``: ``h264`` when ``av`` imports and the suffix is one of H.264's, else ``mp4v``.

Sizes are ``(width, height)`` in pixels. Both backends need even sizes (4:2:0 chroma): a frame with an
odd width or height gets one black column on the right or one black row at the bottom (so a 101x75
frame is stored as 102x76, with the picture unchanged at the top left), instead of being refused or
cropped. A frame whose size differs from the writer's is resized to it first. Gray (H x W) and BGRA
frames are converted to BGR.

The rate ``fps`` (frames per second) is stored as an exact fraction: the nearest one with a
denominator up to 10000 (:func:`fps_fraction`; 29.97002997 -> 30000/1001), and frame ``k`` gets the
time stamp ``k / fps`` seconds. A writer writes ``path`` itself, not atomically: callers that publish
files (:class:`~robosight.io.sinks.VideoSink`) hand it a temporary sibling (:func:`robosight.files.temp_sibling`
keeps the suffix) and move it into place after :meth:`close`.
"""

from __future__ import annotations

import importlib
import numbers
from fractions import Fraction
from pathlib import Path
from typing import Any, Protocol

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.checks import as_bgr
from robosight.errors import InputError, MissingDependencyError

#: The codec names :func:`open_video_writer` takes.
CODECS = ("auto", "h264", "mp4v")
#: x264's speed/size trade-off: "veryfast" encodes 640x480 several times faster than real time on
#: one core, at files a little larger than "medium".
H264_PRESET = "veryfast"
#: x264's constant quality (0 lossless .. 51; 23 is x264's default): 20 keeps drawn lines and text sharp.
H264_CRF = 20
#: Container format (FFmpeg's name) of each file suffix the H.264 writer writes.
H264_SUFFIXES = {".mp4": "mp4", ".m4v": "mp4", ".mov": "mov", ".mkv": "matroska"}
#: Largest denominator of the frame rate's fraction (30000/1001 fits; MP4 time scales stay 32-bit).
MAX_FPS_DENOMINATOR = 10_000

# FFmpeg's colour tags (AVColorPrimaries / AVColorTransferCharacteristic / AVColorSpace) for BT.601
# 525-line (SMPTE 170M), and limited ("MPEG", 16-235) range: the matrix swscale converts BGR with.
_SMPTE170M = 6
_MPEG_RANGE = 1


class VideoWriter(Protocol):
    """What :func:`open_video_writer` returns."""

    path: Path
    codec: str
    fps: float
    size: tuple[int, int]
    count: int

    def write(self, image: NDArray[np.uint8]) -> None: ...

    def close(self) -> None: ...


def fps_fraction(fps: float) -> Fraction:
    """``fps`` (frames per second, finite and > 0) as the nearest fraction with a denominator up to
    :data:`MAX_FPS_DENOMINATOR`; :class:`InputError` otherwise."""
    if isinstance(fps, bool) or not isinstance(fps, numbers.Real) or not (np.isfinite(float(fps)) and fps > 0):
        raise InputError(f"video fps must be a positive number, got {fps!r}")
    rate = Fraction(float(fps)).limit_denominator(MAX_FPS_DENOMINATOR)
    if rate <= 0:
        raise InputError(f"video fps {fps!r} is too small")
    return rate


def even_size(size: tuple[int, int]) -> tuple[int, int]:
    """The stored size of frames of ``size`` = ``(width, height)``: each rounded up to even."""
    w, h = size
    return w + (w % 2), h + (h % 2)


def check_size(size: tuple[int, int]) -> tuple[int, int]:
    """``size`` as ``(width, height)``, both integers >= 1; :class:`InputError` otherwise."""
    try:
        w, h = (int(v) for v in size)
    except (TypeError, ValueError):
        raise InputError(f"video size must be (width, height), got {size!r}") from None
    if w < 1 or h < 1 or (w, h) != tuple(size):
        raise InputError(f"video size must be two integers >= 1, got {size!r}")
    return w, h


def fit_frame(image: NDArray[Any], size: tuple[int, int]) -> NDArray[np.uint8]:
    """``image`` as a contiguous BGR ``uint8`` frame of :func:`even_size` (``size``): converted from
    gray or BGRA, resized to ``size`` when it differs, then padded with black on the right/bottom."""
    image = as_bgr(image, "a video frame")
    w, h = size
    if image.shape[:2] != (h, w):
        image = cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA)
    ew, eh = even_size(size)
    if (ew, eh) != (w, h):
        image = cv2.copyMakeBorder(image, 0, eh - h, 0, ew - w, cv2.BORDER_CONSTANT, value=(0, 0, 0))
    return np.ascontiguousarray(image)


def import_av() -> Any:
    """The ``av`` module (PyAV); :class:`MissingDependencyError` naming the ``video`` extra when missing."""
    try:
        return importlib.import_module("av")
    except ImportError as exc:
        raise MissingDependencyError("av", "video", "writing H.264 videos that browsers play") from exc


def h264_available() -> bool:
    """True when PyAV imports (so ``codec="auto"`` means H.264)."""
    try:
        import_av()
    except MissingDependencyError:
        return False
    return True


class H264Writer:
    """H.264 (Constrained Baseline, ``yuv420p``) in MP4/MOV/MKV through PyAV; see the module docstring.

    Opens ``path`` at once (:class:`InputError` for a suffix not in :data:`H264_SUFFIXES` or a file
    FFmpeg cannot open); :meth:`close` flushes the encoder and writes the index. The encoder uses
    x264's own threads only (no FFmpeg frame threads), which end when the encoder is freed at close."""

    codec = "h264"

    def __init__(self, path: str | Path, fps: float, size: tuple[int, int]) -> None:
        av = import_av()
        self.path = Path(path)
        self.size = check_size(size)
        rate = fps_fraction(fps)
        self.fps = float(rate)
        fmt = H264_SUFFIXES.get(self.path.suffix.lower())
        if fmt is None:
            raise InputError(f"cannot write H.264 to {self.path}: use one of {', '.join(H264_SUFFIXES)}")
        options = {"movflags": "+faststart"} if fmt in ("mp4", "mov") else {}
        try:
            self._container = av.open(str(self.path), "w", format=fmt, container_options=options)
        except (av.FFmpegError, OSError) as exc:
            raise InputError(f"cannot write video {self.path}: {exc}") from None
        try:
            self._stream = self._add_stream(rate)
        except BaseException:
            self._container.close()
            raise
        self._av = av
        self.count = 0

    def _add_stream(self, rate: Fraction) -> Any:
        stream = self._container.add_stream("libx264", rate=rate)
        stream.width, stream.height = even_size(self.size)
        stream.pix_fmt = "yuv420p"
        stream.options = {"preset": H264_PRESET, "crf": str(H264_CRF), "profile": "baseline"}
        cc = stream.codec_context
        cc.color_primaries = cc.color_trc = cc.colorspace = _SMPTE170M
        cc.color_range = _MPEG_RANGE
        return stream

    def write(self, image: NDArray[np.uint8]) -> None:
        """Encode one BGR frame (see :func:`fit_frame`); its time stamp is ``count / fps``."""
        if self._container is None:
            raise InputError(f"video {self.path} is already closed")
        frame = self._av.VideoFrame.from_ndarray(fit_frame(image, self.size), format="bgr24")
        frame.pts = self.count  # in units of the codec's time base, 1 / fps
        self._mux(self._container, self._stream.encode(frame))
        self.count += 1

    @staticmethod
    def _mux(container: Any, packets: list[Any]) -> None:
        for packet in packets:
            container.mux(packet)

    def close(self) -> None:
        """Flush the encoder and finalise the container (idempotent; the container is closed even when
        flushing fails, so no encoder thread outlives it)."""
        container, self._container = self._container, None
        if container is None:
            return
        try:
            self._mux(container, self._stream.encode(None))
        finally:
            container.close()


class Mp4vWriter:
    """MPEG-4 part 2 (``mp4v``) through ``cv2.VideoWriter``; see the module docstring. Opens ``path``
    at once (:class:`InputError` when OpenCV cannot)."""

    codec = "mp4v"

    def __init__(self, path: str | Path, fps: float, size: tuple[int, int]) -> None:
        self.path = Path(path)
        self.size = check_size(size)
        self.fps = float(fps_fraction(fps))
        self._writer: cv2.VideoWriter | None = cv2.VideoWriter(
            str(self.path), cv2.VideoWriter.fourcc(*"mp4v"), self.fps, even_size(self.size))
        if not self._writer.isOpened():
            self._writer = None
            raise InputError(f"cannot write video {self.path} with codec mp4v")
        self.count = 0

    def write(self, image: NDArray[np.uint8]) -> None:
        """Encode one BGR frame (see :func:`fit_frame`)."""
        if self._writer is None:
            raise InputError(f"video {self.path} is already closed")
        self._writer.write(fit_frame(image, self.size))
        self.count += 1

    def close(self) -> None:
        """Finalise the container (idempotent)."""
        writer, self._writer = self._writer, None
        if writer is not None:
            writer.release()


def resolve_codec(path: str | Path, codec: str = "auto") -> str:
    """The codec (``"h264"`` or ``"mp4v"``) :func:`open_video_writer` would use for ``path``: checks
    ``codec`` and, for ``"h264"``, that PyAV imports (:class:`MissingDependencyError` naming the
    ``video`` extra) and the suffix is one of :data:`H264_SUFFIXES` (:class:`InputError`)."""
    if codec not in CODECS:
        raise InputError(f"video codec must be one of {', '.join(CODECS)}, got {codec!r}")
    h264_suffix = Path(path).suffix.lower() in H264_SUFFIXES
    if codec == "auto":
        return "h264" if h264_suffix and h264_available() else "mp4v"
    if codec == "h264":
        import_av()
        if not h264_suffix:
            raise InputError(f"cannot write H.264 to {path}: use one of {', '.join(H264_SUFFIXES)}")
    return codec


def open_video_writer(path: str | Path, fps: float, size: tuple[int, int], codec: str = "auto") -> VideoWriter:
    """A writer of ``size`` = ``(width, height)`` frames at ``fps`` frames per second into ``path``.

    ``codec``: ``"h264"`` (:class:`H264Writer`; :class:`MissingDependencyError` naming the ``video``
    extra without PyAV), ``"mp4v"`` (:class:`Mp4vWriter`) or ``"auto"`` (H.264 when PyAV imports and
    the suffix is in :data:`H264_SUFFIXES`, else mp4v; :func:`resolve_codec`). The returned writer's
    ``codec`` says which.

    >>> import tempfile, numpy as np
    >>> with tempfile.TemporaryDirectory() as d:
    ...     w = open_video_writer(f"{d}/a.mp4", 30.0, (64, 48), codec="mp4v")
    ...     w.write(np.zeros((48, 64, 3), np.uint8)); w.close()
    ...     (w.codec, w.count)
    ('mp4v', 1)
    """
    if resolve_codec(path, codec) == "h264":
        return H264Writer(path, fps, size)
    return Mp4vWriter(path, fps, size)
