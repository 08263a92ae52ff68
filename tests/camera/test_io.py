"""Camera file I/O: round trips per flavour, recorded version and units, real OpenCV files, bad files."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robosight.camera import CameraModel, load_camera, save_camera
from robosight.errors import CameraFileError, InputError

REAL = Path("/work/shared/data/real/charuco")
FLAVOURS = ["opencv", "ros", "json"]

# Values with long binary expansions, so a lossy writer (fixed decimals, float32) would be caught.
_FX, _FY, _CX, _CY = 612.3456789012345, 610.9876543210987, 319.123456789, 241.987654321
_RNG = np.random.default_rng(7)
CAMERAS = {
    "no-distortion": CameraModel.from_intrinsics(_FX, _FY, _CX, _CY, 640, 480),
    "dist-5": CameraModel.from_intrinsics(_FX, _FY, _CX, _CY, 640, 480, dist=_RNG.normal(0, 0.05, 5)),
    "dist-8": CameraModel.from_intrinsics(_FX, _FY, _CX, _CY, 1280, 720, dist=_RNG.normal(0, 0.05, 8)),
    "dist-14": CameraModel.from_intrinsics(_FX, _FY, _CX, _CY, 640, 480, dist=_RNG.normal(0, 0.01, 14)),
    "fisheye": CameraModel.from_intrinsics(
        _FX / 2, _FY / 2, _CX, _CY, 640, 480, dist=_RNG.normal(0, 0.01, 4), model="fisheye"
    ),
}


@pytest.mark.parametrize("camera_id", CAMERAS)
@pytest.mark.parametrize("flavour", FLAVOURS)
def test_save_then_load_returns_the_same_camera(tmp_path: Path, flavour: str, camera_id: str) -> None:
    camera = CAMERAS[camera_id]
    path = save_camera(camera, tmp_path / "camera.yaml", flavour)  # type: ignore[arg-type]
    loaded = load_camera(path)
    assert loaded == camera  # exact: K, dist, size and model
    assert loaded.model == camera.model and loaded.dist.shape == camera.dist.shape


def _read_back(path: Path, flavour: str) -> dict[str, Any]:
    """The written file as plain data, read by the tool its flavour is for (not by robosight)."""
    if flavour == "json":
        return json.loads(path.read_text())
    if flavour == "ros":
        return yaml.safe_load(path.read_text())
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    units = fs.getNode("units")
    out = {
        "robosight_format_version": int(fs.getNode("robosight_format_version").real()),
        "units": {k: units.getNode(k).string() for k in units.keys()},
        "model": fs.getNode("model").string(),
        "K": fs.getNode("camera_matrix").mat(),
        "dist": fs.getNode("distortion_coefficients").mat(),
        "image_width": int(fs.getNode("image_width").real()),
    }
    fs.release()
    return out


@pytest.mark.parametrize("flavour", FLAVOURS)
def test_written_file_records_format_version_and_units(tmp_path: Path, flavour: str) -> None:
    path = save_camera(CAMERAS["dist-5"], tmp_path / "c", flavour)  # type: ignore[arg-type]
    data = _read_back(path, flavour)
    version_key = "format_version" if flavour == "json" else "robosight_format_version"
    assert data[version_key] == 1
    assert data["units"]["camera_matrix"] == "pixels"
    assert data["units"]["distortion_coefficients"] == "dimensionless"


def test_opencv_file_is_readable_by_plain_cv2_filestorage(tmp_path: Path) -> None:
    camera = CAMERAS["dist-8"]
    data = _read_back(save_camera(camera, tmp_path / "c.yml", "opencv"), "opencv")
    assert np.array_equal(data["K"], camera.K)
    assert np.array_equal(data["dist"].ravel(), camera.dist)
    assert data["image_width"] == 1280 and data["model"] == "pinhole"


def test_opencv_fisheye_file_records_the_model_node(tmp_path: Path) -> None:
    data = _read_back(save_camera(CAMERAS["fisheye"], tmp_path / "c.yml", "opencv"), "opencv")
    assert data["model"] == "fisheye"


@pytest.mark.parametrize(
    ("camera_id", "ros_model"),
    [
        ("no-distortion", "plumb_bob"),
        ("dist-5", "plumb_bob"),
        ("dist-8", "rational_polynomial"),
        ("dist-14", "rational_polynomial"),
        ("fisheye", "equidistant"),
    ],
)
def test_ros_file_has_camera_info_layout_and_ros_model_name(
    tmp_path: Path, camera_id: str, ros_model: str
) -> None:
    camera = CAMERAS[camera_id]
    data = _read_back(save_camera(camera, tmp_path / "c.yaml", "ros", camera_name="left"), "ros")
    assert data["distortion_model"] == ros_model
    assert data["camera_name"] == "left"
    assert (data["image_width"], data["image_height"]) == camera.size
    assert data["camera_matrix"] == {"rows": 3, "cols": 3, "data": camera.K.ravel().tolist()}
    assert data["distortion_coefficients"]["cols"] == camera.dist.size
    assert data["rectification_matrix"]["data"] == np.eye(3).ravel().tolist()
    p = np.array(data["projection_matrix"]["data"]).reshape(3, 4)
    # P is the rectified image's camera (ROS's camera_calibration: OpenCV's new camera matrix, alpha 0);
    # it equals K only without distortion.
    expected = camera.K if not np.any(camera.dist) else _opencv_new_camera_matrix(camera)
    assert np.allclose(p[:, :3], expected, rtol=1e-9, atol=1e-9) and not p[:, 3].any()


def _opencv_new_camera_matrix(camera) -> np.ndarray:
    import cv2

    if camera.model == "fisheye":
        return cv2.fisheye.estimateNewCameraMatrixForUndistortRectify(
            camera.K, camera.dist.reshape(-1)[:4], camera.size, np.eye(3), balance=0.0)
    return cv2.getOptimalNewCameraMatrix(camera.K, camera.dist, camera.size, 0.0)[0]


def test_real_opencv_charuco_calibration_loads() -> None:
    camera = load_camera(REAL / "tutorial_camera_charuco.yml")
    assert camera.fx == pytest.approx(452.5107, abs=1e-3)
    assert camera.fy == pytest.approx(456.7671, abs=1e-3)
    assert (camera.cx, camera.cy) == pytest.approx((317.7030, 277.7516), abs=1e-3)
    assert camera.size == (640, 480) and camera.model == "pinhole" and camera.dist.size == 5


def test_real_opencv_file_without_image_size_names_the_field_and_takes_image_size() -> None:
    path = REAL / "tutorial_camera_params.yml"
    with pytest.raises(CameraFileError) as info:
        load_camera(path)
    assert info.value.field == "image_width" and "image_size=" in str(info.value)
    camera = load_camera(path, image_size=(640, 480))
    assert camera.size == (640, 480)
    assert (camera.fx, camera.fy) == pytest.approx((628.158, 628.156))


def test_image_size_that_contradicts_the_file_is_an_error() -> None:
    path = REAL / "tutorial_camera_charuco.yml"
    with pytest.raises(CameraFileError, match=r"640x480.*\(1280, 720\)"):
        load_camera(path, image_size=(1280, 720))


@pytest.mark.parametrize("image_size", [(640,), (0, 480), (640.0, 480), "640x480", (70000, 480), (640, True)])
def test_invalid_image_size_argument_is_an_input_error(image_size: Any) -> None:
    with pytest.raises(InputError, match="image_size"):
        load_camera(REAL / "tutorial_camera_params.yml", image_size=image_size)


def test_missing_file_is_an_input_error_naming_the_path(tmp_path: Path) -> None:
    path = tmp_path / "nowhere" / "camera.yml"
    with pytest.raises(InputError, match="not found") as info:
        load_camera(path)
    assert str(path) in str(info.value)
    assert not isinstance(info.value, CameraFileError)


# ----- files written by other tools ------------------------------------------------------------------
ROS_CALIBRATOR_FILE = """\
image_width: 640
image_height: 480
camera_name: narrow_stereo
camera_matrix:
  rows: 3
  cols: 3
  data: [430.21555, 0, 306.691343, 0, 430.531693, 227.2248, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.337586, 0.111612, -2.18e-4, -2.32e-04, 1e-05]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [356.3, 0, 305.8, 0, 0, 385.6, 226.4, 0, 0, 0, 1, 0]
"""


def test_loads_ros_calibrator_file_including_exponents_without_a_dot(tmp_path: Path) -> None:
    path = tmp_path / "ost.yaml"
    path.write_text(ROS_CALIBRATOR_FILE)
    camera = load_camera(path)
    assert camera.fx == 430.21555 and camera.size == (640, 480) and camera.model == "pinhole"
    # PyYAML alone reads "1e-05" as a string; the loader must read it as the number it is.
    np.testing.assert_array_equal(camera.dist, [-0.337586, 0.111612, -2.18e-4, -2.32e-4, 1e-5])


def test_loads_ros_equidistant_file_as_fisheye(tmp_path: Path) -> None:
    text = ROS_CALIBRATOR_FILE.replace("plumb_bob", "equidistant").replace(
        "cols: 5\n  data: [-0.337586, 0.111612, -2.18e-4, -2.32e-04, 1e-05]",
        "cols: 4\n  data: [0.01, -0.002, 0.0003, -0.00004]",
    )
    path = tmp_path / "fisheye.yaml"
    path.write_text(text)
    camera = load_camera(path)
    assert camera.model == "fisheye" and camera.dist.tolist() == [0.01, -0.002, 0.0003, -0.00004]


def test_loads_opencv_tutorial_file_with_fisheye_model_flag(tmp_path: Path) -> None:
    text = (REAL / "tutorial_camera_charuco.yml").read_text()
    start = text.index("distortion_coefficients:")
    end = text.index("avg_reprojection_error:")
    fisheye_dist = "distortion_coefficients: !!opencv-matrix\n   rows: 4\n   cols: 1\n   dt: d\n"
    fisheye_dist += "   data: [ 0.01, -0.002, 3.0e-04, -4.0e-05 ]\n"
    text = text[:start] + fisheye_dist + text[end:]
    text = text.replace("flags: 0\n", "flags: 0\nfisheye_model: 1\n")
    path = tmp_path / "fisheye.yml"
    path.write_text(text)
    camera = load_camera(path)
    assert camera.model == "fisheye" and camera.dist.tolist() == [0.01, -0.002, 3.0e-4, -4.0e-5]


def test_loads_opencv_json_filestorage(tmp_path: Path) -> None:
    camera = CAMERAS["dist-5"]
    path = tmp_path / "opencv.json"
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_FORMAT_JSON)
    fs.write("image_width", camera.width)
    fs.write("image_height", camera.height)
    fs.write("camera_matrix", camera.K)
    fs.write("distortion_coefficients", camera.dist.reshape(-1, 1))
    fs.release()
    assert load_camera(path) == camera


@pytest.mark.parametrize("flavour", FLAVOURS)
def test_file_from_a_newer_format_version_is_rejected(tmp_path: Path, flavour: str) -> None:
    path = save_camera(CAMERAS["dist-5"], tmp_path / "c", flavour)  # type: ignore[arg-type]
    key = "format_version" if flavour == "json" else "robosight_format_version"
    text = path.read_text()
    assert f'"{key}": 1' in text or f"{key}: 1" in text
    path.write_text(text.replace(f'"{key}": 1', f'"{key}": 2').replace(f"{key}: 1", f"{key}: 2"))
    with pytest.raises(CameraFileError, match="newer") as info:
        load_camera(path)
    assert info.value.field == key


# ----- malformed files -------------------------------------------------------------------------------
_ROS: dict[str, Any] = yaml.safe_load(ROS_CALIBRATOR_FILE)
_JSON: dict[str, Any] = {
    "format_version": 1,
    "model": "pinhole",
    "image_width": 640,
    "image_height": 480,
    "camera_matrix": [[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]],
    "distortion_coefficients": [0.1, -0.05, 0.0, 0.0, 0.0],
}
_OPENCV = (REAL / "tutorial_camera_charuco.yml").read_text()
_DELETE = object()


def _changed(base: dict[str, Any], changes: dict[str, Any]) -> dict[str, Any]:
    """Deep copy of ``base`` with ``changes`` applied; keys may be dotted (``camera_matrix.rows``)."""
    doc = copy.deepcopy(base)
    for dotted, value in changes.items():
        *parents, last = dotted.split(".")
        node = doc
        for key in parents:
            node = node[key]
        if value is _DELETE:
            del node[last]
        else:
            node[last] = value
    return doc


def _ros(**changes: Any) -> str:
    return yaml.safe_dump(_changed(_ROS, {k.replace("__", "."): v for k, v in changes.items()}))


def _json(**changes: Any) -> str:
    return json.dumps(_changed(_JSON, changes))


def _opencv(old: str, new: str) -> str:
    """The real OpenCV file with ``old`` replaced by ``new`` (which must be there: else the table would
    test the unchanged, valid file)."""
    assert old in _OPENCV, old
    return _OPENCV.replace(old, new, 1)


K_DATA = _ROS["camera_matrix"]["data"]

BAD_FILES = [
    # (id, file content, field named in the error; None = the file as a whole)
    ("empty", "", None),
    ("unparseable-yaml", "image_width: [640\ncamera_matrix: {", None),
    ("unparseable-json", '{"image_width": 640,', None),
    ("unparseable-opencv", "%YAML:1.0\n---\ncamera_matrix: [1, 2\n  foo: : :\n", None),
    ("top-level-list", "- 640\n- 480\n", None),
    ("not-utf8", b"\xff\xfe\x00garbage", None),
    ("ros-K-2x2", _ros(camera_matrix={"rows": 2, "cols": 2, "data": [1, 0, 0, 1]}), "camera_matrix"),
    ("ros-K-rows-cols-vs-data", _ros(camera_matrix__data=K_DATA[:8]), "camera_matrix"),
    ("ros-dist-rows-cols-vs-data", _ros(distortion_coefficients__cols=4), "distortion_coefficients"),
    ("ros-K-no-data", _ros(camera_matrix__data=_DELETE), "camera_matrix"),
    ("ros-K-not-a-matrix", _ros(camera_matrix="identity"), "camera_matrix"),
    ("ros-fx-negative", _ros(camera_matrix__data=[-430.0, *K_DATA[1:]]), "camera_matrix"),
    ("ros-fy-zero", _ros(camera_matrix__data=[*K_DATA[:4], 0, *K_DATA[5:]]), "camera_matrix"),
    ("ros-K-non-numeric", _ros(camera_matrix__data=["430", *K_DATA[1:]]), "camera_matrix"),
    ("ros-K-boolean", _ros(camera_matrix__data=[True, *K_DATA[1:]]), "camera_matrix"),
    (
        "ros-dist-length-6",
        _ros(distortion_coefficients={"rows": 1, "cols": 6, "data": [0.0] * 6}),
        "distortion_coefficients",
    ),
    ("ros-equidistant-with-5", _ros(distortion_model="equidistant"), "distortion_coefficients"),
    ("ros-unknown-model", _ros(distortion_model="mei"), "distortion_model"),
    ("ros-missing-K", _ros(camera_matrix=_DELETE), "camera_matrix"),
    ("ros-missing-dist", _ros(distortion_coefficients=_DELETE), "distortion_coefficients"),
    ("ros-missing-height", _ros(image_height=_DELETE), "image_height"),
    ("ros-width-text", _ros(image_width="wide"), "image_width"),
    ("ros-width-zero", _ros(image_width=0), "image_width"),
    (
        "ros-projection-3x3",
        _ros(projection_matrix={"rows": 3, "cols": 3, "data": K_DATA}),
        "projection_matrix",
    ),
    ("ros-newer-version-text", _ros(robosight_format_version="one"), "robosight_format_version"),
    ("ros-units-mm", _ros(units={"camera_matrix": "millimetres"}), "units.camera_matrix"),
    ("json-K-nan", _json(camera_matrix=[[float("nan"), 0, 320], [0, 500, 240], [0, 0, 1]]), "camera_matrix"),
    ("json-K-ragged", _json(camera_matrix=[[500, 0, 320], [0, 500], [0, 0, 1]]), "camera_matrix"),
    ("json-K-4x4", _json(camera_matrix=np.eye(4).tolist()), "camera_matrix"),
    ("json-K-huge-integer", _json(camera_matrix=[[10**400, 0, 0], [0, 1, 0], [0, 0, 1]]), "camera_matrix"),
    ("json-dist-2x5", _json(distortion_coefficients=[[0.0] * 5] * 2), "distortion_coefficients"),
    ("json-model-conflict", _json(model="fisheye", distortion_model="plumb_bob"), "distortion_model"),
    ("json-two-K-names", _json(cameraMatrix=_JSON["camera_matrix"]), "cameraMatrix"),
    ("json-version-zero", _json(format_version=0), "format_version"),
    ("json-model-number", _json(model=3), "model"),
    (
        "opencv-K-rows-cols-vs-data",
        _OPENCV.replace("0., 0., 1. ]", "0., 1. ]"),
        "camera_matrix",
    ),
    ("opencv-K-non-numeric", _OPENCV.replace("4.5251072219637672e+02", "fx"), "camera_matrix"),
    ("opencv-width-text", _OPENCV.replace("image_width: 640", 'image_width: "640px"'), "image_width"),
    ("opencv-fisheye-flag-2", _OPENCV.replace("flags: 0", "flags: 0\nfisheye_model: 2"), "fisheye_model"),
    # numbers out of range or not numbers at all (issue 12)
    ("ros-cx-far-outside", _ros(camera_matrix__data=[*K_DATA[:2], -5000.0, *K_DATA[3:]]), "camera_matrix"),
    ("ros-cy-far-outside", _ros(camera_matrix__data=[*K_DATA[:5], 1e5, *K_DATA[6:]]), "camera_matrix"),
    ("json-fx-zero", _json(camera_matrix=[[0.0, 0, 320], [0, 500, 240], [0, 0, 1]]), "camera_matrix"),
    ("json-fy-huge", _json(camera_matrix=[[500.0, 0, 320], [0, 1e9, 240], [0, 0, 1]]), "camera_matrix"),
    ("json-K-infinity", _json(camera_matrix=[[float("inf"), 0, 320], [0, 500, 240], [0, 0, 1]]), "camera_matrix"),
    ("json-dist-nan", _json(distortion_coefficients=[0.1, float("nan"), 0, 0, 0]), "distortion_coefficients"),
    ("json-dist-infinity", _json(distortion_coefficients=[0.1, 0, 0, 0, float("-inf")]), "distortion_coefficients"),
    ("json-dist-length-3", _json(distortion_coefficients=[0.1, 0.0, 0.0]), "distortion_coefficients"),
    ("json-fisheye-with-5", _json(model="fisheye"), "distortion_coefficients"),
    ("json-width-zero", _json(image_width=0), "image_width"),
    ("json-height-absurd", _json(image_height=10**6), "image_height"),
    ("json-width-nan", _json(image_width=float("nan")), "image_width"),
    ("json-width-infinity", _json(image_width=float("inf")), "image_width"),
    ("ros-projection-nan", _ros(projection_matrix__data=[float("nan")] * 12), "projection_matrix"),
    ("ros-rectification-infinity", _ros(rectification_matrix__data=[float("inf"), *([0.0] * 8)]), "rectification_matrix"),
    ("opencv-width-absurd", _opencv("image_width: 640", "image_width: 70000"), "image_width"),
    ("opencv-cx-far-outside", _opencv("3.1770297317353277e+02", "-5.0e+03"), "camera_matrix"),
    ("opencv-K-nan", _opencv("4.5251072219637672e+02", ".nan"), "camera_matrix"),
    ("opencv-dist-inf", _opencv("2.9542589406810080e+00", "-.inf"), "distortion_coefficients"),
    # nesting: parsers recurse once per level (RecursionError), or a field nests absurdly deep
    ("json-nested-100000", '{"camera_matrix": ' + "[" * 100_000 + "]" * 100_000 + "}", None),
    ("yaml-nested-100000", "camera_matrix: " + "[" * 100_000 + "]" * 100_000 + "\n", None),
    ("json-nested-200", _json(camera_matrix=json.loads("[" * 200 + "]" * 200)), "camera_matrix"),
    ("opencv-nested-1000", _OPENCV + "\nextra: " + "[" * 1000 + "]" * 1000 + "\n", "extra"),
]


@pytest.mark.parametrize(("content", "field"), [pytest.param(c, f, id=i) for i, c, f in BAD_FILES])
def test_bad_file_raises_camera_file_error_naming_file_and_field(
    tmp_path: Path, content: str | bytes, field: str | None
) -> None:
    path = tmp_path / "bad_camera.yaml"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    with pytest.raises(CameraFileError) as info:
        load_camera(path)
    assert info.value.field == field
    assert info.value.path == str(path) and str(path) in str(info.value)
    if field is not None:
        assert f"'{field}'" in str(info.value)


def test_bad_file_base_documents_are_themselves_valid(tmp_path: Path) -> None:
    # The table above mutates these; they must load, or the table would prove nothing.
    for name, content in [("ros", _ros()), ("json", _json()), ("opencv", _OPENCV)]:
        path = tmp_path / f"{name}.yaml"
        path.write_text(content)
        assert isinstance(load_camera(path), CameraModel)


_JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=5), inner, max_size=3),
    max_leaves=12,
)


@settings(
    max_examples=150,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(field=st.sampled_from([*_JSON, "units", "cameraMatrix", "fisheye_model"]), value=_JSON_VALUES)
def test_any_field_value_loads_or_raises_camera_file_error(tmp_path: Path, field: str, value: Any) -> None:
    path = tmp_path / "fuzz.json"
    path.write_text(json.dumps(_changed(_JSON, {field: value})))
    try:
        camera = load_camera(path)
    except CameraFileError as exc:
        assert exc.path == str(path)
    else:
        assert isinstance(camera, CameraModel)


def test_save_rejects_unknown_flavour_and_missing_directory(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="flavour"):
        save_camera(CAMERAS["dist-5"], tmp_path / "c.yml", "xml")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="does not exist"):
        save_camera(CAMERAS["dist-5"], tmp_path / "missing" / "c.yml")


# ----- the numbers of a camera (issue 12) -----------------------------------------------------------
def test_principal_point_far_outside_the_image_names_cx_and_its_range(tmp_path: Path) -> None:
    path = tmp_path / "cam.yaml"
    path.write_text(_ros(camera_matrix__data=[*K_DATA[:2], -5000.0, *K_DATA[3:]]))
    with pytest.raises(CameraFileError) as info:
        load_camera(path)
    message = str(info.value)
    assert info.value.field == "camera_matrix" and "cx" in message and "-5000" in message
    assert ">= -640" in message and "<= 1280" in message  # the image, widened by one image size


@pytest.mark.parametrize(("cx", "cy"), [(-640.0, 240.0), (1280.0, 240.0), (-100.0, 600.0), (320.0, -480.0)])
def test_principal_point_off_the_image_but_within_one_image_size_loads(tmp_path: Path, cx: float, cy: float) -> None:
    path = tmp_path / "cam.json"
    path.write_text(_json(camera_matrix=[[500.0, 0, cx], [0, 500.0, cy], [0, 0, 1]]))
    camera = load_camera(path)
    assert (camera.cx, camera.cy) == (cx, cy)


def test_a_huge_field_value_gives_a_short_message(tmp_path: Path) -> None:
    path = tmp_path / "cam.json"
    path.write_text(_json(distortion_coefficients={"data": [[0.0]] * 100_000}))
    with pytest.raises(CameraFileError) as info:
        load_camera(path)
    assert info.value.field == "distortion_coefficients" and len(str(info.value)) < 400


# ----- writing ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("flavour", FLAVOURS)
def test_a_failed_write_leaves_the_existing_file_as_it_was(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, flavour: str) -> None:
    import errno

    from robosight import files

    path = save_camera(CAMERAS["dist-5"], tmp_path / "cam.yaml", flavour)  # type: ignore[arg-type]
    before = path.read_bytes()

    def full_disk(self: files.AtomicFile, data: object) -> int:
        self.file.write(str(data)[:100])  # part of it reaches the disk, then the disk is full
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(files.AtomicFile, "write", full_disk)
    with pytest.raises(InputError, match="cannot write camera file .*No space left on device"):
        save_camera(CAMERAS["dist-8"], path, flavour, overwrite=True)  # type: ignore[arg-type]
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cam.yaml"]  # no temporary file left behind
    monkeypatch.undo()
    assert load_camera(path) == CAMERAS["dist-5"]


def test_save_refuses_an_existing_file_unless_asked(tmp_path: Path) -> None:
    from robosight.files import OutputExistsError

    path = save_camera(CAMERAS["dist-5"], tmp_path / "cam.yaml")
    with pytest.raises(OutputExistsError, match="overwrite"):
        save_camera(CAMERAS["dist-8"], path)  # the default: never replaced silently
    assert load_camera(path) == CAMERAS["dist-5"]
    save_camera(CAMERAS["dist-8"], path, overwrite=True)
    assert load_camera(path) == CAMERAS["dist-8"]
    fresh = save_camera(CAMERAS["dist-5"], tmp_path / "new.yaml", overwrite=False)
    assert load_camera(fresh) == CAMERAS["dist-5"]


def test_save_into_a_folder_path_is_an_input_error(tmp_path: Path) -> None:
    (tmp_path / "cam.yaml").mkdir()
    with pytest.raises(InputError, match="is a folder"):
        save_camera(CAMERAS["dist-5"], tmp_path / "cam.yaml")
