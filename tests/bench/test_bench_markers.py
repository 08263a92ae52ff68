"""``robosight bench markers``: scoring by location, motion-blurred views, the crowd scene and the
crowd / video-speed / real-photo tables, and the CLI's ``--out`` convention. Tiny sizes; no timing asserts."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from robosight.bench.markers import (
    MethodRecord,
    format_crowd_report,
    format_real_photo_report,
    format_report,
    format_video_speed_report,
    match_by_location,
    run_crowd_bench,
    run_marker_bench,
    run_real_photo_bench,
    run_video_speed_bench,
    score_detections,
    write_report,
)
from robosight.bench.scenes import bench_camera, crowd_views, marker_views
from robosight.cli import main
from robosight.errors import InputError
from robosight.synth import TargetTruth
from robosight.synth.scenes import viewed_pose
from robosight.synth.targets import marker_corners_m

CHARUCO = Path(__file__).resolve().parents[3] / "shared" / "data" / "real" / "charuco"  # /work/shared/...


def _truth(camera, marker_id: int, direction, distance_m=0.8) -> TargetTruth:
    T = viewed_pose(direction, distance_m, 0.3, 0.5, 0.2)
    kp = camera.project(T.apply(marker_corners_m(0.05)))
    return TargetTruth(f"marker_{marker_id}", marker_id, T, kp, 1.0, True, distance_m, 0.3)


# ---- scoring ------------------------------------------------------------------------------------------


def test_two_detections_of_one_repeated_id_are_two_true_positives_and_a_misplaced_one_is_false():
    camera = bench_camera()
    truth = [_truth(camera, 7, (-0.3, 0.0)), _truth(camera, 7, (0.3, 0.0)), _truth(camera, 9, (0.0, 0.2))]
    offset = np.array([0.1, -0.2])
    ids = np.array([7, 7, 7, 11])
    corners = np.stack([
        truth[1].keypoints_px + offset,  # listed out of order on purpose
        truth[0].keypoints_px - offset,
        truth[0].keypoints_px + 25.0,  # right id, 25 px off: not a match
        truth[2].keypoints_px,  # right place, id not in the scene
    ])
    rec = MethodRecord("m")
    score_detections(rec, ids, corners, truth, camera)
    assert rec.detected == [True, True, False]
    assert rec.false_positives == 2
    # Corner errors are those applied (|offset| at every corner), for both copies of id 7.
    assert np.sqrt(rec.corner_sq_px[:2]) == pytest.approx([np.linalg.norm(offset)] * 2, abs=1e-9)
    assert np.isnan(rec.corner_sq_px[2])
    assert rec.t_err_mm[0] < 5 and rec.t_err_mm[1] < 5


def test_location_matching_takes_each_detection_and_truth_once_closest_first():
    truth = np.array([[[0, 0], [10, 0], [10, 10], [0, 10]]], float)
    dets = np.stack([truth[0] + 3.0, truth[0] + 0.5, truth[0] + 11.0])
    pairs = match_by_location(np.array([4, 4, 4]), dets, np.array([4]), truth)
    assert pairs.tolist() == [[0, 1]]
    assert match_by_location(np.array([5]), dets[:1], np.array([4]), truth).shape == (0, 2)


# ---- views ----------------------------------------------------------------------------------------------


def test_motion_blur_share_blurs_that_share_of_views_and_leaves_the_rest_unchanged():
    camera = bench_camera()
    sharp = list(marker_views(camera, "apriltag_36h11", 6, seed=3))
    mixed = list(marker_views(camera, "apriltag_36h11", 6, seed=3, motion_blur_share=1 / 3))
    lengths = [v.motion_blur_px for v in mixed]
    assert [v.motion_blur_px for v in sharp] == [0.0] * 6
    assert sum(x > 0 for x in lengths) == 2 and all(x == 0 or 3 <= x <= 9 for x in lengths)
    for a, b in zip(sharp, mixed):
        assert [t.T_cam_target for t in a.truth] == [t.T_cam_target for t in b.truth]  # same poses
        assert np.array_equal(a.image, b.image) == (b.motion_blur_px == 0)


def test_crowd_scene_has_30_small_non_overlapping_markers_with_repeated_ids():
    view = next(crowd_views(1, seed=1))
    truth = [t for t in view.truth if t.marker_id is not None]
    assert len(truth) >= 30
    quads = np.array([t.keypoints_px for t in truth])
    sides = np.linalg.norm(quads - np.roll(quads, -1, axis=1), axis=2)
    assert sides.min() >= 15 and sides.max() <= 40
    ids = [t.marker_id for t in truth]
    assert len(set(ids)) < len(ids) and max(ids.count(i) for i in ids) >= 2
    assert max(np.degrees(t.tilt_rad) for t in truth) > 40
    assert all(t.in_view for t in truth)
    # No two black squares share a pixel (rasterised independently of the placement code), and the
    # renderer sees every marker whole (nothing nearer covers it).
    count = np.zeros(view.image.shape[:2], np.int32)
    for q in quads:
        mask = np.zeros_like(count, dtype=np.uint8)
        cv2.fillConvexPoly(mask, np.round(q * 16).astype(np.int32), 1, cv2.LINE_8, 4)
        count += mask
    assert count.max() == 1
    assert min(t.visible_fraction for t in truth) > 0.999


# ---- reports --------------------------------------------------------------------------------------------


def test_marker_bench_records_blur_per_marker_and_reports_blur_and_goal_tables():
    rep = run_marker_bench(n_views=3, seed=0, only=["robosight", "opencv default"], motion_blur_share=1 / 3)
    rec = rep.records["robosight (edges)"]
    blur = rec.arrays()["motion_blur_px"]
    assert len(blur) == 9 and (blur == 0).sum() == 6 and np.all((blur[blur > 0] >= 3) & (blur[blur > 0] <= 9))
    text = format_report(rep)
    for needle in ("By motion blur", "| method | sharp | 3–5 px | 5–7 px | 7–9 px |", "Goals (issue 11",
                   "t median mm 0.7–1.3 m", "corner RMSE px, blurred", "By distance", "By tilt", "OpenCV default"):
        assert needle in text


def test_crowd_report_counts_every_true_marker_for_both_methods():
    rep = run_crowd_bench(n_views=1, seed=2)
    text = format_crowd_report(rep)
    assert rep.n_markers >= 30
    for name in ("robosight", "OpenCV default"):
        assert sum(len(f) for f in rep.records[name].found) == rep.n_markers
        assert f"/ {rep.n_markers} |" in text
    assert "# Crowd:" in text and "missed vs OpenCV" in text and "ms ratio" in text


def test_video_speed_report_has_a_row_per_mode_and_scores_every_true_marker():
    threads = cv2.getNumThreads()
    rep = run_video_speed_bench(n_frames=10, seed=0, counts=(1, 2))
    assert rep.n_frames == 10
    assert rep.environment["opencv threads"] == "1" and cv2.getNumThreads() == threads  # one, then restored
    for rec in rep.records.values():
        assert len(rec.frame_ms) == 10
        assert len(rec.detected) == 5 * 1 + 5 * 2  # 1 marker in 5 frames, then 2 in 5
    text = format_video_speed_report(rep)
    for needle in ("robosight video mode (MarkerTracker)", "OpenCV default", "robosight full frame", "frames/s",
                   "0.9–1.1 m", "≥ 500 frames/s"):
        assert needle in text


def test_real_photo_report_lists_ids_per_image_and_skips_absent_ones(tmp_path):
    if not CHARUCO.is_dir():
        pytest.skip(f"real test images not present at {CHARUCO}")
    rep = run_real_photo_bench(CHARUCO, names=("singlemarkersoriginal.jpg", "no_such.jpg"), repeats=1)
    assert [r.name for r in rep.rows] == ["singlemarkersoriginal.jpg"]
    assert rep.rows[0].opencv_ids == (23, 40, 62, 98, 124, 203)  # the tutorial image's markers
    text = format_real_photo_report(rep)
    assert "| singlemarkersoriginal.jpg | 640x480 |" in text and "no_such.jpg (absent)" in text
    with pytest.raises(InputError):
        run_real_photo_bench(tmp_path / "missing")


# ---- files and CLI --------------------------------------------------------------------------------------


def test_write_report_refuses_to_replace_a_file_unless_asked_and_leaves_no_temporary(tmp_path):
    out = tmp_path / "bench.md"
    write_report(out, "one")
    with pytest.raises(InputError):
        write_report(out, "two")
    assert out.read_text() == "one"
    write_report(out, "three", overwrite=True)
    assert out.read_text() == "three"
    assert [p.name for p in tmp_path.iterdir()] == ["bench.md"]


_SMALL = ["bench", "markers", "--views", "1", "--only", "robosight,opencv default", "--no-tracking",
          "--no-ambiguity"]


def test_cli_out_refuses_an_existing_file_without_overwrite(tmp_path, capsys):
    out = tmp_path / "bench.md"
    out.write_text("keep me")
    args = _SMALL + ["--no-crowd", "--no-video-speed", "--no-real-photos", "--out", str(out)]
    assert main(args) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert out.read_text() == "keep me"
    assert main(args + ["--overwrite"]) == 0
    assert out.read_text().startswith("# Marker benchmark")
    assert main(_SMALL + ["--no-crowd", "--no-video-speed", "--real", str(tmp_path / "nope")]) == 2


def test_cli_appends_every_new_table_to_the_text_and_the_out_file(tmp_path, capsys):
    out = tmp_path / "bench.md"
    args = _SMALL + ["--crowd-views", "1", "--video-frames", "5", "--out", str(out)]
    if CHARUCO.is_dir():
        args += ["--real", str(CHARUCO)]
    else:
        args += ["--no-real-photos"]
    assert main(args) == 0
    text = capsys.readouterr().out
    for needle in ("# Marker benchmark", "By motion blur", "# Crowd:", "# Video mode speed"):
        assert needle in text
    if CHARUCO.is_dir():
        assert "# Real photos" in text
    assert text.strip().endswith(f"wrote {out}")
    assert out.read_text().strip() == text.strip().removesuffix(f"wrote {out}").strip()


def test_cli_notes_absent_real_photos_instead_of_failing(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)  # no ../shared/data/real/charuco from here
    assert main(_SMALL + ["--no-crowd", "--no-video-speed"]) == 0
    assert "Real photos: skipped" in capsys.readouterr().out
