"""YOLO / YOLOX ONNX models run by onnxruntime, with NumPy/OpenCV pre- and post-processing.

``OnnxDetector("yolo11n.onnx")(image_bgr) -> Detections``. The output layout (see
:mod:`robosight.detect.adapters.yolo`) is inferred from the output shape unless given; class names come
from the model's metadata (Ultralytics exports), else a names file, else COCO's 80 names for an 80-class
model without names. onnxruntime is an optional dependency (extra ``onnx``), imported when a detector is
made. One inference thread by default: on a shared CPU that is the robust choice.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.detect.adapters.yolo import LAYOUTS, Layout, decode, infer_layout
from robosight.detect.base import as_bgr_image
from robosight.detect.detections import Detections
from robosight.detect.letterbox import Letterbox, Placement, apply_letterbox, plan_letterbox
from robosight.detect.names import COCO80, load_names_file, names_from_metadata
from robosight.detect.nms import nms
from robosight.errors import FileFormatError, InputError, MissingDependencyError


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

    - ``model_path``: an ``.onnx`` file (a missing file is an :class:`InputError`; nothing is downloaded);
    - ``imgsz``: network input size for models with a dynamic input (int or (h, w)); a fixed-size model
      must be run at its own size;
    - ``conf``: minimum score; ``iou``: NMS IoU threshold (default: the family's own, 0.7 for Ultralytics
      and 0.45 for YOLOX/YOLOv5); ``classes``: keep only these ids or names; ``agnostic``: NMS across
      classes; ``max_det``: at most this many boxes;
    - ``layout``: ``auto`` or one of ``ultralytics``, ``end2end``, ``yolov5``, ``yolox``;
    - ``names``: a names file (or a sequence of names) when the model has none in its metadata;
    - ``threads``: onnxruntime intra-op threads (1 by default).

    ``last_times`` holds the pre/inference/post milliseconds of the last call.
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
    ) -> None:
        path = Path(model_path)
        if not path.is_file():
            raise InputError(f"model file not found: {path} (pass the path of an existing .onnx file)")
        if not 0.0 <= conf <= 1.0:
            raise InputError(f"conf must be in [0, 1], got {conf}")
        if iou is not None and not 0.0 <= iou <= 1.0:
            raise InputError(f"iou must be in [0, 1], got {iou}")
        if threads < 1:
            raise InputError(f"threads must be >= 1, got {threads}")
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
        except Exception as exc:  # onnxruntime raises its own Fail/InvalidGraph types
            raise FileFormatError(path, None, f"not a loadable ONNX model: {str(exc).splitlines()[0]}") from None
        self.model_path = path
        inputs = self._session.get_inputs()
        channels = inputs[0].shape[1] if len(inputs) == 1 and len(inputs[0].shape) == 4 else None
        if channels is None or (isinstance(channels, int) and channels != 3):
            raise FileFormatError(path, "inputs", "expected one image input of shape (1, 3, H, W)")
        self._input_name = inputs[0].name
        meta = dict(self._session.get_modelmeta().custom_metadata_map)
        self.metadata = meta
        self.input_hw = self._input_size(inputs[0].shape, imgsz, meta, path)
        outputs = self._session.get_outputs()
        self._output_names = [o.name for o in outputs]
        self._proto_index = next(
            (i for i, o in enumerate(outputs) if len(o.shape) == 4), None
        )  # -seg models: (1, nm, mh, mw) mask prototypes
        self._det_index = next((i for i, o in enumerate(outputs) if len(o.shape) == 3), None)
        if self._det_index is None:
            raise FileFormatError(path, "outputs", "no 3-D detection output (1, a, b) found")
        nm = 0
        if self._proto_index is not None:
            nm_dim = outputs[self._proto_index].shape[1]
            nm = int(nm_dim) if isinstance(nm_dim, int) else 32
        self._nm = nm
        det_shape = tuple(outputs[self._det_index].shape)
        if layout == "auto":
            if any(not isinstance(d, int) for d in det_shape):
                det_shape = tuple(self._run(self._blank())[self._det_index].shape)
            self.layout: Layout = infer_layout(det_shape, self.input_hw, nm)
        elif layout in LAYOUTS:
            self.layout = layout  # type: ignore[assignment]
        else:
            raise InputError(f"layout must be 'auto' or one of {', '.join(LAYOUTS)}, got {layout!r}")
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
        self.last_times = StageTimes()

    # --- set-up helpers ---------------------------------------------------------------------------

    @staticmethod
    def _input_size(
        shape: list[Any], imgsz: int | tuple[int, int] | None, meta: dict[str, str], path: Path
    ) -> tuple[int, int]:
        fixed = all(isinstance(d, int) and d > 0 for d in shape[2:])
        want: tuple[int, int] | None = None
        if imgsz is not None:
            want = (int(imgsz), int(imgsz)) if isinstance(imgsz, (int, np.integer)) else (
                int(imgsz[0]),
                int(imgsz[1]),
            )
            if min(want) < 32 or want[0] % 32 or want[1] % 32:
                raise InputError(f"imgsz must be a multiple of 32 (>= 32), got {imgsz}")
        if fixed:
            size = (int(shape[2]), int(shape[3]))
            if want is not None and want != size:
                raise InputError(
                    f"{path.name} has a fixed input of {size[0]}x{size[1]}; run it at that size "
                    f"(or export the model again at imgsz {want[0]})"
                )
            return size
        if want is not None:
            return want
        if "imgsz" in meta:
            try:
                import ast

                v = ast.literal_eval(meta["imgsz"])
                return (int(v[0]), int(v[1])) if isinstance(v, (list, tuple)) else (int(v), int(v))
            except (ValueError, SyntaxError, TypeError, IndexError):
                pass
        return (640, 640)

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

    def _blank(self) -> NDArray[np.float32]:
        return np.zeros((1, 3, *self.input_hw), np.float32)

    def _run(self, blob: NDArray[np.float32]) -> list[NDArray[np.float32]]:
        return self._session.run(self._output_names, {self._input_name: blob})  # type: ignore[no-any-return]

    # --- the three stages -------------------------------------------------------------------------

    def preprocess(self, image: NDArray[np.uint8]) -> tuple[NDArray[np.float32], Letterbox]:
        """8-bit BGR (or grey) image -> network input blob (1, 3, H, W) float32 and its letterbox."""
        img = as_bgr_image(image)
        box = plan_letterbox(img.shape[:2], self.input_hw, self.spec.placement)
        padded = apply_letterbox(img, box)
        blob = cv2.dnn.blobFromImage(padded, self.spec.scale, swapRB=self.spec.rgb, crop=False)
        return np.asarray(blob, dtype=np.float32), box

    def postprocess(self, outputs: list[NDArray[np.float32]], box: Letterbox) -> Detections:
        """Raw outputs -> Detections in image pixels (decode, NMS, undo the letterbox, masks)."""
        det = outputs[self._det_index]  # type: ignore[index]
        nc = len(self.class_names)
        cand = decode(self.layout, det, nc, self.conf, self._classes, self.input_hw)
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
        outputs = self._run(blob)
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
