"""``robosight markers detect|generate`` and ``robosight bench markers`` end to end."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from robosight.camera import save_camera
from robosight.cli import main
from robosight.geometry import Transform
from robosight.synth import Imaging, Placement, Renderer, marker_target
from robosight.synth.scenes import cluttered_background, demo_camera, facing_rotation


@pytest.fixture(scope="module")
def scene_files(tmp_path_factory):
    """Two rendered images of known markers, and the camera file that made them."""
    d = tmp_path_factory.mktemp("scene")
    cam = demo_camera()
    save_camera(cam, d / "cam.yaml")
    renderer = Renderer(cam)
    truths = []
    for k, (mid, p) in enumerate([(7, (0.05, 0.02, 0.5)), (11, (-0.04, -0.03, 0.6))]):
        T = Transform.from_rt(facing_rotation(np.array(p)), p)
        res = renderer.render([Placement(marker_target("6x6_250", mid, 0.04), T)], cluttered_background(cam.size),
                              Imaging(blur_sigma_px=0.6, noise_sigma=2.0), np.random.default_rng(k))
        (d / "images").mkdir(exist_ok=True)
        cv2.imwrite(str(d / "images" / f"view_{k}.png"), res.image)
        truths.append((mid, T))
    return d, truths


def test_markers_detect_writes_poses_that_match_the_truth(scene_files, tmp_path):
    d, truths = scene_files
    out = tmp_path / "out"
    code = main(["markers", "detect", str(d / "images"), "--camera", str(d / "cam.yaml"), "--marker-mm", "40",
                 "--out", str(out), "--no-progress"])
    assert code == 0
    lines = (out / "poses.jsonl").read_text().splitlines()
    records = [json.loads(line) for line in lines[1:]]
    assert len(records) == 2
    for k, (rec, (mid, T)) in enumerate(zip(records, truths)):
        assert [m["id"] for m in rec["markers"]] == [mid]
        assert rec["source"] == str(d / "images" / f"view_{k}.png")
        xyz = np.array(rec["markers"][0]["xyz_m"])
        assert np.linalg.norm(xyz - T.translation) < 0.002
    assert sorted(p.name for p in out.glob("*.png")) == ["view_0_markers.png", "view_1_markers.png"]


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--marker-mm", "0"], "--marker-mm"),
        (["--marker-mm", "40", "--dict", "7x7_7"], "unknown marker dictionary"),
    ],
)
def test_markers_detect_bad_values_are_one_line_errors(scene_files, capsys, args, needle):
    d, _ = scene_files
    code = main(["markers", "detect", str(d / "images"), "--camera", str(d / "cam.yaml"), *args, "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and needle in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_markers_detect_with_a_bad_camera_file_names_the_field(scene_files, tmp_path, capsys):
    d, _ = scene_files
    bad = tmp_path / "bad.yaml"
    bad.write_text("image_width: 640\nimage_height: 480\ncamera_matrix: [1, 2, 3]\ndistortion_coefficients: []\n")
    code = main(["markers", "detect", str(d / "images"), "--camera", str(bad), "--marker-mm", "40", "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and "camera_matrix" in err and str(bad) in err


def test_markers_generate_writes_a_pdf_of_the_requested_markers(tmp_path):
    out = tmp_path / "m.pdf"
    assert main(["markers", "generate", "--dict", "6x6_250", "--ids", "0-3", "--marker-mm", "50", "--out", str(out)]) == 0
    import re

    data = out.read_bytes()
    assert data.startswith(b"%PDF")
    box = [float(v) for v in re.search(rb"/MediaBox \[([^\]]*)\]", data).group(1).split()]
    assert box == pytest.approx([0, 0, 210 / 25.4 * 72, 297 / 25.4 * 72], abs=0.01)  # A4 in points


def test_markers_generate_png_has_exact_scale(tmp_path):
    out = tmp_path / "m.png"
    assert main(["markers", "generate", "--ids", "5", "--marker-mm", "40", "--dpi", "254", "--out", str(out)]) == 0
    img = cv2.imread(str(out), cv2.IMREAD_GRAYSCALE)
    assert img.shape == (2970, 2100)  # A4 at 10 px/mm
    corners, ids, _ = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_6X6_250)).detectMarkers(img)
    assert ids.ravel().tolist() == [5]
    side = np.linalg.norm(np.diff(corners[0].reshape(4, 2)[[0, 1]], axis=0))
    assert side == pytest.approx(400 - 1, abs=1.5)  # 40 mm at 10 px/mm (OpenCV's corners sit 0.5 px inside)


def test_bench_markers_runs_and_prints_every_method(capsys, tmp_path):
    out = tmp_path / "bench.md"
    assert main(["bench", "markers", "--views", "2", "--tracking-frames", "3", "--ambiguity-frames", "2",
                 "--crowd-views", "1", "--video-frames", "5", "--no-real-photos", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    for needle in ("robosight (edges)", "OpenCV default", "OpenCV APRILTAG", "ms ratio", "Tracking mode", "MarkerTracker",
                   "AmbiguityResolver", "# Crowd", "# Video mode speed", "By motion blur"):
        assert needle in text
    assert out.read_text().strip() in text


def test_markers_detect_with_a_body_file_reports_the_joint_body_pose(tmp_path):
    from robosight.markers import grid_board_body, save_body

    cam = demo_camera()
    save_camera(cam, tmp_path / "cam.yaml")
    body = grid_board_body("6x6_250", 2, 2, 0.04, 0.01, first_id=20, name="plate")
    save_body(body, tmp_path / "plate.yaml")
    T_cam_body = Transform.from_rpy(0.3, -0.2, 0.1, (-0.03, -0.02, 0.55))
    placements = [Placement(marker_target("6x6_250", int(i), 0.04), T_cam_body @ body.T_body_marker(int(i)))
                  for i in body.ids]
    res = Renderer(cam).render(placements, cluttered_background(cam.size), Imaging(blur_sigma_px=0.6, noise_sigma=2.0),
                               np.random.default_rng(0))
    (tmp_path / "img").mkdir()
    cv2.imwrite(str(tmp_path / "img" / "plate.png"), res.image)
    out = tmp_path / "out"
    assert main(["markers", "detect", str(tmp_path / "img"), "--camera", str(tmp_path / "cam.yaml"),
                 "--marker-mm", "40", "--body", str(tmp_path / "plate.yaml"), "--out", str(out), "--no-progress"]) == 0
    rec = json.loads((out / "poses.jsonl").read_text().splitlines()[1])
    plate = rec["bodies"]["plate"]
    assert sorted(plate["inlier_ids"]) == [20, 21, 22, 23]
    assert np.linalg.norm(np.array(plate["xyz_m"]) - T_cam_body.translation) < 0.001
    assert np.allclose(np.array(plate["T_cam_body"])[:3, :3], T_cam_body.rotation, atol=0.005)


@pytest.fixture(scope="module")
def two_copies(tmp_path_factory):
    """One image with two printed copies of id 7 and one id 11, the camera file and the truth."""
    d = tmp_path_factory.mktemp("copies")
    cam = demo_camera()
    save_camera(cam, d / "cam.yaml")
    placements = []
    for mid, p in ((7, (-0.08, 0.0, 0.5)), (7, (0.08, 0.03, 0.55)), (11, (0.0, -0.07, 0.6))):
        placements.append(Placement(marker_target("6x6_250", mid, 0.04), Transform.from_rt(facing_rotation(np.array(p)), p)))
    res = Renderer(cam).render(placements, cluttered_background(cam.size), Imaging(blur_sigma_px=0.6, noise_sigma=2.0),
                               np.random.default_rng(5))
    cv2.imwrite(str(d / "copies.png"), res.image)
    return d, res.truth


def _match(entries, truth):
    """Pairs (entry, truth) matched by the nearest quad centre."""
    pairs = []
    for tr in truth:
        c = tr.keypoints_px.mean(axis=0)
        pairs.append((min(entries, key=lambda e: np.linalg.norm(np.mean(e["corners_px"], axis=0) - c)), tr))
    return pairs


def test_markers_detect_without_camera_and_length_writes_ids_and_corners_of_every_copy(two_copies, tmp_path, capsys):
    from robosight.io import read_pose_records

    d, truth = two_copies
    out = tmp_path / "out"
    assert main(["markers", "detect", str(d / "copies.png"), "--dict", "6x6_250", "--out", str(out), "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "markers 7×2, 11×1" in printed and "ids and corners only" in printed
    header, records = read_pose_records(out / "poses.jsonl")
    assert header.fields["poses"] is False and header.fields["marker_length_m"] is None
    assert header.fields["camera_file"] is None
    (rec,) = records
    assert rec["source"] == str(d / "copies.png")
    assert sorted(m["id"] for m in rec["markers"]) == [7, 7, 11]
    for entry, tr in _match(rec["markers"], truth):
        assert set(entry) == {"id", "corners_px"}
        assert entry["id"] == tr.marker_id
        assert np.abs(np.array(entry["corners_px"]) - tr.keypoints_px).max() < 0.5
    assert (out / "copies_markers.png").is_file()


def test_markers_detect_solves_a_pose_for_each_copy_of_one_id(two_copies, tmp_path):
    d, truth = two_copies
    out = tmp_path / "out"
    assert main(["markers", "detect", str(d / "copies.png"), "--camera", str(d / "cam.yaml"), "--marker-mm", "40",
                 "--out", str(out), "--no-progress"]) == 0
    rec = json.loads((out / "poses.jsonl").read_text().splitlines()[1])
    assert len(rec["markers"]) == 3
    for entry, tr in _match(rec["markers"], truth):
        assert entry["id"] == tr.marker_id
        assert np.linalg.norm(np.array(entry["xyz_m"]) - tr.T_cam_target.translation) < 0.002


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--camera", "CAM"], "--camera needs --marker-mm"),
        (["--marker-mm", "40"], "--marker-mm needs --camera"),
        (["--body", "plate.yaml"], "--body needs --camera"),
        (["--camera", "CAM", "--marker-mm", "inf"], "--marker-mm must be"),
    ],
)
def test_markers_detect_flags_that_need_each_other_are_one_line_errors(two_copies, tmp_path, capsys, args, needle):
    d, _ = two_copies
    out = tmp_path / "out"
    args = [str(d / "cam.yaml") if a == "CAM" else a for a in args]
    code = main(["markers", "detect", str(d / "copies.png"), *args, "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and needle in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not out.exists()  # nothing written before the inputs were validated


@pytest.mark.parametrize("length_mm,needle", [("0.04", "did you mean metres? (0.04 m = 40 mm)"),
                                              ("40000", "the unit is millimetres")])
def test_markers_detect_warns_about_a_marker_length_that_looks_like_the_wrong_unit(two_copies, tmp_path, capsys,
                                                                                    length_mm, needle):
    d, _ = two_copies
    code = main(["markers", "detect", str(d / "copies.png"), "--camera", str(d / "cam.yaml"), "--marker-mm", length_mm,
                 "--out", str(tmp_path / "out"), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 0 and needle in err and len(err.strip().splitlines()) == 1


def test_markers_detect_refuses_a_camera_file_for_another_image_size_up_front(two_copies, tmp_path, capsys):
    from robosight.camera import CameraModel

    d, _ = two_copies
    save_camera(CameraModel.from_intrinsics(900, 900, 639.5, 359.5, 1280, 720), tmp_path / "hd.yaml")
    out = tmp_path / "out"
    code = main(["markers", "detect", str(d / "copies.png"), "--camera", str(tmp_path / "hd.yaml"), "--marker-mm", "40",
                 "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert f"{tmp_path / 'hd.yaml'} is for 1280x720 images but {d / 'copies.png'} is 640x480" in err
    assert not out.exists()


def test_markers_detect_hints_at_the_dictionary_when_squares_did_not_decode(two_copies, tmp_path, capsys, monkeypatch):
    from robosight.markers import MarkerDetections, MarkerDetector

    # Stand-in for a detector that saw 4 marker-like squares that are not in the dictionary.
    monkeypatch.setattr(MarkerDetector, "__call__", lambda self, image, camera=None, **kw:
                        MarkerDetections(np.zeros(0), np.zeros((0, 4, 2)), undecoded=4))
    d, _ = two_copies
    code = main(["markers", "detect", str(d / "copies.png"), "--dict", "apriltag_36h11", "--out", str(tmp_path / "out"),
                 "--no-progress"])
    captured = capsys.readouterr()
    assert code == 0 and "markers none" in captured.out
    (line,) = captured.err.strip().splitlines()
    assert "4 square candidate(s)" in line and "--dict apriltag_36h11" in line


def test_markers_detect_exits_1_when_no_frame_could_be_processed(tmp_path, capsys):
    from robosight.cli import app

    (tmp_path / "imgs").mkdir()
    (tmp_path / "imgs" / "broken.png").write_bytes(b"not a png")
    # The command's own exit status (robosight.cli.main does not pass typer.Exit codes on yet).
    code = app(args=["markers", "detect", str(tmp_path / "imgs"), "--out", str(tmp_path / "out"), "--no-progress"],
               prog_name="robosight", standalone_mode=False)
    captured = capsys.readouterr()
    assert code == 1 and "skipped 1" in captured.out and "no frame" in captured.err


@pytest.mark.parametrize("mode", ["--no-video-mode", "--video-mode"])
def test_markers_detect_on_a_video_reports_every_copy_in_every_frame(two_copies, tmp_path, mode):
    d, truth = two_copies
    img = cv2.imread(str(d / "copies.png"))
    video = tmp_path / "copies.mp4"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter.fourcc(*"mp4v"), 10, (img.shape[1], img.shape[0]))
    for i in range(6):
        writer.write(np.roll(img, i, axis=1))  # 1 px per frame to the right
    writer.release()
    for extra in ([], ["--camera", str(d / "cam.yaml"), "--marker-mm", "40", "--smooth"]):
        out = tmp_path / f"out{len(extra)}"
        assert main(["markers", "detect", str(video), mode, *extra, "--out", str(out), "--no-progress"]) == 0
        records = [json.loads(line) for line in (out / "poses.jsonl").read_text().splitlines()[1:]]
        assert len(records) == 6 and {r["source"] for r in records} == {str(video)}
        for i, rec in enumerate(records):
            assert sorted(m["id"] for m in rec["markers"]) == [7, 7, 11]
            for entry, tr in _match(rec["markers"], truth):
                assert np.abs(np.array(entry["corners_px"]) - tr.keypoints_px - [i, 0]).max() < 1.0  # mp4v is lossy
                assert ("xyz_m" in entry) == bool(extra)
        assert (out / "copies_markers.mp4").is_file()


_REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "real" / "charuco"  # /work/shared/data/real
needs_real = pytest.mark.skipif(not _REAL.is_dir(), reason=f"real test images not present at {_REAL}")


@needs_real
def test_markers_detect_on_the_opencv_tutorial_photo_detection_only_then_poses(tmp_path, capsys):
    from robosight.io import read_pose_records

    photo = _REAL / "singlemarkersoriginal.jpg"
    assert main(["markers", "detect", str(photo), "--dict", "6x6_250", "--out", str(tmp_path / "a"), "--no-progress"]) == 0
    _, (rec,) = read_pose_records(tmp_path / "a" / "poses.jsonl")
    assert sorted(m["id"] for m in rec["markers"]) == [23, 40, 62, 98, 124, 203]
    assert all(set(m) == {"id", "corners_px"} for m in rec["markers"])
    assert main(["markers", "detect", str(photo), "--camera", str(_REAL / "tutorial_camera_params.yml"),
                 "--marker-mm", "50", "--out", str(tmp_path / "b"), "--no-progress"]) == 0
    _, (rec,) = read_pose_records(tmp_path / "b" / "poses.jsonl")
    assert all(0.5 < m["distance_m"] < 1.0 and m["reprojection_error_px"] < 1.0 for m in rec["markers"])
    capsys.readouterr()
    # The wrong dictionary: nothing decodes, and the squares that did not decode prompt a --dict hint.
    assert main(["markers", "detect", str(photo), "--dict", "apriltag_36h11", "--out", str(tmp_path / "c"),
                 "--no-progress"]) == 0
    captured = capsys.readouterr()
    assert "markers none" in captured.out and "is --dict apriltag_36h11" in captured.err
