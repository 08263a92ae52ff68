"""`robosight track run | eval`."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from robosight.cli.app import track_app
from robosight.cli.common import (
    OVERWRITE_HELP,
    check_flag,
    check_out,
    finish_run,
    make_tracker_factory,
    print_table,
    split_classes,
)


@track_app.command("run")
def track_run(
    source: Annotated[Path, typer.Argument(help="A video file, or a folder of images in sequence order.")],
    model: Annotated[str, typer.Option("--model", help="An .onnx file (YOLO/YOLOX), an ultralytics .pt, 'hog', or 'color:red,green'.")],
    tracker: Annotated[str, typer.Option("--tracker", help="botsort (default), bytetrack, sort or ocsort.")] = "botsort",
    cmc: Annotated[bool, typer.Option("--cmc/--no-cmc", help="Camera-motion compensation (sparse optical flow, ~2 ms/frame): use it when the camera moves.")] = False,
    classes: Annotated[Optional[str], typer.Option("--classes", help="Track only these classes, e.g. person,cup or 0,41.")] = None,
    conf: Annotated[Optional[float], typer.Option("--conf", help="Minimum detection score (default 0.25 for YOLO models).")] = None,
    imgsz: Annotated[Optional[int], typer.Option("--imgsz", help="Network input size for models with a dynamic input.")] = None,
    out: Annotated[Path, typer.Option("--out", help="Output folder (annotated video or images, tracks.jsonl).")] = Path("robosight-track"),
    trail: Annotated[int, typer.Option("--trail", help="Frames of trail drawn behind each track (0: none).")] = 30,
    progress: Annotated[bool, typer.Option("--progress/--no-progress", help="Show a progress bar.")] = True,
    overwrite: Annotated[bool, typer.Option("--overwrite", help=OVERWRITE_HELP)] = False,
) -> None:
    """Detect and track objects: an annotated video (or images) with track ids and trails, and JSONL records."""
    from collections import deque

    from robosight.detect.factory import make_detector
    from robosight.detect.stage import DetectStage
    from robosight.errors import InputError
    from robosight.io import JsonlSink, VideoSink, VideoSource, open_source
    from robosight.io.sinks import ImageFolderSink, detection_record
    from robosight.pipeline import run_pipeline
    from robosight.track.stage import TrackStage
    from robosight.viz.draw import draw_tracks

    if not source.exists():
        raise InputError(f"input not found: {source}")
    if trail < 0:
        raise InputError(f"--trail must be >= 0 frames, got {trail}")
    if conf is not None:
        check_flag("--conf", conf, "confidence")
    if imgsz is not None:
        check_flag("--imgsz", imgsz, "imgsz")
    make_tracker = make_tracker_factory(tracker, cmc)
    detector = make_detector(model, imgsz=imgsz, conf=conf, classes=split_classes(classes))
    src = open_source(source)
    is_video = isinstance(src, VideoSource)
    trails: dict[int, deque] = {}
    last_seen: dict[int, int] = {}
    ids_seen: set[int] = set()
    step = [0]

    def annotate(frame, result):
        det = result.extras["detections"]
        step[0] += 1
        if det.tracker_id is not None and trail > 0:
            centres = (det.xyxy[:, :2] + det.xyxy[:, 2:]) / 2
            for tid, (x, y) in zip(det.tracker_id.tolist(), centres.tolist()):
                trails.setdefault(tid, deque(maxlen=trail)).append((x, y))
                last_seen[tid] = step[0]
            for tid in [t for t, s in last_seen.items() if step[0] - s >= trail]:
                del trails[tid], last_seen[tid]
        return draw_tracks(frame.image.copy(), det, {k: list(v) for k, v in trails.items()})

    class _Count:
        def write(self, frame, result):
            det = result.extras["detections"]
            if det.tracker_id is not None:
                ids_seen.update(det.tracker_id.tolist())

        def close(self):
            pass

    header = {"format": "robosight.detections", "units": {"t": "s", "xyxy_px": "px"}, "model": str(model),
              "class_names": list(detector.class_names), "tracker": tracker.strip().lower(), "cmc": cmc}
    sinks = [JsonlSink(out / "tracks.jsonl", detection_record, header=header, overwrite=overwrite),
             VideoSink(out / f"{source.stem}_tracks.mp4", getattr(src, "fps", 0) or 30.0, annotate, overwrite=overwrite)
             if is_video else ImageFolderSink(out, annotate, "_tracks.png", getattr(src, "paths", None), overwrite)]
    stats = run_pipeline(src, [DetectStage(detector), TrackStage(make_tracker())],  # type: ignore[list-item]
                         [*sinks, _Count()], progress=progress, description="track")  # type: ignore[list-item]
    typer.echo(f"frames {stats.frames_processed} (skipped {stats.frames_skipped}"
               + (f": {dict(stats.skip_reasons)}" if stats.skip_reasons else "") + f"); tracks {len(ids_seen)}; "
               f"tracker {stats.stage_time_s.get('track', 0.0) * 1e3 / max(stats.frames_processed, 1):.2f} ms/frame")
    finish_run(stats, sinks, source, out)


@track_app.command("eval")
def track_eval(
    data: Annotated[Path, typer.Option("--data", help="MOTChallenge folder of sequences (seqinfo.ini, det/det.txt, gt/gt.txt).")],
    tracker: Annotated[str, typer.Option("--tracker", help="botsort (default), bytetrack, sort or ocsort.")] = "botsort",
    sequences: Annotated[Optional[str], typer.Option("--sequences", help="Comma-separated sequence names (default: all).")] = None,
    benchmark: Annotated[Optional[str], typer.Option("--benchmark", help="Scoring protocol: auto (from the ground truth's columns), MOT15, MOT16, MOT17 or MOT20 (any case).")] = None,
    min_conf: Annotated[Optional[float], typer.Option("--min-conf", help="Drop detections below this score first.")] = None,
    out: Annotated[Optional[Path], typer.Option("--out", help="Also write the table to this file.")] = None,
    overwrite: Annotated[bool, typer.Option("--overwrite", help=OVERWRITE_HELP)] = False,
) -> None:
    """Track the sequences' public detections and score them with TrackEval: HOTA, MOTA, IDF1, IDSW per sequence and combined."""
    from robosight.errors import MissingDependencyError
    from robosight.track.evaluate import evaluate_mot

    check_out(out, overwrite)  # before the run, not after it
    if min_conf is not None:
        check_flag("--min-conf", min_conf, "mot_min_confidence")
    make_tracker = make_tracker_factory(tracker)
    try:
        import trackeval  # noqa: F401
    except ImportError:
        raise MissingDependencyError("trackeval", extra="eval", purpose="Scoring trackers with HOTA / MOTA / IDF1") from None
    names = [s.strip() for s in sequences.split(",") if s.strip()] if sequences else None
    scores = evaluate_mot(data, make_tracker, names, benchmark=benchmark, min_confidence=min_conf,
                          name=tracker.strip().lower())
    text = (scores.table(("HOTA", "MOTA", "IDF1", "IDSW", "DetA", "AssA"))
            + f"\n\n{tracker.strip().lower()}: {scores.frames} frames, tracker-only {scores.fps:,.0f} fps")
    print_table(text, out, overwrite)
