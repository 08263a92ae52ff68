"""YOLO / YOLOX ONNX models run by onnxruntime, with NumPy/OpenCV pre- and post-processing.

``OnnxDetector("yolo11n.onnx")(image_bgr) -> Detections``. The output layout (see
:mod:`robosight.detect.adapters.yolo`) is inferred from the output shape unless given; class names come
from the model's metadata (Ultralytics exports), else a names file, else COCO's 80 names for an 80-class
model without names. onnxruntime is an optional dependency (extra ``onnx``), imported when a detector is
made. One inference thread by default: on a shared CPU that is the robust choice.

What a model must look like is checked when the detector is made, never at the first frame (see
:func:`check_model_input` and :meth:`OnnxDetector.__init__`): one image input ``(1, 3, H, W)`` (batch 1
or symbolic, channels-first, 3 channels or a symbolic count, which is taken as 3) of element type
float32, float16 or uint8; a height and width that are fixed or symbolic (then ``imgsz``, else the
model's ``imgsz`` metadata, else :data:`DEFAULT_IMGSZ`); a floating-point 3-D detection output. The model
is then run once on a blank input, so a graph onnxruntime cannot execute, or scores that are not
probabilities, fail at load with a :class:`~robosight.errors.FileFormatError` naming the model file.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.detect.adapters.scores import ScoreKind, check_score_kind
from robosight.detect.adapters.yolo import LAYOUTS, Layout, decode, infer_layout
from robosight.detect.base import as_bgr_image, check_imgsz
from robosight.detect.detections import Detections
from robosight.detect.letterbox import (
    Letterbox,
    Placement,
    apply_letterbox,
    plan_letterbox,
)
from robosight.detect.names import COCO80, load_names_file, names_from_metadata
from robosight.detect.nms import nms
from robosight.errors import (
    FileFormatError,
    FrameError,
    InputError,
    MissingDependencyError,
    require_float,
    require_int,
)
from robosight.files import regular_file


@dataclass(frozen=True)
class InputSpec:
    """How an image becomes the network input: channel order, scale and letterbox placement."""

    rgb: bool
    scale: float
    placement: Placement


# What each family was trained with: Ultralytics RGB in [0, 1] centred; YOLOX BGR in [0, 255] top-left.
_INPUT_SPECS: dict[str, InputSpec] = {
    "ultralytics": InputSpec(rgb=True, scale=1.0 / 255.0, placement="centre"),
    "end2end": InputSpec(rgb=True, scale=1.0 / 255.0, placement="centre"),
    "yolov5": InputSpec(rgb=True, scale=1.0 / 255.0, placement="centre"),
    "yolox": InputSpec(rgb=False, scale=1.0, placement="top_left"),
}
# Default IoU thresholds of each family's reference predictor (Ultralytics predict: 0.7; YOLOX: 0.45).
_DEFAULT_IOU = {"ultralytics": 0.7, "end2end": 0.7, "yolov5": 0.45, "yolox": 0.45}


#: Input size (pixels, height = width) of a model whose input size is symbolic, when neither ``imgsz``
#: nor the model's ``imgsz`` metadata gives one: what Ultralytics and most YOLO exports use.
DEFAULT_IMGSZ = 640

#: onnxruntime input element types and the NumPy type robosight feeds for each. A uint8 input gets the
#: letterboxed 0..255 pixel values unscaled (such a model normalises in its graph); float inputs get
#: them scaled as the family's :class:`InputSpec` says.
INPUT_TYPES: dict[str, type] = {
    "tensor(float)": np.float32,
    "tensor(float16)": np.float16,
    "tensor(uint8)": np.uint8,
}


@dataclass(frozen=True)
class ModelInput:
    """A model's image input as robosight feeds it: onnxruntime ``name``, the NumPy ``dtype`` fed, and
    the fixed ``height`` / ``width`` in pixels (None where the model's dimension is symbolic)."""

    name: str
    dtype: type
    height: int | None
    width: int | None


def _fixed(dim: Any) -> bool:
    """A dimension onnxruntime reports as a positive int (symbolic ones are names or None)."""
    return isinstance(dim, int) and not isinstance(dim, bool) and dim > 0


def _shape_text(shape: Any) -> str:
    return "(" + ", ".join(str(d) if _fixed(d) else repr(d if d is not None else "?") for d in shape) + ")"


def check_model_input(path: Path, inputs: list[Any]) -> ModelInput:
    """The one image input of a model, from onnxruntime's ``session.get_inputs()`` (objects with
    ``name``, ``shape``, ``type``), or :class:`FileFormatError` naming ``path`` and what is wrong:
    not exactly one input, not rank 4, a fixed batch other than 1, channels-last (N, H, W, 3), a fixed
    channel count other than 3, or an element type other than float32, float16 or uint8. A symbolic
    channel count is taken as 3 (the detector's load-time run proves it)."""
    if len(inputs) != 1:
        listed = ", ".join(f"'{i.name}' {_shape_text(i.shape)}" for i in inputs) or "none"
        raise FileFormatError(
            path, "inputs", f"expected one image input (1, 3, H, W), the model has {len(inputs)}: {listed}"
        )
    arg = inputs[0]
    shape = list(arg.shape) if arg.shape is not None else []
    where = f"input '{arg.name}' {_shape_text(shape)}"
    if len(shape) != 4:
        raise FileFormatError(path, "inputs", f"{where}: expected rank 4 (1, 3, H, W) = batch, channels, height, width")
    batch, channels, _, last = shape
    if _fixed(batch) and batch != 1:
        raise FileFormatError(
            path, "inputs", f"{where}: fixed batch of {batch}; robosight runs one image at a time "
            "(export with batch 1 or a dynamic batch)"
        )
    if last == 3 and channels != 3:
        raise FileFormatError(
            path, "inputs", f"{where}: looks channels-last (N, H, W, 3); robosight feeds channels-first "
            "(1, 3, H, W): export the model as NCHW"
        )
    if _fixed(channels) and channels != 3:
        raise FileFormatError(
            path, "inputs", f"{where}: takes {channels} channel{'s' if channels != 1 else ''}; robosight feeds "
            "3-channel colour images"
        )
    dtype = INPUT_TYPES.get(str(arg.type))
    if dtype is None:
        raise FileFormatError(
            path, "inputs", f"{where}: element type {arg.type} is not supported (float32, float16 or uint8)"
        )
    h, w = shape[2], shape[3]
    return ModelInput(str(arg.name), dtype, int(h) if _fixed(h) else None, int(w) if _fixed(w) else None)


@dataclass
class StageTimes:
    """Milliseconds spent in each stage of the last call."""

    pre_ms: float = 0.0
    infer_ms: float = 0.0
    post_ms: float = 0.0

    @property
    def total_ms(self) -> float:
        return self.pre_ms + self.infer_ms + self.post_ms


def _import_onnxruntime() -> Any:
    try:
        import onnxruntime
    except ImportError as exc:
        raise MissingDependencyError("onnxruntime", "onnx", "running ONNX detection models") from exc
    return onnxruntime


class OnnxDetector:
    """A YOLO-family ONNX model as a :class:`~robosight.detect.Detector`.

    - ``model_path``: an ``.onnx`` file (a missing file or one that is not a regular file is an
      :class:`InputError`; nothing is downloaded). A file onnxruntime cannot load, or a model whose input
      or outputs robosight cannot feed or read (see the module docstring), is a :class:`FileFormatError`
      naming the file and what is wrong, raised here, not at the first frame;
    - ``imgsz``: network input size for models with a symbolic input size (int or (h, w), multiples of
      32); default: the model's ``imgsz`` metadata, else :data:`DEFAULT_IMGSZ`. A fixed-size model must
      be run at its own size (a fixed height or width must agree with ``imgsz``);
    - ``conf``: minimum score; ``iou``: NMS IoU threshold (default: the family's own, 0.7 for Ultralytics
      and 0.45 for YOLOX/YOLOv5); ``classes``: keep only these ids or names; ``agnostic``: NMS across
      classes; ``max_det``: at most this many boxes;
    - ``layout``: ``auto`` or one of ``ultralytics``, ``end2end``, ``yolov5``, ``yolox``;
    - ``names``: a names file (or a sequence of names) when the model has none in its metadata;
    - ``threads``: onnxruntime intra-op threads (1 by default);
    - ``scores``: ``"probability"`` (every family's reference export: a sigmoid in the graph; a score
      outside [0, 1] or NaN is an error) or ``"logits"`` (a head exported without the sigmoid: robosight
      applies it). See :mod:`robosight.detect.adapters.yolo`.

    Making a detector runs the model once on a blank input (the checks above, and the layout of outputs
    with symbolic shapes). A frame whose outputs hold scores that are not probabilities, NaN, or
    non-finite or inverted boxes raises :class:`~robosight.errors.FrameError` naming the model, so
    ``confidence`` is always in [0, 1]. ``last_times`` holds the pre/inference/post milliseconds of the
    last call.
    """

    def __init__(
        self,
        model_path: str | Path,
        *,
        imgsz: int | tuple[int, int] | None = None,
        conf: float = 0.25,
        iou: float | None = None,
        classes: list[int | str] | tuple[int | str, ...] | None = None,
        agnostic: bool = False,
        max_det: int = 300,
        layout: str = "auto",
        names: str | Path | tuple[str, ...] | list[str] | None = None,
        threads: int = 1,
        scores: ScoreKind = "probability",
    ) -> None:
        path = Path(model_path)
        if not path.exists():
            raise InputError(f"model file not found: {path} (pass the path of an existing .onnx file)")
        regular_file(path, "model file")
        conf = require_float("conf", conf, 0.0, 1.0)
        if iou is not None:
            iou = require_float("iou", iou, 0.0, 1.0)
        threads = require_int("threads", threads, 1)
        max_det = require_int("max_det", max_det, 1)
        self.scores: ScoreKind = check_score_kind(scores)
        if layout != "auto" and layout not in LAYOUTS:
            raise InputError(f"layout must be 'auto' or one of {', '.join(LAYOUTS)}, got {layout!r}")
        ort = _import_onnxruntime()
        options = ort.SessionOptions()
        options.intra_op_num_threads = int(threads)
        options.inter_op_num_threads = 1
        options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        options.log_severity_level = 3
        try:
            self._session = ort.InferenceSession(
                str(path), sess_options=options, providers=["CPUExecutionProvider"]
            )
        except Exception as exc:  # noqa: BLE001 - onnxruntime raises its own Fail/InvalidGraph/InvalidProtobuf types
            raise FileFormatError(path, None, f"not a loadable ONNX model: {_first_line(exc)}") from None
        self.model_path = path
        self._input = check_model_input(path, list(self._session.get_inputs()))
        self._input_name = self._input.name
        self.input_dtype = np.dtype(self._input.dtype)
        meta = dict(self._session.get_modelmeta().custom_metadata_map)
        self.metadata = meta
        self.input_hw = self._input_size(self._input, imgsz, meta, path)
        self._output_names = [o.name for o in self._session.get_outputs()]

        # One run on a blank input: whatever onnxruntime cannot execute fails here, with the file named,
        # and the real output shapes (symbolic ones included) are known from now on.
        try:
            probe = self.infer(self._blank())
        except Exception as exc:  # noqa: BLE001 - onnxruntime's Fail/InvalidArgument/RuntimeException
            raise FileFormatError(
                path, "inputs", f"onnxruntime cannot run it on a blank {self.input_dtype} input "
                f"(1, 3, {self.input_hw[0]}, {self.input_hw[1]}): {_first_line(exc)}"
            ) from None
        self._det_index, self._proto_index = _find_outputs(path, self._output_names, probe)
        nm = int(probe[self._proto_index].shape[1]) if self._proto_index is not None else 0
        self._nm = nm  # -seg models: (1, nm, mh, mw) mask prototypes
        det_shape = tuple(int(d) for d in probe[self._det_index].shape)
        if layout == "auto":
            try:
                self.layout: Layout = infer_layout(det_shape, self.input_hw, nm)
            except InputError as exc:
                raise InputError(f"{path}: {exc}") from None
        else:
            self.layout = layout  # type: ignore[assignment]
        nc = self._nc_from_shape(det_shape, nm)
        if nc is not None and nc < 1:
            raise FileFormatError(
                path, "outputs", f"detection output {det_shape} leaves {nc} class channels for the "
                f"{self.layout} layout{f' with {nm} mask coefficients' if nm else ''}"
            )
        self.class_names = self._class_names(names, meta, det_shape, nm)
        self.spec = _INPUT_SPECS[self.layout]
        self.conf = float(conf)
        self.iou = float(iou) if iou is not None else _DEFAULT_IOU[self.layout]
        self.agnostic = bool(agnostic)
        self.max_det = int(max_det)
        self._classes = (
            None
            if classes is None
            else Detections.empty(self.class_names).class_ids_for(classes)
        )
        try:  # scores on the blank input: a logit head declared as probabilities is caught at load
            decode(self.layout, probe[self._det_index], len(self.class_names), self.conf, None,
                   self.input_hw, self.scores)
        except FrameError as exc:
            raise FileFormatError(path, "outputs", f"on a blank input: {exc}") from None
        except InputError as exc:  # an explicit layout the output does not fit
            raise InputError(f"{path}: {exc}") from None
        self.last_times = StageTimes()

    # --- set-up helpers ---------------------------------------------------------------------------

    @staticmethod
    def _input_size(
        model_input: ModelInput, imgsz: int | tuple[int, int] | None, meta: dict[str, str], path: Path
    ) -> tuple[int, int]:
        """(h, w) pixels: the model's fixed dimensions; symbolic ones from ``imgsz``, else the
        ``imgsz`` metadata, else :data:`DEFAULT_IMGSZ`. :class:`InputError` when ``imgsz`` is not a
        multiple of 32 or contradicts a fixed dimension; :class:`FileFormatError` for unusable
        ``imgsz`` metadata that would be needed."""
        want = check_imgsz(imgsz)
        fixed = (model_input.height, model_input.width)
        if fixed[0] is not None and fixed[1] is not None:
            size = (fixed[0], fixed[1])
            if want is not None and want != size:
                raise InputError(
                    f"{path.name} has a fixed input of {size[0]}x{size[1]}; run it at that size "
                    f"(or export the model again at imgsz {want[0]})"
                )
            return size
        default = want if want is not None else _metadata_imgsz(meta, path) or (DEFAULT_IMGSZ, DEFAULT_IMGSZ)
        size = (fixed[0] or default[0], fixed[1] or default[1])
        if want is not None and want != size:
            dim, value = ("height", fixed[0]) if fixed[0] is not None else ("width", fixed[1])
            raise InputError(f"{path.name} has a fixed input {dim} of {value}; imgsz {want} does not match it")
        return size

    def _class_names(
        self,
        names: str | Path | tuple[str, ...] | list[str] | None,
        meta: dict[str, str],
        det_shape: tuple[Any, ...],
        nm: int,
    ) -> tuple[str, ...]:
        if isinstance(names, (list, tuple)):
            given: tuple[str, ...] | None = tuple(str(n) for n in names)
        elif names is not None:
            given = load_names_file(names)
        else:
            given = None
        from_meta = names_from_metadata(meta)
        nc = self._nc_from_shape(det_shape, nm)
        chosen = given or from_meta
        if chosen is None:
            if nc == len(COCO80):
                return COCO80
            if nc is None:
                raise InputError(f"{self.model_path.name} has no class names; pass names= (a names file)")
            return tuple(str(i) for i in range(nc))
        if nc is not None and len(chosen) != nc:
            raise InputError(
                f"{len(chosen)} class names given but {self.model_path.name} has {nc} classes"
            )
        return chosen

    def _nc_from_shape(self, det_shape: tuple[Any, ...], nm: int) -> int | None:
        _, a, b = det_shape
        if self.layout == "ultralytics":
            return int(a) - 4 - nm if isinstance(a, int) else None
        if self.layout in ("yolov5", "yolox"):
            return int(b) - 5 - nm if isinstance(b, int) else None
        return None  # end2end: class ids are values, not channels

    def _blank(self) -> NDArray[Any]:
        return np.zeros((1, 3, *self.input_hw), self.input_dtype)

    def infer(self, blob: NDArray[Any]) -> list[NDArray[Any]]:
        """The model's raw outputs for one :meth:`preprocess` blob, in the graph's output order (float16
        and float64 outputs come back as float32): the middle step of ``detector(image)``, between
        :meth:`preprocess` and :meth:`postprocess`, for inspecting a model's head."""
        outs = self._session.run(self._output_names, {self._input_name: blob})
        return [o.astype(np.float32) if o.dtype in (np.float16, np.float64) else o for o in outs]

    # --- the three stages -------------------------------------------------------------------------

    def preprocess(self, image: NDArray[np.uint8]) -> tuple[NDArray[Any], Letterbox]:
        """8-bit BGR (or grey) image -> network input blob (1, 3, H, W) of :attr:`input_dtype` and its
        letterbox: float32/float16 scaled as the family was trained, uint8 as the 0..255 pixels."""
        img = as_bgr_image(image)
        box = plan_letterbox(img.shape[:2], self.input_hw, self.spec.placement)
        padded = apply_letterbox(img, box)
        if self.input_dtype == np.uint8:
            chw = (padded[..., ::-1] if self.spec.rgb else padded).transpose(2, 0, 1)
            return np.ascontiguousarray(chw)[None], box
        blob = cv2.dnn.blobFromImage(padded, self.spec.scale, swapRB=self.spec.rgb, crop=False)
        return np.asarray(blob, dtype=self.input_dtype), box

    def postprocess(self, outputs: list[NDArray[np.float32]], box: Letterbox) -> Detections:
        """Raw outputs -> Detections in image pixels (decode, NMS, undo the letterbox, masks);
        :class:`FrameError` naming the model for scores or boxes that are not valid (see the class)."""
        det = outputs[self._det_index]  # type: ignore[index]
        nc = len(self.class_names)
        try:
            cand = decode(self.layout, det, nc, self.conf, self._classes, self.input_hw, self.scores)
        except FrameError as exc:
            raise FrameError(f"{self.model_path}: {exc}") from None
        if self.layout == "end2end":
            keep = np.arange(min(len(cand.score), self.max_det))
        else:
            keep = nms(
                cand.xyxy,
                cand.score,
                self.iou,
                None if self.agnostic else cand.class_id,
                self.max_det,
            )
        xyxy = box.boxes_to_image(cand.xyxy[keep])
        masks = None
        if self._proto_index is not None and cand.mask_coef is not None:
            protos = outputs[self._proto_index][0]
            masks = masks_from_prototypes(cand.mask_coef[keep], protos, box, xyxy)
            # As Ultralytics does: a detection whose mask is empty inside its own box is dropped.
            nonempty = masks.reshape(len(masks), -1).any(axis=1)
            if not nonempty.all():
                keep, xyxy, masks = keep[nonempty], xyxy[nonempty], masks[nonempty]
        return Detections(
            xyxy=xyxy,
            confidence=cand.score[keep],
            class_id=cand.class_id[keep],
            mask=masks,
            class_names=self.class_names,
        )

    def __call__(self, image: NDArray[np.uint8]) -> Detections:
        t0 = time.perf_counter()
        blob, box = self.preprocess(image)
        t1 = time.perf_counter()
        outputs = self.infer(blob)
        t2 = time.perf_counter()
        result = self.postprocess(outputs, box)
        t3 = time.perf_counter()
        self.last_times = StageTimes((t1 - t0) * 1e3, (t2 - t1) * 1e3, (t3 - t2) * 1e3)
        return result

    def __repr__(self) -> str:
        return (
            f"OnnxDetector({self.model_path.name}, layout={self.layout}, input={self.input_hw}, "
            f"classes={len(self.class_names)}, conf={self.conf}, iou={self.iou})"
        )


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def _metadata_imgsz(meta: dict[str, str], path: Path) -> tuple[int, int] | None:
    """``imgsz`` from Ultralytics' export metadata (``"640"`` or ``"[640, 640]"``) as (h, w), None when
    absent; :class:`FileFormatError` when present but not one or two positive whole numbers."""
    if "imgsz" not in meta:
        return None
    import ast

    try:
        v = ast.literal_eval(meta["imgsz"])
        hw = (v[0], v[1]) if isinstance(v, (list, tuple)) and len(v) == 2 else (v, v)
    except (ValueError, SyntaxError, TypeError, IndexError, MemoryError, RecursionError):
        hw = None
    if hw is None or not all(isinstance(d, int) and not isinstance(d, bool) and 0 < d <= 65535 for d in hw):
        raise FileFormatError(
            path, "metadata.imgsz", f"must be a positive size such as [640, 640], got {meta['imgsz'][:40]!r}"
        )
    return int(hw[0]), int(hw[1])


def _find_outputs(path: Path, names: list[str], outputs: list[NDArray[Any]]) -> tuple[int, int | None]:
    """Indices of the detection output (the first 3-D one) and of the mask prototypes (the first 4-D
    one, or None) among ``outputs`` of a run; :class:`FileFormatError` when there is no 3-D output, its
    batch is not 1, or either is not floating-point."""
    det = next((i for i, o in enumerate(outputs) if o.ndim == 3), None)
    proto = next((i for i, o in enumerate(outputs) if o.ndim == 4), None)
    if det is None:
        listed = ", ".join(f"'{n}' {tuple(o.shape)}" for n, o in zip(names, outputs))
        raise FileFormatError(path, "outputs", f"no 3-D detection output (1, a, b) found; outputs: {listed}")
    for i in (det, proto):
        if i is None:
            continue
        o = outputs[i]
        if not np.issubdtype(o.dtype, np.floating):
            raise FileFormatError(path, "outputs", f"output '{names[i]}' has element type {o.dtype}; expected float")
        if o.shape[0] != 1:
            raise FileFormatError(
                path, "outputs", f"output '{names[i]}' has shape {tuple(o.shape)}; expected batch 1 for one image"
            )
    return det, proto


def masks_from_prototypes(
    coef: NDArray[np.float32],
    protos: NDArray[np.float32],
    box: Letterbox,
    xyxy_image: NDArray[np.float32],
) -> NDArray[np.bool_]:
    """Instance masks (N, H, W) bool at the original image size from mask coefficients (N, nm) and
    prototypes (nm, mh, mw): the logits ``coef @ protos`` are sampled bilinearly at the position of every
    image pixel centre inside its box (through the letterbox; padding never leaks in); pixel column ``u``
    belongs to a box when ``x1 <= u < x2`` (Ultralytics' rule); a pixel is in the mask where the logit is
    > 0 (probability > 0.5). Only each box's pixels are sampled, so the
    cost grows with box area, not with the number of masks x image size."""
    nm, mh, mw = protos.shape
    h, w = box.image_size
    ih, iw = box.input_size
    n = coef.shape[0]
    out = np.zeros((n, h, w), dtype=bool)
    if n == 0:
        return out
    logits = (coef.astype(np.float32) @ protos.reshape(nm, -1)).reshape(n, mh, mw)
    # Where the letterbox padding is not a whole number of prototype pixels, Ultralytics first upsamples
    # the prototypes by the factor that makes it whole (bilinear), then resamples; do the same so masks
    # agree with it pixel for pixel.
    fct = _proto_upsampling(box, mh, mw)
    if fct > 1:
        logits = _upsample(logits, fct)
        mh, mw = mh * fct, mw * fct
    # Image pixel centre u (edge coordinate u + 0.5) -> input edge coordinate -> prototype pixel
    # coordinate (centre convention, as cv2.remap samples).
    px, py = mw / iw, mh / ih
    for i in range(n):
        x1, y1, x2, y2 = (float(v) for v in xyxy_image[i])
        u0, u1 = max(int(np.ceil(x1)), 0), min(int(np.ceil(x2)), w)
        v0, v1 = max(int(np.ceil(y1)), 0), min(int(np.ceil(y2)), h)
        if u1 <= u0 or v1 <= v0:
            continue
        mx = ((np.arange(u0, u1) + 0.5) * box.scale_x + box.pad_x) * px - 0.5
        my = ((np.arange(v0, v1) + 0.5) * box.scale_y + box.pad_y) * py - 0.5
        map_x = np.broadcast_to(mx.astype(np.float32)[None, :], (v1 - v0, u1 - u0))
        map_y = np.broadcast_to(my.astype(np.float32)[:, None], (v1 - v0, u1 - u0))
        roi = cv2.remap(logits[i], np.ascontiguousarray(map_x), np.ascontiguousarray(map_y),
                        cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        out[i, v0:v1, u0:u1] = roi > 0
    return out


def _proto_upsampling(box: Letterbox, mh: int, mw: int) -> int:
    """Ultralytics' factor (1, 2 or 4) that makes the letterbox padding whole prototype pixels."""
    import math

    ih, iw = box.input_size
    if ih != 4 * mh or iw != 4 * mw:
        return 1
    nh, nw = box.resized_size
    pad = (ih - nh) | (iw - nw)
    return 4 // math.gcd(4, pad | (pad // 2))


def _upsample(logits: NDArray[np.float32], fct: int) -> NDArray[np.float32]:
    """(N, h, w) -> (N, h*fct, w*fct), bilinear with half-pixel centres (OpenCV <= 512 channels a call)."""
    n, h, w = logits.shape
    out = np.empty((n, h * fct, w * fct), np.float32)
    for start in range(0, n, 512):
        part = np.ascontiguousarray(logits[start : start + 512].transpose(1, 2, 0))
        up = cv2.resize(part, (w * fct, h * fct), interpolation=cv2.INTER_LINEAR)
        out[start : start + 512] = up.reshape(h * fct, w * fct, -1).transpose(2, 0, 1)
    return out
