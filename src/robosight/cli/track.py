"""`robosight track run | eval`."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal, Optional, cast

import typer

from robosight.cli import common
from robosight.cli.app import track_app

Offline = Annotated[bool, typer.Option("--offline/--online", help="Recorded data: track the whole recording, then join tracks broken by occlusion, fill each track's gaps (and smooth) before writing.")]
Smooth = Annotated[str, typer.Option("--smooth", help="Offline: gsi (Gaussian-smoothed interpolation) or linear.")]
MaxGap = Annotated[int, typer.Option("--max-gap", help="Offline: longest gap filled, frames.")]
Link = Annotated[bool, typer.Option("--link/--no-link", help="Offline: first join tracks broken by a long occlusion (up to 80 frames), by motion alone.")]
# The names TrackStageConfig takes (checked by make_tracker_factory / check_offline_flags before use).
_TrackerName = Literal["botsort", "bytetrack", "sort", "ocsort"]
_SmoothName = Literal["gsi", "linear"]


def check_offline_flags(smooth: str, max_gap: int) -> str:
    """The --smooth name, lower-case; InputError for a bad --smooth or --max-gap."""
    from robosight.errors import InputError

    name = smooth.strip().lower()
    if name not in ("gsi", "linear"):
        raise InputError(f"--smooth must be gsi or linear, got '{smooth}'")
    from robosight.apps.compose.config import MAX_TRACK_FRAMES

    if not 1 <= max_gap <= MAX_TRACK_FRAMES:
        raise InputError(f"--max-gap must be 1 to {MAX_TRACK_FRAMES} frames, got {max_gap}")
    return name


def check_not_mot_data(source: str) -> None:
    """InputError for a MOTChallenge text file (det.txt, gt.txt) or sequence folder given to ``track run``,
    which tracks what its detector finds in images: ``track eval`` is what tracks a det.txt."""
    from robosight.errors import InputError
    from robosight.imagefile import IMAGE_SUFFIXES

    path = Path(source)
    if path.suffix.lower() == ".txt" and path.is_file():
        raise InputError(f"{source} is a text file, not a video or images: track run detects objects in images "
                         "(--model); to track a MOTChallenge det.txt and score it, pass its data folder to "
                         "robosight track eval --data")
    if (path.is_dir() and (path / "seqinfo.ini").is_file()
            and not any(p.suffix.lower() in IMAGE_SUFFIXES for p in path.iterdir())):
        raise InputError(f"{source} is a MOTChallenge sequence folder: pass its image folder (seqinfo.ini's imDir, "
                         f"e.g. {path / 'img1'}) to track run, or its parent to robosight track eval --data to "
                         "track its det.txt")


@track_app.command("run")
@common.pipeline_options()
def track_run(
    source: Annotated[str, typer.Argument(help="A video file, a folder of images in sequence order, a live camera camera:0, a stream ws://… / http://… (MJPEG) / rtsp://…, a ROS bag bag:PATH, or a ROS 2 topic dds:/camera/image_raw.")],
    model: common.DetectorModel,
    tracker: Annotated[str, typer.Option("--tracker", help="botsort (default), bytetrack, sort or ocsort.")] = "botsort",
    cmc: Annotated[Optional[bool], typer.Option("--cmc/--no-cmc", help="Camera-motion compensation (sparse optical flow, ~1-2 ms/frame): the same tracks on a still camera, far fewer ID switches on a moving or shaking one. On by default for every tracker that has it (all but ocsort); --no-cmc saves the time.", show_default=False)] = None,
    classes: Annotated[Optional[str], typer.Option("--classes", help="Track only these classes, e.g. person,cup or 0,41.")] = None,
    conf: Annotated[Optional[float], typer.Option("--conf", help="Minimum detection score (default 0.25 for YOLO models).")] = None,
    imgsz: common.ImageSize = None,
    out: Annotated[Path, typer.Option("--out", help="Output folder (annotated video or images, tracks.jsonl).")] = Path("robosight-track"),
    trail: Annotated[int, typer.Option("--trail", help="Frames of trail drawn behind each track (0: none).")] = 30,
    offline: Offline = False,
    smooth: Smooth = "gsi",
    max_gap: MaxGap = 20,
    link: Link = True,
    *,
    opts: common.RunOptions,
) -> None:
    """Detect and track objects: an annotated video (or images) with track ids and trails, and JSONL records."""
    from robosight.apps.compose import DetectStageConfig, StageConfig, TrackStageConfig
    from robosight.apps.compose.config import MAX_TRACK_FRAMES
    from robosight.errors import InputError

    if not 0 <= trail <= MAX_TRACK_FRAMES:
        raise InputError(f"--trail must be 0 to {MAX_TRACK_FRAMES} frames, got {trail}")
    if conf is not None:
        common.check_flag("--conf", conf, "confidence")
    if imgsz is not None:
        common.check_flag("--imgsz", imgsz, "imgsz")
    from robosight.track.factory import resolve_cmc

    common.make_tracker_factory(tracker)  # checks the name
    resolve_cmc(tracker, cmc)  # and --cmc against the tracker
    smooth = check_offline_flags(smooth, max_gap)
    check_not_mot_data(source)
    src_cfg = opts.source(source)
    stages: list[StageConfig] = [
        DetectStageConfig(model=model, imgsz=imgsz, conf=conf, classes=common.split_classes(classes)),
        TrackStageConfig(tracker=cast(_TrackerName, tracker.strip().lower()), cmc=cmc, trail=trail, offline=offline,
                         max_gap=max_gap, smooth=cast(_SmoothName, smooth), link=link)]
    config = opts.config(src_cfg, stages, opts.sinks(src_cfg, out, "tracks.jsonl", "_tracks"))
    if opts.print_yaml(config):
        return
    summary = common.run_and_report(config, out, opts.progress, "track")
    stats = summary.stats
    tracker_ms = stats.stage_time_s.get("track", 0.0) * 1e3 / max(stats.frames_processed, 1)
    typer.echo(f"{common.frames_line(stats)}; tracks {len(summary.tally.track_ids)}; tracker {tracker_ms:.2f} ms/frame")
    common.finish_run(stats, summary.pipeline.sinks, source, out)


def eval_cmc(data: Path, names: Optional[list[str]], tracker: str, cmc: Optional[bool]) -> tuple[bool, str]:
    """Whether ``track eval`` tracks with the sequences' images (camera-motion compensation), and the line
    that says so. ``--cmc`` without every image is one clear error; by default CMC is on exactly when
    the tracker has it and every frame of every sequence has its image."""
    from robosight.errors import InputError
    from robosight.track.evaluate import check_images
    from robosight.track.factory import resolve_cmc
    from robosight.track.mot import list_sequences

    common.make_tracker_factory(tracker)  # the --tracker error first
    wanted = resolve_cmc(tracker, cmc)  # --cmc against the tracker
    if not wanted:
        why = "--no-cmc" if cmc is False else f"{tracker.strip().lower()} has none"
        return False, f"camera-motion compensation: off ({why})"
    missing = check_images(list_sequences(data, names))
    if missing is None:
        return True, "camera-motion compensation: on (every frame's image found; --no-cmc to track boxes alone)"
    if cmc:
        raise InputError(f"--cmc needs every frame's image, but {missing}; leave out --cmc to track without images")
    return False, f"camera-motion compensation: off (no images: {missing})"


def eval_cmc_share(scores) -> str:
    """What camera-motion compensation took of ``track eval``'s tracker CPU time."""
    frames = max(scores.frames, 1)
    boxes = scores.tracker_seconds - scores.cmc_seconds
    boxes_fps = f"{frames / boxes:,.0f}" if boxes > 0 else "n/a"
    return (f" (camera-motion compensation included: {scores.cmc_seconds * 1e3 / frames:.2f} ms/frame of it; "
            f"the rest {boxes_fps} fps; image reading not counted)")


def benchmark_flag_spelling(message: str) -> str:
    """``message`` with the library's ``benchmark='MOT17'`` and ``None`` (choose from the columns) in this
    command's spelling: ``--benchmark MOT17``, and leaving ``--benchmark`` out."""
    import re

    text = message.replace(", or None to choose from the columns", ", or leave --benchmark out to choose from the columns")
    return re.sub(r"\bbenchmark='([^']*)'", r"--benchmark \1", text)


@track_app.command("eval")
def track_eval(
    data: Annotated[Path, typer.Option("--data", help="MOTChallenge folder of sequences (seqinfo.ini, det/det.txt, gt/gt.txt).")],
    tracker: Annotated[str, typer.Option("--tracker", help="botsort (default), bytetrack, sort or ocsort.")] = "botsort",
    sequences: Annotated[Optional[str], typer.Option("--sequences", help="Comma-separated sequence names (default: all).")] = None,
    benchmark: Annotated[Optional[str], typer.Option("--benchmark", help="Scoring protocol: auto (from the ground truth's columns), MOT15, MOT16, MOT17 or MOT20 (any case).")] = None,
    conf: Annotated[Optional[float], typer.Option("--conf", help="Drop detections below this score first (any number: det.txt scores need not be 0-1).")] = None,
    cmc: Annotated[Optional[bool], typer.Option("--cmc/--no-cmc", help="Camera-motion compensation from the sequences' images (seqinfo.ini's imDir, img1/ by default). On by default when every frame has its image and the tracker has CMC (all but ocsort); off when the images are missing (MOT15's public release has none). --cmc insists; --no-cmc tracks boxes alone.", show_default=False)] = None,
    offline: Offline = False,
    smooth: Smooth = "gsi",
    max_gap: MaxGap = 20,
    link: Link = True,
    out: Annotated[Optional[Path], typer.Option("--out", help="Also write the table to this file.")] = None,
    overwrite: common.Overwrite = False,
    old_min_conf: Annotated[Optional[float], common.old_flag("--min-conf")] = None,
) -> None:
    """Track the sequences' public detections and score them with TrackEval: HOTA, MOTA, IDF1, IDSW per sequence and combined."""
    from robosight.errors import InputError, MissingDependencyError
    from robosight.track.evaluate import check_benchmark, evaluate_mot

    min_conf = common.renamed_flag("--conf", conf, "--min-conf", old_min_conf)
    common.check_out(out, overwrite)  # before the run, not after it
    if min_conf is not None:
        common.check_flag("--conf", min_conf, "mot_min_confidence")
    try:
        import trackeval  # noqa: F401
    except ImportError:
        raise MissingDependencyError("trackeval", extra="eval", purpose="Scoring trackers with HOTA / MOTA / IDF1") from None
    names = [s.strip() for s in sequences.split(",") if s.strip()] if sequences is not None else None
    if names == []:
        raise InputError(f"--sequences names no sequence, got {sequences!r} (leave it out to score them all)")
    check_benchmark(benchmark)  # the flags before the data
    smooth = check_offline_flags(smooth, max_gap)  # checked online too: a typo is not silently ignored
    use_images, cmc_line = eval_cmc(data, names, tracker, cmc)
    make_tracker = common.make_tracker_factory(tracker, use_images)
    postprocess = None
    if offline:
        import functools

        from robosight.track.offline import GSI_TAU, offline_postprocess

        postprocess = functools.partial(offline_postprocess, max_gap=max_gap, smooth=GSI_TAU if smooth == "gsi" else None,
                                        link=link)
    try:
        scores = evaluate_mot(data, make_tracker, names, benchmark=benchmark, min_confidence=min_conf,
                              postprocess=postprocess, name=tracker.strip().lower(), images=use_images)
    except InputError as exc:
        spelled = benchmark_flag_spelling(str(exc))
        if spelled == str(exc):
            raise
        raise InputError(spelled) from None
    text = (scores.table(("HOTA", "MOTA", "IDF1", "IDSW", "DetA", "AssA")) + f"\n{cmc_line}"
            + f"\n\n{tracker.strip().lower()}: {scores.frames} frames, tracker-only {scores.fps:,.0f} fps of CPU time"
            + (eval_cmc_share(scores) if use_images else ""))
    common.print_table(benchmark_flag_spelling(text), out, overwrite)
