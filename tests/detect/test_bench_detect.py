"""`robosight bench detect` runs and reports, on a tiny hand-built model (no weights needed)."""

from __future__ import annotations

import numpy as np

from robosight.bench.detect import format_detect_report, match_detections, run_detect_bench
from robosight.detect import Detections


def test_bench_runs_on_a_tiny_model_and_reports(constant_model):
    head = np.zeros((1, 6, 2100), np.float32)
    head[0, :4, 7] = [100, 100, 40, 40]
    head[0, 4, 7] = 0.9
    model = constant_model({"output0": head})  # no metadata: not an Ultralytics export, so no comparison
    res = run_detect_bench(model, runs=3, warmup=1)
    assert len(res.ours.total_ms) == 3  # runs x one synthetic image
    text = format_detect_report(res)
    assert "| robosight |" in text and "not an Ultralytics export" in text and "| onnxruntime |" in text
    assert res.ours.median("total_ms") > 0


def test_match_detections_counts_missing_extra_and_class_mismatches():
    ref = Detections(np.array([[0, 0, 10, 10], [20, 20, 30, 30], [50, 50, 60, 60]]), [0.9, 0.8, 0.7], [0, 1, 2])
    ours = Detections(np.array([[0, 0, 10, 11], [20, 20, 30, 30], [80, 80, 90, 90]]), [0.9, 0.75, 0.5], [0, 2, 0])
    a = match_detections(ours, ref)
    assert (a.matched, a.missing, a.extra, a.class_mismatches) == (2, 1, 1, 1)
    assert a.min_iou == np.float32(100 / 110)
    assert abs(a.max_score_diff - 0.05) < 1e-6
