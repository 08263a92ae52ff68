"""One processed frame as Foxglove messages: what :class:`~robosight.io.ros.foxglove_sinks.FoxgloveMcapSink`
writes and :class:`~robosight.io.ros.foxglove_sinks.FoxgloveLiveSink` serves.

:func:`scene_messages` turns one ``(Frame, Result)`` into foxglove-sdk message objects (protobuf-encoded
by the SDK, schema names ``foxglove.*``), one per topic of :class:`FoxgloveTopics`:

* ``foxglove.CameraCalibration`` from the frame's :class:`~robosight.camera.CameraModel` (``K``, ``D``,
  ``R = I``, ``P = [K | 0]``), so the Image and 3-D panels can project; only for frames with a camera.
* ``foxglove.FrameTransforms``: the frame tree below the camera (``parent_frame_id -> child_frame_id``,
  the transform maps child coordinates into the parent, i.e. it is ``T_parent_child``):

  - ``camera -> marker_<id>``: ``MarkerPose.T_cam_marker``; the k-th pose of an id seen more than once
    in a frame is ``marker_<id>_<k>`` (k = 2, 3, ...; see :func:`marker_frame_ids`);
  - ``camera -> body_<name>``: ``BodyPose.T_cam_body``;
  - ``camera -> arm_base`` (``T_cam_base``), ``arm_base -> arm_<link>`` for every link but the base
    (``T_base_links``, named by ``link_names``), ``arm_base -> arm_end`` (``T_base_end``) from
    ``result.arm``, read by attribute (an :class:`robosight.apps.arm.ArmFrameResult`; ``io`` comes before
    ``apps`` in the import order, so the type is not imported here).

  ``camera`` (:attr:`SceneOptions.camera_frame_id`) is the optical frame: x right, y down, z forward.
* ``foxglove.ImageAnnotations``: marker outlines (closed polygons TL, TR, BR, BL) with their id as text,
  detection boxes with ``class score`` and ``#track`` when tracked. Foxglove puts the pixel origin at the
  top-left *corner* of the top-left pixel, robosight at its centre, so every point is shifted by
  :data:`PIXEL_ORIGIN_SHIFT_PX` (``x_foxglove = u + 0.5``).
* ``foxglove.SceneUpdate`` (frame ``camera``; every update first deletes all earlier entities): per
  marker pose a flat tile of its real side (``marker_length_m``, or recovered from its corners and pose,
  see :func:`side_from_corners`) and thickness side x :data:`MARKER_TILE_THICKNESS_RATIO`, plus x/y/z axis
  arrows; axes per body; a box per detection with a 3-D ``position_cam`` (see :func:`detection_box_size`).
* ``foxglove.JointStates`` from ``result.arm`` (radians; unknown joints without a position).
* ``foxglove.CompressedImage`` (JPEG) of the raw image or of ``annotate(frame, result)``.

The SDK is imported lazily (:func:`foxglove_module`); without it :class:`MissingDependencyError`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import ModuleType
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from robosight.camera import CameraModel
from robosight.errors import InputError, MissingDependencyError
from robosight.frames import Frame, Result
from robosight.geometry import Transform

#: Added to robosight pixel coordinates (origin: centre of the top-left pixel) to get Foxglove's
#: (origin: top-left corner of the top-left pixel).
PIXEL_ORIGIN_SHIFT_PX = 0.5
#: A marker's tile is this fraction of its side thick (a printed square, not a cube).
MARKER_TILE_THICKNESS_RATIO = 0.02

_MARKER_RGBA = (0.24, 0.86, 0.24, 1.0)
_DETECTION_RGBA = (1.0, 0.47, 0.12, 1.0)
_AXIS_RGBA = ((0.9, 0.15, 0.15, 1.0), (0.15, 0.85, 0.15, 1.0), (0.15, 0.35, 0.95, 1.0))
# The rotation that turns an arrow (Foxglove arrows point along their +x) onto the frame's x, y, z axes.
_AXIS_TURNS = (np.eye(3), np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]), np.array([[0.0, 0, -1], [0, 1, 0], [1, 0, 0]]))


def foxglove_module() -> ModuleType:
    """The ``foxglove`` package (foxglove-sdk); :class:`MissingDependencyError` naming the ``ros`` extra
    when it is not installed."""
    try:
        import foxglove
        import foxglove.channels  # noqa: F401  (sub-modules the sinks use)
        import foxglove.messages  # noqa: F401
    except ImportError:
        raise MissingDependencyError("foxglove-sdk", "ros", "Foxglove MCAP files and the Foxglove live server") from None
    return foxglove


@dataclass(frozen=True)
class FoxgloveTopics:
    """The topic of each message kind; :class:`InputError` on an empty or repeated topic."""

    calibration: str = "/camera/calibration"
    transforms: str = "/tf"
    annotations: str = "/camera/annotations"
    scene: str = "/scene"
    joints: str = "/arm/joint_states"
    image: str = "/camera/image/compressed"

    def __post_init__(self) -> None:
        names = [self.calibration, self.transforms, self.annotations, self.scene, self.joints, self.image]
        if len(set(names)) != len(names) or not all(isinstance(n, str) and n for n in names):
            raise InputError(f"Foxglove topics must be distinct, non-empty strings, got {names}")


@dataclass(frozen=True)
class SceneOptions:
    """How a frame is drawn. ``marker_length_m``: the markers' black square side, metres (one for all, or
    per id; ``None``: recovered from each pose and its corners); ``axis_length_m``: axes of bodies and of
    markers whose side is unknown; ``jpeg_quality`` 1..100."""

    camera_frame_id: str = "camera"
    marker_length_m: float | Mapping[int, float] | None = None
    axis_length_m: float = 0.05
    jpeg_quality: int = 90

    def __post_init__(self) -> None:
        if not self.camera_frame_id:
            raise InputError("camera_frame_id must not be empty")
        q = self.jpeg_quality
        if isinstance(q, bool) or not isinstance(q, int) or not 1 <= q <= 100:
            raise InputError(f"jpeg_quality must be an integer in 1..100, got {q!r}")
        if not _positive_length(self.axis_length_m):
            raise InputError(f"axis_length_m must be a positive length in metres, got {self.axis_length_m!r}")
        lengths = self.marker_length_m
        values = [] if lengths is None else list(lengths.values()) if isinstance(lengths, Mapping) else [lengths]
        if not all(_positive_length(v) for v in values):
            raise InputError(f"marker_length_m must be positive lengths in metres, got {lengths!r}")


def _positive_length(value: object) -> bool:
    if isinstance(value, bool):
        return False
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return False
    return v > 0 and math.isfinite(v)


@dataclass(frozen=True)
class SceneMessages:
    """The messages of one frame (foxglove-sdk objects; ``None`` where the frame has nothing for a topic)."""

    stamp_ns: int
    calibration: Any = None
    transforms: Any = None
    annotations: Any = None
    scene: Any = None
    joints: Any = None
    image: Any = None
    #: Child frame ids of ``transforms``, in order.
    frame_ids: tuple[str, ...] = field(default=())

    def in_order(self) -> list[tuple[str, Any]]:
        """``(kind, message)`` for every message present, small ones first and the image last (a small
        message sent right after a large one can wait ~40 ms on the server's socket; see the sinks)."""
        kinds = ("calibration", "transforms", "annotations", "scene", "joints", "image")
        return [(k, getattr(self, k)) for k in kinds if getattr(self, k) is not None]


# ----- small conversions -------------------------------------------------------------------------------
def time_ns(t_s: float) -> int:
    """Seconds -> integer nanoseconds (negative or non-finite times become 0: MCAP times are unsigned)."""
    return int(round(t_s * 1e9)) if math.isfinite(t_s) and t_s > 0 else 0


def _stamp(fm: ModuleType, stamp_ns: int) -> Any:
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return fm.Timestamp(sec, nsec)


def _color(fm: ModuleType, rgba: Sequence[float]) -> Any:
    return fm.Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])


def quaternions_xyzw(rotations: NDArray[np.float64]) -> NDArray[np.float64]:
    """(N, 3, 3) rotation matrices -> (N, 4) quaternions ``(x, y, z, w)``, ``w >= 0`` (one SciPy call for
    the whole batch: a call per primitive cost ~70% of a frame's small messages)."""
    R = np.asarray(rotations, dtype=np.float64).reshape(-1, 3, 3)
    return Rotation.from_matrix(R).as_quat(canonical=True) if len(R) else np.zeros((0, 4))


_IDENTITY_XYZW = np.array([0.0, 0.0, 0.0, 1.0])


def _pose(fm: ModuleType, q: NDArray[np.float64], translation: NDArray[np.float64]) -> Any:
    return fm.Pose(position=fm.Vector3(x=float(translation[0]), y=float(translation[1]), z=float(translation[2])),
                   orientation=fm.Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])))


def _point(fm: ModuleType, uv: Sequence[float]) -> Any:
    return fm.Point2(x=float(uv[0]) + PIXEL_ORIGIN_SHIFT_PX, y=float(uv[1]) + PIXEL_ORIGIN_SHIFT_PX)


def marker_frame_ids(ids: Sequence[int]) -> list[str]:
    """Frame ids for markers in order: ``marker_<id>``, and ``marker_<id>_<k>`` for the k-th (k >= 2)
    marker of an id already seen in this list (two printed copies of one id)."""
    seen: dict[int, int] = {}
    out = []
    for i in ids:
        k = seen[int(i)] = seen.get(int(i), 0) + 1
        out.append(f"marker_{int(i)}" if k == 1 else f"marker_{int(i)}_{k}")
    return out


# ----- one message each --------------------------------------------------------------------------------
def compressed_image(image: NDArray[np.uint8], stamp_ns: int, frame_id: str, quality: int = 90) -> Any:
    """``foxglove.CompressedImage``: ``image`` (BGR or grey ``uint8``) as JPEG; :class:`InputError` on
    anything OpenCV cannot encode."""
    fm = foxglove_module().messages
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.ndim not in (2, 3) or image.size == 0:
        raise InputError("the image to send must be a non-empty uint8 array (H, W) or (H, W, 3)")
    ok, data = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise InputError(f"cannot JPEG-encode an image of shape {image.shape}")
    return fm.CompressedImage(timestamp=_stamp(fm, stamp_ns), frame_id=frame_id, data=data.tobytes(), format="jpeg")


def distortion_model_name(camera: CameraModel) -> str:
    """The ROS / Foxglove name of the camera's distortion model: ``kannala_brandt`` (fisheye),
    ``plumb_bob`` (up to 5 coefficients), ``rational_polynomial`` (8 or more: Foxglove uses the first 8)."""
    if camera.model == "fisheye":
        return "kannala_brandt"
    return "plumb_bob" if camera.dist.size <= 5 else "rational_polynomial"


def camera_calibration(camera: CameraModel, stamp_ns: int, frame_id: str) -> Any:
    """``foxglove.CameraCalibration`` of ``camera``: ``K`` row-major, ``D`` all coefficients (OpenCV order;
    4 or fewer pinhole ones padded to 5), ``R`` identity, ``P = [K | 0]`` (a monocular, unrectified camera)."""
    fm = foxglove_module().messages
    d = camera.dist.tolist()
    if camera.model != "fisheye" and len(d) < 5:
        d = d + [0.0] * (5 - len(d))
    P = np.hstack([camera.K, np.zeros((3, 1))])
    return fm.CameraCalibration(
        timestamp=_stamp(fm, stamp_ns), frame_id=frame_id, width=camera.width, height=camera.height,
        distortion_model=distortion_model_name(camera), D=[float(x) for x in d],
        K=[float(x) for x in camera.K.reshape(-1)], R=[float(x) for x in np.eye(3).reshape(-1)],
        P=[float(x) for x in P.reshape(-1)])


def image_annotations(result: Result, stamp_ns: int) -> Any:
    """``foxglove.ImageAnnotations`` of the frame's marker outlines and detection boxes (see the module
    docstring for the pixel origin)."""
    fm = foxglove_module().messages
    ts = _stamp(fm, stamp_ns)
    polygons, texts = [], []
    markers = result.markers
    if markers is not None:
        for k in range(len(markers)):
            quad = markers.corners[k]
            polygons.append(fm.PointsAnnotation(
                timestamp=ts, type=fm.PointsAnnotationType.LineLoop, points=[_point(fm, c) for c in quad],
                outline_color=_color(fm, _MARKER_RGBA), thickness=2.0))
            label = f"id {int(markers.ids[k])}"
            texts.append(fm.TextAnnotation(timestamp=ts, position=_point(fm, quad[0]), text=label, font_size=14.0,
                                           text_color=_color(fm, _MARKER_RGBA), background_color=fm.Color(a=0.6)))
    det = result.detections
    if det is not None:
        names = det.names
        for i in range(len(det)):
            x1, y1, x2, y2 = (float(v) for v in det.xyxy[i])
            polygons.append(fm.PointsAnnotation(
                timestamp=ts, type=fm.PointsAnnotationType.LineLoop,
                points=[_point(fm, p) for p in ((x1, y1), (x2, y1), (x2, y2), (x1, y2))],
                outline_color=_color(fm, _DETECTION_RGBA), thickness=2.0))
            texts.append(fm.TextAnnotation(timestamp=ts, position=_point(fm, (x1, y1)), text=detection_label(det, i, names),
                                           font_size=14.0, text_color=_color(fm, _DETECTION_RGBA),
                                           background_color=fm.Color(a=0.6)))
    return fm.ImageAnnotations(timestamp=ts, points=polygons, texts=texts)


def detection_label(det: Any, i: int, names: Sequence[str] | None = None) -> str:
    """``class score`` (score to 2 decimals) and `` #track`` when the detections are tracked."""
    name = (names if names is not None else det.names)[i]
    label = f"{name} {float(det.confidence[i]):.2f}"
    if det.tracker_id is not None:
        label += f" #{int(det.tracker_id[i])}"
    return label


def _transform(fm: ModuleType, ts: Any, m: NDArray[np.float64], q: NDArray[np.float64], parent: str, child: str) -> Any:
    return fm.FrameTransform(timestamp=ts, parent_frame_id=parent, child_frame_id=child,
                             translation=fm.Vector3(x=float(m[0, 3]), y=float(m[1, 3]), z=float(m[2, 3])),
                             rotation=fm.Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])))


def frame_transform_list(result: Result, camera_frame_id: str = "camera") -> list[tuple[str, str, NDArray[np.float64]]]:
    """The frame tree of one result as ``(parent, child, T_parent_child 4x4)``, in the order of the module
    docstring (markers, bodies, arm); arm transforms that are unknown (None, or with NaN) are left out."""
    out: list[tuple[str, str, NDArray[np.float64]]] = []
    ids = marker_frame_ids([p.marker_id for p in result.marker_poses])
    out += [(camera_frame_id, fid, p.T_cam_marker.matrix) for fid, p in zip(ids, result.marker_poses)]
    out += [(camera_frame_id, f"body_{b.body_name}", b.T_cam_body.matrix) for b in result.body_poses]
    arm = result.arm
    T_cam_base = getattr(arm, "T_cam_base", None)
    if T_cam_base is None:
        return out
    out.append((camera_frame_id, "arm_base", T_cam_base.matrix))
    links = getattr(arm, "T_base_links", None)
    if links is not None and np.all(np.isfinite(links)):
        names = list(getattr(arm, "link_names", ())) or [f"link_{i}" for i in range(len(links))]
        out += [("arm_base", f"arm_{name}", np.asarray(T)) for name, T in zip(names, links) if name != "base"]
    T_base_end = getattr(arm, "T_base_end", None)
    if T_base_end is not None and np.all(np.isfinite(T_base_end)):
        out.append(("arm_base", "arm_end", np.asarray(T_base_end)))
    return out


def frame_transforms(result: Result, stamp_ns: int, camera_frame_id: str = "camera",
                     tree: list[tuple[str, str, NDArray[np.float64]]] | None = None) -> Any:
    """``foxglove.FrameTransforms`` of ``tree`` (default :func:`frame_transform_list` of ``result``)."""
    fm = foxglove_module().messages
    ts = _stamp(fm, stamp_ns)
    tree = frame_transform_list(result, camera_frame_id) if tree is None else tree
    quats = quaternions_xyzw(np.array([T[:3, :3] for _, _, T in tree]))
    return fm.FrameTransforms(transforms=[_transform(fm, ts, T, q, parent, child)
                                          for (parent, child, T), q in zip(tree, quats)])


# ----- the 3-D scene -----------------------------------------------------------------------------------
def side_from_corners(corners_px: NDArray[np.float64], T_cam_marker: Transform, camera: CameraModel) -> float:
    """A marker's side (metres) from its 4 distorted corner pixels and its pose: the corner rays are cut
    with the marker's plane (through ``T_cam_marker``'s origin, normal its z axis) and the 4 edges of that
    quad averaged. NaN when a ray misses the plane (seen edge-on or from behind)."""
    xy = camera.normalize(np.asarray(corners_px, dtype=np.float64).reshape(4, 2))
    rays = np.hstack([xy, np.ones((4, 1))])
    n, t = T_cam_marker.rotation[:, 2], T_cam_marker.translation
    denom = rays @ n
    if np.any(np.abs(denom) < 1e-12):
        return float("nan")
    s = float(n @ t) / denom
    if np.any(s <= 0):
        return float("nan")
    quad = rays * s[:, None]
    return float(np.linalg.norm(quad - np.roll(quad, -1, axis=0), axis=1).mean())


def marker_side_m(result: Result, pose: Any, camera: CameraModel | None,
                  marker_length_m: float | Mapping[int, float] | None) -> float | None:
    """The side of ``pose``'s marker: ``marker_length_m`` (its entry for the id when a mapping), else
    :func:`side_from_corners` on the detection row the pose was solved from; None when neither is known."""
    if isinstance(marker_length_m, Mapping):
        if pose.marker_id in marker_length_m:
            return float(marker_length_m[pose.marker_id])
    elif marker_length_m is not None:
        return float(marker_length_m)
    rows = result.markers
    k = pose.detection_index
    if camera is None or rows is None or not 0 <= k < len(rows):
        return None
    side = side_from_corners(rows.corners[k], pose.T_cam_marker, camera)
    return side if math.isfinite(side) else None


def _axes(fm: ModuleType, T: NDArray[np.float64], length: float) -> tuple[NDArray[np.float64], list[Any]]:
    """The frame's quaternion and its x, y, z arrows (one batched conversion for all four)."""
    R, t = T[:3, :3], T[:3, 3]
    quats = quaternions_xyzw(np.stack([R @ turn for turn in _AXIS_TURNS]))  # the first turn is the identity
    arrows = [fm.ArrowPrimitive(pose=_pose(fm, q, t), shaft_length=0.8 * length, shaft_diameter=0.06 * length,
                                head_length=0.2 * length, head_diameter=0.12 * length, color=_color(fm, rgba))
              for q, rgba in zip(quats, _AXIS_RGBA)]
    return quats[0], arrows


def detection_box_size(xyxy: NDArray[Any], position_cam: NDArray[np.float64], camera: CameraModel | None,
                       default_m: float) -> tuple[float, float, float]:
    """Size (x, y, z metres, camera frame) of a detection's 3-D box: the image box's width and height at
    the object's depth (``w_px * z / fx``, ``h_px * z / fy``), as deep as the smaller of the two; a cube of
    ``default_m`` without a camera."""
    if camera is None:
        return (default_m, default_m, default_m)
    z = float(position_cam[2])
    w = abs(float(xyxy[2] - xyxy[0])) * z / camera.fx
    h = abs(float(xyxy[3] - xyxy[1])) * z / camera.fy
    return (w, h, min(w, h))


def _detection_entities(fm: ModuleType, ts: Any, result: Result, camera: CameraModel | None, frame_id: str,
                        default_m: float) -> list[Any]:
    det = result.detections
    if det is None or "position_cam" not in det.data:
        return []
    pos = np.asarray(det.data["position_cam"], dtype=np.float64)
    names = det.names
    entities = []
    for i in range(len(det)):
        if not np.all(np.isfinite(pos[i])) or pos[i][2] <= 0:
            continue  # no depth reading for this object
        size = detection_box_size(det.xyxy[i], pos[i], camera, default_m)
        ident = f"detection_{int(det.tracker_id[i])}" if det.tracker_id is not None else f"detection_row_{i}"
        cube = fm.CubePrimitive(pose=_pose(fm, _IDENTITY_XYZW, pos[i]), size=fm.Vector3(x=size[0], y=size[1], z=size[2]),
                                color=_color(fm, (*_DETECTION_RGBA[:3], 0.5)))
        label = fm.TextPrimitive(pose=_pose(fm, _IDENTITY_XYZW, pos[i]), billboard=True, font_size=14.0,
                                 scale_invariant=True, color=_color(fm, _DETECTION_RGBA),
                                 text=detection_label(det, i, names))
        entities.append(fm.SceneEntity(timestamp=ts, frame_id=frame_id, id=ident, cubes=[cube], texts=[label]))
    return entities


def scene_update(result: Result, stamp_ns: int, camera: CameraModel | None, options: SceneOptions) -> Any:
    """``foxglove.SceneUpdate`` of one result (see the module docstring); entity ids are the frame ids
    of :func:`frame_transform_list` (``detection_<track>`` / ``detection_row_<i>`` for detections)."""
    fm = foxglove_module().messages
    ts, frame_id = _stamp(fm, stamp_ns), options.camera_frame_id
    entities = []
    ids = marker_frame_ids([p.marker_id for p in result.marker_poses])
    for ident, pose in zip(ids, result.marker_poses):
        T = pose.T_cam_marker.matrix
        side = marker_side_m(result, pose, camera, options.marker_length_m)
        q, arrows = _axes(fm, T, side / 2 if side else options.axis_length_m)
        cubes = [] if side is None else [fm.CubePrimitive(
            pose=_pose(fm, q, T[:3, 3]), color=_color(fm, _MARKER_RGBA),
            size=fm.Vector3(x=side, y=side, z=side * MARKER_TILE_THICKNESS_RATIO))]
        entities.append(fm.SceneEntity(timestamp=ts, frame_id=frame_id, id=ident, cubes=cubes, arrows=arrows))
    for b in result.body_poses:
        entities.append(fm.SceneEntity(timestamp=ts, frame_id=frame_id, id=f"body_{b.body_name}",
                                       arrows=_axes(fm, b.T_cam_body.matrix, options.axis_length_m)[1]))
    entities += _detection_entities(fm, ts, result, camera, frame_id, options.axis_length_m)
    deletion = fm.SceneEntityDeletion(timestamp=ts, type=fm.SceneEntityDeletionType.All)
    return fm.SceneUpdate(deletions=[deletion], entities=entities)


def joint_states(arm: Any, stamp_ns: int) -> Any:
    """``foxglove.JointStates`` of an arm result (``q`` radians, ``joint_names``); None without an arm."""
    q = getattr(arm, "q", None)
    if q is None:
        return None
    fm = foxglove_module().messages
    names = list(getattr(arm, "joint_names", ())) or [f"joint_{i + 1}" for i in range(len(q))]
    joints = [fm.JointState(name=name, position=float(v) if math.isfinite(float(v)) else None)
              for name, v in zip(names, q)]
    return fm.JointStates(timestamp=_stamp(fm, stamp_ns), joints=joints)


# ----- everything of one frame -------------------------------------------------------------------------
def frame_image(frame: Frame, result: Result, options: SceneOptions | None = None,
                annotate: Callable[[Frame, Result], NDArray[np.uint8]] | None = None,
                stamp_ns: int | None = None) -> Any:
    """The ``foxglove.CompressedImage`` of one frame: ``annotate(frame, result)`` when given, else
    ``frame.image``; None when the frame has no image. Stamped as :func:`scene_messages`."""
    if frame.image is None:
        return None
    options = options or SceneOptions()
    stamp = time_ns(frame.t) if stamp_ns is None else int(stamp_ns)
    pixels = annotate(frame, result) if annotate is not None else frame.image
    return compressed_image(pixels, stamp, options.camera_frame_id, options.jpeg_quality)


def scene_messages(
    frame: Frame,
    result: Result,
    options: SceneOptions | None = None,
    annotate: Callable[[Frame, Result], NDArray[np.uint8]] | None = None,
    stamp_ns: int | None = None,
    with_image: bool = True,
) -> SceneMessages:
    """Every message of one frame, stamped ``stamp_ns`` (default: ``frame.t`` in nanoseconds). The image
    is :func:`frame_image`'s (left out with ``with_image=False``: a live sink sends the small messages
    before it spends the JPEG encoding time); the calibration is ``frame.camera``'s (none without one)."""
    options = options or SceneOptions()
    stamp = time_ns(frame.t) if stamp_ns is None else int(stamp_ns)
    cam_id = options.camera_frame_id
    camera = frame.camera
    tree = frame_transform_list(result, cam_id)
    return SceneMessages(
        stamp_ns=stamp,
        calibration=None if camera is None else camera_calibration(camera, stamp, cam_id),
        transforms=frame_transforms(result, stamp, cam_id, tree),
        annotations=image_annotations(result, stamp),
        scene=scene_update(result, stamp, camera, options),
        joints=joint_states(result.arm, stamp) if result.arm is not None else None,
        image=frame_image(frame, result, options, annotate, stamp) if with_image else None,
        frame_ids=tuple(child for _, child, _ in tree),
    )
