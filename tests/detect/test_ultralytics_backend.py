"""The ultralytics backend: offline guards and the Results adapter run everywhere (no ultralytics needed);
real predictions run only where ultralytics is installed, and the comparisons with saved reference
outputs only where reference models exist (a folder named by ``$ROBOSIGHT_ULTRALYTICS_MODELS``, made by a
script such as the one described in the README)."""

from __future__ import annotations

import os
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from robosight.detect.adapters.ultralytics import (
    class_names_from_mapping,
    from_ultralytics,
)
from robosight.detect.detections import Detections
from robosight.errors import FrameError, InputError, MissingDependencyError

REAL_IMAGES = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "real" / "images"
MODELS = Path(os.environ.get("ROBOSIGHT_ULTRALYTICS_MODELS", "/nonexistent-ultralytics-models"))


# --------------------------------------------------------------------------------------------------
# Offline guards (no ultralytics needed)
# --------------------------------------------------------------------------------------------------


@pytest.fixture
def no_ultralytics(monkeypatch):  # type: ignore[no-untyped-def]
    """Make ``import ultralytics`` fail, so reaching the import shows as MissingDependencyError."""
    monkeypatch.setitem(sys.modules, "ultralytics", None)


def test_missing_model_path_is_an_input_error_raised_before_importing_ultralytics(no_ultralytics, tmp_path):  # type: ignore[no-untyped-def]
    from robosight.detect.ultralytics import UltralyticsDetector

    missing = tmp_path / "yolo11n.pt"
    with pytest.raises(InputError) as info:
        UltralyticsDetector(missing)
    message = str(info.value)
    assert str(missing) in message and ".pt or .onnx" in message and "\n" not in message


@pytest.mark.parametrize(
    ("model", "expected"),
    [
        ("https://example.invalid/yolo11n.pt", "not a URL"),
        ("yolo11n.pt", "model file not found"),  # a bare name is never resolved or downloaded
        ("weights.txt", "must be a .pt or .onnx"),
    ],
)
def test_model_path_must_be_a_local_pt_or_onnx_file(no_ultralytics, tmp_path, monkeypatch, model, expected):  # type: ignore[no-untyped-def]
    from robosight.detect.ultralytics import UltralyticsDetector

    monkeypatch.chdir(tmp_path)
    (tmp_path / "weights.txt").write_text("not a model")
    with pytest.raises(InputError, match=expected):
        UltralyticsDetector(model)


def test_without_ultralytics_an_existing_model_names_the_extra_and_sets_offline_env(no_ultralytics, tmp_path, monkeypatch):  # type: ignore[no-untyped-def]
    from robosight.detect.ultralytics import UltralyticsDetector

    for var in ("YOLO_OFFLINE", "YOLO_AUTOINSTALL", "YOLO_CONFIG_DIR"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    weights = tmp_path / "model.pt"
    weights.write_bytes(b"\0")
    with pytest.raises(MissingDependencyError) as info:
        UltralyticsDetector(weights)
    assert "robosight[ultralytics]" in str(info.value) and "running .pt models" in str(info.value)
    assert os.environ["YOLO_OFFLINE"] == "1"
    assert os.environ["YOLO_AUTOINSTALL"] == "false"
    assert Path(os.environ["YOLO_CONFIG_DIR"]) == tmp_path / "cache" / "robosight" / "ultralytics"


def test_offline_env_variables_already_set_are_kept(no_ultralytics, tmp_path, monkeypatch):  # type: ignore[no-untyped-def]
    from robosight.detect.ultralytics import UltralyticsDetector

    monkeypatch.setenv("YOLO_CONFIG_DIR", str(tmp_path / "mine"))
    weights = tmp_path / "model.onnx"
    weights.write_bytes(b"\0")
    with pytest.raises(MissingDependencyError):
        UltralyticsDetector(weights)
    assert os.environ["YOLO_CONFIG_DIR"] == str(tmp_path / "mine")


@pytest.mark.parametrize(
    ("kwargs", "expected"),
    [
        ({"conf": 1.5}, "conf"),
        ({"iou": -0.1}, "iou"),
        ({"threads": 0}, "threads"),
        ({"imgsz": 100}, "multiple of 32"),
    ],
)
def test_bad_parameters_are_input_errors_before_importing(no_ultralytics, tmp_path, kwargs, expected):  # type: ignore[no-untyped-def]
    from robosight.detect.ultralytics import UltralyticsDetector

    weights = tmp_path / "model.pt"
    weights.write_bytes(b"\0")
    with pytest.raises(InputError, match=expected):
        UltralyticsDetector(weights, **kwargs)


# --------------------------------------------------------------------------------------------------
# Adapter, on duck-typed stand-ins for ultralytics Results (NumPy arrays, and tensor-like wrappers)
# --------------------------------------------------------------------------------------------------


class FakeTensor:
    """Just enough of a torch tensor: ``.detach().cpu().numpy()``."""

    def __init__(self, array: np.ndarray) -> None:
        self._array = np.asarray(array)
        self.moved = False

    def detach(self) -> FakeTensor:
        return self

    def cpu(self) -> FakeTensor:
        self.moved = True
        return self

    def numpy(self) -> np.ndarray:
        return self._array


def fake_result(xyxy, conf, cls, names, orig_shape=(100, 200), masks=None, ids=None, keypoints=None, wrap=np.asarray):  # type: ignore[no-untyped-def]
    boxes = SimpleNamespace(xyxy=wrap(np.asarray(xyxy, np.float32).reshape(-1, 4)), conf=wrap(conf), cls=wrap(cls), id=None if ids is None else wrap(ids))
    return SimpleNamespace(
        boxes=boxes,
        masks=None if masks is None else SimpleNamespace(data=wrap(masks)),
        keypoints=None if keypoints is None else SimpleNamespace(data=wrap(keypoints)),
        names=names,
        orig_shape=orig_shape,
        probs=None,
        obb=None,
    )


NAMES = {0: "person", 1: "bicycle", 2: "car"}


@pytest.mark.parametrize("wrap", [np.asarray, FakeTensor], ids=["numpy", "tensor-like"])
def test_adapter_converts_boxes_scores_classes_and_names(wrap):  # type: ignore[no-untyped-def]
    result = fake_result(
        [[10, 20, 30, 40], [0, 0, 200, 100]],
        np.array([0.9, 0.3], np.float32),
        np.array([2.0, 0.0], np.float32),
        NAMES,
        wrap=wrap,
    )
    det = from_ultralytics(result)
    assert isinstance(det, Detections) and len(det) == 2
    np.testing.assert_array_equal(det.xyxy, [[10, 20, 30, 40], [0, 0, 200, 100]])
    assert det.xyxy.dtype == np.float32 and det.confidence.dtype == np.float32 and det.class_id.dtype == np.int32
    np.testing.assert_allclose(det.confidence, [0.9, 0.3])
    np.testing.assert_array_equal(det.class_id, [2, 0])
    assert det.class_names == ("person", "bicycle", "car")
    assert det.names == ["car", "person"]
    assert det.mask is None and det.tracker_id is None
    if wrap is FakeTensor:
        assert result.boxes.xyxy.moved  # tensors went through .cpu()


def test_adapter_keeps_tracker_ids_and_keypoints():  # type: ignore[no-untyped-def]
    kp = np.random.default_rng(0).random((2, 17, 3)).astype(np.float32)
    det = from_ultralytics(
        fake_result([[1, 1, 5, 5], [2, 2, 9, 9]], [0.5, 0.6], [0, 0], NAMES, ids=np.array([7.0, 3.0]), keypoints=kp)
    )
    np.testing.assert_array_equal(det.tracker_id, [7, 3])
    assert det.tracker_id.dtype == np.int64
    np.testing.assert_array_equal(det.data["keypoints"], kp)


def test_adapter_passes_masks_at_original_size_through_as_bool():  # type: ignore[no-untyped-def]
    masks = np.zeros((1, 100, 200), np.uint8)
    masks[0, 10:20, 30:50] = 1
    det = from_ultralytics(fake_result([[30, 10, 50, 20]], [0.8], [1], NAMES, masks=masks))
    assert det.mask is not None and det.mask.dtype == bool and det.mask.shape == (1, 100, 200)
    np.testing.assert_array_equal(det.mask, masks.astype(bool))


def test_adapter_maps_letterboxed_masks_back_to_the_original_image():  # type: ignore[no-untyped-def]
    # A 100x200 image letterboxed to 64x64: gain 0.32, content 32x64, 16 rows of padding at the top.
    orig = np.zeros((100, 200), bool)
    orig[25:75, 50:150] = True
    lb = np.zeros((1, 64, 64), np.float32)
    lb[0, 16 + 8 : 16 + 24, 16:48] = 1.0  # the same rectangle in letterbox pixels
    det = from_ultralytics(fake_result([[50, 25, 150, 75]], [0.8], [1], NAMES, masks=lb))
    assert det.mask.shape == (1, 100, 200)
    inter = np.logical_and(det.mask[0], orig).sum()
    union = np.logical_or(det.mask[0], orig).sum()
    assert inter / union > 0.95


def test_adapter_handles_an_empty_result():  # type: ignore[no-untyped-def]
    det = from_ultralytics(fake_result(np.zeros((0, 4)), np.zeros(0), np.zeros(0), NAMES))
    assert len(det) == 0 and det.class_names == ("person", "bicycle", "car")
    det = from_ultralytics(fake_result(np.zeros((0, 4)), np.zeros(0), np.zeros(0), NAMES, masks=np.zeros((0, 64, 64))))
    assert det.mask is not None and det.mask.shape == (0, 100, 200)


def test_adapter_refuses_results_without_boxes_and_mismatched_masks():  # type: ignore[no-untyped-def]
    probs_only = SimpleNamespace(boxes=None, obb=None, probs=np.ones(3), names=NAMES, orig_shape=(10, 10))
    with pytest.raises(InputError, match="no boxes"):
        from_ultralytics(probs_only)
    with pytest.raises(InputError, match="obb"):
        from_ultralytics(SimpleNamespace(boxes=None, obb=object(), names=NAMES, orig_shape=(10, 10)))
    with pytest.raises(InputError, match="2 masks for 1 boxes"):
        from_ultralytics(fake_result([[0, 0, 5, 5]], [0.5], [0], NAMES, masks=np.zeros((2, 100, 200))))


@pytest.mark.parametrize(
    ("conf", "words"),
    [([0.5, 10.0], "probabilities in \\[0, 1\\]"), ([0.5, -0.2], "probabilities"), ([np.nan, 0.5], "NaN")],
)
def test_adapter_refuses_confidences_outside_zero_one(conf, words):  # type: ignore[no-untyped-def]
    result = fake_result([[0, 0, 5, 5], [1, 1, 6, 6]], np.array(conf, np.float32), [0, 1], NAMES)
    with pytest.raises(FrameError, match=words):
        from_ultralytics(result)


def test_adapter_refuses_non_finite_boxes():  # type: ignore[no-untyped-def]
    with pytest.raises(FrameError, match="non-finite"):
        from_ultralytics(fake_result([[0, 0, np.inf, 5]], [0.5], [0], NAMES))


@pytest.mark.parametrize(
    ("names", "expected"),
    [
        ({0: "a", 1: "b"}, ("a", "b")),
        ({1: "b", 0: "a"}, ("a", "b")),  # ordered by id, not by insertion
        ({0: "a", 2: "c"}, ("a", "1", "c")),  # a gap is named by its number
        (["x", "y"], ("x", "y")),
        ({}, ()),
        (None, ()),
    ],
)
def test_class_names_are_ordered_by_id(names, expected):  # type: ignore[no-untyped-def]
    assert class_names_from_mapping(names) == expected


# --------------------------------------------------------------------------------------------------
# With ultralytics installed
# --------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def ultralytics_ok(tmp_path_factory):  # type: ignore[no-untyped-def]
    os.environ.setdefault("YOLO_OFFLINE", "1")
    os.environ.setdefault("YOLO_AUTOINSTALL", "false")
    os.environ.setdefault("YOLO_CONFIG_DIR", str(tmp_path_factory.mktemp("ultralytics_config")))
    return pytest.importorskip("ultralytics", reason="ultralytics not installed (pip install 'robosight[ultralytics]')")


def _bus() -> np.ndarray:
    import cv2

    path = REAL_IMAGES / "bus.jpg"
    if not path.is_file():
        pytest.skip(f"test image missing: {path}")
    return cv2.imread(str(path))


def test_a_pt_built_from_an_architecture_runs_offline(ultralytics_ok, tmp_path):  # type: ignore[no-untyped-def]
    from robosight.detect.ultralytics import UltralyticsDetector

    weights = tmp_path / "tiny.pt"
    ultralytics_ok.YOLO("yolov8n.yaml").save(weights)  # random init, built from the YAML inside ultralytics
    detector = UltralyticsDetector(weights, imgsz=320, conf=0.0001, threads=1)
    image = np.full((240, 320, 3), 127, np.uint8)
    det = detector(image)
    assert isinstance(det, Detections) and len(detector.class_names) == 80
    assert det.xyxy.dtype == np.float32 and np.all(det.xyxy[:, [0, 2]] <= 320) and np.all(det.xyxy[:, [1, 3]] <= 240)
    import torch

    assert torch.get_num_threads() == 1


def _model(name: str) -> Path:
    path = MODELS / name
    if not path.is_file():
        pytest.skip(f"test model not found: {path} (made by make_models.py; not in the repository)")
    return path


def test_onnx_export_reproduces_the_saved_ultralytics_reference(ultralytics_ok):  # type: ignore[no-untyped-def]
    from robosight.detect.ultralytics import UltralyticsDetector

    model = _model("yolo11n_rand_640.onnx")
    ref = np.load(_model("reference_yolo11n_rand_640_bus_0.25.npz"))
    detector = UltralyticsDetector(model, threads=1)
    det = detector(_bus())
    assert detector.input_hw == (640, 640) and detector.class_names[0] == "person"
    session = detector._model.predictor.model.backend.session
    assert session.get_session_options().intra_op_num_threads == 1
    np.testing.assert_allclose(det.xyxy, ref["xyxy"], atol=1e-3)
    np.testing.assert_allclose(det.confidence, ref["confidence"], atol=1e-5)
    np.testing.assert_array_equal(det.class_id, ref["class_id"])


def test_segmentation_masks_come_at_the_image_size(ultralytics_ok):  # type: ignore[no-untyped-def]
    from robosight.detect.ultralytics import UltralyticsDetector

    model = _model("yolo11n-seg_rand_640.onnx")
    ref = np.load(_model("reference_yolo11n-seg_rand_640_bus_0.25.npz"))
    image = _bus()
    det = UltralyticsDetector(model)(image)
    assert det.mask is not None and det.mask.shape == (len(det), *image.shape[:2])
    np.testing.assert_array_equal(det.mask, ref["masks"])


def test_a_fixed_size_onnx_refuses_another_imgsz(ultralytics_ok):  # type: ignore[no-untyped-def]
    from robosight.detect.ultralytics import UltralyticsDetector

    with pytest.raises(InputError, match="fixed input of 320x320"):
        UltralyticsDetector(_model("yolo11n_rand_320.onnx"), imgsz=640)


@pytest.mark.parametrize("name", ["broken.pt", "broken.onnx"])
def test_a_corrupt_model_file_is_a_file_format_error(ultralytics_ok, tmp_path, name):  # type: ignore[no-untyped-def]
    from robosight.detect.ultralytics import UltralyticsDetector
    from robosight.errors import FileFormatError

    path = tmp_path / name
    path.write_bytes(b"this is not a model")
    with pytest.raises(FileFormatError, match=name):
        UltralyticsDetector(path)
