"""`robosight bench bag` and `robosight bench dds`: small runs that check the tables hold what was
measured (counts that must match), never how fast anything was."""

from __future__ import annotations

import pytest

from robosight.cli import main


def test_bench_bag_reads_every_image_with_both_readers(tmp_path, capsys):
    pytest.importorskip("rosbags", reason="the ros extra is not installed")
    from robosight.bench.ros import format_bag_report, run_bag_bench

    rep = run_bag_bench(n_images=12, width=64, height=48, repeat=1)
    assert set(rep.speeds) == {"raw", "jpeg"}
    for s in rep.speeds.values():
        assert s.n_images == 12 and s.ours_images_per_s > 0 and s.baseline_images_per_s > 0
    text = format_bag_report(rep)
    assert "sensor_msgs/Image bgr8" in text and "CompressedImage jpeg" in text
    out = tmp_path / "bag.md"
    assert main(["bench", "bag", "--images", "10", "--repeat", "1", "--out", str(out)]) == 0
    assert out.read_text().startswith("# ROS bag reading")


def test_bench_dds_delivers_every_reliable_message(tmp_path):
    pytest.importorskip("cyclonedds", reason="the dds extra is not installed")
    out = tmp_path / "dds.md"
    assert main(["bench", "dds", "--rate", "20", "--duration", "1", "--count", "40", "--domain", "117",
                 "--out", str(out)]) == 0
    rows = [line for line in out.read_text().splitlines() if line.startswith("| unpaced")]
    cells = [c.strip() for c in rows[0].split("|")]
    assert cells[2] == "40" and cells[3] == "40" and cells[4] == "0"  # sent, received, lost (keep-all)


@pytest.mark.parametrize("args, message", [
    (["bench", "dds", "--rate", "0"], "--rate and --duration"),
    (["bench", "dds", "--domain", "400"], "--domain"),
    (["bench", "bag", "--images", "3"], "--images must be >= 10"),
])
def test_bench_ros_flags_are_checked(capsys, args, message):
    assert main(args) == 2
    assert message in capsys.readouterr().err
