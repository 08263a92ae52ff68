"""Intrinsic calibration: real OpenCV sample sets against published figures, synthetic ground truth,
honest warnings, and clear errors on bad input."""

from __future__ import annotations

import shutil
from functools import cache
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from robosight.apps.calibrate import run_calibrate
from robosight.calib import (
    CharucoBoard,
    ChessboardPattern,
    calibrate,
    detect_pattern,
    detect_views,
    report_markdown,
    run_calibration,
    save_report_images,
    select_views,
)
from robosight.camera import CameraModel, load_camera
from robosight.errors import InputError
from robosight.geometry import Transform
from robosight.io import read_views
from robosight.synth import Imaging, Placement, Renderer, chessboard_target

REAL = Path(__file__).resolve().parents[3] / "shared" / "data" / "real"
CHESS = REAL / "chessboard"
CHARUCO = REAL / "charuco"
needs_chess = pytest.mark.skipif(not CHESS.is_dir(), reason=f"real chessboard images not found at {CHESS}")
needs_charuco = pytest.mark.skipif(not CHARUCO.is_dir(), reason=f"real ChArUco images not found at {CHARUCO}")

CHARUCO_BOARD = {"squares_x": 5, "squares_y": 7, "square_length_m": 0.04, "marker_length_m": 0.02, "dictionary": "6x6_250"}


# ----- real chessboard set ---------------------------------------------------------------------------
@cache
def _chess_observations(sb: bool):
    obs, log = detect_views(read_views(CHESS), ChessboardPattern(9, 6, 1.0, sb=sb))
    return obs, log


@cache
def _chess_result():
    return calibrate(_chess_observations(False)[0])


@needs_chess
def test_real_chessboard_matches_opencv_reference_and_finds_left02_worst():
    obs, log = _chess_observations(False)
    assert len(obs) == 13 and all(found for _, found, _ in log)
    r = _chess_result()
    print(f"\nchessboard: RMS {r.rms_px:.4f} px, fx {r.camera.fx:.2f}, fy {r.camera.fy:.2f}, "
          f"cx {r.camera.cx:.2f}, cy {r.camera.cy:.2f}, worst {r.worst_view} {r.per_view_rms_px.max():.3f} px")
    assert r.rms_px <= 0.41
    assert r.camera.fx == pytest.approx(536.0, rel=0.01)
    assert r.camera.fy == pytest.approx(536.0, rel=0.01)
    assert r.worst_view == "left02.jpg"
    assert r.outliers == ["left02.jpg"]
    assert not r.ill_conditioned


@needs_chess
def test_per_view_rms_is_rms_point_distance_as_opencv_per_view_errors():
    r = _chess_result()
    np.testing.assert_allclose(r.per_view_rms_px, r.opencv_per_view_errors, rtol=1e-4)
    # the overall RMS is the point-weighted RMS of the per-view figures
    n = np.array([v.n_points for v in r.views])
    assert r.rms_px == pytest.approx(np.sqrt(np.sum(n * r.per_view_rms_px**2) / n.sum()), rel=1e-9)
    assert r.rms_per_coordinate_px == pytest.approx(r.rms_px / np.sqrt(2))


@needs_chess
def test_own_covariance_agrees_with_opencv_standard_deviations():
    r = _chess_result()
    ours = np.array([r.std[n] for n in r.param_names])
    assert r.opencv_std is not None
    theirs = np.array([r.opencv_std[n] for n in r.param_names])
    np.testing.assert_allclose(ours, theirs, rtol=0.05)
    assert np.allclose(np.diag(r.correlation), 1.0)


@needs_chess
def test_real_chessboard_sector_based_detector_beats_classic():
    obs, _ = _chess_observations(True)
    r = calibrate(obs)
    print(f"\nchessboard SB: {len(obs)} views, RMS {r.rms_px:.4f} px (reference 0.235), fx {r.camera.fx:.2f}")
    assert len(obs) >= 10
    assert r.rms_px < _chess_result().rms_px


@needs_chess
def test_reject_outliers_removes_left02_and_resolves():
    r = calibrate(_chess_observations(False)[0], reject_outliers=True)
    assert r.removed == ("left02.jpg",)
    left02 = next(v for v in r.views if v.name == "left02.jpg")
    assert not left02.used and left02.outlier
    assert r.rms_px < 0.3
    assert r.n_views_used == 12


# ----- real ChArUco set ------------------------------------------------------------------------------
@needs_charuco
def test_real_charuco_four_views_match_published_and_are_flagged_ill_conditioned():
    paths = [CHARUCO / f"img_0{i}.jpg" for i in range(4)]
    obs, _ = detect_views(read_views(paths), CharucoBoard(**CHARUCO_BOARD))
    assert len(obs) == 4 and all(o.ids is not None for o in obs)
    r = calibrate(obs)
    print(f"\ncharuco: RMS {r.rms_px:.4f} px, fx {r.camera.fx:.1f}, fy {r.camera.fy:.1f}, "
          f"k3 check {r.k3_check}\n  " + "\n  ".join(r.warnings))
    ref = load_camera(CHARUCO / "tutorial_camera_charuco.yml")
    assert r.camera.fx == pytest.approx(ref.fx, rel=0.02)
    assert r.camera.fy == pytest.approx(ref.fy, rel=0.02)
    assert r.ill_conditioned
    text = " ".join(r.warnings)
    assert "too few views" in text and "k3" in text and "poorly determined" in text


# ----- synthetic ground truth ------------------------------------------------------------------------
TRUE_CAM = CameraModel.from_intrinsics(600.0, 605.0, 322.0, 238.0, 640, 480, dist=[-0.1, 0.03, 0, 0, 0])


@cache
def _renderer() -> Renderer:
    return Renderer(TRUE_CAM)


def _synthetic_poses(rng: np.random.Generator, n: int = 20) -> list[Transform]:
    """Boards 0.5-0.65 m away on a 5x4 grid of image positions, tilted 15-40 deg in turning directions."""
    poses = []
    for i in range(n):
        angle = np.radians([15, 25, 35, 40][i % 4] + rng.uniform(-3, 3))
        az = np.radians(i * 137.5)
        R = Rotation.from_rotvec(angle * np.array([np.cos(az), np.sin(az), 0.0])).as_matrix() @ np.diag([1, -1, -1])
        z = rng.uniform(0.5, 0.65)
        gx, gy = (i % 5 - 2) / 2, ((i // 5) % 4 - 1.5) / 1.5
        poses.append(Transform.from_rt(R, [gx * 0.11 * z / 0.5, gy * 0.07 * z / 0.5, z]))
    return poses


@cache
def _synthetic_views(seed: int = 0, noise: float = 1.5):
    """(images, observations, detected-minus-truth corner errors (N, 2))."""
    rng = np.random.default_rng(seed)
    target = chessboard_target(10, 7, 0.03)
    pattern = ChessboardPattern(9, 6, 0.03)
    images, obs, errs = [], [], []
    for i, T in enumerate(_synthetic_poses(rng)):
        res = _renderer().render([Placement(target, T)], background=128.0,
                                 imaging=Imaging(noise_sigma=noise), rng=rng)
        truth = res.truth[0]
        o = detect_pattern(res.image, pattern, f"synth_{i:02d}")
        assert truth.in_view and o is not None, f"view {i} not detected"
        kp = truth.keypoints_px
        if np.linalg.norm(o.image_points - kp[::-1]) < np.linalg.norm(o.image_points - kp):
            kp = kp[::-1]  # the detector may number a 180-degree-symmetric board from the other end
        images.append(res.image)
        obs.append(o)
        errs.append(o.image_points - kp)
    return images, obs, np.vstack(errs)


def test_synthetic_recovers_intrinsics_and_rms_matches_injected_noise():
    _, obs, err = _synthetic_views()
    r = calibrate(obs)
    c = r.camera
    expected_rms = float(np.sqrt(np.mean(np.sum(err**2, axis=1))))
    rel = {n: abs(getattr(c, n) - getattr(TRUE_CAM, n)) / getattr(TRUE_CAM, n) for n in ("fx", "fy", "cx", "cy")}
    print(f"\nsynthetic: RMS {r.rms_px:.4f} px, detector-vs-truth RMS {expected_rms:.4f} px, "
          + ", ".join(f"{n} err {100 * e:.3f}%" for n, e in rel.items()))
    for n, e in rel.items():
        assert e < 0.002, f"{n} off by {100 * e:.3f}%"
    assert expected_rms / 1.5 < r.rms_px < expected_rms * 1.5
    np.testing.assert_allclose(c.dist[:2], TRUE_CAM.dist[:2], atol=0.02)
    assert not r.ill_conditioned and r.warnings == ()
    # the 1-sigma figures are honest: the true focal length is within 4 sigma
    assert abs(c.fx - TRUE_CAM.fx) < 4 * r.std["fx"]
    # poses: each view's board pose is recovered
    assert r.views[0].T_cam_board.to_frame == "camera"


def test_synthetic_fisheye_model_runs_and_reports_uncertainty():
    _, obs, _ = _synthetic_views()
    r = calibrate(obs, model="fisheye")
    assert r.camera.model == "fisheye" and r.camera.dist.size == 4
    assert r.camera.fx == pytest.approx(600.0, rel=0.02)
    assert set(r.param_names) == {"fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4"}
    assert all(s > 0 for s in r.std.values())


def test_too_few_views_are_warned_about():
    _, obs, _ = _synthetic_views()
    r = calibrate(obs[:5])
    assert any("too few views" in w for w in r.warnings)


def test_fronto_parallel_views_are_warned_about_and_ill_conditioned():
    """Boards always facing the camera: focal length and distance are not separable."""
    rng = np.random.default_rng(3)
    target = chessboard_target(10, 7, 0.03)
    obs = []
    for i in range(12):
        gx, gy = (i % 4 - 1.5) / 1.5, (i // 4 - 1) / 1.0
        z = 0.5 + 0.01 * i
        T = Transform.from_rt(np.diag([1.0, -1.0, -1.0]), [gx * 0.1, gy * 0.06, z])
        res = _renderer().render([Placement(target, T)], imaging=Imaging(noise_sigma=1.5), rng=rng)
        o = detect_pattern(res.image, ChessboardPattern(9, 6, 0.03), f"flat_{i}")
        assert o is not None
        obs.append(o)
    r = calibrate(obs)
    print(f"\nfronto-parallel: fx {r.camera.fx:.1f} +- {r.std['fx']:.1f} (OpenCV's own: +- "
          f"{r.opencv_std['fx']:.2f}), warnings {r.warnings}")
    assert any("too little tilt" in w for w in r.warnings)
    assert any("fx is poorly determined" in w for w in r.warnings)
    assert r.std["fx"] > 0.1 * r.camera.fx  # not OpenCV's 0.03 px: fx is not determined at all
    assert r.ill_conditioned


def test_view_selection_rejects_blurred_and_redundant_views():
    images, obs, _ = _synthetic_views()
    pattern = ChessboardPattern(9, 6, 0.03)
    blurred = detect_pattern(cv2.GaussianBlur(images[3], (0, 0), 2.5), pattern, "blurred")
    assert blurred is not None
    duplicate = detect_pattern(images[4], pattern, "duplicate_of_4")
    sel = select_views([*obs, blurred, duplicate], max_views=40)
    decisions = {name: (kept, why) for name, kept, why in sel.as_tuples()}
    assert not decisions["blurred"][0] and "blurred" in decisions["blurred"][1]
    # exactly one of a view and its duplicate adds anything
    assert decisions["duplicate_of_4"][0] + decisions["synth_04"][0] == 1
    assert sel.blur_threshold > 0 and len(sel.kept) >= 10
    capped = select_views(obs, max_views=5)
    assert len(capped.kept) == 5
    assert sum("max_views" in d.reason for d in capped.decisions) >= 1


# ----- end to end, report, bad inputs ----------------------------------------------------------------
@needs_chess
def test_run_calibration_saves_camera_and_report_and_skips_corrupt_image(tmp_path):
    folder = tmp_path / "imgs"
    folder.mkdir()
    for p in sorted(CHESS.glob("*.jpg")):
        shutil.copy(p, folder / p.name)
    (folder / "broken.jpg").write_bytes(b"\xff\xd8\xff\xe0 this is not really a jpeg")
    out = tmp_path / "camera.yml"
    rep = tmp_path / "report"
    r = run_calibrate(folder, pattern="chessboard", cols=9, rows=6, square_m=1.0, out_path=out, report_dir=rep)
    assert any("broken.jpg" in n and "skipped" in n for n in r.notes)
    assert r.n_views_used == 13
    cam = load_camera(out)
    assert cam.fx == pytest.approx(r.camera.fx)
    text = (rep / "report.md").read_text()
    assert "left02.jpg" in text and "**outlier**" in text and "RMS" in text and "broken.jpg" in text
    for png in ("coverage.png", "view_errors.png"):
        img = cv2.imread(str(rep / png))
        assert img is not None and img.shape[0] > 100 and img.shape[1] > 100


def test_report_images_exist_and_markdown_lists_every_view(tmp_path):
    _, obs, _ = _synthetic_views()
    r = calibrate(obs)
    paths = save_report_images(r, obs, tmp_path / "rep")
    assert [p.name for p in paths] == ["coverage.png", "view_errors.png"]
    assert all(cv2.imread(str(p)) is not None for p in paths)
    md = report_markdown(r)
    assert all(o.name in md for o in obs) and "| fx |" in md


def _board_video(path: Path, codec: str, repeats: int) -> list:
    """The synthetic views written to ``path`` with ``codec``, each frame ``repeats`` times; the views."""
    images, _, _ = _synthetic_views()
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*codec), 10, (640, 480))
    if not vw.isOpened():
        pytest.skip(f"no {codec} video writer in this OpenCV build")
    for img in images:
        for _ in range(repeats):
            vw.write(img)
    vw.release()
    return images


def test_video_input_samples_every_kth_frame_and_selects(tmp_path):
    path = tmp_path / "board.avi"
    images = _board_video(path, "MJPG", 2)  # every frame twice: every=2 reads each view once
    names = [n for n, _ in read_views(path, every=2)]
    assert len(names) == len(images) and names[1] == "board.avi#000002"
    r = run_calibrate(path, pattern="chessboard", cols=9, rows=6, square_m=0.03, every=2, max_views=15)
    assert r.n_views_used <= 15
    assert r.camera.fx == pytest.approx(600.0, rel=0.01)


def test_pattern_not_found_in_any_image_is_a_clear_error(tmp_path):
    for i in range(3):
        cv2.imwrite(str(tmp_path / f"blank_{i}.png"), np.full((120, 160), 128, np.uint8))
    with pytest.raises(InputError, match=r"pattern not found in any of 3 images: check cols and rows \(the inner corners"):
        run_calibrate(tmp_path, pattern="chessboard", cols=9, rows=6, square_m=0.025)


def test_corrupt_image_among_good_ones_is_skipped_and_reported(tmp_path):
    good = tmp_path / "good.png"
    cv2.imwrite(str(good), np.zeros((10, 12), np.uint8))
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"\x89PNG\r\n\x1a\n garbage")
    skipped: list[tuple[str, str]] = []
    names = [n for n, _ in read_views([good, bad, good], skipped=skipped)]
    assert names == ["good.png", "good.png"]
    assert [name for name, _ in skipped] == ["bad.png"] and "truncated PNG" in skipped[0][1]


def test_missing_input_is_an_error(tmp_path):
    with pytest.raises(InputError, match="input not found"):
        list(read_views(tmp_path / "nope.png"))
    with pytest.raises(InputError, match="holds no images"):
        list(read_views(tmp_path))


def test_unknown_dictionary_is_an_error():
    with pytest.raises(InputError, match="unknown marker dictionary"):
        CharucoBoard(5, 7, 0.04, 0.02, "7x7_9999")
    with pytest.raises(InputError, match="unknown marker dictionary"):
        run_calibration([], pattern="charuco", cols=5, rows=7, square_m=0.04, marker_m=0.02, dictionary="nonsense")


@pytest.mark.parametrize(
    "make",
    [
        lambda: ChessboardPattern(9, 6, 0.0),
        lambda: ChessboardPattern(9, 6, -0.02),
        lambda: ChessboardPattern(1, 6, 0.02),
        lambda: CharucoBoard(5, 7, 0.04, 0.0),
        lambda: CharucoBoard(5, 7, 0.02, 0.04),
        lambda: run_calibration(".", pattern="chessboard", cols=9, rows=6, square_m=0.0),
    ],
    ids=["zero-square", "negative-square", "one-column", "zero-marker", "marker-bigger-than-square", "cli-zero"],
)
def test_bad_sizes_are_errors(make):
    with pytest.raises(InputError):
        make()


def test_calibration_options_have_one_default_each_and_unknown_names_are_type_errors(tmp_path):
    from robosight.calib import CALIBRATION_DEFAULTS, CalibrationOptions, calibration_options

    assert set(CALIBRATION_DEFAULTS) == CalibrationOptions.__optional_keys__
    assert calibration_options({}) == dict(CALIBRATION_DEFAULTS)
    assert calibration_options({"cols": 5})["cols"] == 5
    with pytest.raises(TypeError, match="^run_calibration\\(\\) got an unexpected keyword argument 'colz'$"):
        run_calibration([], colz=5)  # type: ignore[call-arg]
    # The app's own name, before any input is looked at (the folder does not exist).
    with pytest.raises(TypeError, match="^run_calibrate\\(\\) got an unexpected keyword argument 'square'$"):
        run_calibrate(tmp_path / "nope", square=0.03)  # type: ignore[call-arg]


def test_run_calibrate_passes_its_options_on_as_given(tmp_path, monkeypatch):
    import robosight.calib

    calls: list[dict] = []
    monkeypatch.setattr(robosight.calib, "run_calibration", lambda views, **kwargs: calls.append(kwargs))
    run_calibrate(tmp_path, cols=5, rows=7, max_views=3, overwrite=True)
    run_calibrate(tmp_path, select=False, pattern="charuco", marker_m=0.02)
    (tmp_path / "clip.mp4").touch()  # a folder holding a video: its frames are near-duplicates
    run_calibrate(tmp_path)
    run_calibrate(tmp_path / "clip.mp4", drop_redundant=False)
    assert calls == [
        {"select": True, "drop_redundant": False, "skipped": [], "cols": 5, "rows": 7, "max_views": 3,
         "overwrite": True},
        {"select": False, "drop_redundant": False, "skipped": [], "pattern": "charuco", "marker_m": 0.02},
        {"select": True, "drop_redundant": True, "skipped": []},
        {"select": True, "drop_redundant": False, "skipped": []},
    ]


def test_bad_model_and_distortion_count_are_errors():
    _, obs, _ = _synthetic_views()
    with pytest.raises(InputError, match="n_dist"):
        calibrate(obs, n_dist=6)
    with pytest.raises(InputError, match="unknown camera model"):
        calibrate(obs, model="omni")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="at least 3 views"):
        calibrate(obs[:2])


@pytest.mark.parametrize("backend", ["opencv", "matplotlib"])
def test_report_images_are_drawn_with_either_backend(tmp_path, monkeypatch, backend):
    import sys

    if backend == "opencv":
        monkeypatch.setitem(sys.modules, "matplotlib", None)  # import fails: the OpenCV fallback draws
    else:
        pytest.importorskip("matplotlib", reason="matplotlib not installed (pip install 'robosight[plots]')")
    _, obs, _ = _synthetic_views()
    r = calibrate(obs)
    paths = save_report_images(r, obs, tmp_path / backend)
    for p in paths:
        img = cv2.imread(str(p))
        assert img is not None and min(img.shape[:2]) > 200
        assert img.std() > 10  # a drawn chart, not an empty canvas


# ----- view selection: stills keep every usable view, videos report what they drop --------------------
def _views_line(report: str) -> str:
    return next(line for line in report.splitlines() if line.startswith("- Views used:"))


@needs_chess
def test_max_views_above_the_views_found_uses_every_still_and_gives_the_same_camera(tmp_path):
    """13 sharp stills: --max-views 20 (or none) calibrates all 13, bit for bit the published solve."""
    ref = _chess_result()  # calibrate() on all 13 views: RMS 0.409 px, fx 536.07 (README, PROVENANCE.md)
    assert f"{ref.rms_px:.3f} {ref.camera.fx:.2f}" == "0.409 536.07"
    for max_views, folder in ((None, "plain"), (20, "capped"), (13, "exact")):
        r = run_calibrate(CHESS, square_m=1.0, max_views=max_views, report_dir=tmp_path / folder)
        assert (r.n_views_used, r.n_views_found) == (13, 13), max_views
        np.testing.assert_array_equal(r.camera.K, ref.camera.K)
        np.testing.assert_array_equal(r.camera.dist, ref.camera.dist)
        assert r.rms_px == ref.rms_px and r.worst_view == "left02.jpg"
        assert _views_line((tmp_path / folder / "report.md").read_text()) == "- Views used: 13 of 13 found"


@needs_chess
def test_sharp_stills_are_not_rejected_as_blurred_relative_to_each_other():
    """Sharpness varies 3.5x across the real set with the board's size and light; none of it is blur."""
    obs, _ = _chess_observations(False)
    sel = select_views(obs, max_views=40)
    assert not [d.name for d in sel.decisions if "blurred" in d.reason]
    assert sel.blur_threshold < min(o.sharpness for o in obs)


def _blurred_copies(images):
    """Two genuinely blurred views: a defocused copy of view 3 (Gaussian 1.5 px) and a 9 px motion blur of
    view 7, each still detected."""
    k = np.zeros((9, 9))
    k[4, :] = 1 / 9
    return {"defocused_03": cv2.GaussianBlur(images[3], (0, 0), 1.5), "shaken_07": cv2.filter2D(images[7], -1, k)}


def test_genuinely_blurred_stills_are_still_dropped_and_the_report_says_so(tmp_path):
    images, obs, _ = _synthetic_views()
    folder = tmp_path / "stills"
    folder.mkdir()
    for i, img in enumerate(images):
        cv2.imwrite(str(folder / f"synth_{i:02d}.png"), img)
    blurred = _blurred_copies(images)
    for name, img in blurred.items():
        cv2.imwrite(str(folder / f"{name}.png"), img)
    for max_views, rep in ((None, "plain"), (30, "capped")):
        r = run_calibrate(folder, square_m=0.03, max_views=max_views, report_dir=tmp_path / rep)
        assert (r.n_views_used, r.n_views_found) == (20, 22)
        assert {v.name for v in r.views} == {f"synth_{i:02d}.png" for i in range(20)}
        for n in ("fx", "fy", "cx", "cy"):
            assert getattr(r.camera, n) == pytest.approx(getattr(TRUE_CAM, n), rel=0.002)
        line = _views_line((tmp_path / rep / "report.md").read_text())
        assert line.startswith("- Views used: 20 of 22 found (2 dropped: ")
        assert "defocused_03.png (blurred: " in line and "shaken_07.png (blurred: " in line


def test_a_video_of_near_duplicate_frames_selects_a_subset_and_reports_what_it_dropped(tmp_path):
    path = tmp_path / "hold_still.avi"
    _board_video(path, "FFV1", 3)  # lossless; the board held still for three frames
    r = run_calibrate(path, square_m=0.03, every=1, report_dir=tmp_path / "rep")
    assert r.n_views_found == 60 and 10 <= r.n_views_used <= 20
    dropped = 60 - r.n_views_used
    line = _views_line((tmp_path / "rep" / "report.md").read_text())
    assert line.startswith(f"- Views used: {r.n_views_used} of 60 found ({dropped} dropped: ")
    assert "add no new image cells or tilt" in line
    assert r.camera.fx == pytest.approx(TRUE_CAM.fx, rel=0.005)


@needs_chess
def test_a_cap_below_the_views_found_is_reported_against_the_views_found(tmp_path):
    r = run_calibrate(CHESS, square_m=1.0, max_views=6, report_dir=tmp_path / "rep")
    assert (r.n_views_used, r.n_views_found) == (6, 13)
    text = (tmp_path / "rep" / "report.md").read_text()
    assert _views_line(text).startswith("- Views used: 6 of 13 found (7 dropped: ")
    assert "max_views=6 reached" in text  # library callers read the parameter's own name


@needs_chess
def test_a_cap_on_stills_fills_up_to_the_cap_instead_of_dropping_redundant_views():
    obs, _ = _chess_observations(False)
    sel = select_views(obs, max_views=12, drop_redundant=False)
    assert len(sel.kept) == 12
    assert [d.reason for d in sel.decisions if not d.kept] == ["max_views=12 reached"]


@needs_chess
def test_worst_view_describes_the_final_solve_after_rejecting_outliers():
    r = calibrate(_chess_observations(False)[0], reject_outliers=True)
    used = [v for v in r.views if v.used]
    assert r.worst_view == max(used, key=lambda v: v.rms_px).name != "left02.jpg"
    assert _chess_result().worst_view == "left02.jpg"


@needs_chess
def test_library_warnings_name_library_parameters():
    assert any("consider reject_outliers=True" in w for w in _chess_result().warnings)


@pytest.mark.parametrize(
    "text,expected",
    [
        ("max_views=6 reached", "--max-views 6 reached"),
        ("consider reject_outliers=True", "consider --reject-outliers"),
        ("reject_outliers=False stays; blur_ratio=0.5 stays", "reject_outliers=False stays; blur_ratio=0.5 stays"),
        ("my_max_views=6 and max_views=12.", "my_max_views=6 and --max-views 12."),
    ],
)
def test_options_named_in_messages_are_respelled_with_the_callers_names(text, expected):
    from robosight.calib.report import spell_options

    names = {"max_views": "--max-views", "reject_outliers": "--reject-outliers"}
    assert spell_options(text, names) == expected
    assert spell_options(text, None) == text
