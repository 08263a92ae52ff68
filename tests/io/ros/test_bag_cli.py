"""`robosight bag info`: topics, types and counts of a bag; a missing path is one line and exit 2."""

from __future__ import annotations

import numpy as np
from ros_bag_helpers import REAL_BAGS, STORE, hdr, needs_real_bags, write_bag

from robosight.cli import main


@needs_real_bags
def test_info_on_the_real_bags_lists_topics_types_and_counts(capsys):
    assert main(["bag", "info", str(REAL_BAGS / "aruco_images.bag")]) == 0
    out = capsys.readouterr().out
    assert "ros1, 16 messages, 0.856 s" in out
    lines = {line.split()[0]: line.split() for line in out.splitlines()[2:]}
    assert lines["/raspicam_node/camera_info"][1:4] == ["sensor_msgs/msg/CameraInfo", "15", "1280x960"]
    assert lines["/raspicam_node/image/compressed"][1:4] == ["sensor_msgs/msg/CompressedImage", "1", "1280x960"]
    assert main(["bag", "info", str(REAL_BAGS / "aruco_marker.bag")]) == 0
    assert "1280x720" in capsys.readouterr().out


def test_info_on_a_ros2_bag_gives_raw_image_size_and_encoding(tmp_path, capsys):
    img = np.zeros((6, 8), np.uint16)
    msg = STORE.types["sensor_msgs/msg/Image"](header=hdr(5), height=6, width=8, encoding="16UC1", is_bigendian=0,
                                               step=16, data=img.view(np.uint8).reshape(-1))
    path = write_bag(tmp_path / "b", [("/depth", "sensor_msgs/msg/Image", t, msg) for t in (1, 2, 3)], "sqlite3")
    assert main(["bag", "info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "sqlite3, 3 messages" in out and out.splitlines()[-1].split() == ["/depth", "sensor_msgs/msg/Image", "3", "8x6", "16UC1"]


def test_a_missing_bag_is_one_line_and_exit_2(tmp_path, capsys):
    assert main(["bag", "info", str(tmp_path / "nope.bag")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("robosight: error: bag not found") and "Traceback" not in err
