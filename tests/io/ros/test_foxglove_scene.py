"""One frame as Foxglove messages: every message is encoded by foxglove-sdk and decoded again with the
protobuf schema the SDK ships with it, then compared with the synthetic truth the frame was built from."""

from __future__ import annotations

import subprocess
import sys

import cv2
import numpy as np
import pytest

pytest.importorskip("foxglove")
pytest.importorskip("google.protobuf")

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from robosight.apps.arm import ArmFrameResult  # noqa: E402
from robosight.camera import CameraModel  # noqa: E402
from robosight.detect.detections import Detections  # noqa: E402
from robosight.errors import InputError, MissingDependencyError  # noqa: E402
from robosight.frames import Frame, Result  # noqa: E402
from robosight.geometry import Transform  # noqa: E402
from robosight.io.ros.foxglove_scene import (  # noqa: E402
    MARKER_TILE_THICKNESS_RATIO,
    PIXEL_ORIGIN_SHIFT_PX,
    FoxgloveTopics,
    SceneOptions,
    camera_calibration,
    foxglove_module,
    marker_frame_ids,
    scene_messages,
    side_from_corners,
    time_ns,
)
from robosight.markers.body_pose import BodyPose  # noqa: E402
from robosight.markers.detect import MarkerDetections  # noqa: E402
from robosight.markers.pose import MarkerPose, marker_object_points  # noqa: E402

CAMERA = CameraModel.from_intrinsics(610.0, 605.0, 318.5, 241.0, 640, 480, dist=(-0.21, 0.07, 0.001, -0.0005, 0.0))
LENGTH_M = 0.06
POSES = {  # marker id -> T_cam_marker
    7: Transform.from_rpy(np.pi + 0.3, 0.2, -0.4, (0.05, -0.03, 0.55)),
    3: Transform.from_rpy(np.pi - 0.1, -0.35, 1.2, (-0.12, 0.06, 0.8)),
}


def decode(message):
    """A foxglove-sdk message decoded with its own protobuf schema (FileDescriptorSet)."""
    schema = message.get_schema()
    assert schema.encoding == "protobuf"
    pool = descriptor_pool.DescriptorPool()
    for f in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name)).FromString(message.encode())


def _corners(T: Transform, length_m: float = LENGTH_M) -> np.ndarray:
    return CAMERA.project(T.apply(marker_object_points(length_m)))


def marker_scene(ids=(7, 3)) -> tuple[Frame, Result]:
    """A frame of the markers ``ids`` at :data:`POSES`, corners projected through :data:`CAMERA`."""
    rng = np.random.default_rng(4)
    image = cv2.GaussianBlur(rng.integers(0, 255, (480, 640, 3), dtype=np.uint8), (0, 0), 4)
    image[100:180, 200:300] = (0, 0, 255)  # a red patch: BGR order must survive the JPEG
    corners = np.stack([_corners(POSES[i]) for i in ids])
    markers = MarkerDetections(np.array(ids), corners)
    poses = [MarkerPose(i, POSES[i], 0.1, False, detection_index=k) for k, i in enumerate(ids)]
    return Frame(image, 12.25, 5, CAMERA), Result(markers=markers, marker_poses=poses)


def _rotation(q) -> np.ndarray:
    return Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()


def _xyz(v) -> np.ndarray:
    return np.array([v.x, v.y, v.z])


def test_transforms_equal_the_marker_poses_with_documented_frame_ids():
    frame, result = marker_scene()
    msgs = scene_messages(frame, result)
    tf = decode(msgs.transforms).transforms
    assert [(t.parent_frame_id, t.child_frame_id) for t in tf] == [("camera", "marker_7"), ("camera", "marker_3")]
    for t, i in zip(tf, (7, 3)):
        np.testing.assert_allclose(_xyz(t.translation), POSES[i].translation, atol=1e-6)
        np.testing.assert_allclose(_rotation(t.rotation), POSES[i].rotation, atol=1e-6)
        assert (t.timestamp.seconds, t.timestamp.nanos) == (12, 250_000_000)
    assert msgs.stamp_ns == 12_250_000_000 and msgs.frame_ids == ("marker_7", "marker_3")


def test_two_copies_of_one_id_get_distinct_frames():
    assert marker_frame_ids([7, 3, 7, 7]) == ["marker_7", "marker_3", "marker_7_2", "marker_7_3"]


def test_bodies_and_arm_links_join_the_frame_tree():
    T_cam_body = Transform.from_rpy(0.1, 0.2, 0.3, (0.1, 0.2, 0.9))
    body = BodyPose("cube", T_cam_body, (1,), (0,), (True,), 0.2, np.eye(6) * 1e-6, False, 4, 0.2)
    T_cam_base = Transform.from_rpy(-1.2, 0.1, 0.4, (0.0, 0.1, 1.2))
    links = np.stack([np.eye(4), Transform.from_rpy(0, 0, 0.5, (0, 0, 0.1)).matrix,
                      Transform.from_rpy(0, 0.4, 0.5, (0.2, 0, 0.1)).matrix])
    arm = ArmFrameResult(q=np.array([0.5, np.nan]), q_std=np.zeros(2), observable=np.array([True, False]),
                         T_cam_base=T_cam_base, T_cam_end=T_cam_base @ Transform.of_rigid(links[-1]),
                         T_base_links=links, method="fit", n_markers=3, marker_ids=(1, 2, 3), rms_px=0.3,
                         joint_names=("shoulder", "elbow"), link_names=("base", "link_1", "link_2"))
    msgs = scene_messages(Frame(None, 1.0, 0, CAMERA), Result(body_poses=[body], arm=arm))
    tf = {t.child_frame_id: t for t in decode(msgs.transforms).transforms}
    truth = {"body_cube": ("camera", T_cam_body.matrix), "arm_base": ("camera", T_cam_base.matrix),
             "arm_link_1": ("arm_base", links[1]), "arm_link_2": ("arm_base", links[2]), "arm_end": ("arm_base", links[2])}
    assert set(tf) == set(truth)
    for child, (parent, T) in truth.items():
        assert tf[child].parent_frame_id == parent
        np.testing.assert_allclose(_xyz(tf[child].translation), T[:3, 3], atol=1e-6)
        np.testing.assert_allclose(_rotation(tf[child].rotation), T[:3, :3], atol=1e-6)
    joints = decode(msgs.joints).joints
    assert [j.name for j in joints] == ["shoulder", "elbow"]
    assert joints[0].position == pytest.approx(0.5) and not joints[1].HasField("position")
    assert msgs.image is None  # no pixels, no image message


def test_annotations_outline_each_marker_at_its_corners():
    frame, result = marker_scene()
    ann = decode(scene_messages(frame, result).annotations)
    assert len(ann.points) == 2 and [t.text for t in ann.texts] == ["id 7", "id 3"]
    for poly, quad in zip(ann.points, result.markers.corners):
        assert poly.type == 2  # LINE_LOOP: a closed polygon
        got = np.array([[p.x, p.y] for p in poly.points])
        np.testing.assert_allclose(got, quad + PIXEL_ORIGIN_SHIFT_PX, atol=1e-9)


def test_annotations_label_detection_boxes_with_class_score_and_track():
    det = Detections(np.array([[10, 20, 110, 220], [300, 40, 350, 90]], np.float32), np.array([0.9, 0.456], np.float32),
                     np.array([1, 0], np.int32), tracker_id=np.array([17, 4]), class_names=("cup", "bottle"))
    ann = decode(scene_messages(Frame(None, 0.0, 0), Result(detections=det)).annotations)
    boxes = [np.array([[p.x, p.y] for p in poly.points]) for poly in ann.points]
    np.testing.assert_allclose(boxes[0], np.array([[10, 20], [110, 20], [110, 220], [10, 220]]) + 0.5)
    np.testing.assert_allclose(boxes[1], np.array([[300, 40], [350, 40], [350, 90], [300, 90]]) + 0.5)
    assert [t.text for t in ann.texts] == ["bottle 0.90 #17", "cup 0.46 #4"]


def test_camera_calibration_carries_k_and_distortion():
    cal = decode(camera_calibration(CAMERA, 0, "camera"))
    np.testing.assert_array_equal(np.array(cal.K).reshape(3, 3), CAMERA.K)
    np.testing.assert_array_equal(cal.D, CAMERA.dist)
    np.testing.assert_array_equal(np.array(cal.P).reshape(3, 4), np.hstack([CAMERA.K, np.zeros((3, 1))]))
    np.testing.assert_array_equal(np.array(cal.R).reshape(3, 3), np.eye(3))
    assert (cal.width, cal.height, cal.distortion_model, cal.frame_id) == (640, 480, "plumb_bob", "camera")
    fisheye = CameraModel.from_intrinsics(300, 300, 320, 240, 640, 480, dist=(0.1, -0.02, 0.003, 0.0), model="fisheye")
    assert decode(camera_calibration(fisheye, 0, "camera")).distortion_model == "kannala_brandt"
    rational = CameraModel.from_intrinsics(300, 300, 320, 240, 640, 480, dist=np.arange(8) * 0.01)
    assert list(decode(camera_calibration(rational, 0, "camera")).D) == pytest.approx(np.arange(8) * 0.01)


def test_jpeg_decodes_to_the_image_or_to_the_annotated_one():
    frame, result = marker_scene()
    img = decode(scene_messages(frame, result).image)
    assert img.format == "jpeg" and img.frame_id == "camera"
    back = cv2.imdecode(np.frombuffer(img.data, np.uint8), cv2.IMREAD_COLOR)
    assert back.shape == frame.image.shape
    assert np.abs(back.astype(int) - frame.image).mean() < 2.0  # JPEG loss at quality 90
    assert back[140, 250].tolist() == pytest.approx([0, 0, 255], abs=12)  # still red in BGR
    inverted = decode(scene_messages(frame, result, annotate=lambda f, r: 255 - f.image).image)
    back = cv2.imdecode(np.frombuffer(inverted.data, np.uint8), cv2.IMREAD_COLOR)
    assert np.abs(back.astype(int) - (255 - frame.image)).mean() < 2.0


@pytest.mark.parametrize("lengths", [LENGTH_M, {7: LENGTH_M, 3: LENGTH_M}, None])
def test_scene_draws_each_marker_as_a_tile_of_its_real_side(lengths):
    """Given one length, one per id, or none (recovered from the corners and the pose)."""
    frame, result = marker_scene()
    scene = decode(scene_messages(frame, result, SceneOptions(marker_length_m=lengths)).scene)
    assert [d.type for d in scene.deletions] == [1]  # ALL: the previous frame's entities go
    assert [e.id for e in scene.entities] == ["marker_7", "marker_3"]
    for entity, i in zip(scene.entities, (7, 3)):
        (cube,) = entity.cubes
        assert entity.frame_id == "camera" and len(entity.arrows) == 3
        np.testing.assert_allclose(_xyz(cube.size), [LENGTH_M, LENGTH_M, LENGTH_M * MARKER_TILE_THICKNESS_RATIO],
                                   rtol=1e-6)
        np.testing.assert_allclose(_xyz(cube.pose.position), POSES[i].translation, atol=1e-9)
        np.testing.assert_allclose(_rotation(cube.pose.orientation), POSES[i].rotation, atol=1e-9)
        x_arrow = entity.arrows[0]
        np.testing.assert_allclose(_rotation(x_arrow.pose.orientation)[:, 0], POSES[i].rotation[:, 0], atol=1e-9)


def test_side_from_corners_recovers_the_printed_side():
    for side in (0.02, 0.1):
        for T in POSES.values():
            assert side_from_corners(_corners(T, side), T, CAMERA) == pytest.approx(side, rel=1e-6)


def test_a_marker_without_a_known_side_gets_axes_only():
    T = POSES[7]
    result = Result(marker_poses=[MarkerPose(7, T, 0.1, False)])  # no detection row to measure
    (entity,) = decode(scene_messages(Frame(None, 0.0, 0, CAMERA), result).scene).entities
    assert len(entity.cubes) == 0 and len(entity.arrows) == 3
    assert entity.arrows[0].shaft_length + entity.arrows[0].head_length == pytest.approx(SceneOptions().axis_length_m)


def test_scene_boxes_3d_detections_at_their_position():
    pos = np.array([[0.1, -0.05, 1.5], [np.nan, np.nan, np.nan]])
    det = Detections(np.array([[100, 100, 160, 220], [0, 0, 5, 5]], np.float32), np.array([0.8, 0.7], np.float32),
                     np.array([0, 0], np.int32), class_names=("cup",), data={"position_cam": pos})
    (entity,) = decode(scene_messages(Frame(None, 0.0, 0, CAMERA), Result(detections=det)).scene).entities
    (cube,) = entity.cubes
    w, h = 60 * 1.5 / CAMERA.fx, 120 * 1.5 / CAMERA.fy
    np.testing.assert_allclose(_xyz(cube.pose.position), pos[0], atol=1e-9)
    np.testing.assert_allclose(_xyz(cube.size), [w, h, min(w, h)], rtol=1e-6)
    assert entity.id == "detection_row_0" and entity.texts[0].text == "cup 0.80"


def test_negative_or_non_finite_times_stamp_zero():
    assert time_ns(-1.0) == 0 and time_ns(float("nan")) == 0 and time_ns(1.5) == 1_500_000_000


@pytest.mark.parametrize("kwargs", [{"jpeg_quality": 0}, {"jpeg_quality": 101}, {"axis_length_m": 0.0},
                                    {"marker_length_m": -0.05}, {"marker_length_m": {3: 0.0}}, {"marker_length_m": "big"},
                                    {"jpeg_quality": True}, {"camera_frame_id": ""}])
def test_bad_options_are_refused(kwargs):
    with pytest.raises(InputError):
        SceneOptions(**kwargs)


def test_repeated_topics_are_refused():
    with pytest.raises(InputError, match="distinct"):
        FoxgloveTopics(scene="/tf")


def test_missing_sdk_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "foxglove", None)
    with pytest.raises(MissingDependencyError, match=r"robosight\[ros\]"):
        foxglove_module()


def test_modules_import_without_the_sdk():
    code = ("import sys; sys.modules['foxglove'] = None\n"
            "import robosight.io, robosight.io.ros.foxglove_scene, robosight.io.ros.foxglove_sinks\n"
            "from robosight.io.ros.foxglove_sinks import FoxgloveMcapSink\n"
            "try:\n    FoxgloveMcapSink('/nonexistent/x.mcap')\nexcept ImportError as e:\n    print(type(e).__name__)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "MissingDependencyError"
