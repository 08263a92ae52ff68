"""Damaged bags are one clear line: a message count that metadata.yaml or an mcap summary gets wrong
(negative, absurd, not a number), a CameraInfo whose bytes do not deserialize, and a metadata.yaml whose
YAML error spans lines. Checked through the library (the exception type) and the CLI (``robosight bag
info`` and a command that reads the frames: exit 2, one line on stderr, no traceback). Bags are written by
rosbags' own Writer and damaged here; the real ROS 1 bag of ../shared is damaged in a copy."""

from __future__ import annotations

import struct
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from ros_bag_helpers import REAL_BAGS, STORE, hdr, needs_real_bags
from rosbags.rosbag2 import StoragePlugin, Writer

from robosight.cli import main
from robosight.errors import InputError
from robosight.io.ros.bag_source import MAX_BAG_MESSAGES, BagSource
from robosight.io.ros.info import bag_info

IMAGE_TOPIC, INFO_TOPIC = "/cam/image/compressed", "/cam/camera_info"
COMPRESSED, CAMERA_INFO = "sensor_msgs/msg/CompressedImage", "sensor_msgs/msg/CameraInfo"


def _png(t_ns: int):
    pixels = np.random.default_rng(t_ns).integers(0, 256, (12, 16, 3), dtype=np.uint8)
    return STORE.types[COMPRESSED](header=hdr(t_ns), format="png", data=cv2.imencode(".png", pixels)[1].reshape(-1))


def _camera_info():
    roi = STORE.types["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    return STORE.types[CAMERA_INFO](
        header=hdr(1), height=12, width=16, distortion_model="plumb_bob", d=np.zeros(5),
        k=np.array([20.0, 0, 8, 0, 20, 6, 0, 0, 1]), r=np.eye(3).reshape(9), p=np.zeros(12), binning_x=0,
        binning_y=0, roi=roi)


def _bag(path: Path, camera_info_bytes: bytes | None = None) -> Path:
    """A ROS 2 mcap bag folder: one CameraInfo (``camera_info_bytes`` if given, else a sound one) and three
    PNG CompressedImages on the camera's image topic."""
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        info = writer.add_connection(INFO_TOPIC, CAMERA_INFO, typestore=STORE)
        image = writer.add_connection(IMAGE_TOPIC, COMPRESSED, typestore=STORE)
        sound = STORE.serialize_cdr(_camera_info(), CAMERA_INFO)
        writer.write(info, 1, bytes(sound) if camera_info_bytes is None else camera_info_bytes)
        for t in (2, 3, 4):
            writer.write(image, t, bytes(STORE.serialize_cdr(_png(t), COMPRESSED)))
    return path


KEEP = object()


def _edit_metadata(bag: Path, total: object = KEEP, topic: object = KEEP) -> Path:
    """Set metadata.yaml's ``message_count`` (``total``) and the image topic's count (``topic``)."""
    meta_path = bag / "metadata.yaml"
    meta = yaml.safe_load(meta_path.read_text())
    info = meta["rosbag2_bagfile_information"]
    if total is not KEEP:
        info["message_count"] = total
    for entry in info["topics_with_message_count"]:
        if topic is not KEEP and entry["topic_metadata"]["name"] == IMAGE_TOPIC:
            entry["message_count"] = topic
    meta_path.write_text(yaml.safe_dump(meta))
    return bag


def _mcap_claiming(bag: Path, out: Path, count: int) -> Path:
    """A copy at ``out`` of the bag's .mcap file whose summary Statistics record claims ``count`` messages in
    all and on every channel (the MCAP spec: op 0x0B; message_count u64, then 42 bytes in, a u32-sized
    map of u16 channel id -> u64 count)."""
    data = bytearray(next(bag.glob("*.mcap")).read_bytes())
    (pos,) = struct.unpack_from("<Q", data, len(data) - 37 + 9)  # the footer's summary_start
    while pos < len(data) - 37:
        op, length = data[pos], struct.unpack_from("<Q", data, pos + 1)[0]
        if op == 0x0B:
            body = pos + 9
            struct.pack_into("<Q", data, body, count)
            (map_len,) = struct.unpack_from("<I", data, body + 42)
            for k in range(map_len // 10):
                struct.pack_into("<Q", data, body + 42 + 4 + 10 * k + 2, count)
        pos += 9 + length
    out.write_bytes(bytes(data))
    return out


def _one_error_line(capsys) -> str:
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err and captured.err.count("\n") == 1, captured.err
    assert captured.err.startswith("robosight: error: ")
    return captured.err


def _reads_frames(source: str, out: Path) -> int:
    return main(["detect", source, "--model", "color:red", "--out", str(out), "--no-progress"])


DAMAGED_COUNTS = {  # id: (damage, the count the refusal names)
    "negative total": (lambda b, tmp: _edit_metadata(b, total=-5), "-5"),
    "negative topic": (lambda b, tmp: _edit_metadata(b, topic=-3), "-3"),
    "absurd topic": (lambda b, tmp: _edit_metadata(b, topic=10**30), str(10**30)),
    "absurd total": (lambda b, tmp: _edit_metadata(b, total=MAX_BAG_MESSAGES + 1), str(MAX_BAG_MESSAGES + 1)),
    "text topic": (lambda b, tmp: _edit_metadata(b, topic="many"), "'many'"),
    "null total": (lambda b, tmp: _edit_metadata(b, total=None), "None"),
    "fraction topic": (lambda b, tmp: _edit_metadata(b, topic=2.5), "2.5"),
    "mcap summary": (lambda b, tmp: _mcap_claiming(b, tmp / "bare.mcap", 2**64 - 5), str(2**64 - 5)),
}


@pytest.mark.parametrize("damage", sorted(DAMAGED_COUNTS))
def test_a_bag_claiming_an_impossible_message_count_is_refused_by_the_library(tmp_path, damage):
    edit, claimed = DAMAGED_COUNTS[damage]
    bag = edit(_bag(tmp_path / "bag"), tmp_path)
    with pytest.raises(InputError, match=rf"bag .*claims {claimed} messages") as info_error:
        bag_info(bag)
    with pytest.raises(InputError, match=rf"bag .*claims {claimed} messages"):
        BagSource(bag)
    assert "\n" not in str(info_error.value)


@pytest.mark.parametrize("damage", sorted(DAMAGED_COUNTS))
def test_a_bag_claiming_an_impossible_message_count_is_one_line_and_exit_2(tmp_path, capsys, damage):
    edit, claimed = DAMAGED_COUNTS[damage]
    bag = edit(_bag(tmp_path / "bag"), tmp_path)
    assert main(["bag", "info", str(bag)]) == 2
    assert f"claims {claimed} messages" in _one_error_line(capsys)
    assert _reads_frames(f"bag:{bag}", tmp_path / "out") == 2
    assert f"claims {claimed} messages" in _one_error_line(capsys)


def test_the_largest_plausible_count_is_not_refused(tmp_path):
    """The limit refuses damage, not big bags: MAX_BAG_MESSAGES itself is a count a bag may claim."""
    bag = _edit_metadata(_bag(tmp_path / "bag"), topic=MAX_BAG_MESSAGES)
    assert bag_info(bag).topic(IMAGE_TOPIC).count == MAX_BAG_MESSAGES


def test_a_camera_info_that_does_not_deserialize_is_one_line_when_reading_frames(tmp_path, capsys):
    sound = bytes(STORE.serialize_cdr(_camera_info(), CAMERA_INFO))
    bag = _bag(tmp_path / "bag", camera_info_bytes=sound[:40])  # cut inside the header's frame_id
    with pytest.raises(InputError, match=f"the CameraInfo on {INFO_TOPIC} cannot be read"):
        BagSource(bag)
    assert _reads_frames(f"bag:{bag}", tmp_path / "out") == 2
    assert f"CameraInfo on {INFO_TOPIC} cannot be read" in _one_error_line(capsys)
    # `bag info` still summarizes the bag: the CameraInfo's size is unknown, the image's is read
    assert bag_info(bag).topic(INFO_TOPIC).width is None and bag_info(bag).topic(IMAGE_TOPIC).size == "16x12"
    assert main(["bag", "info", str(bag)]) == 0
    captured = capsys.readouterr()
    rows = {line.split()[0]: line.split()[1:] for line in captured.out.splitlines()[2:]}
    assert captured.err == "" and rows[INFO_TOPIC] == [CAMERA_INFO, "1"] and rows[IMAGE_TOPIC][2] == "16x12"


@needs_real_bags
def test_a_copy_of_the_real_ros1_bag_with_a_corrupt_camera_info_is_one_line(tmp_path, capsys):
    data = bytearray((REAL_BAGS / "aruco_marker.bag").read_bytes())
    model = b"\t\x00\x00\x00plumb_bob"  # the CameraInfo's distortion_model; its D array's length follows
    assert data.count(model) == 1
    at = data.index(model) + len(model)
    data[at:at + 4] = struct.pack("<I", 0x7FFFFFF0)
    bag = tmp_path / "corrupt_camera_info.bag"
    bag.write_bytes(bytes(data))
    with pytest.raises(InputError, match="the CameraInfo on /raspicam_node/camera_info cannot be read"):
        BagSource(bag)
    code = main(["markers", "detect", f"bag:{bag}", "--dict", "5x5_1000", "--marker-mm", "145",
                 "--out", str(tmp_path / "out"), "--no-progress"])
    assert code == 2
    assert "CameraInfo on /raspicam_node/camera_info cannot be read" in _one_error_line(capsys)


BROKEN_YAML = """rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  message_count: [4
  duration: {nanoseconds: 2
"""


def test_a_metadata_yaml_error_spanning_lines_is_one_line(tmp_path, capsys):
    bag = _bag(tmp_path / "bag")
    (bag / "metadata.yaml").write_text(BROKEN_YAML)
    with pytest.raises(InputError, match="metadata.yaml") as info_error:
        bag_info(bag)
    assert "\n" not in str(info_error.value) and "line 4" in str(info_error.value)
    with pytest.raises(InputError, match="metadata.yaml"):
        BagSource(bag)
    assert main(["bag", "info", str(bag)]) == 2
    assert "metadata.yaml" in _one_error_line(capsys)
    assert _reads_frames(f"bag:{bag}", tmp_path / "out") == 2
    assert "metadata.yaml" in _one_error_line(capsys)


def test_an_mcap_file_that_is_not_a_ros_bag_is_named_as_such(tmp_path):
    writer_module = pytest.importorskip("mcap.writer")
    path = tmp_path / "scene.mcap"
    with open(path, "wb") as f:
        w = writer_module.Writer(f)
        w.start(profile="", library="test")
        w.finish()
    with pytest.raises(InputError, match=r"an MCAP file but not a ROS bag \(its profile is ''.*open it in Foxglove"):
        bag_info(path)
