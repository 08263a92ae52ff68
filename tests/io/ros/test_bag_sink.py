"""RosBagSink writes a ROS 2 mcap bag that rosbags' own AnyReader (and mcap's own ROS 2 decoder) read
back field for field: poses to 1e-9, boxes, class ids and scores, joints, JPEG within its loss."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from ros_bag_helpers import STORE  # noqa: F401  (skips without rosbags)
from rosbags.highlevel import AnyReader

from robosight.apps.arm import ArmFrameResult
from robosight.camera import CameraModel
from robosight.detect.detections import Detections
from robosight.files import OutputExistsError
from robosight.frames import Frame, Result
from robosight.geometry import Transform
from robosight.io.ros.bag_sink import RosBagSink
from robosight.markers import BodyPose, MarkerPose

CAMERA = CameraModel.from_intrinsics(500, 505, 160, 120, 320, 240, [0.1, -0.05, 0.001, 0.0, 0.01])
RNG = np.random.default_rng(3)
T_MARKERS = [Transform.from_rpy(*RNG.uniform(-0.5, 0.5, 3), RNG.uniform([-0.3, -0.3, 0.5], [0.3, 0.3, 2.0]))
             for _ in range(3)]


def image(i: int) -> np.ndarray:
    base = cv2.GaussianBlur(np.random.default_rng(i).integers(0, 256, (240, 320, 3), dtype=np.uint8), (0, 0), 4)
    return cv2.normalize(base, None, 0, 255, cv2.NORM_MINMAX)


def arm_result(i: int) -> ArmFrameResult:
    q = np.array([0.1, -0.2, 0.3]) * (i + 1)
    T_base_links = np.stack([Transform.from_rpy(0, 0, 0.1 * k, [0, 0, 0.1 * k]).matrix for k in range(4)])
    return ArmFrameResult(q=q, q_std=np.full(3, 0.01), observable=np.ones(3, bool),
                          T_cam_base=Transform.from_rpy(0.2, 0, 0, [0, 0.1, 1.0]), T_cam_end=None,
                          T_base_links=T_base_links, method="fit", n_markers=3, marker_ids=(1, 2, 3), rms_px=0.2,
                          joint_names=("q1", "q2", "q3"), link_names=("base", "link_1", "link_2", "link_3"))


def result(i: int) -> Result:
    det = Detections(np.array([[10, 20, 30, 60], [100, 50, 180, 90.5]], np.float32), [0.9, 0.4 + 0.1 * i], [2, 5],
                     tracker_id=[11, 12 + i], data={"position_cam": np.array([[0.1, 0.2, 2.0 + i], [np.nan] * 3])})
    poses = [MarkerPose(7 + k, T, 0.1, False) for k, T in enumerate(T_MARKERS)]
    body = BodyPose("board A", T_MARKERS[0] @ Transform.from_rpy(0, 0, 0.3, [0.01, 0, 0]), (7, 8), (0, 1),
                    (True, True), 0.2, np.eye(6) * 1e-6, False, 8, 0.2)
    return Result(marker_poses=poses, body_poses=[body], detections=det, arm=arm_result(i))


FRAMES = [Frame(image(i), 10.0 + 0.1 * i, i, CAMERA) for i in range(3)]


def write(path: Path, **kwargs) -> RosBagSink:
    sink = RosBagSink(path, **kwargs)
    for f in FRAMES:
        sink.write(f, result(f.index))
    sink.close()
    return sink


def read_all(path: Path) -> dict[str, list[tuple[int, object]]]:
    out: dict[str, list[tuple[int, object]]] = {}
    with AnyReader([path]) as reader:
        for conn, t_ns, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t_ns, reader.deserialize(raw, conn.msgtype)))
    return out


def as_transform(position, orientation) -> Transform:
    return Transform.from_quaternion([orientation.x, orientation.y, orientation.z, orientation.w],
                                     [position.x, position.y, position.z])


@pytest.fixture(scope="module")
def bag(tmp_path_factory) -> tuple[Path, dict]:
    path = tmp_path_factory.mktemp("sink") / "run"
    sink = write(path)
    assert sink.written == [path] and sink.count == 3
    return path, read_all(path)


def test_every_topic_has_one_message_per_frame_stamped_with_frame_t(bag):
    path, msgs = bag
    assert sorted(msgs) == sorted([
        "/robosight/detections", "/robosight/detections_3d", "/robosight/markers/marker_7/pose",
        "/robosight/markers/marker_8/pose", "/robosight/markers/marker_9/pose", "/robosight/bodies/board_A/pose",
        "/tf", "/robosight/arm/joint_states", "/robosight/image/compressed", "/robosight/camera_info"])
    for topic, items in msgs.items():
        assert [t for t, _ in items] == [round(f.t * 1e9) for f in FRAMES], topic
        for (_, msg), f in zip(items, FRAMES):
            stamp = (msg.transforms[0] if topic == "/tf" else msg).header.stamp
            assert stamp.sec * 10**9 + stamp.nanosec == round(f.t * 1e9)
    assert sorted(p.name for p in path.iterdir()) == ["metadata.yaml", "run.mcap"]
    assert not [p for p in path.parent.iterdir() if p.name.startswith(".")]  # no temporary left


def test_marker_and_body_poses_and_tf_match_to_1e_9(bag):
    _, msgs = bag
    for k, T in enumerate(T_MARKERS):
        for _, ps in msgs[f"/robosight/markers/marker_{7 + k}/pose"]:
            assert ps.header.frame_id == "camera"
            assert np.abs(as_transform(ps.pose.position, ps.pose.orientation).matrix - T.matrix).max() < 1e-9
    _, body = msgs["/robosight/bodies/board_A/pose"][0]
    assert np.abs(as_transform(body.pose.position, body.pose.orientation).matrix
                  - result(0).body_poses[0].T_cam_body.matrix).max() < 1e-9
    _, tf = msgs["/tf"][0]
    by_child = {ts.child_frame_id: ts for ts in tf.transforms}
    assert set(by_child) == {"marker_7", "marker_8", "marker_9", "board_A", "base", "link_1", "link_2", "link_3"}
    arm = arm_result(0)
    assert by_child["base"].header.frame_id == "camera" and by_child["link_2"].header.frame_id == "base"
    got = as_transform(by_child["link_2"].transform.translation, by_child["link_2"].transform.rotation)
    assert np.abs(got.matrix - arm.T_base_links[2]).max() < 1e-9
    got = as_transform(by_child["marker_8"].transform.translation, by_child["marker_8"].transform.rotation)
    assert np.abs(got.matrix - T_MARKERS[1].matrix).max() < 1e-9


def test_detections_boxes_class_ids_scores_and_tracks(bag):
    _, msgs = bag
    for (_, arr), f in zip(msgs["/robosight/detections"], FRAMES):
        det = result(f.index).detections
        assert len(arr.detections) == len(det)
        for d, box, cls, conf, tid in zip(arr.detections, det.xyxy, det.class_id, det.confidence, det.tracker_id):
            c, s = d.bbox.center.position, d.bbox
            xyxy = [c.x - s.size_x / 2, c.y - s.size_y / 2, c.x + s.size_x / 2, c.y + s.size_y / 2]
            assert np.allclose(xyxy, box, atol=1e-5)
            assert d.results[0].hypothesis.class_id == str(cls) and d.id == str(tid)
            assert d.results[0].hypothesis.score == pytest.approx(float(conf), abs=1e-7)
    for (_, arr), f in zip(msgs["/robosight/detections_3d"], FRAMES):
        (d,) = arr.detections
        p = d.bbox.center.position
        assert (p.x, p.y, p.z) == (0.1, 0.2, 2.0 + f.index) and d.results[0].hypothesis.class_id == "2"


def test_joint_states_image_and_camera_info(bag):
    _, msgs = bag
    for (_, js), f in zip(msgs["/robosight/arm/joint_states"], FRAMES):
        assert js.name == ["q1", "q2", "q3"] and np.array_equal(js.position, arm_result(f.index).q)
    for (_, ci), f in zip(msgs["/robosight/image/compressed"], FRAMES):
        decoded = cv2.imdecode(np.asarray(ci.data), cv2.IMREAD_COLOR)
        assert decoded.shape == f.image.shape and np.abs(decoded.astype(int) - f.image).mean() < 3.0
    _, info = msgs["/robosight/camera_info"][0]
    assert (info.width, info.height, info.distortion_model) == (320, 240, "plumb_bob")
    assert np.array_equal(info.k, CAMERA.K.ravel()) and np.array_equal(info.d, CAMERA.dist)


def test_mcap_ros2_decoder_reads_the_vision_msgs_definitions(bag):
    mcap_reader = pytest.importorskip("mcap.reader")
    decoder = pytest.importorskip("mcap_ros2.decoder")
    path, _ = bag
    with open(path / "run.mcap", "rb") as f:
        reader = mcap_reader.make_reader(f, decoder_factories=[decoder.DecoderFactory()])
        seen = {}
        for _schema, channel, _message, decoded in reader.iter_decoded_messages():
            seen.setdefault(channel.topic, decoded)
    arr = seen["/robosight/detections"]
    assert arr.detections[0].bbox.size_x == 20 and arr.detections[0].results[0].hypothesis.class_id == "2"
    assert seen["/robosight/detections_3d"].detections[0].bbox.center.position.z == 2.0


def test_selected_kinds_only(tmp_path):
    path = tmp_path / "poses"
    write(path, record=("marker_poses",), prefix="/x")
    assert sorted(read_all(path)) == ["/x/markers/marker_7/pose", "/x/markers/marker_8/pose", "/x/markers/marker_9/pose"]
    with pytest.raises(Exception, match="unknown record kind"):
        RosBagSink(tmp_path / "bad", record=("poses",))


def test_existing_output_is_refused_unless_overwrite_and_nothing_is_left_by_discard_or_no_frames(tmp_path):
    path = tmp_path / "run"
    write(path, record=("joint_states",))
    with pytest.raises(OutputExistsError):
        RosBagSink(path)
    write(path, record=("marker_poses",), overwrite=True)
    assert "/robosight/arm/joint_states" not in read_all(path)
    (tmp_path / "notabag").mkdir()
    (tmp_path / "notabag" / "keep.txt").write_text("x")
    with pytest.raises(Exception, match="not a ROS 2 bag"):
        RosBagSink(tmp_path / "notabag", overwrite=True)
    sink = RosBagSink(tmp_path / "dropped")
    sink.write(FRAMES[0], result(0))
    sink.discard()
    RosBagSink(tmp_path / "empty").close()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notabag", "run"]
