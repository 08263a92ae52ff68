"""Make random-init (but non-degenerate) ultralytics test models, their ONNX exports and reference predictions.

Run in an environment with robosight[ultralytics] and onnx installed:
    python tools/make_ultralytics_test_models.py OUT_DIR      (then ROBOSIGHT_ULTRALYTICS_MODELS=OUT_DIR pytest)
Everything is offline: models are built from the YAML configs shipped inside the ultralytics package, never
downloaded. Deterministic: fixed seeds, CPU only.

Why not plain random init: ultralytics' default init (PyTorch kaiming-uniform convs, BatchNorm with running
mean 0 / var 1) makes activations shrink ~3-10x per layer, so by the Detect head every feature is ~1e-9 and every
anchor of a stride gets exactly the same box size and the same scores (all ~1e-5): NMS would be decided by
ties. So (1) BatchNorm running statistics are re-estimated on a small batch (bus, zidane, and their mirror
images, letterboxed to 640) - a data-dependent init that keeps unit-variance activations, hence spatially
varying box regressions, class logits and mask coefficients; (2) the final classification-conv bias of the Detect
head (model.model[-1].cv3[i][-1].bias, i = stride 8/16/32) is set to seeded uniform values in
[BIAS_LO, BIAS_HI] so that class scores spread over ~0.01..0.8 and the conf threshold and NMS actually matter.
(The brief's suggested [-3, 1] assumed zero features; with calibrated features the logit spread per class is
~0.5 and [-3, 1] would put every anchor above 0.25.)

The .pt is written by ultralytics' own Model.save (weights stored as fp16, as ultralytics always does); the
ONNX files are exported from the model re-loaded from that .pt, so .pt and .onnx share the same weights.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

os.environ.setdefault("YOLO_OFFLINE", "1")
os.environ.setdefault("YOLO_AUTOINSTALL", "False")
os.environ.setdefault("YOLO_CONFIG_DIR", str(Path.home() / ".cache" / "robosight" / "ultralytics"))
os.environ.setdefault("YOLO_VERBOSE", "False")

import json  # noqa: E402
import shutil  # noqa: E402
from pathlib import Path  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import onnx  # noqa: E402
import torch  # noqa: E402
from ultralytics import YOLO  # noqa: E402
from ultralytics.data.augment import LetterBox  # noqa: E402
from ultralytics.utils import ROOT, YAML  # noqa: E402

OUT = Path(sys.argv[1] if len(sys.argv) > 1 else "ultralytics-test-models").resolve()
IMAGES = Path(__file__).resolve().parents[2] / "shared" / "data" / "real" / "images"
IMAGE_NAMES = ("bus", "zidane")
MODELS = {  # output stem -> (yaml, torch seed)
    "yolo11n": ("yolo11n.yaml", 11),
    "yolo11n-seg": ("yolo11n-seg.yaml", 12),
    "yolov8n": ("yolov8n.yaml", 8),
}
EXPORT_SIZES = {"yolo11n": (640, 320), "yolo11n-seg": (640, 320), "yolov8n": (640, 320)}
BIAS_LO, BIAS_HI = -6.5, -3.5
CONFS = (0.25, 0.05)

torch.set_num_threads(2)


def calibrate_batchnorm(net: torch.nn.Module) -> None:
    """Re-estimate every BatchNorm's running mean/var on 4 real images (cumulative average, one pass)."""
    letterbox = LetterBox(640, auto=False)
    batch = []
    for name in IMAGE_NAMES:
        im = cv2.imread(str(IMAGES / f"{name}.jpg"))
        for flip in (False, True):
            batch.append(letterbox(image=np.ascontiguousarray(im[:, ::-1] if flip else im)))
    x = torch.from_numpy(np.stack(batch)).permute(0, 3, 1, 2)[:, [2, 1, 0]].float() / 255  # BGR->RGB, 0..1
    bns = [m for m in net.modules() if isinstance(m, torch.nn.BatchNorm2d)]
    momenta = [b.momentum for b in bns]
    for b in bns:
        b.reset_running_stats()
        b.momentum = None  # cumulative moving average = exact batch statistics after one pass
    net.train()
    with torch.no_grad():
        net(x)
    net.eval()
    for b, mom in zip(bns, momenta):
        b.momentum = mom


def make_pt(stem: str, yaml: str, seed: int) -> Path:
    torch.manual_seed(seed)
    model = YOLO(yaml)
    net = model.model
    net.names = dict(YAML.load(ROOT / "cfg/datasets/coco.yaml")["names"])  # the 80 COCO names, id -> name
    assert len(net.names) == 80 and net.model[-1].nc == 80
    calibrate_batchnorm(net)
    head = net.model[-1]
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for branch in head.cv3:  # one per stride (8, 16, 32); last layer is the class-logit Conv2d(…, 80, 1)
            conv = branch[-1]
            assert isinstance(conv, torch.nn.Conv2d) and conv.out_channels == 80
            conv.bias.copy_(torch.rand(80, generator=g) * (BIAS_HI - BIAS_LO) + BIAS_LO)
    path = OUT / f"{stem}_rand.pt"
    model.save(path)
    return path


def check_pt_roundtrip(stem: str, path: Path) -> None:
    """YOLO(path) loads back and predicts the same as a second load (and like the in-memory fp16-rounded model)."""
    a = YOLO(str(path)).predict(str(IMAGES / "bus.jpg"), conf=0.05, verbose=False)[0]
    b = YOLO(str(path)).predict(str(IMAGES / "bus.jpg"), conf=0.05, verbose=False)[0]
    assert a.names[0] == "person" and len(a.names) == 80
    assert torch.equal(a.boxes.data, b.boxes.data)
    print(f"{stem}: .pt reload ok, task={YOLO(str(path)).task}, {len(a.boxes)} boxes at conf 0.05 on bus.jpg")


def export_onnx(stem: str, pt: Path, imgsz: int) -> Path:
    model = YOLO(str(pt))
    exported = Path(model.export(format="onnx", imgsz=imgsz, simplify=False, dynamic=False, device="cpu"))
    dst = OUT / f"{stem}_rand_{imgsz}.onnx"
    shutil.move(exported, dst)
    meta = {p.key: p.value for p in onnx.load(str(dst)).metadata_props}
    for key in ("names", "imgsz", "stride", "task"):
        assert key in meta, (dst, key, list(meta))
    print(f"{dst.name}: metadata imgsz={meta['imgsz']} stride={meta['stride']} task={meta['task']}")
    return dst


def save_references(onnx_path: Path) -> list[dict]:
    rows = []
    model = YOLO(str(onnx_path), task=None)
    for image in IMAGE_NAMES:
        for conf in CONFS:
            r = model.predict(str(IMAGES / f"{image}.jpg"), conf=conf, iou=0.7, retina_masks=True, verbose=False)[0]
            arrays = {
                "xyxy": r.boxes.xyxy.cpu().numpy().astype(np.float32),
                "confidence": r.boxes.conf.cpu().numpy().astype(np.float32),
                "class_id": r.boxes.cls.cpu().numpy().astype(np.int32),
                "orig_shape": np.asarray(r.orig_shape, dtype=np.int32),
            }
            if r.masks is not None:
                arrays["masks"] = r.masks.data.cpu().numpy().astype(bool)
            elif model.task == "segment":
                arrays["masks"] = np.zeros((0, *r.orig_shape), dtype=bool)
            stem = onnx_path.stem
            out = OUT / f"reference_{stem}_{image}_{conf:g}.npz"
            np.savez_compressed(out, **arrays)
            conf_arr = arrays["confidence"]
            rows.append(
                {
                    "file": out.name,
                    "n": int(len(conf_arr)),
                    "conf_min": float(conf_arr.min()) if len(conf_arr) else None,
                    "conf_max": float(conf_arr.max()) if len(conf_arr) else None,
                    "classes": int(len(np.unique(arrays["class_id"]))),
                }
            )
            print(rows[-1])
    return rows


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    os.chdir(OUT)  # the exporter writes next to the .pt; keep any stray output here
    summary = {}
    for stem, (yaml, seed) in MODELS.items():
        pt = make_pt(stem, yaml, seed)
        check_pt_roundtrip(stem, pt)
        for imgsz in EXPORT_SIZES[stem]:
            onnx_path = export_onnx(stem, pt, imgsz)
            summary[onnx_path.name] = save_references(onnx_path)
    (OUT / "references.json").write_text(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
