"""Calibration reads its views through robosight.io (read_views -> open_source): a folder and a video of
the same views calibrate the same, and a suffix is a video exactly when io's VIDEO_SUFFIXES say so."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from robosight.apps.calibrate import run_calibrate
from robosight.calib import CharucoBoard, ChessboardPattern, detect_views, run_calibration
from robosight.camera import CameraModel
from robosight.errors import InputError
from robosight.geometry import Transform
from robosight.imagefile import IMAGE_SUFFIXES, VIDEO_SUFFIXES, read_image
from robosight.io import ImageFolderSource, VideoSource, is_video_input, open_source, read_views
from robosight.synth import Placement, Renderer, chessboard_target

CHARUCO = Path(__file__).resolve().parents[3] / "shared" / "data" / "real" / "charuco"


def _write_lossless_video(path: Path, images: list[np.ndarray]) -> None:
    h, w = images[0].shape[:2]
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"FFV1"), 5, (w, h))
    if not vw.isOpened():
        pytest.skip("no FFV1 (lossless) video writer in this OpenCV build")
    for img in images:
        vw.write(img)
    vw.release()


def _synthetic_chessboard_views(n: int = 8) -> list[np.ndarray]:
    cam = CameraModel.from_intrinsics(600.0, 605.0, 322.0, 238.0, 640, 480, dist=[-0.1, 0.03, 0, 0, 0])
    target, renderer, images = chessboard_target(10, 7, 0.03), Renderer(cam), []
    for i in range(n):
        tilt = np.radians(20 + 5 * (i % 3))
        az = np.radians(i * 137.5)
        R = cv2.Rodrigues(tilt * np.array([np.cos(az), np.sin(az), 0.0]))[0] @ np.diag([1.0, -1.0, -1.0])
        T = Transform.from_rt(R, [0.04 * ((i % 3) - 1), 0.03 * ((i // 3) % 3 - 1), 0.55])
        images.append(renderer.render([Placement(target, T)], background=128.0).image)
    return images


def _cases():
    yield pytest.param(_synthetic_chessboard_views, {"pattern": "chessboard", "cols": 9, "rows": 6, "square_m": 0.03},
                       id="synthetic-chessboard")
    real = pytest.mark.skipif(not CHARUCO.is_dir(), reason=f"real ChArUco images not found at {CHARUCO}")
    yield pytest.param(lambda: [read_image(CHARUCO / f"img_0{i}.jpg") for i in range(4)],
                       {"pattern": "charuco", "cols": 5, "rows": 7, "square_m": 0.04, "marker_m": 0.02,
                        "dictionary": "6x6_250"}, id="real-charuco", marks=real)


@pytest.mark.parametrize("make_images,options", list(_cases()))
def test_a_folder_and_a_video_of_the_same_views_give_the_same_corners_and_calibration(tmp_path, make_images, options):
    images = make_images()
    folder = tmp_path / "views"
    folder.mkdir()
    for k, img in enumerate(images):
        cv2.imwrite(str(folder / f"view_{k:02d}.png"), img)
    video = tmp_path / "views.avi"
    _write_lossless_video(video, images)

    from_folder = list(read_views(folder))
    from_video = list(read_views(video))
    assert [n for n, _ in from_folder] == [f"view_{k:02d}.png" for k in range(len(images))]
    assert [n for n, _ in from_video] == [f"views.avi#{k:06d}" for k in range(len(images))]
    spec = (ChessboardPattern(options["cols"], options["rows"], options["square_m"]) if options["pattern"] == "chessboard"
            else CharucoBoard(options["cols"], options["rows"], options["square_m"], options["marker_m"]))
    obs_f, _ = detect_views(from_folder, spec)
    obs_v, _ = detect_views(from_video, spec)
    assert len(obs_f) == len(obs_v) == len(images)
    for a, b in zip(obs_f, obs_v):
        np.testing.assert_array_equal(a.image_points, b.image_points)
        np.testing.assert_array_equal(a.object_points, b.object_points)
        assert (a.ids is None and b.ids is None) or np.array_equal(a.ids, b.ids)

    rf = run_calibrate(folder, select=False, **options)
    rv = run_calibrate(video, select=False, **options)
    np.testing.assert_array_equal(rf.camera.K, rv.camera.K)
    np.testing.assert_array_equal(rf.camera.dist, rv.camera.dist)
    assert rf.rms_px == rv.rms_px and rf.n_views_used == rv.n_views_used == len(images)


@pytest.mark.parametrize("suffix", VIDEO_SUFFIXES)
def test_every_video_suffix_of_io_is_a_video_to_calibration_too(tmp_path, suffix):
    """``.wmv`` (and every other suffix io calls a video) is read as a video by calibration: one list."""
    frames = [np.full((48, 64, 3), v, np.uint8) for v in (40, 120, 200)]
    path = tmp_path / f"clip{suffix}"
    _write_lossless_video(tmp_path / "clip.avi", frames)
    (tmp_path / "clip.avi").rename(path)  # FFmpeg reads the stream by its content, whatever the suffix
    assert is_video_input(path) and is_video_input(str(path).upper())
    source = open_source(path)
    assert isinstance(source, VideoSource)
    source.close()
    names = [n for n, _ in read_views(path, every=2)]
    assert names == [f"clip{suffix}#000000", f"clip{suffix}#000002"]
    assert [n for n, _ in read_views(tmp_path)] == [f"clip{suffix}#{k:06d}" for k in range(3)]  # in a folder too


@pytest.mark.parametrize("suffix", IMAGE_SUFFIXES)
def test_image_suffixes_are_images_to_calibration_and_io(tmp_path, suffix):
    assert not is_video_input(f"a{suffix}")
    path = tmp_path / f"a{suffix}"
    shape = (8, 8, 3) if suffix == ".ppm" else (8, 8)  # .pgm and .pbm hold grey, .ppm colour
    ok = cv2.imwrite(str(path), np.full(shape, 255, np.uint8))
    if not ok:
        pytest.skip(f"this OpenCV build cannot write {suffix}")
    source = open_source(path)
    assert isinstance(source, ImageFolderSource)
    assert [n for n, _ in read_views(path)] == [f"a{suffix}"]


def test_calib_takes_views_not_paths(tmp_path):
    with pytest.raises(InputError, match="read_views"):
        run_calibration(tmp_path, pattern="chessboard", cols=9, rows=6, square_m=0.03)
    with pytest.raises(InputError, match="no input images given"):
        list(read_views([]))
