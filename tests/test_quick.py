"""The one-call functions (robosight.quick), their doctests, the README quickstart, the lazy top-level
exports, and OpenCV's cv2.aruco.DICT_* constants as dictionary names; all on rendered ground truth."""

from __future__ import annotations

import contextlib
import doctest
import io
import math
import subprocess
import sys
import textwrap

import cv2
import numpy as np
import pytest

import robosight
import robosight.markers.dictionary
import robosight.quick
from robosight.camera import CameraModel, save_camera
from robosight.errors import CameraFileError, FrameError, InputError, RobosightError
from robosight.geometry import Transform
from robosight.markers import MarkerDetector, get_dictionary
from robosight.markers.dictionary import (
    DICTIONARY_NAMES,
    OPENCV_CONSTANTS,
    canonical_name,
    marker_bits,
)
from robosight.quick import detect_markers, marker_poses
from robosight.synth import Imaging, Placement, Renderer, marker_target
from robosight.synth.scenes import cluttered_background, demo_camera, viewed_pose

CAMERA = demo_camera()  # 640x480, f = 600 px, barrel distortion
_RENDERER = Renderer(CAMERA, 4)


_SHARP = Imaging()  # no blur, no noise


def _render(placements, imaging=_SHARP, seed=0):
    return _RENDERER.render(placements, cluttered_background(CAMERA.size, seed), imaging,
                            np.random.default_rng(seed)).image


def _pose(direction, distance, tilt_deg=0.0, axis_deg=0.0, spin_deg=0.0) -> Transform:
    return viewed_pose(direction, distance, math.radians(tilt_deg), math.radians(axis_deg), math.radians(spin_deg))


def _errors_mm_deg(T_true: Transform, T: Transform) -> tuple[float, float]:
    dt, da = T_true.distance_to(T)
    return dt * 1000.0, math.degrees(da)


# ----- doctests --------------------------------------------------------------------------------------
@pytest.mark.parametrize("module", [robosight.quick, robosight.markers.dictionary], ids=lambda m: m.__name__)
def test_docstring_examples_run_and_pass(module):
    result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0
    assert result.failed == 0


def test_every_public_quick_function_has_a_runnable_example():
    finder = doctest.DocTestFinder()
    for name in robosight.quick.__all__:
        func = getattr(robosight.quick, name)
        if func.__module__ != "robosight.quick":
            continue  # a re-export (load_camera): its own module documents it
        tests = [t for t in finder.find(func, name) if t.examples]
        assert tests, f"robosight.quick.{name} has no >>> example"


# ----- marker_poses against rendered ground truth -----------------------------------------------------
@pytest.mark.parametrize(
    "direction,tilt,axis,spin",
    [((0.05, -0.03), 10, 0, 10), ((0.05, -0.03), 30, 40, -60), ((-0.2, 0.15), 45, 120, 170), ((0.25, 0.2), 55, -30, 45)],
)
def test_marker_poses_match_the_rendered_pose_within_1mm_and_1deg_at_half_a_metre(direction, tilt, axis, spin):
    T_true = _pose(direction, 0.5, tilt, axis, spin)
    image = _render([Placement(marker_target("6x6_250", 23, 0.05), T_true)], Imaging(blur_sigma_px=0.6, noise_sigma=2.0))
    poses = marker_poses(image, CAMERA, 0.05)
    assert [p.marker_id for p in poses] == [23]
    mm, deg = _errors_mm_deg(T_true, poses[0].T_cam_marker)
    assert mm < 1.0 and deg < 1.0
    assert poses[0].T_cam_marker.to_frame == "cam" and poses[0].T_cam_marker.from_frame == "marker_23"
    assert poses[0].reprojection_error_px < 0.5


def test_a_face_on_marker_is_placed_within_1mm_and_flagged_ambiguous():
    # Face-on, a 5 cm square's orientation is weakly observable (both IPPE solutions fit the noisy corners
    # to ~0.03 px; measured 0.9-1.8 degrees off over 4 seeds): the position stays sub-millimetre and the
    # pose says it is ambiguous. From ~10 degrees of tilt the 1-degree bound above holds.
    for seed in range(3):
        T_true = _pose((0.05, -0.03), 0.5, 0, 0, 10)
        image = _render([Placement(marker_target("6x6_250", 23, 0.05), T_true)],
                        Imaging(blur_sigma_px=0.6, noise_sigma=2.0), seed=seed)
        (pose,) = marker_poses(image, CAMERA, 0.05)
        mm, deg = _errors_mm_deg(T_true, pose.T_cam_marker)
        assert mm < 1.0 and deg < 3.0
        assert pose.ambiguous


def test_marker_poses_finds_every_marker_of_a_scene_each_at_its_own_pose():
    truth = {3: _pose((-0.2, -0.1), 0.5, 20, 0, 0), 11: _pose((0.2, 0.1), 0.5, 35, 90, 30),
             40: _pose((0.0, 0.25), 0.5, 10, 45, -90)}
    # Imaging as a real lens gives it (blur 0.6 px, noise): on blur-free renders, edges that run along
    # pixel rows (spin 0) leave the edge fit ~0.2 px off (measured), ~1 mm at 0.5 m.
    image = _render([Placement(marker_target("6x6_250", i, 0.05), T) for i, T in truth.items()],
                    Imaging(blur_sigma_px=0.6, noise_sigma=2.0))
    poses = {p.marker_id: p for p in marker_poses(image, CAMERA, 0.05)}
    assert set(poses) == set(truth)
    for i, T in truth.items():
        mm, deg = _errors_mm_deg(T, poses[i].T_cam_marker)
        assert mm < 1.0 and deg < 1.0, (i, mm, deg)
        assert poses[i].detection_index >= 0


def test_marker_length_scales_the_distance_not_the_direction():
    T_true = _pose((0.05, -0.03), 0.5, 30, 40, 0)
    image = _render([Placement(marker_target("6x6_250", 5, 0.05), T_true)])
    (half,) = marker_poses(image, CAMERA, 0.025)
    assert half.distance_m == pytest.approx(0.25, abs=1e-3)


def test_files_and_arrays_give_the_same_poses(tmp_path):
    T_true = _pose((0.05, -0.03), 0.5, 30, 40, -60)
    image = _render([Placement(marker_target("6x6_250", 7, 0.05), T_true)])
    cv2.imwrite(str(tmp_path / "frame.png"), image)
    expected = marker_poses(image, CAMERA, 0.05)
    for flavour, name in [("opencv", "cam.yaml"), ("ros", "cam_ros.yaml"), ("json", "cam.json")]:
        path = save_camera(CAMERA, tmp_path / name, flavour)
        for image_arg in (tmp_path / "frame.png", str(tmp_path / "frame.png")):
            for camera_arg in (path, str(path)):
                got = marker_poses(image_arg, camera_arg, 0.05)
                assert [p.marker_id for p in got] == [7]
                # Files round the distortion coefficients to text; the pose agrees far below 1 um.
                assert got[0].T_cam_marker.distance_to(expected[0].T_cam_marker)[0] < 1e-6
    assert detect_markers(tmp_path / "frame.png").ids.tolist() == [7]


def test_a_camera_file_without_a_size_takes_the_image_size(tmp_path):
    text = save_camera(CAMERA, tmp_path / "full.yaml").read_text()
    lines = [ln for ln in text.splitlines() if not ln.startswith(("image_width:", "image_height:"))
             and "image_width" not in ln and "image_height" not in ln]
    (tmp_path / "nosize.yaml").write_text("\n".join(lines) + "\n")
    T_true = _pose((0.05, -0.03), 0.5, 30, 40, 0)
    image = _render([Placement(marker_target("6x6_250", 7, 0.05), T_true)])
    (pose,) = marker_poses(image, tmp_path / "nosize.yaml", 0.05)
    assert _errors_mm_deg(T_true, pose.T_cam_marker)[0] < 1.0


def test_a_camera_for_another_resolution_is_refused_with_both_sizes():
    image = _render([Placement(marker_target("6x6_250", 7, 0.05), _pose((0.0, 0.0), 0.5, 20))])
    half = CameraModel.from_intrinsics(300.0, 300.0, 159.5, 119.5, 320, 240)
    for call in (lambda: marker_poses(image, half, 0.05), lambda: detect_markers(image, camera=half)):
        with pytest.raises(InputError, match="320x240.*640x480"):
            call()


# ----- detect_markers -----------------------------------------------------------------------------------
def test_detect_markers_returns_corners_at_the_rendered_corners():
    T_true = _pose((0.1, 0.05), 0.5, 35, 60, 20)
    scene = [Placement(marker_target("6x6_250", 17, 0.05), T_true)]
    res = _RENDERER.render(scene, cluttered_background(CAMERA.size, 1), Imaging(), None)
    for camera in (None, CAMERA):
        found = detect_markers(res.image, camera=camera)
        assert found.ids.tolist() == [17]
        assert np.abs(found.corners[0] - res.truth[0].keypoints_px).max() < 0.3


def test_detect_markers_accepts_grey_images_and_other_refinements():
    image = _render([Placement(marker_target("6x6_250", 9, 0.05), _pose((0.0, 0.0), 0.4, 30))])
    grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    assert detect_markers(grey).ids.tolist() == [9]
    assert detect_markers(image, corner_refinement="subpix").ids.tolist() == [9]


def test_an_image_without_markers_gives_no_detections_and_no_poses():
    image = _render([])
    assert len(detect_markers(image)) == 0
    assert marker_poses(image, CAMERA, 0.05) == []


# ----- bad input: always the library's errors ------------------------------------------------------------
_IMAGE = np.zeros((480, 640, 3), np.uint8)


@pytest.mark.parametrize(
    "kwargs,error",
    [
        ({"image": None}, InputError),
        ({"image": [[0, 1], [2, 3]]}, InputError),
        ({"image": 3.5}, InputError),
        ({"image": np.zeros((480, 640), np.float32)}, InputError),
        ({"image": np.zeros((0, 0, 3), np.uint8)}, InputError),
        ({"image": np.zeros((480, 640, 2), np.uint8)}, InputError),
        ({"image": np.zeros(5, np.uint8)}, InputError),
        ({"image": "no/such/frame.png"}, InputError),
        ({"camera": None}, InputError),
        ({"camera": 5}, InputError),
        ({"camera": np.eye(3)}, InputError),
        ({"camera": "no/such/camera.yaml"}, InputError),
        ({"marker_length_m": 0.0}, InputError),
        ({"marker_length_m": -0.05}, InputError),
        ({"marker_length_m": float("nan")}, InputError),
        ({"marker_length_m": "0.05"}, InputError),
        ({"marker_length_m": True}, InputError),
        ({"dictionary": "6x6_251"}, InputError),
        ({"dictionary": 99}, InputError),
        ({"dictionary": -1}, InputError),
        ({"dictionary": True}, InputError),
        ({"dictionary": 10.0}, InputError),
        ({"dictionary": None}, InputError),
        ({"corner_refinement": "best"}, InputError),
    ],
)
def test_bad_arguments_raise_input_errors_not_numpy_tracebacks(kwargs, error):
    args = {"image": _IMAGE, "camera": CAMERA, "marker_length_m": 0.05, "dictionary": "6x6_250", **kwargs}
    with pytest.raises(error):
        marker_poses(**args)
    if "marker_length_m" not in kwargs and not ("camera" in kwargs and kwargs["camera"] is None):
        with pytest.raises(error):
            detect_markers(args["image"], args["dictionary"], args["camera"],
                           corner_refinement=args.get("corner_refinement", "edges"))


def test_unreadable_files_are_library_errors_naming_the_file(tmp_path):
    (tmp_path / "broken.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"\0" * 20)
    with pytest.raises(FrameError, match="broken.png"):
        detect_markers(tmp_path / "broken.png")
    (tmp_path / "bad.yaml").write_text("camera_matrix: [1, 2]\n")
    with pytest.raises(CameraFileError, match="bad.yaml"):
        marker_poses(_IMAGE, tmp_path / "bad.yaml", 0.05)
    with pytest.raises(InputError):
        marker_poses(tmp_path, CAMERA, 0.05)  # a folder is not an image file
    assert issubclass(FrameError, RobosightError) and issubclass(CameraFileError, RobosightError)


# ----- cv2.aruco.DICT_* constants ------------------------------------------------------------------------
_CV_CONSTANTS = sorted(n for n in dir(cv2.aruco) if n.startswith("DICT_") and isinstance(getattr(cv2.aruco, n), int))


def test_opencv_has_the_predefined_dictionaries_we_expect():
    assert len(_CV_CONSTANTS) >= 21  # 16 DICT_NxN_M, ARUCO_ORIGINAL, MIP_36h12, 4 APRILTAG (some spelled twice)
    assert {getattr(cv2.aruco, n) for n in _CV_CONSTANTS} == set(OPENCV_CONSTANTS)
    assert len(set(OPENCV_CONSTANTS.values())) == len(OPENCV_CONSTANTS) == len(DICTIONARY_NAMES)


@pytest.mark.parametrize("constant_name", _CV_CONSTANTS)
def test_every_opencv_constant_maps_to_our_name_and_the_same_dictionary(constant_name):
    value = getattr(cv2.aruco, constant_name)
    reference = cv2.aruco.getPredefinedDictionary(value)
    name = canonical_name(value)
    assert name in DICTIONARY_NAMES
    # Round trips: constant -> name -> dictionary, constant -> dictionary, and OpenCV's spelled name.
    for spelling in (value, np.int64(value), name, constant_name, name.upper()):
        d = get_dictionary(spelling)
        assert d.markerSize == reference.markerSize
        assert d.maxCorrectionBits == reference.maxCorrectionBits
        assert np.array_equal(d.bytesList, reference.bytesList), spelling
    assert canonical_name(constant_name) == name
    assert get_dictionary(value) is get_dictionary(name)  # one cached object per dictionary
    assert marker_bits(value) == reference.markerSize


@pytest.mark.parametrize(
    "constant,name,marker_id",
    [(cv2.aruco.DICT_4X4_50, "4x4_50", 3), (cv2.aruco.DICT_APRILTAG_36h11, "apriltag_36h11", 101),
     (cv2.aruco.DICT_ARUCO_ORIGINAL, "aruco_original", 600), (cv2.aruco.DICT_ARUCO_MIP_36h12, "aruco_mip_36h12", 40)],
)
def test_marker_detector_and_quick_functions_accept_opencv_constants(constant, name, marker_id):
    T_true = _pose((0.05, -0.03), 0.5, 30, 40, 15)
    image = _render([Placement(marker_target(name, marker_id, 0.05), T_true)])
    assert MarkerDetector(constant)(image, CAMERA).ids.tolist() == [marker_id]
    assert detect_markers(image, constant).ids.tolist() == [marker_id]
    (pose,) = marker_poses(image, CAMERA, 0.05, dictionary=constant)
    mm, deg = _errors_mm_deg(T_true, pose.T_cam_marker)
    assert pose.marker_id == marker_id and mm < 1.0 and deg < 1.0


def test_an_unknown_constant_names_the_valid_range_and_names():
    with pytest.raises(InputError, match=r"constant 99.*0-21.*6x6_250"):
        get_dictionary(99)
    with pytest.raises(InputError, match="cv2.aruco.DICT_"):
        canonical_name([10])  # type: ignore[arg-type]


# ----- the top-level package: lazy and cheap ---------------------------------------------------------------
def test_top_level_exports_are_the_quick_functions():
    assert robosight.marker_poses is robosight.quick.marker_poses
    assert robosight.detect_markers is robosight.quick.detect_markers
    assert robosight.load_camera is robosight.camera.load_camera
    assert {"marker_poses", "detect_markers", "load_camera", "RobosightError"} <= set(dir(robosight))
    assert set(robosight.__all__) >= {"marker_poses", "detect_markers", "load_camera", "RobosightError", "__version__"}
    with pytest.raises(AttributeError, match="no_such_thing"):
        robosight.no_such_thing  # noqa: B018


def test_importing_robosight_imports_no_opencv_numpy_or_scipy_until_a_quick_function_is_used():
    code = textwrap.dedent("""
        import sys
        import robosight
        heavy = ("cv2", "numpy", "scipy", "robosight.quick", "robosight.markers")
        assert not [m for m in heavy if m in sys.modules], [m for m in heavy if m in sys.modules]
        from robosight import marker_poses
        assert "cv2" in sys.modules and marker_poses.__module__ == "robosight.quick"
        print("ok")
    """)
    out = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


# ----- the README's Python quickstart, run as written ----------------------------------------------------
def _readme_quickstart() -> str:
    """The code block under "## Python quickstart" in README.md: the README itself is what runs."""
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    section = text.split("## Python quickstart", 1)[1]
    return section.split("```python\n", 1)[1].split("```", 1)[0]


README_QUICKSTART = _readme_quickstart()


def test_the_readme_quickstart_runs_and_prints_the_rendered_poses(tmp_path, monkeypatch):
    truth = {7: _pose((-0.15, -0.05), 0.5, 30, 40, -20), 42: _pose((0.2, 0.1), 0.6, 40, 100, 60)}
    image = _render([Placement(marker_target("6x6_250", i, 0.05), T) for i, T in truth.items()],
                    Imaging(blur_sigma_px=0.6, noise_sigma=2.0))
    cv2.imwrite(str(tmp_path / "frame.png"), image)
    save_camera(CAMERA, tmp_path / "camera.yaml")
    monkeypatch.chdir(tmp_path)
    assert len(README_QUICKSTART.strip().splitlines()) <= 15
    out = io.StringIO()
    with contextlib.redirect_stdout(out), np.printoptions():
        exec(compile(README_QUICKSTART, "README.md", "exec"), {"__name__": "__readme__"})  # noqa: S102 (our own text)
    text = out.getvalue()
    assert text.startswith("2 markers, ids [")
    for i, T in truth.items():
        assert f"marker {i}: {np.linalg.norm(T.translation):.3f} m away" in text
    # The printed 4x4 matrices are the rendered poses (to the 4 printed decimals, within 1 mm).
    blocks = text.split("T_cam_marker =\n")[1:]
    assert len(blocks) == 2
    for block, line in zip(blocks, [ln for ln in text.splitlines() if ln.startswith("marker ")]):
        marker_id = int(line.split()[1].rstrip(":"))
        rows = [[float(x) for x in row.strip(" []").split()] for row in block.splitlines()[:4]]
        printed = np.array(rows)
        assert np.abs(printed[:3, 3] - truth[marker_id].translation).max() < 1e-3
        assert np.abs(printed[:3, :3] - truth[marker_id].rotation).max() < 0.02  # ~1 degree
