"""`robosight detect` and `robosight train prepare | run`."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from robosight.cli.app import app, train_app
from robosight.cli.common import (
    OVERWRITE_HELP,
    check_flag,
    finish_run,
    load_camera_for,
    split_classes,
)


@app.command()
def detect(
    source: Annotated[Path, typer.Argument(help="An image, a folder of images, or a video file.")],
    model: Annotated[str, typer.Option("--model", help="An .onnx file (YOLO/YOLOX), an ultralytics .pt, 'hog', or 'color:red,green'.")],
    out: Annotated[Path, typer.Option("--out", help="Output folder (annotated images or video, detections.jsonl).")] = Path("robosight-detect"),
    imgsz: Annotated[Optional[int], typer.Option("--imgsz", help="Network input size for models with a dynamic input.")] = None,
    conf: Annotated[Optional[float], typer.Option("--conf", help="Minimum score (default 0.25 for YOLO models).")] = None,
    iou: Annotated[Optional[float], typer.Option("--iou", help="NMS IoU threshold (default: the model family's own).")] = None,
    classes: Annotated[Optional[str], typer.Option("--classes", help="Keep only these classes, e.g. person,cup or 0,41.")] = None,
    names: Annotated[Optional[Path], typer.Option("--names", help="Class names file (one per line, or a data.yaml) for models without names.")] = None,
    threads: Annotated[int, typer.Option("--threads", help="Inference threads.")] = 1,
    depth: Annotated[Optional[Path], typer.Option("--depth", help="Depth image registered to the colour image, or a folder of them (matched by name, or in order for a video).")] = None,
    depth_scale: Annotated[Optional[float], typer.Option("--depth-scale", help="Metres per depth unit (default 0.001 for 16-bit images, 1 for float).")] = None,
    camera: Annotated[Optional[Path], typer.Option("--camera", help="Camera model file; needed for 3-D positions.")] = None,
    object_width_m: Annotated[Optional[float], typer.Option("--object-width-m", help="Without depth: known object width (m) for monocular distance.")] = None,
    handeye: Annotated[Optional[Path], typer.Option("--handeye", help="Eye-to-hand result YAML (T_base_cam): adds positions in the robot base frame.")] = None,
    progress: Annotated[bool, typer.Option("--progress/--no-progress", help="Show a progress bar.")] = True,
    overwrite: Annotated[bool, typer.Option("--overwrite", help=OVERWRITE_HELP)] = False,
) -> None:
    """Detect objects (boxes, classes, scores, masks) and, with depth or a known width, their 3-D positions."""
    from collections import Counter

    from robosight.detect.factory import make_detector
    from robosight.detect.stage import DepthLocateStage, DetectStage, WidthLocateStage
    from robosight.errors import InputError
    from robosight.io import JsonlSink, VideoSink, open_source
    from robosight.io.sinks import ImageFolderSink, detection_record
    from robosight.pipeline import run_pipeline
    from robosight.viz import annotate_detections

    if not source.exists():
        raise InputError(f"input not found: {source}")
    if threads < 1:
        raise InputError(f"--threads must be >= 1, got {threads}")
    if (depth is not None or object_width_m is not None or handeye is not None) and camera is None:
        raise InputError("3-D positions (--depth, --object-width-m, --handeye) need --camera")
    if depth is not None and object_width_m is not None:
        raise InputError("give either --depth or --object-width-m, not both")
    if object_width_m is not None:
        check_flag("--object-width-m", object_width_m, "object_width_m", unit="m")
    if depth_scale is not None:
        check_flag("--depth-scale", depth_scale, "depth_scale_m", unit="m per depth unit")
    if conf is not None:
        check_flag("--conf", conf, "confidence")
    if iou is not None:
        check_flag("--iou", iou, "iou_threshold")
    if imgsz is not None:
        check_flag("--imgsz", imgsz, "imgsz")
    detector = make_detector(model, imgsz=imgsz, conf=conf, iou=iou, classes=split_classes(classes),
                             threads=threads, names=names)
    cam = load_camera_for(camera, source) if camera is not None else None
    T_base_cam = None
    if handeye is not None:
        from robosight.calib.handeye import load_hand_eye

        he = load_hand_eye(handeye)
        if he.setup != "eye_to_hand":
            raise InputError(f"{handeye}: --handeye needs an eye_to_hand result (T_base_cam), got {he.setup}")
        T_base_cam = he.transform
    src = open_source(source, cam)
    from robosight.io import VideoSource

    is_video = isinstance(src, VideoSource)
    stages: list = [DetectStage(detector)]
    lookup = None
    if depth is not None:
        from robosight.io.depth import DepthLookup

        lookup = DepthLookup(depth, depth_scale)
        stages.append(DepthLocateStage(cam, lookup, T_base_cam=T_base_cam))  # type: ignore[arg-type]
    elif object_width_m is not None:
        stages.append(WidthLocateStage(cam, object_width_m, T_base_cam=T_base_cam))  # type: ignore[arg-type]

    counts: Counter = Counter()

    class _Count:
        def write(self, frame, result):
            det = result.extras.get("detections")
            if det is not None:
                counts.update(det.names)

        def close(self):
            pass

    header = {"format": "robosight.detections", "units": {"t": "s", "xyxy_px": "px", "position_cam_m": "m"},
              "model": str(model), "class_names": list(detector.class_names),
              "camera_file": str(camera) if camera else None}
    sinks = [JsonlSink(out / "detections.jsonl", detection_record, header=header, overwrite=overwrite),
             VideoSink(out / f"{source.stem}_detections.mp4", getattr(src, "fps", 0) or 30.0, annotate_detections,
                       overwrite=overwrite) if is_video
             else ImageFolderSink(out, annotate_detections, "_detections.png", getattr(src, "paths", None), overwrite)]
    stats = run_pipeline(src, stages, [*sinks, _Count()], progress=progress, description="detect")  # type: ignore[list-item]
    found = ", ".join(f"{k}×{v}" for k, v in counts.most_common()) or "none"
    typer.echo(f"frames {stats.frames_processed} (skipped {stats.frames_skipped}"
               + (f": {dict(stats.skip_reasons)}" if stats.skip_reasons else "") + f"); objects {found}")
    if lookup is not None and lookup.missing:
        typer.echo(f"warning: {lookup.missing} frame(s) had no matching depth image (no 3-D positions there)")
    finish_run(stats, sinks, source, out)


@train_app.command("prepare")
def train_prepare(
    images: Annotated[Path, typer.Option("--images", help="Folder of the annotated images.")],
    out: Annotated[Path, typer.Option("--out", help="Output data-set folder (images/, labels/, data.yaml).")],
    voc: Annotated[Optional[Path], typer.Option("--voc", help="Pascal VOC XML file or folder (LabelImg).")] = None,
    coco: Annotated[Optional[Path], typer.Option("--coco", help="COCO instances JSON file.")] = None,
    classes: Annotated[Optional[str], typer.Option("--classes", help="VOC: class names in id order, e.g. cup,bottle (default: first-seen order).")] = None,
    val_fraction: Annotated[float, typer.Option("--val-fraction", help="Share of images for validation.")] = 0.2,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the train/val split.")] = 0,
    overwrite: Annotated[bool, typer.Option("--overwrite", help="Replace an existing split in --out.")] = False,
) -> None:
    """Convert VOC or COCO annotations to YOLO labels, split train/val (seeded) and write data.yaml."""
    from robosight.detect.training import (
        coco_to_yolo,
        split_dataset,
        voc_to_yolo,
        write_data_yaml,
    )
    from robosight.errors import InputError

    if (voc is None) == (coco is None):
        raise InputError("give exactly one of --voc and --coco")
    if not images.is_dir():
        raise InputError(f"--images must be a folder of images, got {images}")
    labels = out / "all_labels"
    # Refuse before touching anything: labels, split and data.yaml of a previous run stay consistent.
    previous = [p for p in (out / "data.yaml", labels, out / "images", out / "labels") if p.exists()]
    if previous and not overwrite:
        raise InputError(f"{previous[0]} exists (a previous split in {out}); pass --overwrite to replace it")
    if labels.exists():
        import shutil

        shutil.rmtree(labels)  # labels of a previous run must not outlive their annotations
    if voc is not None:
        report = voc_to_yolo(voc, labels, class_names=split_classes(classes))
    else:
        report = coco_to_yolo(coco, labels)  # type: ignore[arg-type]
    split = split_dataset(images, labels, out, val_fraction=val_fraction, seed=seed, overwrite=overwrite)
    data_yaml = write_data_yaml(out, report.class_names, overwrite=overwrite)
    typer.echo(f"{report.n_images} annotation files, {report.n_boxes} boxes "
               f"(clipped {report.n_clipped}, skipped {report.n_skipped}); classes: {', '.join(report.class_names)}")
    typer.echo(f"train {split.n_train} / val {split.n_val} images"
               + (f", {len(split.background)} without labels (background)" if split.background else ""))
    typer.echo(f"wrote {data_yaml}")


@train_app.command("run")
def train_run(
    data: Annotated[Path, typer.Option("--data", help="data.yaml (from 'robosight train prepare').")],
    model: Annotated[str, typer.Option("--model", help="A local .pt to fine-tune, or an architecture such as yolo11n.yaml.")] = "yolo11n.yaml",
    epochs: Annotated[int, typer.Option("--epochs")] = 50,
    imgsz: Annotated[int, typer.Option("--imgsz")] = 640,
    batch: Annotated[int, typer.Option("--batch")] = 16,
    device: Annotated[str, typer.Option("--device", help="cpu, or a CUDA device index.")] = "cpu",
    project: Annotated[Optional[Path], typer.Option("--project", help="Runs folder (default: runs/ beside data.yaml).")] = None,
    name: Annotated[str, typer.Option("--name")] = "train",
    font: Annotated[Optional[Path], typer.Option("--font", help="A local .ttf for plots (else one found on this machine).")] = None,
    export_onnx: Annotated[bool, typer.Option("--onnx/--no-onnx", help="Also export best.pt to ONNX for 'robosight detect'.")] = True,
) -> None:
    """Train an Ultralytics YOLO detector fully offline; prints the path of best.pt (and best.onnx)."""
    from robosight.detect.training import train_yolo

    if export_onnx:
        try:
            import onnx  # noqa: F401  (checked before training: the export needs it)
        except ImportError:
            from robosight.errors import MissingDependencyError

            raise MissingDependencyError("onnx", "ultralytics", "exporting the trained model (--onnx)") from None
    best = train_yolo(data, model, epochs=epochs, imgsz=imgsz, batch=batch, device=device, project=project,
                      name=name, font_path=font)
    typer.echo(f"best weights: {best}")
    if export_onnx:
        from robosight.detect.training import export_onnx as _export

        typer.echo(f"ONNX: {_export(best, imgsz=imgsz)}")
