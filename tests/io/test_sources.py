"""Sources read what was written, in order, with the right clock; bad inputs are clear errors."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from robosight.errors import InputError
from robosight.io import CameraSource, ImageFolderSource, SyntheticSource, VideoSource, pose_record
from robosight.pipeline import run_pipeline
from robosight.synth import demo_scene


def _levels_video(path, levels, fps=20.0, size=(64, 48)):
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, size)
    for level in levels:
        w.write(np.full((size[1], size[0], 3), level, np.uint8))
    w.release()


LEVELS = [10, 60, 110, 160, 210, 250]


def test_video_source_yields_every_frame_in_order_with_file_timestamps(tmp_path):
    path = tmp_path / "v.avi"
    _levels_video(path, LEVELS, fps=20.0)
    src = VideoSource(path)
    frames = list(src)
    src.close()
    assert [f.index for f in frames] == list(range(len(LEVELS)))
    assert [f.t for f in frames] == pytest.approx([i / 20.0 for i in range(len(LEVELS))])
    assert np.allclose([f.image.mean() for f in frames], LEVELS, atol=3)
    assert all(f.image.shape == (48, 64, 3) and f.image.dtype == np.uint8 for f in frames)


def test_camera_source_reads_a_device_path_with_a_monotonic_clock(tmp_path):
    """No camera here: a video file stands in for the device through the same OpenCV capture path."""
    path = tmp_path / "v.avi"
    _levels_video(path, LEVELS)
    src = CameraSource(str(path))
    frames = list(src)
    src.close()
    assert np.allclose([f.image.mean() for f in frames], LEVELS, atol=3)
    ts = [f.t for f in frames]
    assert ts[0] == 0.0 and all(b >= a for a, b in zip(ts, ts[1:]))


def test_image_folder_source_is_sorted_and_counts_unreadable_files(tmp_path):
    for i, level in enumerate([30, 90, 150]):
        cv2.imwrite(str(tmp_path / f"img_{i:02d}.png"), np.full((20, 30), level, np.uint8))
    (tmp_path / "img_01b.jpg").write_bytes(b"not a jpeg")
    (tmp_path / "notes.txt").write_text("ignored")
    src = ImageFolderSource(tmp_path, fps=2.0)
    frames = list(src)
    assert [f.source.rsplit("/", 1)[-1] for f in frames] == ["img_00.png", "img_01.png", "img_01b.jpg", "img_02.png"]
    assert frames[2].image is None
    assert frames[1].image.shape == (20, 30, 3) and frames[1].image.mean() == 90
    assert [f.t for f in frames] == [0.0, 0.5, 1.0, 1.5]
    stats = run_pipeline(ImageFolderSource(tmp_path), [], [])
    assert stats.frames_processed == 3 and stats.frames_skipped == 1
    (reason,) = stats.skip_reasons  # the reader's own reason, without the file name
    assert "not a readable image" in reason and "img_01b" not in reason


@pytest.mark.parametrize(
    "make",
    [
        lambda p: VideoSource(p / "missing.mp4"),
        lambda p: ImageFolderSource(p / "missing"),
        lambda p: ImageFolderSource(p),  # exists, but holds no images
        lambda p: CameraSource(str(p / "no-such-device")),
    ],
    ids=["video", "folder", "empty-folder", "camera"],
)
def test_missing_inputs_are_clear_input_errors(tmp_path, make):
    with pytest.raises(InputError):
        make(tmp_path)


def test_corrupt_video_file_is_a_clear_input_error(tmp_path):
    path = tmp_path / "bad.mp4"
    path.write_bytes(b"\x00" * 1000)
    with pytest.raises(InputError):
        VideoSource(path)


def test_synthetic_source_carries_ground_truth_and_the_camera():
    scene = demo_scene(duration_s=0.3, fps=10)
    frames = list(SyntheticSource(scene))
    assert len(frames) == 3
    assert frames[0].camera is scene.camera
    assert {t.marker_id for t in frames[0].truth} >= {3, 17, 42, 101, 230}
    assert frames[2].t == pytest.approx(0.2)


def test_pose_record_is_json_with_units_named_in_the_keys():
    from robosight.frames import Frame, Result
    from robosight.geometry import Transform
    from robosight.markers import MarkerDetections
    from robosight.markers.pose import MarkerPose

    T = Transform.from_rpy(np.radians(10), np.radians(-20), np.radians(30), (0.1, 0.2, 0.9))
    result = Result(
        markers=MarkerDetections(np.array([5]), np.zeros((1, 4, 2))),
        marker_poses=[MarkerPose(5, T, 0.12, False)],
    )
    rec = pose_record(Frame(None, 1.5, 45, source="img.png"), result)
    (m,) = rec["markers"]  # the hand-built pose (no detection_index) is matched to the only row of its id
    assert m["id"] == 5 and m["corners_px"] == np.zeros((4, 2)).tolist()
    assert rec["t"] == 1.5 and rec["index"] == 45 and rec["source"] == "img.png"
    assert np.allclose(m["T_cam_marker"], T.matrix)
    assert np.allclose(m["xyz_m"], [0.1, 0.2, 0.9])
    assert np.allclose(m["rpy_deg"], [10, -20, 30])
    assert np.allclose(Transform.from_quaternion(m["quat_xyzw"], m["xyz_m"]).matrix, T.matrix, atol=1e-8)
    assert m["reprojection_error_px"] == 0.12
