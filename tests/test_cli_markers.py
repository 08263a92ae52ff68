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


# ----- `markers generate`: the README's examples, as written ------------------------------------------------
def _pdf_pages(data: bytes) -> list[tuple[tuple[float, float], str]]:
    """((width_pt, height_pt), decompressed content stream) of each page of a PDF we wrote."""
    import re
    import zlib

    boxes = [(float(w), float(h)) for w, h in re.findall(rb"/MediaBox \[0 0 ([\d.]+) ([\d.]+)\]", data)]
    streams = [zlib.decompress(s).decode("latin-1") for s in re.findall(rb"stream\n(.*?)\nendstream", data, re.S)]
    assert len(boxes) == len(streams)
    return list(zip(boxes, streams))


_A4_PT = (210 / 25.4 * 72, 297 / 25.4 * 72)
_A3_PT = (297 / 25.4 * 72, 420 / 25.4 * 72)


def test_readme_grid_example_gives_ids_0_to_11_on_a4_turned_to_landscape(tmp_path, capsys, monkeypatch):
    # README: a 4x3 grid of 40 mm markers, 10 mm apart: 190 x 140 mm of markers, plus a 5 mm quiet zone and
    # 4 mm of cut marks each side = 208 mm across: wider than A4 portrait's 190 mm inside its margins, but
    # it fits A4 landscape (277 x 180 mm).
    monkeypatch.chdir(tmp_path)
    argv = "markers generate --layout grid --markers-x 4 --markers-y 3 --marker-mm 40 --separation-mm 10 --out grid.pdf"
    assert main(argv.split()) == 0
    out = capsys.readouterr().out
    assert out.strip() == "wrote grid.pdf (page A4 turned to landscape: the layout does not fit it upright)"
    ((box, content),) = _pdf_pages((tmp_path / "grid.pdf").read_bytes())
    assert box == pytest.approx(_A4_PT[::-1], abs=0.01)
    assert "ids 0..11" in content


def test_readme_charuco_example_gives_ids_0_to_16_on_a3(tmp_path, capsys, monkeypatch):
    # 5x7 squares of 40 mm are 200 x 280 mm: more than A4 either way once the quiet zone and cut marks are
    # added, so the README's line names A3 (the same board `calibrate` uses).
    monkeypatch.chdir(tmp_path)
    argv = ("markers generate --layout charuco --squares-x 5 --squares-y 7 --square-mm 40 --marker-mm 20 "
            "--page A3 --out board.pdf")
    assert main(argv.split()) == 0
    assert capsys.readouterr().out.strip() == "wrote board.pdf"
    ((box, content),) = _pdf_pages((tmp_path / "board.pdf").read_bytes())
    assert box == pytest.approx(_A3_PT, abs=0.01)  # portrait: it fits upright
    assert "ids 0..16" in content


def test_board_ids_given_explicitly_still_number_the_board(tmp_path, capsys):
    out = tmp_path / "g.pdf"
    assert main(["markers", "generate", "--layout", "grid", "--markers-x", "3", "--markers-y", "2", "--marker-mm",
                 "30", "--separation-mm", "6", "--ids", "20-25", "--out", str(out)]) == 0
    ((box, content),) = _pdf_pages(out.read_bytes())
    assert box == pytest.approx(_A4_PT, abs=0.01) and "ids 20..25" in content
    code = main(["markers", "generate", "--layout", "grid", "--markers-x", "3", "--markers-y", "2", "--marker-mm",
                 "30", "--separation-mm", "6", "--ids", "0-4", "--out", str(tmp_path / "h.pdf")])
    assert code == 2 and "the board has 6 markers but 5 ids were given" in capsys.readouterr().err


def test_sheet_without_ids_still_prints_marker_0(tmp_path):
    out = tmp_path / "s.pdf"
    assert main(["markers", "generate", "--out", str(out)]) == 0
    ((_, content),) = _pdf_pages(out.read_bytes())
    assert "(6x6_250 #0  50.0 mm) Tj" in content and "#1 " not in content


def test_cube_without_ids_says_it_needs_six(tmp_path, capsys):
    code = main(["markers", "generate", "--layout", "cube", "--cube-mm", "60", "--marker-mm", "40", "--out",
                 str(tmp_path / "c.pdf")])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "--layout cube needs --ids" in err and "six" in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("margin,needles", [
    ("10", ["larger than the page itself", "(it fits A3)"]),
    ("0", ["larger than the page itself", "(it fits legal or A3)"]),
])
def test_a_board_too_large_for_any_margin_says_so_and_names_a_page_that_fits(tmp_path, capsys, margin, needles):
    code = main(["markers", "generate", "--layout", "charuco", "--squares-x", "5", "--squares-y", "7", "--square-mm",
                 "40", "--marker-mm", "20", "--margin-mm", margin, "--out", str(tmp_path / "b.pdf")])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert all(n in err for n in needles), err
    assert "smaller margin" not in err
    assert list(tmp_path.iterdir()) == []


def test_a_board_held_back_by_the_footer_names_the_footer_not_the_margin(tmp_path, capsys):
    # 213 x 297.5 mm needed; a 213 x 300 mm page holds it only without the 10 mm footer (scale bar).
    code = main(["markers", "generate", "--layout", "charuco", "--squares-x", "5", "--squares-y", "7", "--square-mm",
                 "40", "--marker-mm", "20", "--margin-mm", "0", "--page", "213x300", "--out", str(tmp_path / "b.pdf")])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "10 mm footer" in err and "smaller margin" not in err and "smaller squares" in err, err


def test_a_board_held_back_by_the_margin_says_how_small_a_margin_fits(tmp_path, capsys):
    # 208 x 162.5 mm on a 212 x 200 mm page (not turned: a page given as WxH keeps its orientation):
    # it fits with a margin of at most 2 mm.
    code = main(["markers", "generate", "--layout", "grid", "--markers-x", "4", "--markers-y", "3", "--marker-mm",
                 "40", "--separation-mm", "10", "--page", "212x200", "--out", str(tmp_path / "g.pdf")])
    err = capsys.readouterr().err
    assert code == 2 and "a margin of at most 2 mm" in err, err


# ----- `markers generate --layout cube`: the net and its body file ------------------------------------------
_CUBE_README = "markers generate --layout cube --ids 0-5 --marker-mm 40 --cube-mm 60 --out cube.pdf"


def _expected_cube_corners_m() -> dict[int, np.ndarray]:
    """Ground truth of a 60 mm cube with a 40 mm marker centred on each face, ids 0-5 on +x, -x, +y, -y, +z, -z:
    every corner 30 mm out along its face's axis and 20 mm either way along the two others."""
    out = {}
    for mid, (axis, sign) in enumerate([(0, 1), (0, -1), (1, 1), (1, -1), (2, 1), (2, -1)]):
        others = [a for a in range(3) if a != axis]
        corners = []
        for da, db in ((-1, -1), (-1, 1), (1, -1), (1, 1)):
            p = np.zeros(3)
            p[axis], p[others[0]], p[others[1]] = sign * 0.03, da * 0.02, db * 0.02
            corners.append(p)
        out[mid] = np.array(corners)
    return out


def test_readme_cube_example_writes_the_net_and_its_body_file(tmp_path, capsys, monkeypatch):
    from robosight.markers import load_body

    monkeypatch.chdir(tmp_path)
    assert main(_CUBE_README.split()) == 0
    assert capsys.readouterr().out.strip() == "wrote cube.pdf, cube.yaml"
    assert (tmp_path / "cube.pdf").read_bytes().startswith(b"%PDF")
    body = load_body(tmp_path / "cube.yaml")
    assert body.name == "cube" and body.dictionary == "6x6_250" and body.ids.tolist() == [0, 1, 2, 3, 4, 5]
    expected = _expected_cube_corners_m()
    for mid in range(6):
        assert body.marker_length_m(mid) == pytest.approx(0.04)
        corners = body.object_points([mid])[0]
        # the same four points (in whichever order the fold gives them) ...
        assert np.abs(np.sort(corners, axis=0) - np.sort(expected[mid], axis=0)).max() < 1e-9
        # ... in OpenCV's order TL, TR, BR, BL seen from outside the cube: (TR - TL) x (BL - TL) points inwards
        inward = np.cross(corners[1] - corners[0], corners[3] - corners[0])
        assert inward @ corners.mean(axis=0) < 0
        np.testing.assert_allclose(body.centres([mid])[0], expected[mid].mean(axis=0), atol=1e-12)
        np.testing.assert_allclose(body.normals([mid])[0], expected[mid].mean(axis=0) / 0.03, atol=1e-12)


def test_cube_body_file_is_checked_with_the_net_before_either_is_written(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "cube.yaml").write_text("mine\n")
    assert main(_CUBE_README.split()) == 2
    err = capsys.readouterr().err
    assert "cube.yaml exists" in err and "--overwrite" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cube.yaml"]  # no cube.pdf either
    assert (tmp_path / "cube.yaml").read_text() == "mine\n"
    assert main([*_CUBE_README.split(), "--overwrite"]) == 0
    assert (tmp_path / "cube.yaml").read_text().startswith("#")  # a body file now
    assert sorted(p.name for p in tmp_path.iterdir() if not p.name.startswith(".")) == ["cube.pdf", "cube.yaml"]


def test_markers_detect_finds_the_pose_of_the_printed_cube_with_its_body_file(printed_cube):
    tmp_path, T_cam_cube = printed_cube.folder, printed_cube.T_cam_cube
    assert main(["markers", "detect", "img", "--camera", "cam.yaml", "--marker-mm", "40", "--body", "cube.yaml",
                 "--out", "out", "--no-progress"]) == 0
    rec = json.loads((tmp_path / "out" / "poses.jsonl").read_text().splitlines()[1])
    cube = rec["bodies"]["cube"]
    assert sorted(cube["inlier_ids"]) == sorted(printed_cube.marker_poses)
    assert np.linalg.norm(np.array(cube["xyz_m"]) - T_cam_cube.translation) < 0.002
    assert np.allclose(np.array(cube["T_cam_body"])[:3, :3], T_cam_cube.rotation, atol=0.01)


# ----- `markers detect --corner-refinement` -----------------------------------------------------------------
def test_markers_detect_takes_corner_refinement_like_demo(two_copies, tmp_path, capsys):
    d, truth = two_copies
    errors = {}
    for method in ("edges", "none"):
        out = tmp_path / method
        assert main(["markers", "detect", str(d / "copies.png"), "--corner-refinement", method, "--out", str(out),
                     "--no-progress"]) == 0
        rec = json.loads((out / "poses.jsonl").read_text().splitlines()[1])
        errors[method] = np.median([np.abs(np.array(e["corners_px"]) - tr.keypoints_px).max()
                                    for e, tr in _match(rec["markers"], truth)])
    assert errors["edges"] < 0.2 < errors["none"], errors  # OpenCV's unrefined corners sit ~0.5 px inside
    capsys.readouterr()
    assert main(["markers", "detect", str(d / "copies.png"), "--corner-refinement", "subpix", "--print-config"]) == 0
    assert "corner_refinement: subpix" in capsys.readouterr().out


def test_markers_detect_refuses_an_unknown_corner_refinement_in_one_line(two_copies, tmp_path, capsys):
    d, _ = two_copies
    code = main(["markers", "detect", str(d / "copies.png"), "--corner-refinement", "best", "--out",
                 str(tmp_path / "o"), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "--corner-refinement must be one of edges, none, subpix, contour, apriltag, got 'best'" in err
    assert not (tmp_path / "o").exists()


def test_corner_refinement_has_the_same_help_on_markers_detect_and_demo(capsys):
    import re

    helps = []
    for command in (["markers", "detect"], ["demo"]):
        assert main([*command, "--help"]) == 0
        text = re.sub(r"[\s│]+", " ", capsys.readouterr().out)
        m = re.search(r"--corner-refinement <str> (.*?\.) ", text)
        assert m is not None, text
        helps.append(m.group(1))
    assert helps[0] == helps[1] and "contour" in helps[0]
