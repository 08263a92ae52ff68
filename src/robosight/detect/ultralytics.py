"""Ultralytics models (``.pt``, or their ``.onnx`` exports) run by ultralytics itself, as a
:class:`~robosight.detect.Detector`.

``UltralyticsDetector("best.pt")(image_bgr) -> Detections``. ultralytics (and torch) is an optional
dependency (extra ``ultralytics``), imported when a detector is made, never at module import. For plain
``.onnx`` exports :class:`robosight.detect.onnx.OnnxDetector` needs neither ultralytics nor torch; this
backend is the reference it is compared with, and the way to run ``.pt`` checkpoints.

Offline by construction: the model path must be an existing local file, checked before ultralytics is
imported, so ultralytics' habit of downloading ``yolo11n.pt`` for a name it does not find can never
trigger. Before the import these defaults are set (variables already set win; an ultralytics imported
earlier in the process keeps the settings it read then): ``YOLO_OFFLINE=1`` (no connectivity checks,
analytics or hub), ``YOLO_AUTOINSTALL=false`` (no pip installs) and ``YOLO_CONFIG_DIR`` in the user cache
(``$XDG_CACHE_HOME/robosight/ultralytics``) so nothing is written to ``~/.config``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.detect.adapters.ultralytics import (
    class_names_from_mapping,
    from_ultralytics,
)
from robosight.detect.base import as_bgr_image, check_imgsz, set_ultralytics_offline_env
from robosight.detect.detections import Detections
from robosight.detect.onnx import StageTimes
from robosight.errors import (
    FileFormatError,
    InputError,
    MissingDependencyError,
    require_int,
)

__all__ = ["SUFFIXES", "UltralyticsDetector"]

#: Model files this backend accepts (ultralytics also reads other exports; these are the ones robosight tests).
SUFFIXES = (".pt", ".onnx")


def _check_model_path(model_path: str | Path) -> Path:
    text = str(model_path)
    if "://" in text:
        raise InputError(f"model_path must be a local .pt or .onnx file, not a URL: {text}")
    path = Path(text).expanduser()
    if not path.is_file():
        raise InputError(
            f"model file not found: {path} (pass the path of an existing .pt or .onnx file; "
            "robosight never downloads weights)"
        )
    if path.suffix.lower() not in SUFFIXES:
        raise InputError(f"model file must be a .pt or .onnx file, got {path.name}")
    return path.resolve()


class UltralyticsDetector:
    """An ultralytics model run by ``ultralytics.YOLO(...).predict`` as a :class:`~robosight.detect.Detector`.

    - ``model_path``: an existing ``.pt`` or ``.onnx`` file (else :class:`InputError`, before any import);
    - ``imgsz``: inference size, an int or (h, w), multiple of 32. ``None``: 640 for ``.pt``, the export size
      for ``.onnx``. A fixed-size ONNX export runs only at its own size: another ``imgsz`` is an
      :class:`InputError` (ultralytics itself would silently use the export size);
    - ``conf``: minimum score (kept when ``score > conf``); ``iou``: NMS IoU threshold (0.7, ultralytics'
      default); ``classes``: keep only these class ids or names (filtered before NMS, as ultralytics does);
      ``agnostic``: NMS across classes; ``max_det``: at most this many boxes;
    - ``device``: ``"cpu"`` (default), ``"cuda:0"``, ... as ultralytics spells it;
    - ``threads``: CPU threads: sets ``torch.set_num_threads(threads)`` (process-wide: torch has one pool;
      re-applied on a call if something reset it) and, for ``.onnx``, the onnxruntime session's intra-op
      threads. The OpenCV thread count that importing ultralytics sets to 0 is restored.

    Masks of ``-seg`` models are computed at the original image size (``retina_masks=True``).
    ``.pt`` models are letterboxed to the smallest stride-multiple rectangle (ultralytics' ``rect``
    predict), fixed ONNX exports to the full square. Making a detector runs one warm-up prediction on a
    blank image (that creates ultralytics' predictor). ``last_times`` holds ultralytics' own pre/inference/
    post milliseconds of the last call.

    Raises :class:`MissingDependencyError` when ultralytics is not installed (``robosight[ultralytics]``).
    """

    def __init__(
        self,
        model_path: str | Path,
        imgsz: int | tuple[int, int] | None = None,
        conf: float = 0.25,
        iou: float = 0.7,
        classes: list[int | str] | tuple[int | str, ...] | None = None,
        device: str = "cpu",
        threads: int = 1,
        *,
        agnostic: bool = False,
        max_det: int = 300,
    ) -> None:
        path = _check_model_path(model_path)
        want_hw = check_imgsz(imgsz)
        if not 0.0 <= float(conf) <= 1.0:
            raise InputError(f"conf must be in [0, 1], got {conf}")
        if not 0.0 <= float(iou) <= 1.0:
            raise InputError(f"iou must be in [0, 1], got {iou}")
        self.threads = require_int("threads", threads, 1)
        self.max_det = require_int("max_det", max_det, 1)

        set_ultralytics_offline_env()
        cv2_threads = cv2.getNumThreads()
        try:
            import torch
            from ultralytics import YOLO
        except ImportError as exc:
            raise MissingDependencyError(
                package="ultralytics", extra="ultralytics", purpose="running .pt models"
            ) from exc
        # Importing ultralytics calls cv2.setNumThreads(0) process-wide; give OpenCV its threads back.
        cv2.setNumThreads(cv2_threads)
        self._torch = torch

        self.model_path = path
        self.is_onnx = path.suffix.lower() == ".onnx"
        try:
            self._model = YOLO(str(path))
        except Exception as exc:  # noqa: BLE001 - ultralytics raises bare Exception/TypeError for bad files
            raise FileFormatError(path, None, f"ultralytics could not load it: {str(exc).splitlines()[0]}") from None
        self.task = str(self._model.task)
        if self.task not in ("detect", "segment", "pose"):
            raise InputError(f"{path.name} is a '{self.task}' model; only detect, segment and pose models give boxes")
        self.conf = float(conf)
        self.iou = float(iou)
        self.agnostic = bool(agnostic)
        self.device = str(device)
        self._classes: list[int] | None = None
        self._imgsz: tuple[int, int] = want_hw if want_hw is not None else (640, 640)
        self.last_times = StageTimes()

        # Warm-up: creates the predictor (and, for ONNX, its onnxruntime session) so it can be configured.
        # Names are read after it: for an export, model.names before predict() builds a throwaway predictor.
        try:
            self._predict(np.zeros((*self._imgsz, 3), dtype=np.uint8))
        except (TypeError, RuntimeError) as exc:  # a corrupt ONNX (ultralytics' TypeError, onnxruntime's Fail)
            raise FileFormatError(path, None, f"ultralytics could not run it: {str(exc).splitlines()[0]}") from None
        self.class_names: tuple[str, ...] = class_names_from_mapping(self._model.names)
        if classes is not None:
            self._classes = [int(c) for c in Detections.empty(self.class_names).class_ids_for(classes)]
        predictor = self._model.predictor
        if self.is_onnx:
            used = tuple(int(v) for v in predictor.imgsz)
            if want_hw is not None and used != want_hw:
                raise InputError(
                    f"{path.name} has a fixed input of {used[0]}x{used[1]}; run it at that size "
                    f"(or export the model again at imgsz {want_hw[0]})"
                )
            self._imgsz = (used[0], used[1])
            self._limit_onnx_threads(predictor)
        self.input_hw = self._imgsz
        # After the warm-up: ultralytics' select_device() resets torch to min(8, cpus - 1) threads.
        self._torch.set_num_threads(self.threads)

    def _limit_onnx_threads(self, predictor: Any) -> None:
        """ultralytics has no session-options knob: rebuild its CPU onnxruntime session with our threads."""
        backend: Any = getattr(getattr(predictor, "model", None), "backend", None)
        session = getattr(backend, "session", None)
        if backend is None or session is None or getattr(backend, "use_io_binding", False):
            return  # a GPU session with bound buffers: leave it as ultralytics made it
        import onnxruntime

        options = onnxruntime.SessionOptions()
        options.intra_op_num_threads = self.threads
        options.inter_op_num_threads = 1
        options.execution_mode = onnxruntime.ExecutionMode.ORT_SEQUENTIAL
        options.log_severity_level = 3
        backend.session = onnxruntime.InferenceSession(
            str(self.model_path), sess_options=options, providers=session.get_providers()
        )

    def _predict(self, image: NDArray[np.uint8]) -> Any:
        return self._model.predict(
            image,
            imgsz=list(self._imgsz),
            conf=self.conf,
            iou=self.iou,
            classes=self._classes,
            agnostic_nms=self.agnostic,
            max_det=self.max_det,
            device=self.device,
            retina_masks=True,
            verbose=False,
            save=False,
        )[0]

    def __call__(self, image: NDArray[np.uint8]) -> Detections:
        """Detections in ``image``'s pixels (8-bit BGR (H, W, 3), BGRA or grey (H, W))."""
        img = as_bgr_image(image)
        if self._torch.get_num_threads() != self.threads:  # another ultralytics predictor reset it
            self._torch.set_num_threads(self.threads)
        result = self._predict(img)
        speed = getattr(result, "speed", None) or {}
        self.last_times = StageTimes(
            float(speed.get("preprocess") or 0.0),
            float(speed.get("inference") or 0.0),
            float(speed.get("postprocess") or 0.0),
        )
        det = from_ultralytics(result)
        if not det.class_names and self.class_names:
            det = det.with_fields(class_names=self.class_names)
        if self.task == "segment" and det.mask is None:  # no detections: keep the mask field present
            det = det.with_fields(mask=np.zeros((len(det), *img.shape[:2]), dtype=bool))
        return det

    def __repr__(self) -> str:
        return (
            f"UltralyticsDetector({self.model_path.name}, task={self.task}, input={self.input_hw}, "
            f"classes={len(self.class_names)}, conf={self.conf}, iou={self.iou})"
        )
