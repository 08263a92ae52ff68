"""The Foxglove sinks against independent readers: the ``mcap`` package's reader for the file (messages
decoded with the protobuf schema stored in the file) and a ``websockets`` client speaking Foxglove's
WebSocket protocol (``foxglove.sdk.v1``) to the live server, on loopback, every wait bounded."""

from __future__ import annotations

import asyncio
import base64
import json
import socket
import struct
import time
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

pytest.importorskip("foxglove")
pytest.importorskip("google.protobuf")
pytest.importorskip("mcap")
websockets = pytest.importorskip("websockets")

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from robosight.camera import CameraModel  # noqa: E402
from robosight.errors import InputError  # noqa: E402
from robosight.files import OutputExistsError  # noqa: E402
from robosight.frames import Frame, Result  # noqa: E402
from robosight.geometry import Transform  # noqa: E402
from robosight.io.ros.foxglove_scene import PIXEL_ORIGIN_SHIFT_PX, FoxgloveTopics  # noqa: E402
from robosight.io.ros.foxglove_sinks import FoxgloveLiveSink, FoxgloveMcapSink  # noqa: E402
from robosight.markers.detect import MarkerDetections  # noqa: E402
from robosight.markers.pose import MarkerPose, marker_object_points  # noqa: E402

CAMERA = CameraModel.from_intrinsics(500.0, 502.0, 160.0, 118.0, 320, 240, dist=(-0.1, 0.02, 0.0, 0.0, 0.0))
TOPICS = FoxgloveTopics()
SCHEMAS = {TOPICS.calibration: "foxglove.CameraCalibration", TOPICS.transforms: "foxglove.FrameTransforms",
           TOPICS.annotations: "foxglove.ImageAnnotations", TOPICS.scene: "foxglove.SceneUpdate",
           TOPICS.image: "foxglove.CompressedImage"}
TIMEOUT_S = 10.0


def decoder(schema_name: str, descriptor_set: bytes):
    """The protobuf message class of ``schema_name`` from a serialized FileDescriptorSet."""
    pool = descriptor_pool.DescriptorPool()
    for f in descriptor_pb2.FileDescriptorSet.FromString(descriptor_set).file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema_name))


def make_frame(i: int) -> tuple[Frame, Result, Transform]:
    """Frame ``i``: one marker (id 5, side 5 cm) at a pose that moves with ``i``; image with a bright square."""
    T = Transform.from_rpy(np.pi + 0.1 * i, 0.2, 0.05 * i, (0.02 * i, -0.01, 0.4 + 0.01 * i))
    corners = CAMERA.project(T.apply(marker_object_points(0.05)))
    image = np.full((240, 320, 3), 40, np.uint8)
    cv2.rectangle(image, (40 + 10 * i, 50), (120 + 10 * i, 130), (30, 200, 250), -1)
    result = Result(markers=MarkerDetections(np.array([5]), corners[None]),
                    marker_poses=[MarkerPose(5, T, 0.1, False, detection_index=0)])
    return Frame(image, 0.5 + 0.1 * i, i, CAMERA), result, T


def _check_transform(tf, T: Transform) -> None:
    (t,) = tf.transforms
    assert (t.parent_frame_id, t.child_frame_id) == ("camera", "marker_5")
    np.testing.assert_allclose([t.translation.x, t.translation.y, t.translation.z], T.translation, atol=1e-6)
    q = t.rotation
    np.testing.assert_allclose(Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix(), T.rotation, atol=1e-6)


def _read_mcap(path):
    """{topic: [(log_time, decoded message)]} and {topic: schema name} as the mcap reader sees the file."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        by_topic: dict[str, list] = {ch.topic: [] for ch in summary.channels.values()}
        names = {ch.topic: summary.schemas[ch.schema_id].name for ch in summary.channels.values()}
        classes = {}
        for schema, channel, message in reader.iter_messages():
            assert schema.encoding == "protobuf" and channel.message_encoding == "protobuf"
            cls = classes.setdefault(schema.id, decoder(schema.name, schema.data))
            by_topic[channel.topic].append((message.log_time, cls.FromString(message.data)))
    return by_topic, names


# ----- MCAP ----------------------------------------------------------------------------------------------
def test_mcap_holds_every_frame_with_foxglove_schemas(tmp_path):
    path = tmp_path / "run.mcap"
    sink = FoxgloveMcapSink(path)
    frames = [make_frame(i) for i in range(4)]
    for frame, result, _ in frames:
        sink.write(frame, result)
    sink.close()
    assert sink.written == [path] and sink.count == 4
    messages, names = _read_mcap(path)
    for topic, schema in SCHEMAS.items():
        assert names[topic] == schema
        assert len(messages[topic]) == len(frames), topic
        assert [t for t, _ in messages[topic]] == [round(f.t * 1e9) for f, _, _ in frames]
    assert TOPICS.joints not in names  # no arm in these frames: the SDK writes no channel without messages
    for k, (frame, result, T) in enumerate(frames):
        _check_transform(messages[TOPICS.transforms][k][1], T)
        (poly,) = messages[TOPICS.annotations][k][1].points
        np.testing.assert_allclose([[p.x, p.y] for p in poly.points], result.markers.corners[0] + PIXEL_ORIGIN_SHIFT_PX)
        cal = messages[TOPICS.calibration][k][1]
        np.testing.assert_array_equal(np.reshape(cal.K, (3, 3)), CAMERA.K)
        img = messages[TOPICS.image][k][1]
        back = cv2.imdecode(np.frombuffer(img.data, np.uint8), cv2.IMREAD_COLOR)
        assert img.format == "jpeg" and np.abs(back.astype(int) - frame.image).mean() < 2.0
        assert messages[TOPICS.scene][k][1].entities[0].id == "marker_5"


def test_mcap_is_published_only_on_close(tmp_path):
    path = tmp_path / "run.mcap"
    sink = FoxgloveMcapSink(path)
    frame, result, _ = make_frame(0)
    sink.write(frame, result)
    assert not path.exists()
    (tmp,) = [p for p in tmp_path.iterdir()]
    assert tmp.name.startswith(".run.")  # a hidden sibling, same folder
    sink.close()
    assert [p.name for p in tmp_path.iterdir()] == ["run.mcap"]


def test_existing_mcap_is_refused_unless_overwrite(tmp_path):
    path = tmp_path / "run.mcap"
    path.write_bytes(b"old")
    with pytest.raises(OutputExistsError):
        FoxgloveMcapSink(path)
    assert path.read_bytes() == b"old"
    sink = FoxgloveMcapSink(path, overwrite=True)
    frame, result, _ = make_frame(1)
    sink.write(frame, result)
    sink.close()
    messages, _ = _read_mcap(path)
    assert len(messages[TOPICS.image]) == 1


def test_mcap_that_appeared_meanwhile_is_not_replaced(tmp_path):
    path = tmp_path / "run.mcap"
    sink = FoxgloveMcapSink(path)
    frame, result, _ = make_frame(0)
    sink.write(frame, result)
    path.write_bytes(b"someone else's")
    with pytest.raises(OutputExistsError):
        sink.close()
    assert path.read_bytes() == b"someone else's"
    assert [p.name for p in tmp_path.iterdir()] == ["run.mcap"]


def test_discard_and_an_empty_run_leave_no_file(tmp_path):
    path = tmp_path / "run.mcap"
    sink = FoxgloveMcapSink(path)
    frame, result, _ = make_frame(0)
    sink.write(frame, result)
    sink.discard()
    empty = FoxgloveMcapSink(tmp_path / "empty.mcap")
    empty.close()
    assert list(tmp_path.iterdir()) == [] and empty.written == []


def test_arm_joints_go_into_the_mcap(tmp_path):
    path = tmp_path / "arm.mcap"
    sink = FoxgloveMcapSink(path)
    q = [np.array([0.1, -0.4]), np.array([0.2, np.nan])]
    for i, qi in enumerate(q):
        arm = SimpleNamespace(T_cam_base=Transform.from_rpy(0.1 * i, 0, 0, (0, 0, 1)), T_base_links=None,
                              T_base_end=None, q=qi, joint_names=("j1", "j2"))
        sink.write(Frame(None, float(i), i, CAMERA), Result(arm=arm))
    sink.close()
    messages, names = _read_mcap(path)
    assert names[TOPICS.joints] == "foxglove.JointStates" and TOPICS.image not in names  # frames without pixels
    got = [[j.position if j.HasField("position") else None for j in m.joints] for _, m in messages[TOPICS.joints]]
    assert got == [pytest.approx([0.1, -0.4]), [pytest.approx(0.2), None]]
    assert [m.transforms[0].child_frame_id for _, m in messages[TOPICS.transforms]] == ["arm_base", "arm_base"]


def test_annotated_image_goes_into_the_mcap(tmp_path):
    path = tmp_path / "run.mcap"
    sink = FoxgloveMcapSink(path, annotate=lambda f, r: np.zeros_like(f.image))
    frame, result, _ = make_frame(0)
    sink.write(frame, result)
    sink.close()
    messages, _ = _read_mcap(path)
    back = cv2.imdecode(np.frombuffer(messages[TOPICS.image][0][1].data, np.uint8), cv2.IMREAD_COLOR)
    assert back.max() <= 2


# ----- live server ---------------------------------------------------------------------------------------
async def _advertised(ws, n: int) -> dict[int, dict]:
    """The first ``n`` channels the server advertises, by channel id."""
    channels: dict[int, dict] = {}
    while len(channels) < n:
        msg = await asyncio.wait_for(ws.recv(), TIMEOUT_S)
        if isinstance(msg, str) and json.loads(msg)["op"] == "advertise":
            channels.update({c["id"]: c for c in json.loads(msg)["channels"]})
    return channels


async def _wait_for(predicate) -> None:
    deadline = time.monotonic() + TIMEOUT_S
    while not predicate():
        assert time.monotonic() < deadline, "the server did not see the subscription"
        await asyncio.sleep(0.01)


async def _live_session(sink: FoxgloveLiveSink, frames) -> tuple[dict[str, list], dict[int, dict]]:
    async with websockets.connect(sink.url, subprotocols=["foxglove.sdk.v1"], max_size=None,
                                  open_timeout=TIMEOUT_S, close_timeout=TIMEOUT_S) as ws:
        assert ws.subprotocol == "foxglove.sdk.v1"
        info = json.loads(await asyncio.wait_for(ws.recv(), TIMEOUT_S))
        assert info["op"] == "serverInfo" and info["name"] == "robosight"
        channels = await _advertised(ws, 6)
        sink.write(*make_frame(0)[:2])  # before anyone subscribed: not sent
        subs = [{"id": 100 + k, "channelId": cid} for k, cid in enumerate(sorted(channels))]
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
        topics = {c["topic"] for c in channels.values()}
        await _wait_for(lambda: sink.subscribed_topics == topics)
        assert sink.has_subscribers
        for frame, result, _ in frames:
            sink.write(frame, result)
        by_sub = {s["id"]: channels[s["channelId"]] for s in subs}
        received: dict[str, list] = {c["topic"]: [] for c in channels.values()}
        order = []
        expected = len(frames) * 5  # every topic but the joints (no arm)
        while len(order) < expected:
            msg = await asyncio.wait_for(ws.recv(), TIMEOUT_S)
            if isinstance(msg, bytes) and msg[0] == 0x01:  # message data: sub id, log time, payload
                sub_id, log_time = struct.unpack_from("<IQ", msg, 1)
                received[by_sub[sub_id]["topic"]].append((log_time, msg[13:]))
                order.append(by_sub[sub_id]["topic"])
        # small messages first, the image last, frame by frame
        assert order == [TOPICS.calibration, TOPICS.transforms, TOPICS.annotations, TOPICS.scene, TOPICS.image] * len(frames)
        sink.close()
        with pytest.raises(websockets.ConnectionClosed):
            while True:  # whatever is still queued, then the close
                await asyncio.wait_for(ws.recv(), TIMEOUT_S)
    return received, channels


def test_live_client_subscribes_and_receives_frames_written_after():
    sink = FoxgloveLiveSink()
    try:
        assert sink.host == "127.0.0.1" and sink.port > 0
        frames = [make_frame(i) for i in range(3)]
        received, channels = asyncio.run(asyncio.wait_for(_live_session(sink, frames), 60))
    finally:
        sink.close()
    assert sink.count == 4 and sink.sent == 3
    by_topic = {c["topic"]: c for c in channels.values()}
    for topic, schema in SCHEMAS.items():
        assert by_topic[topic]["schemaName"] == schema and by_topic[topic]["encoding"] == "protobuf"
        assert len(received[topic]) == len(frames), topic
    tf_channel = by_topic[TOPICS.transforms]
    cls = decoder(tf_channel["schemaName"], base64.b64decode(tf_channel["schema"]))
    for (log_time, payload), (_, _, T) in zip(received[TOPICS.transforms], frames):
        tf = cls.FromString(payload)
        _check_transform(tf, T)
        stamp = tf.transforms[0].timestamp
        assert stamp.seconds * 1_000_000_000 + stamp.nanos == log_time  # one wall-clock stamp per frame


def test_close_stops_the_server():
    sink = FoxgloveLiveSink(host="localhost")
    port = sink.port
    sink.close()
    sink.close()  # idempotent
    assert not sink.has_subscribers and sink.subscribed_topics == frozenset()
    with socket.socket() as s:
        s.settimeout(TIMEOUT_S)
        with pytest.raises(OSError):
            s.connect(("127.0.0.1", port))


@pytest.mark.parametrize("host", ["0.0.0.0", "192.168.1.20", "example.com", ""])
def test_non_loopback_host_is_refused_without_allow_remote(host):
    with pytest.raises(InputError, match="allow_remote"):
        FoxgloveLiveSink(host=host)


def test_busy_port_is_an_input_error():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        with pytest.raises(InputError, match="cannot start"):
            FoxgloveLiveSink(port=s.getsockname()[1])
