"""Tiny hand-built ONNX models with known outputs, so decoders are proven without any weights."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

SHARED = Path(__file__).resolve().parents[2].parent / "shared"
YOLOX_NANO = SHARED / "models" / "yolox_nano.onnx"
REAL_IMAGES = SHARED / "data" / "real" / "images"


def build_constant_model(
    path: Path,
    outputs: dict[str, np.ndarray],
    input_shape: tuple[int | str, ...] = (1, 3, 320, 320),
    metadata: dict[str, str] | None = None,
    echo_input: bool = False,
    input_type: str = "FLOAT",
) -> Path:
    """An ONNX model whose outputs are the given constant arrays (the input is read, times 0, so the
    graph really depends on it); with ``echo_input`` an extra last output ``echo`` returns the
    input, flattened to (1, C*H*W). ``input_type`` is the input's ``TensorProto`` element type name
    (``FLOAT``, ``FLOAT16``, ``UINT8``, ``DOUBLE``, ...); other than ``FLOAT`` it is cast to float inside."""
    onnx = pytest.importorskip("onnx", reason="building test models needs the 'onnx' package")
    from onnx import TensorProto, helper, numpy_helper

    elem = getattr(TensorProto, input_type)
    first = "images"
    nodes = []
    if elem != TensorProto.FLOAT:
        nodes.append(helper.make_node("Cast", ["images"], ["images_f"], to=TensorProto.FLOAT))
        first = "images_f"
    nodes += [
        helper.make_node("ReduceMean", [first], ["mean"], keepdims=0),
        helper.make_node("Mul", ["mean", "zero"], ["nothing"]),
    ]
    inits = [numpy_helper.from_array(np.zeros((), np.float32), "zero")]
    outs = []
    for name, value in outputs.items():
        inits.append(numpy_helper.from_array(np.asarray(value, np.float32), f"{name}_const"))
        nodes.append(helper.make_node("Add", [f"{name}_const", "nothing"], [name]))
        outs.append(helper.make_tensor_value_info(name, TensorProto.FLOAT, list(np.shape(value))))
    if echo_input:
        # Flattened so that it cannot be mistaken for a (1, nm, mh, mw) mask-prototype output.
        nodes.append(helper.make_node("Flatten", ["images"], ["echo"], axis=1))
        flat = int(np.prod([d for d in input_shape[1:] if isinstance(d, int)]))
        outs.append(helper.make_tensor_value_info("echo", elem, [input_shape[0], flat]))
    graph = helper.make_graph(
        nodes,
        "constant_head",
        [helper.make_tensor_value_info("images", elem, list(input_shape))],
        outs,
        initializer=inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    for key, value in (metadata or {}).items():
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.checker.check_model(model)
    path.write_bytes(model.SerializeToString())
    return path


@pytest.fixture
def constant_model(tmp_path):  # type: ignore[no-untyped-def]
    """``constant_model(outputs, input_shape=..., metadata=..., name=...) -> Path``."""
    pytest.importorskip("onnxruntime", reason="ONNX tests need onnxruntime (pip install 'robosight[onnx]')")

    def make(outputs, input_shape=(1, 3, 320, 320), metadata=None, name="tiny.onnx", echo_input=False,  # type: ignore[no-untyped-def]
             input_type="FLOAT"):
        return build_constant_model(tmp_path / name, outputs, input_shape, metadata, echo_input, input_type)

    return make
