"""robosight results as ROS 2 messages (objects of :func:`robosight.io.ros.messages.ros_typestore`).

* :class:`~robosight.detect.Detections` -> ``vision_msgs/Detection2DArray``: one ``Detection2D`` per row,
  ``bbox.center`` the box centre and ``size_x``/``size_y`` its width and height in pixels, in the box's own
  convention ((0, 0) the top-left *corner* of the image, as detectors and ``sensor_msgs/Image`` consumers
  draw boxes); ``results[0].hypothesis`` the class id as a decimal string (vision_msgs' convention: a
  numeric id, names from a ``VisionInfo`` database) and the confidence; ``id`` the tracker id (empty when
  untracked).
* Detections with a ``position_cam`` data column (metres, camera frame; from a depth or width locate
  stage) -> ``vision_msgs/Detection3DArray``: rows with a finite position, ``bbox.center`` at it
  (orientation identity), ``bbox.size`` from a ``size_m`` (N, 3) column when present, else 0.
* A :class:`~robosight.geometry.Transform` -> ``geometry_msgs/PoseStamped`` (``header.frame_id`` is the
  frame the pose is expressed in, e.g. the camera) or ``geometry_msgs/TransformStamped`` (parent
  ``header.frame_id``, ``child_frame_id``), grouped into ``tf2_msgs/TFMessage``.
* Joint angles (radians) -> ``sensor_msgs/JointState``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from robosight.detect.detections import Detections
from robosight.errors import InputError
from robosight.geometry import Transform
from robosight.io.ros.messages import header, ros_typestore


def _types(store: Any | None) -> tuple[Any, dict[str, Any]]:
    store = store or ros_typestore()
    return store, store.types


def pose_msg(T: Transform, store: Any | None = None) -> Any:
    """``geometry_msgs/Pose`` of ``T`` (translation metres, quaternion x, y, z, w with w >= 0)."""
    store, ty = _types(store)
    x, y, z = (float(v) for v in T.translation)
    qx, qy, qz, qw = (float(v) for v in T.as_quaternion())
    return ty["geometry_msgs/msg/Pose"](position=ty["geometry_msgs/msg/Point"](x=x, y=y, z=z),
                                        orientation=ty["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw))


def pose_stamped(T: Transform, t: float, frame_id: str, store: Any | None = None) -> Any:
    """``geometry_msgs/PoseStamped``: ``T`` (e.g. ``T_cam_marker``) as a pose in ``frame_id`` at ``t`` s."""
    store, ty = _types(store)
    return ty["geometry_msgs/msg/PoseStamped"](header=header(t, frame_id, store), pose=pose_msg(T, store))


def transform_stamped(T: Transform, t: float, parent: str, child: str, store: Any | None = None) -> Any:
    """``geometry_msgs/TransformStamped`` for ``T_parent_child`` (tf's convention: it maps points of the
    child frame into the parent frame, as robosight's ``T_a_b``)."""
    store, ty = _types(store)
    x, y, z = (float(v) for v in T.translation)
    qx, qy, qz, qw = (float(v) for v in T.as_quaternion())
    tf = ty["geometry_msgs/msg/Transform"](translation=ty["geometry_msgs/msg/Vector3"](x=x, y=y, z=z),
                                           rotation=ty["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw))
    return ty["geometry_msgs/msg/TransformStamped"](header=header(t, parent, store), child_frame_id=child, transform=tf)


def tf_message(transforms: Sequence[Any], store: Any | None = None) -> Any:
    """``tf2_msgs/TFMessage`` of ``TransformStamped`` messages."""
    store, ty = _types(store)
    return ty["tf2_msgs/msg/TFMessage"](transforms=list(transforms))


def joint_state(names: Sequence[str], positions_rad: ArrayLike, t: float, frame_id: str = "",
                store: Any | None = None) -> Any:
    """``sensor_msgs/JointState`` with ``names`` and ``positions_rad`` (radians; no velocity or effort)."""
    q = np.asarray(positions_rad, dtype=np.float64).reshape(-1)
    if len(names) != q.size:
        raise InputError(f"joint_state: {len(names)} names but {q.size} positions")
    store, ty = _types(store)
    empty = np.zeros(0, dtype=np.float64)
    return ty["sensor_msgs/msg/JointState"](header=header(t, frame_id, store), name=[str(n) for n in names],
                                            position=q.copy(), velocity=empty, effort=empty.copy())


def _hypothesis(class_id: int, score: float, position: ArrayLike | None, store: Any) -> Any:
    ty = store.types
    pose = ty["geometry_msgs/msg/Pose"](position=ty["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
                                        orientation=ty["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))
    if position is not None:
        pose.position = ty["geometry_msgs/msg/Point"](*(float(v) for v in np.asarray(position).reshape(3)))
    hyp = ty["vision_msgs/msg/ObjectHypothesis"](class_id=str(int(class_id)), score=float(score))
    pwc = ty["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36, dtype=np.float64))
    return ty["vision_msgs/msg/ObjectHypothesisWithPose"](hypothesis=hyp, pose=pwc)


def _track_id(det: Detections, i: int) -> str:
    return "" if det.tracker_id is None else str(int(det.tracker_id[i]))


def detection2d_array(det: Detections, t: float, frame_id: str, store: Any | None = None) -> Any:
    """``vision_msgs/Detection2DArray`` of ``det`` (see the module docstring for the fields)."""
    store, ty = _types(store)
    hdr = header(t, frame_id, store)
    out = []
    for i in range(len(det)):
        x1, y1, x2, y2 = (float(v) for v in det.xyxy[i])
        centre = ty["vision_msgs/msg/Pose2D"](position=ty["vision_msgs/msg/Point2D"](x=(x1 + x2) / 2, y=(y1 + y2) / 2),
                                              theta=0.0)
        bbox = ty["vision_msgs/msg/BoundingBox2D"](center=centre, size_x=x2 - x1, size_y=y2 - y1)
        results = [_hypothesis(int(det.class_id[i]), float(det.confidence[i]), None, store)]
        out.append(ty["vision_msgs/msg/Detection2D"](header=hdr, results=results, bbox=bbox, id=_track_id(det, i)))
    return ty["vision_msgs/msg/Detection2DArray"](header=hdr, detections=out)


def detection3d_array(det: Detections, t: float, frame_id: str, store: Any | None = None) -> Any | None:
    """``vision_msgs/Detection3DArray`` of the rows of ``det`` with a finite ``position_cam`` (metres, in
    ``frame_id``, the camera frame); ``None`` when ``det`` has no ``position_cam`` column."""
    pos = det.data.get("position_cam")
    if pos is None:
        return None
    pos = np.asarray(pos, dtype=np.float64).reshape(-1, 3)
    size = det.data.get("size_m")
    size = np.zeros_like(pos) if size is None else np.asarray(size, dtype=np.float64).reshape(-1, 3)
    store, ty = _types(store)
    hdr = header(t, frame_id, store)
    out = []
    for i in np.flatnonzero(np.isfinite(pos).all(axis=1)):
        centre = pose_msg(Transform.from_rt(np.eye(3), pos[i]), store)
        sx, sy, sz = (float(v) for v in size[i])
        bbox = ty["vision_msgs/msg/BoundingBox3D"](center=centre, size=ty["geometry_msgs/msg/Vector3"](x=sx, y=sy, z=sz))
        results = [_hypothesis(int(det.class_id[i]), float(det.confidence[i]), pos[i], store)]
        out.append(ty["vision_msgs/msg/Detection3D"](header=hdr, results=results, bbox=bbox, id=_track_id(det, int(i))))
    return ty["vision_msgs/msg/Detection3DArray"](header=hdr, detections=out)
