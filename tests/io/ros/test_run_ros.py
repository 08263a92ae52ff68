"""`robosight run` with ROS at both ends: a bag as the source (its CameraInfo as the camera) and a ROS 2
bag as a sink. The input bag is written by rosbags' own Writer with rosbags' own types from rendered
frames with known marker poses; the output bag is read back by rosbags' AnyReader."""

from __future__ import annotations

import json

import numpy as np
import pytest
from ros_bag_helpers import REAL_BAGS, STORE, hdr, needs_real_bags, write_bag

from robosight.cli import main
from robosight.io import SyntheticSource
from robosight.synth import demo_scene

AnyReader = pytest.importorskip("rosbags.highlevel").AnyReader


def _camera_info(cam, t_ns: int):
    K = cam.K.ravel().tolist()
    return STORE.types["sensor_msgs/msg/CameraInfo"](
        header=hdr(t_ns), height=cam.height, width=cam.width, distortion_model="plumb_bob",
        d=np.asarray(cam.dist, np.float64).ravel()[:5], k=np.array(K), r=np.eye(3).ravel(),
        p=np.hstack([cam.K, np.zeros((3, 1))]).ravel(),
        binning_x=0, binning_y=0,
        roi=STORE.types["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0,
                                                             do_rectify=False))


@pytest.fixture(scope="module")
def marker_bag(tmp_path_factory):
    """A ROS 2 mcap bag of 6 demo frames (bgr8 Image + CameraInfo), and the frames' truth."""
    scene = demo_scene(duration_s=0.6, fps=10.0, seed=3)
    messages, truth = [], []
    for frame in SyntheticSource(scene):
        t_ns = 1_700_000_000_000_000_000 + int(round(frame.t * 1e9))
        h, w = frame.image.shape[:2]
        img = STORE.types["sensor_msgs/msg/Image"](header=hdr(t_ns), height=h, width=w, encoding="bgr8",
                                                   is_bigendian=0, step=3 * w, data=frame.image.ravel())
        messages.append(("/cam/camera_info", "sensor_msgs/msg/CameraInfo", t_ns, _camera_info(scene.camera, t_ns)))
        messages.append(("/cam/image_raw", "sensor_msgs/msg/Image", t_ns, img))
        truth.append({tt.marker_id: tt for tt in frame.truth if tt.in_view and tt.visible_fraction > 0.99})
    path = write_bag(tmp_path_factory.mktemp("rosin") / "in_bag", messages)
    return path, truth


def test_run_reads_a_bag_and_writes_poses_to_records_and_a_ros2_bag(marker_bag, tmp_path):
    bag, truth = marker_bag
    config = tmp_path / "p.yaml"
    out = tmp_path / "out"
    config.write_text(json.dumps({
        "source": {"input": f"bag:{bag}"},  # no camera file: the bag's CameraInfo
        "stages": [{"type": "markers", "marker_length_m": 0.05}],
        "sinks": [{"type": "records", "path": str(out / "poses.jsonl")},
                  {"type": "bag", "path": str(out / "result_bag"), "record": ["marker_poses", "tf", "camera_info"]}],
    }))
    assert main(["run", str(config), "--no-progress"]) == 0
    lines = [json.loads(x) for x in (out / "poses.jsonl").read_text().splitlines()]
    recs = lines[1:]
    assert len(recs) == len(truth) == 6
    solved = 0
    for rec, tr in zip(recs, truth):
        assert rec["t"] == pytest.approx(1_700_000_000 + rec["index"] / 10.0, abs=1e-6)  # header stamps
        for m in rec["markers"]:
            if "xyz_m" in m and m["id"] in tr:
                err = np.linalg.norm(np.subtract(m["xyz_m"], tr[m["id"]].T_cam_target.translation))
                assert err < 0.02 * tr[m["id"]].distance_m  # against the render's truth
                solved += 1
    assert solved >= 12
    # The ROS 2 bag holds the same poses (PoseStamped per marker) and the camera.
    with AnyReader([out / "result_bag"]) as reader:
        topics = {c.topic: c.msgtype for c in reader.connections}
        poses = {}
        for conn, _t_ns, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.msgtype == "geometry_msgs/msg/PoseStamped":
                poses[(conn.topic, msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)] = msg.pose.position
            if conn.msgtype == "sensor_msgs/msg/CameraInfo":
                cam_k = np.asarray(msg.k).reshape(3, 3)
    assert "/tf" in topics and any(t.endswith("/pose") for t in topics)
    assert np.allclose(cam_k, demo_scene(duration_s=0.6, fps=10.0, seed=3).camera.K)
    checked = 0
    for rec in recs:
        t_ns = 1_700_000_000_000_000_000 + rec["index"] * 100_000_000
        for m in rec["markers"]:
            if "xyz_m" in m:
                p = poses[(f"/robosight/markers/marker_{m['id']}/pose", t_ns)]
                assert np.allclose([p.x, p.y, p.z], m["xyz_m"], atol=1e-8)
                checked += 1
    assert checked >= 12


def test_run_names_the_image_topics_when_a_bag_has_none_chosen(marker_bag, tmp_path, capsys):
    bag, _ = marker_bag
    config = tmp_path / "p.yaml"
    config.write_text(json.dumps({"source": {"input": f"bag:{bag}", "topic": "/nope"},
                                  "stages": [{"type": "markers"}],
                                  "sinks": [{"type": "records", "path": str(tmp_path / "r.jsonl")}]}))
    assert main(["run", str(config), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "/nope" in err and "/cam/image_raw" in err and "Traceback" not in err
    assert not (tmp_path / "r.jsonl").exists()


@needs_real_bags
def test_markers_detect_on_the_real_ros1_bag_finds_marker_1(tmp_path):
    out = tmp_path / "o"
    code = main(["markers", "detect", f"bag:{REAL_BAGS / 'aruco_marker.bag'}", "--dict", "5x5_1000",
                 "--marker-mm", "145", "--out", str(out), "--no-progress"])
    assert code == 0
    recs = [json.loads(x) for x in (out / "poses.jsonl").read_text().splitlines()[1:]]
    assert len(recs) == 1 and [m["id"] for m in recs[0]["markers"]] == [1]
    assert recs[0]["markers"][0]["xyz_m"][2] > 0.5  # in front of the camera


def test_run_writes_a_foxglove_mcap_that_the_mcap_reader_reads(marker_bag, tmp_path):
    make_reader = pytest.importorskip("mcap.reader").make_reader
    bag, truth = marker_bag
    config = tmp_path / "p.yaml"
    config.write_text(json.dumps({"source": {"input": f"bag:{bag}"},
                                  "stages": [{"type": "markers", "marker_length_m": 0.05}],
                                  "sinks": [{"type": "mcap", "path": str(tmp_path / "scene.mcap")}]}))
    assert main(["run", str(config), "--no-progress"]) == 0
    with open(tmp_path / "scene.mcap", "rb") as f:
        reader = make_reader(f)
        schemas = {ch.topic: reader.get_summary().schemas[ch.schema_id].name
                   for ch in reader.get_summary().channels.values()}
        counts = {}
        for _, channel, _message in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    assert schemas["/tf"] == "foxglove.FrameTransforms"
    assert schemas["/camera/image/compressed"] == "foxglove.CompressedImage"
    assert counts["/camera/image/compressed"] == len(truth) == 6


@pytest.mark.parametrize("sink, message", [
    ({"type": "foxglove", "host": "0.0.0.0"}, "127.0.0.1"),
    ({"type": "foxglove", "token": "abc"}, "takes no token"),
])
def test_run_refuses_a_foxglove_server_it_cannot_protect(marker_bag, tmp_path, capsys, sink, message):
    bag, _ = marker_bag
    config = tmp_path / "p.yaml"
    config.write_text(json.dumps({"source": {"input": f"bag:{bag}"}, "stages": [{"type": "markers"}],
                                  "sinks": [sink]}))
    assert main(["run", str(config), "--no-progress"]) == 2
    assert message in capsys.readouterr().err


def test_run_locates_detections_with_the_depth_topic_of_a_bag(tmp_path):
    """A red square on a flat wall 1.5 m away (16UC1 millimetres): its 3-D centre is K^-1 of its pixel
    centre scaled to 1.5 m, analytically."""
    from robosight.camera import CameraModel

    cam = CameraModel.from_intrinsics(fx=500.0, fy=500.0, cx=159.5, cy=119.5, width=320, height=240)
    messages = []
    for i in range(3):
        t_ns = 1_000_000_000 * (i + 1)
        img = np.full((240, 320, 3), 200, np.uint8)
        img[100:140, 200:240] = (0, 0, 230)  # centre (219.5, 119.5) px
        depth = np.full((240, 320), 1500, np.uint16)
        messages += [
            ("/cam/camera_info", "sensor_msgs/msg/CameraInfo", t_ns, _camera_info(cam, t_ns)),
            ("/cam/image_raw", "sensor_msgs/msg/Image", t_ns,
             STORE.types["sensor_msgs/msg/Image"](header=hdr(t_ns), height=240, width=320, encoding="bgr8",
                                                  is_bigendian=0, step=960, data=img.ravel())),
            ("/cam/depth", "sensor_msgs/msg/Image", t_ns + 5_000_000,  # 5 ms later: paired within the slop
             STORE.types["sensor_msgs/msg/Image"](header=hdr(t_ns + 5_000_000), height=240, width=320,
                                                  encoding="16UC1", is_bigendian=0, step=640,
                                                  data=depth.view(np.uint8).ravel())),
        ]
    bag = write_bag(tmp_path / "rgbd_bag", messages)
    config = tmp_path / "p.yaml"
    config.write_text(json.dumps({
        "source": {"input": f"bag:{bag}", "topic": "/cam/image_raw", "depth_topic": "/cam/depth"},
        "stages": [{"type": "detect", "model": "color:red"}, {"type": "locate", "depth": "source"}],
        "sinks": [{"type": "records", "path": str(tmp_path / "d.jsonl")}],
    }))
    assert main(["run", str(config), "--no-progress"]) == 0
    recs = [json.loads(x) for x in (tmp_path / "d.jsonl").read_text().splitlines()[1:]]
    assert len(recs) == 3
    expected = [1.5 * (219.5 - 159.5) / 500.0, 0.0, 1.5]
    for rec in recs:
        (obj,) = rec["objects"]
        assert np.allclose(obj["position_cam_m"], expected, atol=0.01)
