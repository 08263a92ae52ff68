"""`robosight detect` and `robosight train prepare | run`."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Optional

import typer

from robosight.cli import common
from robosight.cli.app import app, train_app


@app.command()
@common.pipeline_options()
def detect(
    source: Annotated[str, typer.Argument(help="An image, a folder of images, a video file, a live camera camera:0, a stream ws://… / http://… (MJPEG) / rtsp://…, a ROS bag bag:PATH, or a ROS 2 topic dds:/camera/image_raw.")],
    model: common.DetectorModel,
    out: Annotated[Path, typer.Option("--out", help="Output folder (annotated images or video, detections.jsonl).")] = Path("robosight-detect"),
    imgsz: common.ImageSize = None,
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
    *,
    opts: common.RunOptions,
) -> None:
    """Detect objects (boxes, classes, scores, masks) and, with depth or a known width, their 3-D positions."""
    from robosight.apps.compose import DetectStageConfig, LocateStageConfig
    from robosight.errors import InputError

    if (depth is not None or object_width_m is not None or handeye is not None) and camera is None:
        raise InputError("3-D positions (--depth, --object-width-m, --handeye) need --camera")
    if depth is not None and object_width_m is not None:
        raise InputError("give either --depth or --object-width-m, not both")
    if handeye is not None and depth is None and object_width_m is None:
        raise InputError("--handeye adds base-frame positions to 3-D positions: give --depth or --object-width-m too")
    if object_width_m is not None:
        common.check_flag("--object-width-m", object_width_m, "object_width_m", unit="m")
    if depth_scale is not None:
        common.check_flag("--depth-scale", depth_scale, "depth_scale_m", unit="m per depth unit")
    if conf is not None:
        common.check_flag("--conf", conf, "confidence")
    if iou is not None:
        common.check_flag("--iou", iou, "iou_threshold")
    if imgsz is not None:
        common.check_flag("--imgsz", imgsz, "imgsz")
    common.check_flag("--threads", threads, "threads")
    src_cfg = opts.source(source, camera)
    stages: list = [DetectStageConfig(model=model, imgsz=imgsz, conf=conf, iou=iou,
                                      classes=common.split_classes(classes), names=names, threads=threads)]
    if depth is not None or object_width_m is not None:
        stages.append(LocateStageConfig(depth=depth, depth_scale_m=depth_scale, object_width_m=object_width_m,
                                        handeye=handeye))
    config = opts.config(src_cfg, stages, opts.sinks(src_cfg, out, "detections.jsonl", "_detections"))
    if opts.print_yaml(config):
        return
    summary = common.run_and_report(config, out, opts.progress, "detect")
    stats = summary.stats
    found = ", ".join(f"{k}×{v}" for k, v in summary.tally.objects.most_common()) or "none"
    typer.echo(f"{common.frames_line(stats)}; objects {found}")
    lookup = summary.pipeline.extras.get("depth_lookup")
    if lookup is not None and lookup.missing:
        typer.echo(f"warning: {lookup.missing} frame(s) had no matching depth image (no 3-D positions there)")
    common.finish_run(stats, summary.pipeline.sinks, source, out)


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
    """Convert VOC or COCO annotations to YOLO labels, split train/val (seeded) and write data.yaml.

    All or nothing: every input is checked first and the data set is built beside --out, then moved in;
    an error leaves --out as it was. Every annotation must name an image in --images, and every image
    there must be readable."""
    from robosight.detect.datasets import prepare_dataset
    from robosight.errors import InputError

    if (voc is None) == (coco is None):
        raise InputError("give exactly one of --voc and --coco")
    if not (math.isfinite(val_fraction) and 0 < val_fraction < 1):
        raise InputError(f"--val-fraction must be a share in (0, 1), got {val_fraction:g}")
    if not images.is_dir():
        raise InputError(f"--images must be a folder of images, got {images}")
    class_names = _train_classes(classes, voc is not None)
    result = prepare_dataset(images, out, voc=voc, coco=coco, class_names=class_names, val_fraction=val_fraction,
                             seed=seed, overwrite=overwrite)
    report, split = result.conversion, result.split
    typer.echo(f"{report.n_images} annotation files, {report.n_boxes} boxes "
               f"(clipped {report.n_clipped}, skipped {report.n_skipped}); classes: {', '.join(report.class_names)}")
    typer.echo(f"train {split.n_train} / val {split.n_val} images"
               + (f", {len(split.background)} without labels (background)" if split.background else ""))
    typer.echo(f"wrote {result.data_yaml}")


def _train_classes(classes: Optional[str], is_voc: bool) -> Optional[list[str]]:
    """--classes as a list (VOC only); None when not given."""
    from robosight.errors import InputError

    if classes is None:
        return None
    if not is_voc:
        raise InputError("--classes applies to --voc only (a COCO file names its own categories)")
    return common.split_classes(classes)  # refuses a value that names no class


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
