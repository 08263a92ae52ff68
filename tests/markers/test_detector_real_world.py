"""Detector behaviour found on real photos: repeated ids, every corner mode in our pixel convention, the
undecoded-candidate hint, and the cheap checks that keep real scenes fast (all on renders with truth)."""

from __future__ import annotations

import numpy as np
import pytest

from robosight.camera import CameraModel
from robosight.geometry import Transform
from robosight.markers import MarkerDetector, get_dictionary
from robosight.markers.decode import screen_candidates, white_bit_range
from robosight.synth import Imaging, Placement, Renderer, chessboard_target, marker_target
from robosight.synth.scenes import cluttered_background, demo_camera, viewed_pose

CAMERA = demo_camera()
PINHOLE = CameraModel.from_intrinsics(600.0, 600.0, 319.5, 239.5, 640, 480)
_RENDERERS: dict[int, Renderer] = {}


def _render(camera, placements, imaging=Imaging(blur_sigma_px=0.6, noise_sigma=2.0), seed=0, background=None):
    r = _RENDERERS.setdefault(id(camera), Renderer(camera, 4))
    bg = cluttered_background(camera.size, seed) if background is None else background
    return r.render(placements, bg, imaging, np.random.default_rng(seed))


def _pose(direction, distance, tilt_deg=20.0, axis_deg=30.0, spin_deg=10.0):
    T = viewed_pose(direction, distance, np.radians(tilt_deg), np.radians(axis_deg), np.radians(spin_deg))
    return Transform(T.matrix, "cam", "marker")


def _match(det, truth, tol_px=2.0):
    """Indices of ``truth`` matched one-to-one (same id, every corner within ``tol_px``), and the number
    of detections left unmatched."""
    used: set[int] = set()
    unmatched = 0
    for i, c in zip(det.ids, det.corners):
        hit = [k for k, t in enumerate(truth)
               if k not in used and t.marker_id == int(i) and np.abs(c - t.keypoints_px).max() < tol_px]
        if hit:
            used.add(hit[0])
        else:
            unmatched += 1
    return used, unmatched


@pytest.mark.parametrize("refinement", ["edges", "none", "apriltag"])
def test_every_copy_of_a_repeated_id_is_reported(refinement):
    # Three prints of id 7 and one of id 3; sizes from ~25 px (half-resolution pass is not needed) to
    # ~75 px (found at both pyramid levels), so every pass must de-duplicate by place, not by id.
    t7, t3 = marker_target("6x6_250", 7, 0.05), marker_target("6x6_250", 3, 0.05)
    placements = [Placement(t7, _pose((-0.35, -0.2), 0.4)), Placement(t7, _pose((0.3, -0.15), 1.1, 40, 100)),
                  Placement(t7, _pose((-0.2, 0.25), 0.7, 10, 200)), Placement(t3, _pose((0.3, 0.2), 0.6, 30, 60))]
    res = _render(CAMERA, placements, seed=3)
    det = MarkerDetector("6x6_250", refinement)(res.image, CAMERA)
    matched, unmatched = _match(det, res.truth, 2.0 if refinement != "none" else 3.0)
    assert sorted(det.ids.tolist()) == [3, 7, 7, 7]
    assert matched == {0, 1, 2, 3} and unmatched == 0


def test_tracking_boxes_that_overlap_keep_two_neighbouring_same_id_markers():
    t5 = marker_target("6x6_250", 5, 0.05)
    placements = [Placement(t5, _pose((-0.06, 0.0), 0.6, 0, 0, 0)), Placement(t5, _pose((0.06, 0.0), 0.6, 0, 0, 0))]
    res = _render(PINHOLE, placements, seed=1)
    det = MarkerDetector("6x6_250")
    full = det(res.image, PINHOLE)
    assert sorted(full.ids.tolist()) == [5, 5]
    # One search box around both (as MarkerTracker merges overlapping boxes) and one box each.
    both = det(res.image, PINHOLE, rois=[(200, 160, 440, 320)])
    each = det(res.image, PINHOLE, rois=[(200, 160, 330, 320), (310, 160, 440, 320)])
    for found in (both, each):
        matched, unmatched = _match(found, res.truth)
        assert matched == {0, 1} and unmatched == 0


# Renders for the pixel-convention check: other seeds and poses than those APRILTAG_OFFSET_PX was measured on.
def _convention_views():
    rng = np.random.default_rng(2024)
    target = marker_target("6x6_250", 11, 0.05)
    for k in range(16):
        T = _pose(tuple(rng.uniform(-0.3, 0.3, 2)), rng.uniform(0.3, 0.9), rng.uniform(0, 50),
                  rng.uniform(0, 360), rng.uniform(0, 360))
        yield _render(CAMERA, [Placement(target, T)], Imaging(blur_sigma_px=0.6, noise_sigma=1.5), seed=100 + k)


@pytest.mark.parametrize("refinement", ["edges", "none", "subpix", "contour", "apriltag"])
def test_every_corner_mode_is_in_the_pixel_centre_convention(refinement):
    """The mean corner offset (u, v) from the truth is a shift of the pixel convention: it must be under
    0.05 px in every mode. (Radial, in/out, bias is a property of each mode and is checked elsewhere.)"""
    det = MarkerDetector("6x6_250", refinement)
    offsets = []
    for res in _convention_views():
        d = det(res.image, CAMERA)
        truth = res.truth[0].keypoints_px
        assert len(d) == 1 and d.ids[0] == 11
        offsets.append((d.corners[0] - truth).mean(axis=0))
    mean = np.mean(offsets, axis=0)
    assert np.all(np.abs(mean) < 0.05), f"{refinement}: mean offset {mean} px"


def test_wrong_dictionary_finds_nothing_but_counts_the_undecoded_squares():
    placements = [Placement(marker_target("apriltag_36h11", i, 0.05), _pose((x, 0.0), 0.5, 15, 30 * i, 0))
                  for i, x in enumerate((-0.3, 0.0, 0.3))]
    res = _render(CAMERA, placements, seed=4)
    right = MarkerDetector("apriltag_36h11")(res.image, CAMERA)
    assert sorted(right.ids.tolist()) == [0, 1, 2] and right.undecoded == 0
    for refinement in ("edges", "none"):
        wrong = MarkerDetector("4x4_50", refinement)(res.image, CAMERA)
        assert len(wrong) == 0
        assert wrong.undecoded >= 3, refinement


def test_plain_dark_squares_are_not_taken_for_marker_candidates():
    # A chessboard's black squares have a dark border inside a bright ring, like a marker, but no white
    # bits: screening drops them before the (costly) refinement and decoding.
    board = chessboard_target(6, 5, 0.04)
    res = _render(PINHOLE, [Placement(board, _pose((0.0, 0.0), 0.9, 10, 0, 0))], seed=2,
                  background=np.full((480, 640), 150.0, np.float32))
    det = MarkerDetector("6x6_250")
    found = det(res.image, PINHOLE)
    assert len(found) == 0
    # The squares themselves, as quads, are screened out; a real marker at the same size is kept.
    Tb = res.truth[0].T_cam_target
    sq = 0.04
    centres = [(-2.5 + i, 2.0 - j) for i in range(6) for j in range(5) if (i + j) % 2 == 0]
    quads = np.stack([PINHOLE.project(Tb.apply(np.array([[(x - .5) * sq, (y + .5) * sq, 0], [(x + .5) * sq, (y + .5) * sq, 0],
                                                         [(x + .5) * sq, (y - .5) * sq, 0], [(x - .5) * sq, (y - .5) * sq, 0]])))
                      for x, y in centres])
    gray = res.image[:, :, 0]
    assert not screen_candidates(gray, quads, 8, white_bit_range(get_dictionary("6x6_250"))).any()
    marker = _render(PINHOLE, [Placement(marker_target("6x6_250", 1, 0.04), _pose((0.0, 0.0), 0.9, 10, 0, 0))], seed=2)
    q = marker.truth[0].keypoints_px[None]
    assert screen_candidates(marker.image[:, :, 0], q, 8, white_bit_range(get_dictionary("6x6_250"))).all()


def test_white_bit_range_covers_every_code_of_the_predefined_dictionaries():
    lo, hi = white_bit_range(get_dictionary("4x4_1000"))
    assert 0.1 <= lo <= 0.15 and 0.85 <= hi <= 0.9  # 2 of 16 bits at least, 14 at most
    lo, hi = white_bit_range(get_dictionary("apriltag_36h11"))
    assert 0.25 <= lo < hi <= 0.75


def test_fast_ideal_pixels_match_the_exact_undistortion():
    rng = np.random.default_rng(0)
    uv = np.column_stack([rng.uniform(0, 639, 500), rng.uniform(0, 479, 500)])
    uv = np.vstack([uv, [[-3.0, 10.0], [700.0, 500.0]]])  # outside: exact fallback
    exact = CAMERA.undistort_points(uv)  # ideal pinhole pixels with the same K
    fast = CAMERA.ideal_pixels_fast(uv)
    assert np.abs(fast - exact).max() < 0.003
    assert np.array_equal(PINHOLE.ideal_pixels_fast(uv), uv)


def test_video_mode_follows_each_copy_of_an_id_with_its_own_track_id():
    from robosight.markers import MarkerTracker
    from robosight.synth.scenes import MarkerMotion, MarkerScene

    def motion(direction, phase):
        return MarkerMotion(direction=direction, distance_range_m=(0.5, 0.7), distance_period_s=3.0,
                            distance_phase=phase, tilt_max_rad=np.radians(30), tilt_period_s=2.0, tilt_phase=phase,
                            tilt_axis_rate=0.3, spin_rate=0.8, spin_phase=phase, wobble=0.08, wobble_period_s=1.5)

    t4 = marker_target("6x6_250", 4, 0.05)
    scene = MarkerScene(camera=CAMERA, dictionary="6x6_250", marker_length_m=0.05, fps=30.0, n_frames=24, seed=5,
                        markers=[(t4, motion((-0.25, -0.1), 0.0)), (t4, motion((0.2, 0.12), 2.0)),
                                 (marker_target("6x6_250", 9, 0.05), motion((0.0, 0.25), 4.0))])
    tracker = MarkerTracker(MarkerDetector("6x6_250"), full_frame_every=8)
    owner: dict[int, int] = {}  # track id -> index of the true marker it follows
    for i in range(scene.n_frames):
        _, res = scene.frame(i)
        det = tracker(res.image, CAMERA)
        assert det.track_ids is not None and len(set(det.track_ids.tolist())) == len(det)
        for tid, mid, c in zip(det.track_ids.tolist(), det.ids, det.corners):
            k = int(np.argmin([np.abs(c - t.keypoints_px).max() for t in res.truth]))
            assert res.truth[k].marker_id == mid and np.abs(c - res.truth[k].keypoints_px).max() < 1.0
            assert owner.setdefault(tid, k) == k  # a track never jumps to the other copy
        assert sorted(det.ids.tolist()) == [4, 4, 9]
    assert set(owner.values()) == {0, 1, 2} and len(owner) == 3  # one track per marker for the whole clip
    assert tracker.roi_frames >= 15


def _blurred_views(length_px, n=8, seed=0):
    """5 cm markers at 0.7-1.1 m (25-45 px) under a motion streak of ``length_px`` in a random direction."""
    rng = np.random.default_rng([seed, int(10 * length_px)])
    target = marker_target("apriltag_36h11", 21, 0.05)
    for k in range(n):
        T = _pose(tuple(rng.uniform(-0.25, 0.25, 2)), rng.uniform(0.7, 1.1), rng.uniform(0, 45),
                  rng.uniform(0, 360), rng.uniform(0, 360))
        imaging = Imaging(motion_blur_px=length_px, motion_blur_angle_rad=float(rng.uniform(0, np.pi)),
                          blur_sigma_px=0.6, noise_sigma=2.0, shot_noise=0.1)
        yield _render(CAMERA, [Placement(target, T)], imaging, seed=200 + k)


@pytest.mark.parametrize("length_px", [4.0, 7.0])
def test_motion_blurred_markers_get_unbiased_corners_from_the_whole_pattern_fit(length_px):
    """The edge-line fit alone drifts under a streak longer than a cell; the whole-pattern fit with its
    blur keeps corners within the issue's 0.25 px RMSE and without radial bias."""
    det, plain = MarkerDetector("apriltag_36h11"), MarkerDetector("apriltag_36h11")
    plain.deblur = False
    err, err_plain, radial = [], [], []
    for res in _blurred_views(length_px):
        truth = res.truth[0].keypoints_px
        a, b = det(res.image, CAMERA), plain(res.image, CAMERA)
        if len(a) != 1 or len(b) != 1:
            continue
        err += list(np.linalg.norm(a.corners[0] - truth, axis=1))
        err_plain += list(np.linalg.norm(b.corners[0] - truth, axis=1))
        out = (truth - truth.mean(axis=0)) / np.linalg.norm(truth - truth.mean(axis=0), axis=1, keepdims=True)
        radial += list(((a.corners[0] - truth) * out).sum(axis=1))
    assert len(err) >= 4 * 4  # at least 4 of the 8 views decoded
    rmse, rmse_plain = np.sqrt(np.mean(np.square(err))), np.sqrt(np.mean(np.square(err_plain)))
    assert rmse < 0.25 and abs(np.mean(radial)) < 0.1, (rmse, np.mean(radial))
    assert rmse < rmse_plain


def test_whole_pattern_fit_recovers_the_streak_and_leaves_sharp_corners_where_they_are():
    from robosight.markers.align import align_markers

    target = marker_target("apriltag_36h11", 21, 0.05)
    T = _pose((0.05, 0.0), 0.8, 25, 40, 15)
    angle = np.radians(30.0)
    res = _render(PINHOLE, [Placement(target, T)], Imaging(motion_blur_px=6.0, motion_blur_angle_rad=angle,
                                                           blur_sigma_px=0.5, noise_sigma=1.0), seed=7)
    truth = res.truth[0].keypoints_px
    gray = res.image[:, :, 0]
    start = truth + np.random.default_rng(0).normal(0, 0.6, truth.shape)  # a poor start, 0.6 px per axis
    fit = align_markers(gray, start[None], np.array([21]), get_dictionary("apriltag_36h11"))
    assert fit.ok[0] and np.abs(fit.corners[0] - truth).max() < 0.15
    lam, vec = np.linalg.eigh(fit.blur_cov[0])
    assert np.sqrt(12 * (lam[1] - lam[0])) == pytest.approx(6.0, abs=1.0)  # streak length, px
    assert abs(np.cos(np.arctan2(vec[1, 1], vec[0, 1]) - angle)) > np.cos(np.radians(8))  # its direction
    sharp = _render(PINHOLE, [Placement(target, T)], Imaging(blur_sigma_px=0.5, noise_sigma=1.0), seed=7)
    fit = align_markers(sharp.image[:, :, 0], truth[None], np.array([21]), get_dictionary("apriltag_36h11"))
    assert fit.ok[0] and np.abs(fit.corners[0] - truth).max() < 0.08
    for other in (22, 5):  # another id's bits do not explain the image: the fit refuses, corners kept
        wrong = align_markers(gray, start[None], np.array([other]), get_dictionary("apriltag_36h11"))
        assert not wrong.ok[0] and np.array_equal(wrong.corners[0], start)


@pytest.mark.parametrize("camera", [CAMERA, CameraModel.from_intrinsics(300.0, 300.0, 320.0, 240.0, 640, 480,
                                                                   [0.05, -0.01, 0.002, 0.0], "fisheye")],
                         ids=["pinhole-distorted", "fisheye"])
def test_distorting_ideal_pixels_inverts_the_undistortion(camera):
    rng = np.random.default_rng(1)
    uv = np.column_stack([rng.uniform(20, 620, 200), rng.uniform(20, 460, 200)])
    assert np.abs(camera.distort_ideal_pixels(camera.undistort_points(uv)) - uv).max() < 1e-6


def test_running_the_two_pyramid_levels_at_once_finds_the_same_markers():
    import cv2

    t = marker_target("6x6_250", 8, 0.05)
    placements = [Placement(t, _pose((-0.3, 0.0), 0.35, 20, 10, 5)), Placement(t, _pose((0.3, 0.1), 1.0, 30, 80, 40))]
    res = _render(CAMERA, placements, seed=9)
    threads = cv2.getNumThreads()
    try:
        found = {}
        for n in (1, 2):
            cv2.setNumThreads(n)
            found[n] = MarkerDetector("6x6_250")(res.image, CAMERA)
    finally:
        cv2.setNumThreads(threads)
    assert sorted(found[1].ids.tolist()) == sorted(found[2].ids.tolist()) == [8, 8]
    a, b = (np.stack(sorted(f.corners, key=lambda q: q[0, 0])) for f in (found[1], found[2]))
    assert np.array_equal(a, b)


def test_large_markers_under_a_long_streak_are_fitted_in_a_shrunk_image_to_a_quarter_pixel():
    # 5 cm at 0.3-0.4 m: 75-100 px sides, cells over MAX_CELL_PX, so the fit runs at half resolution;
    # an 8 px streak there is wider than the edge fit's window.
    rng = np.random.default_rng(31)
    det = MarkerDetector("apriltag_36h11")
    target = marker_target("apriltag_36h11", 2, 0.05)
    err = []
    for k in range(4):
        T = _pose(tuple(rng.uniform(-0.1, 0.1, 2)), rng.uniform(0.3, 0.4), rng.uniform(0, 40),
                  rng.uniform(0, 360), rng.uniform(0, 360))
        res = _render(CAMERA, [Placement(target, T)], Imaging(motion_blur_px=8.0, motion_blur_angle_rad=float(
            rng.uniform(0, np.pi)), blur_sigma_px=0.6, noise_sigma=2.0), seed=300 + k)
        d = det(res.image, CAMERA)
        assert len(d) == 1
        err += list(np.linalg.norm(d.corners[0] - res.truth[0].keypoints_px, axis=1))
    assert np.sqrt(np.mean(np.square(err))) < 0.25


def test_a_forked_child_detects_with_both_pyramid_levels():
    import multiprocessing

    import cv2

    if "fork" not in multiprocessing.get_all_start_methods():
        pytest.skip("no fork on this platform")
    res = _render(CAMERA, [Placement(marker_target("6x6_250", 8, 0.05), _pose((0.0, 0.0), 0.5))], seed=2)
    threads = cv2.getNumThreads()
    cv2.setNumThreads(2)
    try:
        MarkerDetector("6x6_250")(res.image, CAMERA)  # the parent's pool exists now
        with multiprocessing.get_context("fork").Pool(1) as pool:
            ids = pool.apply_async(_detect_ids, (res.image,)).get(timeout=60)
    finally:
        cv2.setNumThreads(threads)
    assert ids == [8]


def _detect_ids(image):
    import cv2

    cv2.setNumThreads(2)
    return MarkerDetector("6x6_250")(image, CAMERA).ids.tolist()
