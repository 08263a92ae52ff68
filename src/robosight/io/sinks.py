"""Sinks: JSONL records, video files and image folders.

Every sink follows the project's file rules (:mod:`robosight.files`): its outputs are checked when it is
made (folder writable; an existing file is refused unless ``overwrite``), before any frame is processed;
it writes into a hidden temporary file beside the target and moves it into place on ``close()``, which
the runner calls on every exit path (Ctrl-C and SIGTERM included). A sink that received no frame leaves
no file, so a run that processed nothing never replaces a previous result. After SIGKILL only the
hidden ``.NAME.*`` temporary file is left; the target is untouched. :attr:`written` lists what exists.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight import jsontext
from robosight.errors import InputError
from robosight.files import (
    AtomicFile,
    atomic_write,
    check_writable,
    publish,
    temp_sibling,
)
from robosight.frames import Frame, Result
from robosight.io.records import FORMATS, POSES
from robosight.io.video_writer import (
    VideoWriter,
    fps_fraction,
    open_video_writer,
    resolve_codec,
)
from robosight.markers.stage import poses_by_row

if TYPE_CHECKING:
    from robosight.markers.pose import MarkerPose

#: The codec each ``fourcc`` of :class:`VideoSink` stands for.
_FOURCC_CODECS = {"mp4v": "mp4v", "avc1": "h264", "h264": "h264"}

#: The version of ``robosight.poses`` files this code writes (see :mod:`robosight.io.records`).
JSONL_FORMAT_VERSION = POSES.version


def _pose_fields(p: MarkerPose) -> dict[str, Any]:
    T = p.T_cam_marker
    return {
        "T_cam_marker": np.round(T.matrix, 9).tolist(),
        "xyz_m": np.round(T.translation, 9).tolist(),
        "quat_xyzw": np.round(T.as_quaternion(), 9).tolist(),
        "rpy_deg": np.round(np.degrees(T.as_rpy()), 6).tolist(),
        "distance_m": round(p.distance_m, 9),
        "reprojection_error_px": round(p.reprojection_error_px, 6),
        "side_px": round(p.side_px, 3) if np.isfinite(p.side_px) else None,
        "view_angle_deg": round(float(np.degrees(p.view_angle_rad)), 3),
        "ambiguous": p.ambiguous,
    }


def pose_record(frame: Frame, result: Result) -> dict[str, Any]:
    """The ``robosight.poses`` record (version 2, :data:`robosight.io.records.POSES`) of one frame.

    ``t`` (s), ``index``, ``source`` (the image file, video or stream the frame came from; ``None`` if
    unknown) and ``markers``: a list with one entry per row of ``result.markers`` (so two printed copies
    of one id are two entries), in detection order, each with ``id``, ``corners_px`` (TL, TR, BR, BL,
    distorted pixels), ``track_id`` in video mode, and, when a pose was solved from that row, its
    ``T_cam_marker`` as a 4x4 and as ``xyz_m`` + ``quat_xyzw``, ``rpy_deg`` (intrinsic Z-Y-X),
    ``distance_m``, ``reprojection_error_px``, ``side_px``, ``view_angle_deg``, ``ambiguous``. When
    bodies were solved, ``bodies``: per body name ``T_cam_body`` the same way plus its 1-sigma
    ``sigma_xyz_mm`` and ``sigma_rot_deg``, ``inlier_ids`` and ``outlier_ids``."""
    markers: list[dict[str, Any]] = []
    rows = result.markers
    by_row = poses_by_row(rows, result.marker_poses)
    if rows is not None:
        for k in range(len(rows)):
            entry: dict[str, Any] = {"id": int(rows.ids[k])}
            if rows.track_ids is not None:
                entry["track_id"] = int(rows.track_ids[k])
            entry["corners_px"] = np.round(rows.corners[k], 4).tolist()
            if k in by_row:
                entry.update(_pose_fields(by_row[k]))
            markers.append(entry)
    placed = {id(p) for p in by_row.values()}
    for p in result.marker_poses:
        if id(p) not in placed:  # a pose with no detection row: still reported, without corners
            markers.append({"id": int(p.marker_id), **_pose_fields(p)})
    record: dict[str, Any] = {"t": round(float(frame.t), 6), "index": int(frame.index),
                              "source": frame.source or None, "markers": markers}
    if result.body_poses:
        bodies = {}
        for b in result.body_poses:
            T = b.T_cam_body
            bodies[b.body_name] = {
                "T_cam_body": np.round(T.matrix, 9).tolist(),
                "xyz_m": np.round(T.translation, 9).tolist(),
                "quat_xyzw": np.round(T.as_quaternion(), 9).tolist(),
                "rpy_deg": np.round(np.degrees(T.as_rpy()), 6).tolist(),
                "reprojection_error_px": round(b.reprojection_error_px, 6),
                "sigma_xyz_mm": np.round(1000 * b.translation_sigma_m, 4).tolist(),
                "sigma_rot_deg": np.round(np.degrees(b.rotation_sigma_rad), 4).tolist(),
                "inlier_ids": list(b.inlier_ids),
                "outlier_ids": list(b.outlier_ids),
                "ambiguous": b.ambiguous,
            }
        record["bodies"] = bodies
    return record


class JsonlSink:
    """One JSON object per line per frame (default :func:`pose_record`); flushed line by line into a
    temporary file that becomes ``path`` on :meth:`close` (see the module docstring).

    ``header`` (when given) is written first as ``{"header": {...}}``: ``format`` (default
    ``robosight.poses``), and, for a format declared in :mod:`robosight.io.records`, its
    ``format_version`` and ``units``; the given fields are added (and win). ``overwrite``: replace an
    existing ``path`` (else :class:`~robosight.files.OutputExistsError` here, before the run).

    >>> import json, tempfile, pathlib
    >>> from robosight.markers import MarkerDetections
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "poses.jsonl"
    >>> sink = JsonlSink(path)
    >>> found = MarkerDetections([7], [[0, 0], [10, 0], [10, 10], [0, 10]])
    >>> sink.write(Frame(None, t=0.5, index=0), Result(markers=found))
    >>> path.exists()  # nothing in place before close()
    False
    >>> sink.close()
    >>> json.loads(path.read_text())
    {'t': 0.5, 'index': 0, 'source': None,
     'markers': [{'id': 7, 'corners_px': [[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]]}]}
    """

    def __init__(
        self,
        path: str | Path,
        record: Callable[[Frame, Result], dict[str, Any]] = pose_record,
        header: dict[str, Any] | None = None,
        overwrite: bool = False,
    ) -> None:
        self.path = check_writable(path, overwrite, make_parents=True)
        self.overwrite = overwrite
        self._record = record
        self._header = header
        self._file: AtomicFile | None = None
        self.count = 0
        self.written: list[Path] = []

    def _open(self) -> AtomicFile:
        f = AtomicFile(self.path, "w", self.overwrite)
        if self._header is not None:
            # A declared format (io/records.py) gets its version and units; the default is poses.
            name = self._header.get("format", POSES.name)
            fmt = FORMATS.get(name)
            meta = {"format": name, "format_version": fmt.version if fmt else 1,
                    "units": dict(fmt.units) if fmt else {}}
            meta.update(self._header)
            f.write(jsontext.dumps({"header": meta}) + "\n")
        return f

    def write(self, frame: Frame, result: Result) -> None:
        line = jsontext.dumps(self._record(frame, result)) + "\n"
        if self._file is None:
            self._file = self._open()
        self._file.write(line)
        self._file.flush()
        self.count += 1

    def close(self) -> None:
        """Move the records into place (nothing is written if no frame came)."""
        f, self._file = self._file, None
        if f is not None:
            f.commit()
            self.written.append(self.path)

    def discard(self) -> None:
        """Drop what was written; ``path`` is left as it was."""
        f, self._file = self._file, None
        if f is not None:
            f.discard()


class _ImageSink:
    """What the video and image-folder sinks share: the optional ``annotate`` drawing, the overwrite
    convention, the count of frames written and the list of files in place."""

    def __init__(self, annotate: Callable[[Frame, Result], NDArray[np.uint8]] | None, overwrite: bool) -> None:
        self._annotate = annotate
        self.overwrite = overwrite
        self.count = 0
        self.written: list[Path] = []

    def _image(self, frame: Frame, result: Result) -> NDArray[np.uint8] | None:
        """The image to write for this frame (``annotate``'s drawing when given); None when it has none."""
        if frame.image is None:
            return None
        return self._annotate(frame, result) if self._annotate else frame.image


class VideoSink(_ImageSink):
    """Writes frames (optionally annotated by ``annotate(frame, result) -> image``) to a video file.

    ``codec`` (:mod:`robosight.io.video_writer`): ``"auto"`` (default) writes H.264 that browsers play
    when PyAV is installed (``robosight[video]``) and ``path`` ends in ``.mp4``/``.m4v``/``.mov``/``.mkv``,
    else OpenCV's ``mp4v``; ``"h264"`` (:class:`~robosight.errors.MissingDependencyError` here, before
    the run, without PyAV) or ``"mp4v"``. :attr:`codec` says which one is used (``"h264"`` or
    ``"mp4v"``). ``fourcc`` is the older way to choose: ``"mp4v"``, or ``"avc1"``/``"h264"`` for H.264.

    The writer opens at the first frame, with that frame's size (later frames of another size are
    resized to it; odd sizes get one black row/column), on a hidden temporary file with ``path``'s
    suffix that becomes ``path`` on :meth:`close` (after the container is finalised, so the file is
    playable also after Ctrl-C or SIGTERM). ``overwrite`` as for :class:`JsonlSink`.
    """

    def __init__(
        self,
        path: str | Path,
        fps: float,
        annotate: Callable[[Frame, Result], NDArray[np.uint8]] | None = None,
        fourcc: str | None = None,
        overwrite: bool = False,
        codec: str = "auto",
    ) -> None:
        self.fps = float(fps_fraction(fps))
        if fourcc is not None and codec == "auto":
            codec = _FOURCC_CODECS.get(fourcc.lower(), "")
            if not codec:
                raise InputError(f"unsupported video fourcc {fourcc!r}: use codec 'h264' or 'mp4v'")
        self.path = check_writable(path, overwrite, make_parents=True)
        #: The codec this sink writes: ``"h264"`` or ``"mp4v"``.
        self.codec = resolve_codec(self.path, codec)
        super().__init__(annotate, overwrite)
        self._writer: VideoWriter | None = None
        self._tmp: Path | None = None

    def write(self, frame: Frame, result: Result) -> None:
        image = self._image(frame, result)
        if image is None:
            return
        if self._writer is None:
            self._tmp = temp_sibling(self.path, self.overwrite)  # keeps the suffix: the writers go by it
            h, w = image.shape[:2]
            try:
                self._writer = open_video_writer(self._tmp, self.fps, (w, h), self.codec)
            except BaseException:
                self.discard()
                raise
        self._writer.write(image)
        self.count += 1

    def _finish(self) -> Path | None:
        """Finalise the container (when one is open) and let go of it; return its temporary file, which is
        removed if finalising fails."""
        writer, tmp = self._writer, self._tmp
        self._writer = self._tmp = None
        try:
            if writer is not None:
                writer.close()
        except BaseException:
            if tmp is not None:
                tmp.unlink(missing_ok=True)
            raise
        return tmp

    def close(self) -> None:
        """Finalise the container and move it into place (nothing is written if no frame came)."""
        tmp = self._finish()
        if tmp is not None:
            if self.count:
                publish(tmp, self.path, self.overwrite)
                self.written.append(self.path)
            else:
                tmp.unlink(missing_ok=True)

    def discard(self) -> None:
        tmp = self._finish()
        if tmp is not None:
            tmp.unlink(missing_ok=True)


def output_names(inputs: list[Path], suffix: str) -> dict[str, str]:
    """Output file names, one per input path (keyed by ``str(path)``), unique: ``STEM{suffix}``, or
    ``STEM_EXT{suffix}`` for inputs whose stems collide (``shot.jpg`` and ``shot.png``)."""
    stems: dict[str, int] = {}
    for p in inputs:
        stems[p.stem] = stems.get(p.stem, 0) + 1
    names: dict[str, str] = {}
    taken: set[str] = set()
    for p in inputs:
        base = p.stem if stems[p.stem] == 1 else f"{p.stem}_{p.suffix.lstrip('.').lower()}"
        name, k = f"{base}{suffix}", 2
        while name in taken:  # same stem and suffix in different folders
            name, k = f"{base}_{k}{suffix}", k + 1
        taken.add(name)
        names[str(p)] = name
    return names


class ImageFolderSink(_ImageSink):
    """Writes each frame (optionally annotated) as an image named after its source file (or index),
    each atomically. ``inputs``: the source's files, so that names are unique per input
    (:func:`output_names`) and every target is checked before the run; ``overwrite`` as for
    :class:`JsonlSink`."""

    def __init__(
        self,
        folder: str | Path,
        annotate: Callable[[Frame, Result], NDArray[np.uint8]] | None = None,
        suffix: str = ".png",
        inputs: list[Path] | None = None,
        overwrite: bool = False,
    ) -> None:
        self.folder = Path(folder)
        if self.folder.exists() and not self.folder.is_dir():
            raise InputError(f"{self.folder} exists and is not a folder")
        self._suffix = suffix
        self._names = output_names(list(inputs), suffix) if inputs else {}
        for name in self._names.values():
            check_writable(self.folder / name, overwrite, make_parents=True)
        super().__init__(annotate, overwrite)

    def write(self, frame: Frame, result: Result) -> None:
        image = self._image(frame, result)
        if image is None:
            return
        name = self._names.get(frame.source or "")
        if name is None:
            stem = Path(frame.source).stem if frame.source else f"frame_{frame.index:06d}"
            name = f"{stem}{self._suffix}"
        path = self.folder / name
        ok, data = cv2.imencode(Path(self._suffix).suffix or ".png", image)
        if not ok:
            raise InputError(f"cannot encode image {path}")
        self.folder.mkdir(parents=True, exist_ok=True)
        atomic_write(path, data.tobytes(), overwrite=self.overwrite or path in self.written)
        self.written.append(path)
        self.count += 1

    def close(self) -> None:
        pass

    def discard(self) -> None:
        pass


def detection_record(frame: Frame, result: Result) -> dict[str, Any]:
    """The JSONL record of one frame's detections (``result.detections``): ``t`` (s),
    ``index``, and a list of objects with ``class_id``, ``class_name``, ``confidence``, ``xyxy_px``
    (box edges, image pixels), ``tracker_id`` when tracked, and ``position_cam_m`` / ``position_base_m``
    (metres, ``null`` where depth had no valid reading) when 3-D positions were computed, and
    ``grasp_axis_cam`` (unit vector, camera frame) for masked objects with depth; ``interpolated``
    (offline tracking: true for a box filled into a track's gap, false for a tracked detection)."""
    det = result.detections
    objects: list[dict[str, Any]] = []
    if det is not None:
        names = det.names
        pos_cam = det.data.get("position_cam")
        pos_base = det.data.get("position_base")
        axis = det.data.get("grasp_axis_cam")
        filled = det.data.get("interpolated")
        for i in range(len(det)):
            obj: dict[str, Any] = {
                "class_id": int(det.class_id[i]),
                "class_name": names[i],
                "confidence": round(float(det.confidence[i]), 5),
                "xyxy_px": np.round(det.xyxy[i].astype(np.float64), 2).tolist(),
            }
            if det.tracker_id is not None:
                obj["tracker_id"] = int(det.tracker_id[i])
            if filled is not None:
                obj["interpolated"] = bool(filled[i])
            for key, arr in (("position_cam_m", pos_cam), ("position_base_m", pos_base), ("grasp_axis_cam", axis)):
                if arr is not None:
                    p = np.asarray(arr[i], dtype=np.float64)
                    obj[key] = np.round(p, 5).tolist() if np.all(np.isfinite(p)) else None
            objects.append(obj)
    record: dict[str, Any] = {"t": round(float(frame.t), 6), "index": int(frame.index), "objects": objects}
    if frame.source:
        record["source"] = frame.source
    return record
