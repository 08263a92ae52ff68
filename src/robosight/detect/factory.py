"""One place that turns a model argument (``M.onnx``, ``M.pt``, ``hog``, ``color:red,blue``) into a
:class:`~robosight.detect.Detector`, for the CLI, the benchmarks and the apps."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from robosight.detect.base import Detector
from robosight.detect.detections import Detections
from robosight.errors import InputError

MODEL_HELP = (
    "an .onnx file (YOLO/YOLOX), an ultralytics .pt file, 'hog' (people), or 'color:red,green,...' "
    "(HSV ranges as 'color:h,s,v:h,s,v' or 'color:red;mine=h,s,v:h,s,v')"
)


class _Filtered:
    """Wraps a detector without its own class/score filter (HOG, colour) to apply ``classes``/``conf``."""

    def __init__(self, inner: Detector, conf: float | None, classes: Sequence[int | str] | None) -> None:
        self.inner = inner
        self.class_names = inner.class_names
        self.conf = conf
        self.classes = classes
        Detections.empty(self.class_names).class_ids_for(classes or ())  # unknown names fail now, not later

    def __call__(self, image: NDArray[np.uint8]) -> Detections:
        return self.inner(image).filter(min_confidence=self.conf, classes=self.classes)


def make_detector(
    model: str | Path,
    *,
    imgsz: int | None = None,
    conf: float | None = None,
    iou: float | None = None,
    classes: Sequence[int | str] | None = None,
    threads: int = 1,
    names: str | Path | None = None,
) -> Detector:
    """The detector for ``model`` (see :data:`MODEL_HELP`); ``conf=None`` uses each backend's default."""
    text = str(model)
    low = text.lower()
    if low == "hog":
        from robosight.detect.hog import HogPeopleDetector

        return _Filtered(HogPeopleDetector(), conf, classes)
    if low.startswith("color:") or low.startswith("colour:"):
        from robosight.detect.color import ColorBlobDetector

        spec = text.split(":", 1)[1]
        # Names are comma-separated ("color:red,green"); a spec holding an HSV range ("h,s,v:h,s,v",
        # optionally "name=h,s,v:h,s,v") has commas of its own, so such lists are ';'-separated.
        sep = ";" if ":" in spec or ";" in spec else ","
        colors = tuple(c.strip() for c in spec.split(sep) if c.strip())
        if not colors:
            raise InputError("--model color: needs at least one colour, e.g. color:red,green")
        return _Filtered(ColorBlobDetector(colors=colors), conf, classes)
    path = Path(text)
    if path.suffix.lower() == ".onnx":
        from robosight.detect.onnx import OnnxDetector

        return OnnxDetector(
            path,
            imgsz=imgsz,
            conf=0.25 if conf is None else conf,
            iou=iou,
            classes=list(classes) if classes else None,
            names=names,
            threads=threads,
        )
    if path.suffix.lower() == ".pt":
        from robosight.detect.ultralytics import UltralyticsDetector

        return UltralyticsDetector(
            path,
            imgsz=imgsz or 640,
            conf=0.25 if conf is None else conf,
            iou=0.7 if iou is None else iou,
            classes=list(classes) if classes else None,
            threads=threads,
        )
    raise InputError(f"--model '{text}' is not {MODEL_HELP}")
