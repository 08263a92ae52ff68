"""A sink that writes results into a ROS 2 bag (mcap storage, rosbags' ``Writer``, ROS 2 Humble types).

Topics (``prefix`` default ``/robosight``; every stamp, in headers and as the bag's log time, is
``frame.t``):

==============================  ================================  =====================================
topic                           type                              content
==============================  ================================  =====================================
``{prefix}/detections``         vision_msgs/Detection2DArray      ``result.detections`` (boxes, class id,
                                                                  score, tracker id)
``{prefix}/detections_3d``      vision_msgs/Detection3DArray      rows with ``position_cam`` (camera frame)
``{prefix}/markers/marker_<id>/pose``  geometry_msgs/PoseStamped  ``T_cam_marker``, frame_id the camera
``{prefix}/bodies/<name>/pose``  geometry_msgs/PoseStamped        ``T_cam_body``, frame_id the camera
``/tf``                         tf2_msgs/TFMessage                camera -> ``marker_<id>``, bodies, and
                                                                  camera -> arm base -> arm links
``{prefix}/arm/joint_states``   sensor_msgs/JointState            the arm's joint angles (radians)
``{prefix}/image/compressed``   sensor_msgs/CompressedImage       the (annotated) image, JPEG
``{prefix}/camera_info``        sensor_msgs/CameraInfo            ``frame.camera``, with every image
==============================  ================================  =====================================

Poses go on one topic per marker id (and per body) rather than one topic whose ``header.frame_id`` names
the marker: in ROS a pose's ``frame_id`` is the frame the pose is *expressed in* (here the camera), and a
topic per object is what RViz and plotting tools display as one trajectory. A marker id seen twice in one
frame (two printed copies) gives two messages on its topic and one tf (the first).

Files follow :mod:`robosight.files`: the bag is written into a hidden temporary folder beside ``path``
and moved into place on :meth:`RosBagSink.close`; :meth:`RosBagSink.discard` drops it. An existing ``path``
is refused (:class:`~robosight.files.OutputExistsError`, at construction) unless ``overwrite``. A sink that
received no frame leaves nothing.
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from robosight.errors import InputError, MissingDependencyError
from robosight.files import OutputExistsError, check_writable
from robosight.frames import Frame, Result
from robosight.geometry import Transform
from robosight.io.ros.messages import array_to_compressed, model_to_camera_info, ros_typestore, seconds_to_nanoseconds
from robosight.io.ros.result_messages import (
    detection2d_array,
    detection3d_array,
    joint_state,
    pose_stamped,
    tf_message,
    transform_stamped,
)

#: What a :class:`RosBagSink` can record (``record=``); all by default.
RECORD_KINDS = ("detections", "detections_3d", "marker_poses", "body_poses", "tf", "joint_states", "image",
                "camera_info")


def topic_name_part(name: str) -> str:
    """``name`` made a valid ROS topic name token (letters, digits, underscores; not starting with a digit)."""
    token = re.sub(r"[^A-Za-z0-9_]", "_", str(name)) or "_"
    return f"_{token}" if token[0].isdigit() else token


def check_bag_writable(path: str | Path, overwrite: bool = False) -> Path:
    """Check, before any work, that a ROS 2 bag folder can be written at ``path``: its parent is a
    writable folder (made if missing) and ``path`` does not exist, or, with ``overwrite``, is a ROS 2 bag
    folder (has ``metadata.yaml``) or an empty folder, never any other folder or file."""
    p = Path(path)
    if p.is_dir() and not p.is_symlink():
        if not overwrite:
            raise OutputExistsError(p)
        if not ((p / "metadata.yaml").is_file() or not any(p.iterdir())):
            raise InputError(f"{p} is a folder that is not a ROS 2 bag (no metadata.yaml); refusing to replace it")
        check_writable(p.parent / f".{p.name}.probe", overwrite=False)
        return p
    if p.exists() or p.is_symlink():
        raise InputError(f"{p} exists and is not a folder: a ROS 2 bag is a folder") if overwrite else OutputExistsError(p)
    check_writable(p, overwrite=False, make_parents=True)
    return p


class RosBagSink:
    """Writes every frame's results into a ROS 2 bag folder ``path`` (mcap storage); see the module
    docstring for the topics.

    ``record``: a subset of :data:`RECORD_KINDS`. ``frame_id``: the camera's tf frame. ``annotate(frame,
    result) -> BGR image`` draws the image that is recorded (e.g. :func:`robosight.viz.draw.annotate_markers`;
    default: the frame's own image), as JPEG of ``jpeg_quality``. :class:`InputError` on an unknown kind
    and for a ``path`` that cannot be written."""

    def __init__(
        self,
        path: str | Path,
        record: Sequence[str] = RECORD_KINDS,
        *,
        prefix: str = "/robosight",
        frame_id: str = "camera",
        annotate: Callable[[Frame, Result], NDArray[np.uint8]] | None = None,
        jpeg_quality: int = 90,
        overwrite: bool = False,
    ) -> None:
        unknown = sorted(set(record) - set(RECORD_KINDS))
        if unknown:
            raise InputError(f"unknown record kind(s) {', '.join(unknown)} (known: {', '.join(RECORD_KINDS)})")
        try:
            from rosbags.rosbag2 import StoragePlugin, Writer
        except ImportError:
            raise MissingDependencyError("rosbags", "ros", "writing ROS bags") from None
        self._writer_cls, self._plugin = Writer, StoragePlugin.MCAP
        self.path = check_bag_writable(path, overwrite)
        self.overwrite = overwrite
        self.record = frozenset(record)
        self.prefix = "/" + prefix.strip("/") if prefix.strip("/") else ""
        self.frame_id = frame_id
        self._annotate = annotate
        self.jpeg_quality = int(jpeg_quality)
        self._store = ros_typestore()
        self._writer: Any = None
        self._tmp_dir: Path | None = None
        self._connections: dict[str, Any] = {}
        self.count = 0
        self.written: list[Path] = []

    # ----- writing -----------------------------------------------------------------------------------
    def _open(self) -> None:
        self._tmp_dir = Path(tempfile.mkdtemp(prefix=f".{self.path.name}.", dir=self.path.parent))
        self._writer = self._writer_cls(self._tmp_dir / self.path.name, version=9, storage_plugin=self._plugin)
        self._writer.open()

    def _put(self, topic: str, msgtype: str, msg: Any, t_ns: int) -> None:
        conn = self._connections.get(topic)
        if conn is None:
            conn = self._connections[topic] = self._writer.add_connection(topic, msgtype, typestore=self._store)
        self._writer.write(conn, t_ns, self._store.serialize_cdr(msg, msgtype))

    def write(self, frame: Frame, result: Result) -> None:
        t_ns = seconds_to_nanoseconds(frame.t)
        messages = self.messages(frame, result)
        if self._writer is None:
            self._open()
        for topic, msgtype, msg in messages:
            self._put(topic, msgtype, msg, t_ns)
        self.count += 1

    def messages(self, frame: Frame, result: Result) -> list[tuple[str, str, Any]]:
        """The ``(topic, type, message)`` triples this sink records for one frame."""
        out: list[tuple[str, str, Any]] = []
        t, cam, kinds = float(frame.t), self.frame_id, self.record
        det = result.detections
        if det is not None and "detections" in kinds:
            out.append((f"{self.prefix}/detections", "vision_msgs/msg/Detection2DArray",
                        detection2d_array(det, t, cam, self._store)))
        if det is not None and "detections_3d" in kinds:
            msg = detection3d_array(det, t, cam, self._store)
            if msg is not None:
                out.append((f"{self.prefix}/detections_3d", "vision_msgs/msg/Detection3DArray", msg))
        if "marker_poses" in kinds:
            for p in result.marker_poses:
                out.append((f"{self.prefix}/markers/marker_{int(p.marker_id)}/pose", "geometry_msgs/msg/PoseStamped",
                            pose_stamped(p.T_cam_marker, t, cam, self._store)))
        if "body_poses" in kinds:
            for b in result.body_poses:
                out.append((f"{self.prefix}/bodies/{topic_name_part(b.body_name)}/pose",
                            "geometry_msgs/msg/PoseStamped", pose_stamped(b.T_cam_body, t, cam, self._store)))
        if "tf" in kinds:
            tfs = self._transforms(t, result)
            if tfs:
                out.append(("/tf", "tf2_msgs/msg/TFMessage", tf_message(tfs, self._store)))
        arm = result.arm
        if arm is not None and "joint_states" in kinds and getattr(arm, "q", None) is not None:
            names = tuple(arm.joint_names) or tuple(f"q{i + 1}" for i in range(len(arm.q)))
            out.append((f"{self.prefix}/arm/joint_states", "sensor_msgs/msg/JointState",
                        joint_state(names, arm.q, t, "", self._store)))
        if frame.image is not None and "image" in kinds:
            image = self._annotate(frame, result) if self._annotate else frame.image
            out.append((f"{self.prefix}/image/compressed", "sensor_msgs/msg/CompressedImage",
                        array_to_compressed(image, t, cam, "jpeg", self.jpeg_quality, self._store)))
        if frame.camera is not None and "camera_info" in kinds:
            out.append((f"{self.prefix}/camera_info", "sensor_msgs/msg/CameraInfo",
                        model_to_camera_info(frame.camera, t, cam, self._store)))
        return out

    def _transforms(self, t: float, result: Result) -> list[Any]:
        """tf of one frame: camera -> each marker id (first copy), camera -> bodies, camera -> arm links."""
        cam, store = self.frame_id, self._store
        out, seen = [], set()
        for p in result.marker_poses:
            if int(p.marker_id) not in seen:
                seen.add(int(p.marker_id))
                out.append(transform_stamped(p.T_cam_marker, t, cam, f"marker_{int(p.marker_id)}", store))
        for b in result.body_poses:
            out.append(transform_stamped(b.T_cam_body, t, cam, topic_name_part(b.body_name), store))
        arm = result.arm
        if arm is not None and getattr(arm, "T_cam_base", None) is not None:
            links = tuple(arm.link_names) or ("base",)
            out.append(transform_stamped(arm.T_cam_base, t, cam, links[0], store))
            T_base_links = getattr(arm, "T_base_links", None)
            if T_base_links is not None:
                for i in range(1, min(len(links), len(T_base_links))):
                    out.append(transform_stamped(Transform.of_rigid(T_base_links[i]), t, links[0], links[i], store))
        return out

    # ----- finishing ---------------------------------------------------------------------------------
    def close(self) -> None:
        """Finish the bag and move it into place (nothing is written if no frame came). Idempotent."""
        writer, self._writer = self._writer, None
        if writer is None:
            return
        try:
            writer.close()
            self._publish()
        finally:
            self._remove_tmp()
        self.written.append(self.path)

    def discard(self) -> None:
        """Drop what was written; ``path`` is left as it was."""
        writer, self._writer = self._writer, None
        if writer is not None:
            try:
                writer.abort()
            finally:
                self._remove_tmp()

    def _publish(self) -> None:
        assert self._tmp_dir is not None
        new = self._tmp_dir / self.path.name
        if self.path.exists() or self.path.is_symlink():
            if not self.overwrite:
                raise OutputExistsError(self.path)
            # Folders cannot be swapped atomically: move the old one aside first, then the new one in.
            aside = self._tmp_dir / ".replaced"
            os.rename(self.path, aside)
        os.rename(new, self.path)

    def _remove_tmp(self) -> None:
        tmp, self._tmp_dir = self._tmp_dir, None
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
