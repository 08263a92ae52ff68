"""Sinks: JSONL records and video files. Both write as they go and are complete after ``close()``,
which the runner calls on every exit path, Ctrl-C included."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.errors import InputError
from robosight.frames import Frame, Result
from robosight.io.records import FORMATS, POSES
from robosight.markers.stage import poses_by_row

if TYPE_CHECKING:
    from robosight.markers.pose import MarkerPose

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
    """One JSON object per line per frame (default :func:`pose_record`); flushed line by line.

    ``header`` (when given) is written first as ``{"header": {...}}``: ``format`` (default
    ``robosight.poses``), and, for a format declared in :mod:`robosight.io.records`, its
    ``format_version`` and ``units``; the given fields are added (and win)."""

    def __init__(
        self,
        path: str | Path,
        record: Callable[[Frame, Result], dict[str, Any]] = pose_record,
        header: dict[str, Any] | None = None,
    ) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._record = record
        self._file = self.path.open("w", encoding="utf-8")
        self.count = 0
        if header is not None:
            # A declared format (io/records.py) gets its version and units; the default is poses.
            name = header.get("format", POSES.name)
            fmt = FORMATS.get(name)
            meta = {"format": name, "format_version": fmt.version if fmt else 1,
                    "units": dict(fmt.units) if fmt else {}}
            meta.update(header)
            self._file.write(json.dumps({"header": meta}) + "\n")
            self._file.flush()

    def write(self, frame: Frame, result: Result) -> None:
        self._file.write(json.dumps(self._record(frame, result)) + "\n")
        self._file.flush()
        self.count += 1

    def close(self) -> None:
        if not self._file.closed:
            self._file.close()


class VideoSink:
    """Writes frames (optionally annotated by ``annotate(frame, result) -> image``) to a video file.

    MP4 (``mp4v``) by default; the writer opens at the first frame, with that frame's size.
    """

    def __init__(
        self,
        path: str | Path,
        fps: float,
        annotate: Callable[[Frame, Result], NDArray[np.uint8]] | None = None,
        fourcc: str = "mp4v",
    ) -> None:
        if not fps > 0:
            raise InputError("video fps must be positive")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.fps = float(fps)
        self._annotate = annotate
        self._fourcc = fourcc
        self._writer: cv2.VideoWriter | None = None
        self._size: tuple[int, int] | None = None
        self.count = 0

    def write(self, frame: Frame, result: Result) -> None:
        if frame.image is None:
            return
        image = self._annotate(frame, result) if self._annotate else frame.image
        h, w = image.shape[:2]
        if self._writer is None:
            self._writer = cv2.VideoWriter(str(self.path), cv2.VideoWriter.fourcc(*self._fourcc), self.fps, (w, h))
            if not self._writer.isOpened():
                raise InputError(f"cannot write video {self.path} with codec {self._fourcc}")
            self._size = (w, h)
        self._writer.write(image if (w, h) == self._size else cv2.resize(image, self._size))
        self.count += 1

    def close(self) -> None:
        if self._writer is not None:
            self._writer.release()
            self._writer = None


class ImageFolderSink:
    """Writes each frame (optionally annotated) as an image named after its source file (or index)."""

    def __init__(
        self,
        folder: str | Path,
        annotate: Callable[[Frame, Result], NDArray[np.uint8]] | None = None,
        suffix: str = ".png",
    ) -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self._annotate = annotate
        self._suffix = suffix
        self.count = 0

    def write(self, frame: Frame, result: Result) -> None:
        if frame.image is None:
            return
        image = self._annotate(frame, result) if self._annotate else frame.image
        stem = Path(frame.source).stem if frame.source else f"frame_{frame.index:06d}"
        path = self.folder / f"{stem}{self._suffix}"
        if not cv2.imwrite(str(path), image):
            raise InputError(f"cannot write image {path}")
        self.count += 1

    def close(self) -> None:
        pass


def detection_record(frame: Frame, result: Result) -> dict[str, Any]:
    """The JSONL record of one frame's detections (``result.extras["detections"]``): ``t`` (s),
    ``index``, and a list of objects with ``class_id``, ``class_name``, ``confidence``, ``xyxy_px``
    (box edges, image pixels), ``tracker_id`` when tracked, and ``position_cam_m`` / ``position_base_m``
    (metres, ``null`` where depth had no valid reading) when 3-D positions were computed, and
    ``grasp_axis_cam`` (unit vector, camera frame) for masked objects with depth."""
    det = result.extras.get("detections")
    objects: list[dict[str, Any]] = []
    if det is not None:
        names = det.names
        pos_cam = det.data.get("position_cam")
        pos_base = det.data.get("position_base")
        axis = det.data.get("grasp_axis_cam")
        for i in range(len(det)):
            obj: dict[str, Any] = {
                "class_id": int(det.class_id[i]),
                "class_name": names[i],
                "confidence": round(float(det.confidence[i]), 5),
                "xyxy_px": np.round(det.xyxy[i].astype(np.float64), 2).tolist(),
            }
            if det.tracker_id is not None:
                obj["tracker_id"] = int(det.tracker_id[i])
            for key, arr in (("position_cam_m", pos_cam), ("position_base_m", pos_base), ("grasp_axis_cam", axis)):
                if arr is not None:
                    p = np.asarray(arr[i], dtype=np.float64)
                    obj[key] = np.round(p, 5).tolist() if np.all(np.isfinite(p)) else None
            objects.append(obj)
    record: dict[str, Any] = {"t": round(float(frame.t), 6), "index": int(frame.index), "objects": objects}
    if frame.source:
        record["source"] = frame.source
    return record
