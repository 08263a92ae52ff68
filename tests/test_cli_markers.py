"""``robosight markers detect|generate`` and ``robosight bench markers`` end to end."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from robosight.camera import save_camera
from robosight.cli import main
from robosight.synth import Imaging, Placement, Renderer, marker_target
from robosight.synth.scenes import cluttered_background, demo_camera, facing_rotation
from robosight.geometry import Transform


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
    code = main(["markers", "detect", str(d / "images"), "--camera", str(d / "cam.yaml"), "--length-mm", "40",
                 "--out", str(out), "--no-progress"])
    assert code == 0
    lines = (out / "poses.jsonl").read_text().splitlines()
    records = [json.loads(line) for line in lines[1:]]
    assert len(records) == 2
    for rec, (mid, T) in zip(records, truths):
        assert list(rec["markers"]) == [str(mid)]
        xyz = np.array(rec["markers"][str(mid)]["xyz_m"])
        assert np.linalg.norm(xyz - T.translation) < 0.002
    assert sorted(p.name for p in out.glob("*.png")) == ["view_0_markers.png", "view_1_markers.png"]


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--length-mm", "0"], "--length-mm"),
        (["--length-mm", "40", "--dict", "7x7_7"], "unknown marker dictionary"),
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
    code = main(["markers", "detect", str(d / "images"), "--camera", str(bad), "--length-mm", "40", "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and "camera_matrix" in err and str(bad) in err


def test_markers_generate_writes_a_pdf_of_the_requested_markers(tmp_path):
    out = tmp_path / "m.pdf"
    assert main(["markers", "generate", "--dict", "6x6_250", "--ids", "0-3", "--length-mm", "50", "--out", str(out)]) == 0
    import re

    data = out.read_bytes()
    assert data.startswith(b"%PDF")
    box = [float(v) for v in re.search(rb"/MediaBox \[([^\]]*)\]", data).group(1).split()]
    assert box == pytest.approx([0, 0, 210 / 25.4 * 72, 297 / 25.4 * 72], abs=0.01)  # A4 in points


def test_markers_generate_png_has_exact_scale(tmp_path):
    out = tmp_path / "m.png"
    assert main(["markers", "generate", "--ids", "5", "--length-mm", "40", "--dpi", "254", "--out", str(out)]) == 0
    img = cv2.imread(str(out), cv2.IMREAD_GRAYSCALE)
    assert img.shape == (2970, 2100)  # A4 at 10 px/mm
    corners, ids, _ = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_6X6_250)).detectMarkers(img)
    assert ids.ravel().tolist() == [5]
    side = np.linalg.norm(np.diff(corners[0].reshape(4, 2)[[0, 1]], axis=0))
    assert side == pytest.approx(400 - 1, abs=1.5)  # 40 mm at 10 px/mm (OpenCV's corners sit 0.5 px inside)


def test_bench_markers_runs_and_prints_every_method(capsys, tmp_path):
    out = tmp_path / "bench.md"
    assert main(["bench", "markers", "--views", "2", "--tracking-frames", "3", "--ambiguity-frames", "2",
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    for needle in ("robosight (edges)", "OpenCV default", "OpenCV APRILTAG", "ms ratio", "Tracking mode", "MarkerTracker", "AmbiguityResolver"):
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
                 "--length-mm", "40", "--body", str(tmp_path / "plate.yaml"), "--out", str(out), "--no-progress"]) == 0
    rec = json.loads((out / "poses.jsonl").read_text().splitlines()[1])
    plate = rec["bodies"]["plate"]
    assert sorted(plate["inlier_ids"]) == [20, 21, 22, 23]
    assert np.linalg.norm(np.array(plate["xyz_m"]) - T_cam_body.translation) < 0.001
    assert np.allclose(np.array(plate["T_cam_body"])[:3, :3], T_cam_body.rotation, atol=0.005)
