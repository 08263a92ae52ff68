"""``robosight bench detect``: our ONNX detector against Ultralytics predict on the same model and images,
in the same run: per-stage latency, end-to-end latency and ratio, and box agreement.

Timing alternates ours and Ultralytics (with the same session options: onnxruntime intra-op threads,
which Ultralytics has no option for, so its session is rebuilt with ours, and torch's threads) call by call
so that machine load hits both alike; Ultralytics as shipped (onnxruntime's default threads) is timed in a
block of its own afterwards. Medians and 90th percentiles are reported.
"""

from __future__ import annotations

import os
import statistics
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from robosight.detect.detections import Detections, box_iou
from robosight.detect.onnx import OnnxDetector
from robosight.environment import environment


@dataclass
class Timing:
    name: str
    total_ms: list[float] = field(default_factory=list)
    pre_ms: list[float] = field(default_factory=list)
    infer_ms: list[float] = field(default_factory=list)
    post_ms: list[float] = field(default_factory=list)

    def add(self, total_ms: float, pre_ms: float, infer_ms: float, post_ms: float) -> None:
        self.total_ms.append(total_ms)
        self.pre_ms.append(pre_ms)
        self.infer_ms.append(infer_ms)
        self.post_ms.append(post_ms)

    def median(self, key: str) -> float:
        values = getattr(self, key)
        return float(statistics.median(values)) if values else float("nan")

    def p90(self, key: str) -> float:
        values = getattr(self, key)
        return float(np.percentile(values, 90)) if values else float("nan")


@dataclass
class Agreement:
    """Box agreement of ours against a reference on one image."""

    image: str
    n_ours: int
    n_reference: int
    matched: int
    min_iou: float
    max_score_diff: float
    class_mismatches: int
    median_mask_iou: float | None = None

    @property
    def missing(self) -> int:
        return self.n_reference - self.matched

    @property
    def extra(self) -> int:
        return self.n_ours - self.matched


@dataclass
class DetectBenchResult:
    model: str
    input_hw: tuple[int, int]
    layout: str
    threads: int
    runs: int
    ours: Timing
    reference: Timing | None
    agreement: list[Agreement]
    notes: list[str]
    reference_default: Timing | None = None
    environment: dict[str, str] = field(default_factory=dict)


def match_detections(ours: Detections, ref: Detections, image: str = "") -> Agreement:
    """One-to-one matching (Hungarian on IoU, same class preferred) of our boxes to the reference's."""
    if len(ours) == 0 or len(ref) == 0:
        return Agreement(image, len(ours), len(ref), 0, float("nan"), float("nan"), 0)
    iou = box_iou(ours.xyxy, ref.xyxy).astype(np.float64)
    same = ours.class_id[:, None] == ref.class_id[None, :]
    cost = -(iou + same) + 0.1 * np.abs(ours.confidence[:, None] - ref.confidence[None, :])
    i, j = linear_sum_assignment(cost)
    good = iou[i, j] > 0.5
    i, j = i[good], j[good]
    mask_iou = None
    if ours.mask is not None and ref.mask is not None and len(i):
        a, b = ours.mask[i], ref.mask[j]
        inter = (a & b).reshape(len(i), -1).sum(1)
        union = np.maximum((a | b).reshape(len(i), -1).sum(1), 1)
        mask_iou = float(np.median(inter / union))
    return Agreement(
        image,
        len(ours),
        len(ref),
        int(len(i)),
        float(iou[i, j].min()) if len(i) else float("nan"),
        float(np.abs(ours.confidence[i] - ref.confidence[j]).max()) if len(i) else float("nan"),
        int((~same[i, j]).sum()),
        mask_iou,
    )


class _UltralyticsReference:
    """Ultralytics predict on the same ONNX file, with our thread count."""

    def __init__(
        self, model_path: Path, threads: int, conf: float, iou: float, imgsz: tuple[int, int], matched: bool = True
    ) -> None:
        from robosight.detect.base import set_ultralytics_offline_env

        set_ultralytics_offline_env()
        os.environ.setdefault("YOLO_VERBOSE", "False")
        import onnxruntime as ort
        import torch

        cv_threads = cv2.getNumThreads()
        from ultralytics import (
            YOLO,  # sets OpenCV's threads to 0 for the process: restored below
        )

        self.model = YOLO(str(model_path))
        self.kwargs = {"conf": conf, "iou": iou, "imgsz": list(imgsz), "verbose": False, "max_det": 300,
                       "retina_masks": True}
        blank = np.zeros((imgsz[0], imgsz[1], 3), np.uint8)
        self.model.predict(blank, **self.kwargs)  # builds the predictor and its onnxruntime session
        cv2.setNumThreads(cv_threads)
        torch.set_num_threads(threads)  # after the predictor's set-up, which resets torch's threads
        if not matched:
            return  # as shipped: Ultralytics' own session (onnxruntime's default thread count)
        options = ort.SessionOptions()
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
        backend = self.model.predictor.model.backend
        backend.session = ort.InferenceSession(str(model_path), options, providers=["CPUExecutionProvider"])

    def __call__(self, image: NDArray[np.uint8]) -> tuple[Detections, dict[str, float]]:
        from robosight.detect.adapters.ultralytics import from_ultralytics

        result = self.model.predict(image, **self.kwargs)[0]
        return from_ultralytics(result), dict(result.speed)


def _time_reference(reference: _UltralyticsReference, img: NDArray[np.uint8], timing: Timing, record: bool) -> None:
    """One timed Ultralytics call; its own stage times are taken from ``result.speed``."""
    t0 = time.perf_counter()
    _, speed = reference(img)
    t1 = time.perf_counter()
    if record:
        nan = float("nan")
        timing.add((t1 - t0) * 1e3, speed.get("preprocess", nan), speed.get("inference", nan),
                   speed.get("postprocess", nan))


def _ultralytics_available() -> bool:
    try:
        import ultralytics  # noqa: F401
    except ImportError:
        return False
    return True


def run_detect_bench(
    model: str | Path,
    images: list[Path] | None = None,
    *,
    runs: int = 50,
    warmup: int = 5,
    threads: int = 1,
    conf: float = 0.25,
    iou: float | None = None,
    imgsz: int | None = None,
    compare: bool = True,
) -> DetectBenchResult:
    """Time ``OnnxDetector(model)`` (and Ultralytics predict on the same file, when installed and the
    model is an Ultralytics export) over ``images``, ``runs`` times each after ``warmup`` calls."""
    path = Path(model)
    files = list(images) if images else []
    notes: list[str] = []
    if files:
        from robosight.imagefile import read_image

        # The project's reader: a cut-off JPEG is an error naming the file, not an image half grey.
        frames: list[tuple[str, NDArray[np.uint8]]] = [(p.name, read_image(p)) for p in files]
    else:
        rng = np.random.default_rng(0)
        frames = [("synthetic 640x480", rng.integers(0, 255, (480, 640, 3), dtype=np.uint8))]
        notes.append("no images given: timed on a synthetic 640x480 noise image")
    ours = OnnxDetector(path, imgsz=imgsz, conf=conf, iou=iou, threads=threads)
    reference = shipped = None
    if compare:
        if ours.layout not in ("ultralytics", "end2end") or "names" not in ours.metadata:
            notes.append(f"Ultralytics predict not compared: {path.name} is a {ours.layout} model, not an "
                         "Ultralytics export")
        elif not _ultralytics_available():
            notes.append("Ultralytics predict not compared: ultralytics is not installed "
                         "(pip install 'robosight[ultralytics]')")
        else:
            reference = _UltralyticsReference(path, threads, conf, ours.iou, ours.input_hw)
            shipped = _UltralyticsReference(path, threads, conf, ours.iou, ours.input_hw, matched=False)
    t_ours = Timing("robosight")
    t_ref = Timing(f"ultralytics predict, same session options ({threads} thread(s))") if reference is not None else None
    t_shipped = Timing("ultralytics predict as shipped (onnxruntime default threads)") if reference else None
    agreement: list[Agreement] = []
    for name, img in frames:
        mine = ours(img)
        if reference is not None:
            theirs, _ = reference(img)
            agreement.append(match_detections(mine, theirs, name))
        for k in range(warmup + runs):
            t0 = time.perf_counter()
            ours(img)
            t1 = time.perf_counter()
            if k >= warmup:
                times = ours.last_times
                t_ours.add((t1 - t0) * 1e3, times.pre_ms, times.infer_ms, times.post_ms)
            if reference is not None and t_ref is not None:
                _time_reference(reference, img, t_ref, record=k >= warmup)
        # Ultralytics as shipped runs in a block of its own: onnxruntime's default thread pool keeps its
        # threads spinning after each run, which would slow whatever ran next on a 2-core machine.
        if shipped is not None and t_shipped is not None:
            for k in range(warmup + runs):
                _time_reference(shipped, img, t_shipped, record=k >= warmup)
    return DetectBenchResult(str(path), ours.input_hw, ours.layout, threads, runs, t_ours, t_ref, agreement, notes,
                             t_shipped, environment(("onnxruntime", "ultralytics", "torch")))


def format_detect_report(res: DetectBenchResult) -> str:
    """Markdown tables: latency per stage and end to end, ratio, and box agreement."""
    h, w = res.input_hw
    lines = [
        f"## Detection: {Path(res.model).name} ({res.layout} layout, input {w}x{h}, {res.threads} thread(s), "
        f"{res.runs} runs per image)",
        "",
        "| implementation | pre ms | inference ms | post ms | end-to-end ms (median) | p90 ms |",
        "|---|---|---|---|---|---|",
    ]
    for t in (res.ours, res.reference, res.reference_default):
        if t is None:
            continue
        lines.append(
            f"| {t.name} | {t.median('pre_ms'):.2f} | {t.median('infer_ms'):.2f} | {t.median('post_ms'):.2f} "
            f"| {t.median('total_ms'):.2f} | {t.p90('total_ms'):.2f} |"
        )
    for ref in (res.reference, res.reference_default):
        if ref is not None:
            ratio = ref.median("total_ms") / res.ours.median("total_ms")
            lines += ["", f"End-to-end speed-up over {ref.name}: **{ratio:.2f}x** (median vs median)."]
    if res.reference is not None:
        lines += ["", "Ultralytics' own stage times exclude its Python overhead between stages. With the same "
                  "onnxruntime session options the inference is the same graph and the same work."]
    if res.agreement:
        lines += [
            "",
            "| image | ours | ultralytics | matched | min IoU | max abs score diff | class mismatches | "
            "missing | extra | median mask IoU |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for a in res.agreement:
            mask = f"{a.median_mask_iou:.4f}" if a.median_mask_iou is not None else "-"
            lines.append(
                f"| {a.image} | {a.n_ours} | {a.n_reference} | {a.matched} | {a.min_iou:.5f} | "
                f"{a.max_score_diff:.2e} | {a.class_mismatches} | {a.missing} | {a.extra} | {mask} |"
            )
    for note in res.notes:
        lines.append(f"\nNote: {note}")
    lines += ["", "| environment | |", "|---|---|"] + [f"| {k} | {v} |" for k, v in res.environment.items()]
    return "\n".join(lines) + "\n"


def summary(res: DetectBenchResult) -> dict[str, Any]:
    """The headline numbers as a dict (for tests and scripts)."""
    out: dict[str, Any] = {"ours_ms": res.ours.median("total_ms")}
    if res.reference is not None:
        out["ultralytics_ms"] = res.reference.median("total_ms")
        out["speedup"] = out["ultralytics_ms"] / out["ours_ms"]
    if res.reference_default is not None:
        out["ultralytics_shipped_ms"] = res.reference_default.median("total_ms")
        out["speedup_shipped"] = out["ultralytics_shipped_ms"] / out["ours_ms"]
    return out
