"""OnnxDetector checks a model's input and outputs when it is made, not at the first frame: each bad
model here is a tiny hand-built ONNX graph, and each must fail at load with the file and the problem named
(or, where robosight can feed it, work: symbolic channels, uint8 and float16 inputs)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from test_onnx_detector import NAMES, check_boxes, image, ultralytics_head

from robosight.detect.onnx import DEFAULT_IMGSZ, ModelInput, OnnxDetector
from robosight.errors import FileFormatError, FrameError, InputError

pytest.importorskip("onnxruntime", reason="ONNX tests need onnxruntime (pip install 'robosight[onnx]')")
onnx = pytest.importorskip("onnx", reason="building test models needs the 'onnx' package")
from onnx import TensorProto, helper, numpy_helper  # noqa: E402 (after the importorskip guards)


def graph_model(path: Path, nodes, inputs, outputs, inits=()) -> Path:  # type: ignore[no-untyped-def]
    """Save a model made of ``nodes`` with value infos ``inputs`` / ``outputs`` (opset 17)."""
    graph = helper.make_graph(nodes, "g", inputs, outputs, initializer=list(inits))
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    path.write_bytes(model.SerializeToString())
    return path


def head_from(input_name: str, head: np.ndarray, out_type: int = TensorProto.FLOAT):  # type: ignore[no-untyped-def]
    """Nodes and initialisers giving ``head`` (constant) as output 'output0', depending on the input."""
    nodes = [
        helper.make_node("Cast", [input_name], ["x_f"], to=TensorProto.FLOAT),
        helper.make_node("ReduceMean", ["x_f"], ["mean"], keepdims=0),
        helper.make_node("Mul", ["mean", "zero"], ["nothing"]),
        helper.make_node("Add", ["head", "nothing"], ["sum"]),
        helper.make_node("Cast", ["sum"], ["output0"], to=out_type),
    ]
    inits = [numpy_helper.from_array(np.zeros((), np.float32), "zero"), numpy_helper.from_array(head, "head")]
    out = helper.make_tensor_value_info("output0", out_type, list(head.shape))
    return nodes, inits, out


# ----- input checks ------------------------------------------------------------------------------
BAD_INPUTS = [
    # (id, input shape, element type, words the error must contain)
    ("rank-3", (3, 320, 320), TensorProto.FLOAT, "expected rank 4"),
    ("one-channel", (1, 1, 320, 320), TensorProto.FLOAT, "takes 1 channel;"),
    ("four-channels", (1, 4, 320, 320), TensorProto.FLOAT, "takes 4 channels"),
    ("channels-last", (1, 320, 320, 3), TensorProto.FLOAT, "channels-last"),
    ("batch-4", (4, 3, 320, 320), TensorProto.FLOAT, "fixed batch of 4"),
    ("double", (1, 3, 320, 320), TensorProto.DOUBLE, "element type tensor(double)"),
    ("int64", (1, 3, 320, 320), TensorProto.INT64, "element type tensor(int64)"),
]


@pytest.mark.parametrize(("shape", "elem", "words"), [pytest.param(s, e, w, id=i) for i, s, e, w in BAD_INPUTS])
def test_an_input_robosight_cannot_feed_fails_at_load_naming_file_and_problem(tmp_path, shape, elem, words):  # type: ignore[no-untyped-def]
    nodes, inits, out = head_from("images", ultralytics_head())
    path = graph_model(tmp_path / "bad_input.onnx", nodes, [helper.make_tensor_value_info("images", elem, list(shape))],
                       [out], inits)
    with pytest.raises(FileFormatError) as info:
        OnnxDetector(path, names=["cup", "bottle", "person"])
    assert info.value.path == str(path) and info.value.field == "inputs"
    assert words in str(info.value) and str(path) in str(info.value)


def test_a_model_with_two_inputs_is_refused_listing_them(tmp_path):  # type: ignore[no-untyped-def]
    nodes, inits, out = head_from("images", ultralytics_head())
    nodes.append(helper.make_node("Identity", ["sizes"], ["sizes_out"]))
    ins = [helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, 320, 320]),
           helper.make_tensor_value_info("sizes", TensorProto.INT64, [1, 2])]
    outs = [out, helper.make_tensor_value_info("sizes_out", TensorProto.INT64, [1, 2])]
    path = graph_model(tmp_path / "two.onnx", nodes, ins, outs, inits)
    with pytest.raises(FileFormatError, match=r"one image input .* has 2: 'images' .*'sizes'"):
        OnnxDetector(path)


def test_a_symbolic_channel_count_is_fed_three_channels(constant_model):  # type: ignore[no-untyped-def]
    path = constant_model({"output0": ultralytics_head()}, input_shape=(1, "c", 320, 320),
                          metadata={"names": NAMES}, echo_input=True)
    det = OnnxDetector(path)
    blob, _ = det.preprocess(image())
    assert blob.shape == (1, 3, 320, 320)
    assert det.infer(blob)[-1].shape == (1, 3 * 320 * 320)
    check_boxes(det(image()))


def test_a_symbolic_channel_count_the_graph_cannot_take_as_three_fails_at_load(tmp_path):  # type: ignore[no-untyped-def]
    # The graph reshapes its input to one channel: only a 1-channel input runs.
    shape = numpy_helper.from_array(np.array([1, 1, 320, 320], np.int64), "one_channel")
    nodes, inits, out = head_from("grey", ultralytics_head())
    nodes.insert(0, helper.make_node("Reshape", ["images", "one_channel"], ["grey"]))
    ins = [helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, "c", 320, 320])]
    path = graph_model(tmp_path / "grey.onnx", nodes, ins, [out], [*inits, shape])
    with pytest.raises(FileFormatError, match="onnxruntime cannot run it on a blank float32 input") as info:
        OnnxDetector(path, names=["cup", "bottle", "person"])
    assert info.value.path == str(path) and "\n" not in str(info.value)


def test_a_uint8_input_gets_the_unscaled_letterboxed_pixels(constant_model):  # type: ignore[no-untyped-def]
    path = constant_model({"output0": ultralytics_head()}, metadata={"names": NAMES}, echo_input=True,
                          input_type="UINT8")
    det = OnnxDetector(path)
    assert det.input_dtype == np.uint8
    img = image()
    blob, _ = det.preprocess(img)
    assert blob.dtype == np.uint8
    echo = det.infer(blob)[-1].reshape(1, 3, 320, 320)
    expected = np.full((320, 320, 3), 114, np.uint8)
    expected[40:280] = cv2.resize(img, (320, 240), interpolation=cv2.INTER_LINEAR)
    np.testing.assert_array_equal(echo, expected[..., ::-1].transpose(2, 0, 1)[None])  # RGB, 0..255
    check_boxes(det(img))


def test_a_float16_input_is_fed_float16(constant_model):  # type: ignore[no-untyped-def]
    path = constant_model({"output0": ultralytics_head()}, metadata={"names": NAMES}, echo_input=True,
                          input_type="FLOAT16")
    det = OnnxDetector(path)
    blob, _ = det.preprocess(image())
    assert blob.dtype == np.float16 and det.input_dtype == np.float16
    echo = det.infer(blob)[-1]
    assert echo.dtype == np.float32 and 0.0 <= echo.min() and echo.max() <= 1.0
    check_boxes(det(image()))


# ----- spatial size ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("height", "width", "imgsz", "meta", "expected"),
    [
        (320, 320, None, {}, (320, 320)),
        (None, None, None, {}, (DEFAULT_IMGSZ, DEFAULT_IMGSZ)),
        (None, None, None, {"imgsz": "[320, 416]"}, (320, 416)),
        (None, None, None, {"imgsz": "480"}, (480, 480)),
        (None, None, (256, 320), {"imgsz": "[320, 416]"}, (256, 320)),  # imgsz wins over metadata
        (320, None, None, {}, (320, DEFAULT_IMGSZ)),  # a fixed height is kept, the width defaults
        (320, None, (320, 480), {}, (320, 480)),
    ],
)
def test_input_size_is_fixed_or_symbolic_with_a_documented_default(height, width, imgsz, meta, expected):  # type: ignore[no-untyped-def]
    spec = ModelInput("images", np.float32, height, width)
    assert OnnxDetector._input_size(spec, imgsz, meta, Path("m.onnx")) == expected


@pytest.mark.parametrize(
    ("height", "width", "imgsz", "meta", "error", "words"),
    [
        (320, 320, 640, {}, InputError, "fixed input of 320x320"),
        (320, None, (640, 640), {}, InputError, "fixed input height of 320"),
        (None, None, 300, {}, InputError, "multiple of 32"),
        (None, None, None, {"imgsz": "[0, 640]"}, FileFormatError, "metadata.imgsz"),
        (None, None, None, {"imgsz": "big"}, FileFormatError, "metadata.imgsz"),
    ],
)
def test_input_size_contradictions_are_clear_errors(height, width, imgsz, meta, error, words):  # type: ignore[no-untyped-def]
    spec = ModelInput("images", np.float32, height, width)
    with pytest.raises(error, match=words):
        OnnxDetector._input_size(spec, imgsz, meta, Path("m.onnx"))


# ----- outputs -----------------------------------------------------------------------------------
def test_a_model_without_a_3d_output_names_its_outputs(constant_model):  # type: ignore[no-untyped-def]
    path = constant_model({"scores": np.zeros((1, 10), np.float32)}, name="flat.onnx")
    with pytest.raises(FileFormatError, match=r"no 3-D detection output .*'scores' \(1, 10\)") as info:
        OnnxDetector(path)
    assert info.value.path == str(path) and info.value.field == "outputs"


def test_an_integer_detection_output_is_refused(tmp_path):  # type: ignore[no-untyped-def]
    nodes, inits, out = head_from("images", np.zeros((1, 7, 2100), np.float32), TensorProto.INT64)
    ins = [helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, 320, 320])]
    path = graph_model(tmp_path / "ints.onnx", nodes, ins, [out], inits)
    with pytest.raises(FileFormatError, match="element type int64; expected float"):
        OnnxDetector(path)


def test_a_detection_output_with_a_batch_of_two_is_refused(constant_model):  # type: ignore[no-untyped-def]
    head = np.concatenate([ultralytics_head()] * 2)
    path = constant_model({"output0": head}, metadata={"names": NAMES})
    with pytest.raises(FileFormatError, match=r"\(2, 7, 2100\); expected batch 1"):
        OnnxDetector(path)


def test_an_explicit_layout_without_class_channels_is_refused(constant_model):  # type: ignore[no-untyped-def]
    path = constant_model({"output0": np.zeros((1, 4, 2100), np.float32)})
    with pytest.raises(FileFormatError, match="leaves 0 class channels"):
        OnnxDetector(path, layout="ultralytics")


# ----- files that are not models -----------------------------------------------------------------
@pytest.mark.parametrize("content", [b"", b"not a model", "half"], ids=["empty", "junk", "truncated"])
def test_a_file_that_is_not_a_loadable_model_is_one_file_format_error(constant_model, tmp_path, content):  # type: ignore[no-untyped-def]
    if content == "half":
        good = constant_model({"output0": ultralytics_head()}).read_bytes()
        content = good[: len(good) // 2]
    path = tmp_path / "broken.onnx"
    path.write_bytes(content)
    with pytest.raises(FileFormatError, match="not a loadable ONNX model") as info:
        OnnxDetector(path)
    assert info.value.path == str(path) and "\n" not in str(info.value)


def test_a_folder_or_a_missing_file_is_an_input_error(tmp_path):  # type: ignore[no-untyped-def]
    folder = tmp_path / "model.onnx"
    folder.mkdir()
    with pytest.raises(InputError, match="is a folder"):
        OnnxDetector(folder)
    with pytest.raises(InputError, match="model file not found"):
        OnnxDetector(tmp_path / "missing.onnx")


# ----- scores ------------------------------------------------------------------------------------
def test_scores_above_one_fail_at_load_and_suggest_logits(constant_model):  # type: ignore[no-untyped-def]
    head = ultralytics_head()
    head[0, 4, 5] = 10.0  # the bug of issue 12: written out as confidence 10.0
    path = constant_model({"output0": head}, metadata={"names": NAMES})
    with pytest.raises(FileFormatError, match=r"class scores must be probabilities .* to 10 .*scores='logits'") as info:
        OnnxDetector(path)
    assert info.value.path == str(path) and info.value.field == "outputs"


def test_a_logit_head_declared_as_logits_gives_sigmoid_confidences(constant_model):  # type: ignore[no-untyped-def]
    probs = ultralytics_head()
    logits = probs.copy()
    logits[0, 4:7] = np.log(probs[0, 4:7] / (1 - probs[0, 4:7]))
    path = constant_model({"output0": logits}, metadata={"names": NAMES})
    with pytest.raises(FileFormatError, match="probabilities"):
        OnnxDetector(path)  # negative values: not probabilities
    det = OnnxDetector(path, scores="logits")
    out = det(image())
    check_boxes(out)
    assert np.all((out.confidence >= 0) & (out.confidence <= 1))
    with pytest.raises(InputError, match="scores must be one of"):
        OnnxDetector(path, scores="raw")  # type: ignore[arg-type]


def test_a_frame_with_bad_scores_or_boxes_is_a_frame_error_naming_the_model(constant_model):  # type: ignore[no-untyped-def]
    path = constant_model({"output0": ultralytics_head()}, metadata={"names": NAMES})
    det = OnnxDetector(path)
    _, box = det.preprocess(image())
    for value, words in [(10.0, "probabilities"), (np.nan, "NaN")]:
        head = ultralytics_head()
        head[0, 5, 100] = value
        with pytest.raises(FrameError, match=words) as info:
            det.postprocess([head], box)
        assert str(path) in str(info.value)
    head = ultralytics_head()
    head[0, 2, 5] = np.inf  # width of the first box
    with pytest.raises(FrameError, match="non-finite"):
        det.postprocess([head], box)
    head = ultralytics_head()
    head[0, 2, 5] = -10.0
    with pytest.raises(FrameError, match="negative width"):
        det.postprocess([head], box)


def test_a_probability_a_hair_above_one_is_clipped_to_one(constant_model):  # type: ignore[no-untyped-def]
    head = ultralytics_head()
    head[0, 4, 5] = 1.0004  # float16 / dequantisation rounding
    path = constant_model({"output0": head}, metadata={"names": NAMES})
    out = OnnxDetector(path)(image())
    assert out.confidence.max() == 1.0
