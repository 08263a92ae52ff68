"""`robosight bench markers | detect | track | arm`."""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, Optional

import typer

from robosight.cli.app import bench_app
from robosight.cli.common import (
    NoiseSeed,
    Overwrite,
    check_out,
    check_sequence,
    extend_signature,
    old_flag,
    print_table,
    renamed_flag,
)

#: What a bench command returns once its flags are checked: the (long) run that makes its report.
Report = Callable[[], str]
TABLE_HELP = "Also write the table to this Markdown file."
TABLES_HELP = "Also write the tables to this Markdown file."
MotDir = Annotated[Optional[Path], typer.Option("--mot-dir", help="MOT15-train folder (default ../shared/data/mot/MOT15-train).")]


def bench_command(name: str, out_help: str = TABLES_HELP,
                  old_overwrite: str | None = None) -> Callable[[Callable[..., Report]], Callable[..., None]]:
    """Register ``robosight bench NAME``. The command checks its own flags and returns its :data:`Report`;
    this appends ``--out`` (help ``out_help``) and ``--overwrite`` to its flags (and ``old_overwrite``, a
    hidden old spelling of ``--overwrite``), checks ``--out`` before the run, so that a bad one fails at
    once, and prints the report (with ``--out``, writes it there too)."""
    options: dict[str, tuple[object, object]] = {
        "out": (Annotated[Optional[Path], typer.Option("--out", help=out_help)], None),
        "overwrite": (Overwrite, False),
    }
    if old_overwrite is not None:
        options["old_overwrite_given"] = (Annotated[bool, old_flag(old_overwrite)], False)

    def decorate(command: Callable[..., Report]) -> Callable[..., None]:
        @functools.wraps(command)
        def wrapper(*args: Any, out: Optional[Path], overwrite: bool, old_overwrite_given: bool = False,
                    **kwargs: Any) -> None:
            report = command(*args, **kwargs)
            if old_overwrite is not None:
                overwrite = renamed_flag("--overwrite", overwrite or None, old_overwrite, old_overwrite_given,
                                         default=False)
            check_out(out, overwrite)
            print_table(report(), out, overwrite)

        return bench_app.command(name)(extend_signature(wrapper, command, options))

    return decorate


def real_photo_folder(real_photos: bool, real: Optional[Path]) -> tuple[Optional[Path], str]:
    """The folder of ``bench markers``' real photos (``--real``, else ../shared/data/real/charuco if there),
    or None and the note that says why they are skipped."""
    from robosight.errors import InputError

    real_folder: Optional[Path] = None
    note = ""
    if real_photos:
        if real is not None:
            if not real.is_dir():
                raise InputError(f"--real {real} is not a folder")
            real_folder = real
        elif (Path.cwd().parent / "shared" / "data" / "real" / "charuco").is_dir():
            real_folder = Path("..") / "shared" / "data" / "real" / "charuco"
        else:
            note = ("Real photos: skipped, ../shared/data/real/charuco is not there (give the folder of "
                    "OpenCV's ArUco tutorial photos with --real DIR).\n")
    return real_folder, note


@bench_command("markers", old_overwrite="--force")
def bench_markers(
    views: Annotated[int, typer.Option("--views", help="Renders (3 markers each).")] = 120,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the renders.")] = 0,
    dictionary: Annotated[str, typer.Option("--dict", help="Dictionary of the rendered markers.")] = "apriltag_36h11",
    motion_blur_share: Annotated[float, typer.Option("--motion-blur-share", show_default="1/3", help="Share (0-1) of the renders with a 3-9 px motion-blur streak.")] = 1 / 3,
    tracking: Annotated[bool, typer.Option("--tracking/--no-tracking", help="Also run the tracking-mode video bench.")] = True,
    tracking_frames: Annotated[int, typer.Option("--tracking-frames", help="Frames of the tracking bench.")] = 150,
    only: Annotated[Optional[str], typer.Option("--only", help="Comma-separated method names to run, e.g. 'robosight,opencv default'.")] = None,
    ambiguity: Annotated[bool, typer.Option("--ambiguity/--no-ambiguity", help="Also run the frontal-view ambiguity bench.")] = True,
    ambiguity_frames: Annotated[int, typer.Option("--ambiguity-frames", help="Frames per frontal-view sequence.")] = 120,
    crowd: Annotated[bool, typer.Option("--crowd/--no-crowd", help="Also run the crowd bench (30+ small markers, repeated ids) vs OpenCV.")] = True,
    crowd_views: Annotated[int, typer.Option("--crowd-views", help="Renders of the crowd bench.")] = 20,
    video_speed: Annotated[bool, typer.Option("--video-speed/--no-video-speed", help="Also run the one-core video-mode speed bench (640x480, 1-5 markers).")] = True,
    video_frames: Annotated[int, typer.Option("--video-frames", help="Frames of the video-speed bench (>= 5).")] = 200,
    real_photos: Annotated[bool, typer.Option("--real-photos/--no-real-photos", help="Also compare ids found in real photos with OpenCV.")] = True,
    real: Annotated[Optional[Path], typer.Option("--real", help="Folder of the real photos (OpenCV's ArUco tutorial images); default ../shared/data/real/charuco if present.")] = None,
) -> Report:
    """Marker corner/pose accuracy, detection rate and speed vs OpenCV (and AprilTag 3 if installed)."""
    from robosight.bench.markers import (
        format_ambiguity_report,
        format_crowd_report,
        format_real_photo_report,
        format_report,
        format_tracking_report,
        format_video_speed_report,
        run_ambiguity_bench,
        run_crowd_bench,
        run_marker_bench,
        run_real_photo_bench,
        run_tracking_bench,
        run_video_speed_bench,
    )
    from robosight.errors import InputError

    if views < 1 or tracking_frames < 1 or ambiguity_frames < 1 or crowd_views < 1:
        raise InputError("--views, --tracking-frames, --ambiguity-frames and --crowd-views must be >= 1")
    if video_frames < 5:
        raise InputError("--video-frames must be >= 5 (one sequence each of 1-5 markers)")
    if not 0.0 <= motion_blur_share <= 1.0:
        raise InputError(f"--motion-blur-share must be within 0-1, got {motion_blur_share:g}")

    def report() -> str:
        real_folder, note = real_photo_folder(real_photos, real)  # first: a bad --real fails at once, as --out does
        text = format_report(run_marker_bench(n_views=views, seed=seed, dictionary=dictionary,
                                              only=only.split(",") if only else None,
                                              motion_blur_share=motion_blur_share))
        if crowd:
            text += "\n" + format_crowd_report(run_crowd_bench(n_views=crowd_views, seed=seed, dictionary=dictionary))
        if video_speed:
            text += "\n" + format_video_speed_report(run_video_speed_bench(n_frames=video_frames, seed=seed,
                                                                            dictionary=dictionary))
        if real_folder is not None:
            text += "\n" + format_real_photo_report(run_real_photo_bench(real_folder))
        elif note:
            text += "\n" + note
        if tracking:
            text += "\n" + format_tracking_report(run_tracking_bench(n_frames=tracking_frames, seed=seed))
        if ambiguity:
            text += "\n" + format_ambiguity_report(run_ambiguity_bench(n_frames=ambiguity_frames))
        return text

    return report


@bench_command("detect")
def bench_detect(
    model: Annotated[Path, typer.Option("--model", help="An .onnx detection model (Ultralytics export or YOLOX).")],
    image: Annotated[Optional[list[Path]], typer.Option("--image", help="Image(s) to time on (repeatable; default: ../shared/data/real/images).")] = None,
    runs: Annotated[int, typer.Option("--runs", help="Timed calls per image and implementation.")] = 50,
    warmup: Annotated[int, typer.Option("--warmup", help="Untimed calls first.")] = 5,
    threads: Annotated[int, typer.Option("--threads", help="Inference threads for both implementations.")] = 1,
    conf: Annotated[float, typer.Option("--conf")] = 0.25,
    iou: Annotated[Optional[float], typer.Option("--iou")] = None,
    compare: Annotated[bool, typer.Option("--compare/--no-compare", help="Also run ultralytics predict (when installed).")] = True,
) -> Report:
    """Detector latency per stage and end to end vs ultralytics predict on the same model, and box agreement."""
    from robosight.bench.detect import format_detect_report, run_detect_bench
    from robosight.errors import InputError

    if runs < 1 or warmup < 0 or threads < 1:
        raise InputError("--runs and --threads must be >= 1 and --warmup >= 0")
    if not image:
        shared = Path(__file__).resolve().parents[3].parent / "shared" / "data" / "real" / "images"
        image = sorted(shared.glob("*.jpg")) if shared.is_dir() else None
    return lambda: format_detect_report(run_detect_bench(model, image, runs=runs, warmup=warmup, threads=threads,
                                                         conf=conf, iou=iou, compare=compare))



@bench_command("track")
def bench_track(
    scenes: Annotated[str, typer.Option("--scenes", help="Comma-separated: mot15, 10, 50, 200 (synthetic objects per frame), panning (CMC).")] = "mot15,10,50,200,panning",
    frames: Annotated[int, typer.Option("--frames", help="Frames per synthetic scene (MOT15 is always complete; panning at most 150).")] = 300,
    repeats: Annotated[int, typer.Option("--repeats", help="Timed passes per tracker and scene (round-robin).")] = 3,
    only: Annotated[Optional[str], typer.Option("--only", help="Comma-separated tracker keys, e.g. 'botsort,bytetrack,trackers-bytetrack' (ours: sort, bytetrack, botsort, botsort-ideas, ocsort; peers: sv-bytetrack, trackers-bytetrack, trackers-sort, trackers-botsort, trackers-ocsort).")] = None,
    mot_dir: MotDir = None,
    accuracy: Annotated[bool, typer.Option("--accuracy/--no-accuracy", help="Score MOT15 with TrackEval (when installed).")] = True,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the synthetic scenes.")] = 0,
) -> Report:
    """Tracker-only speed vs supervision / Roboflow trackers (same run), MOT15 accuracy, ID switches, and CMC on a panning camera."""
    from robosight.bench.track import format_track_report, run_track_bench

    scene_list = [s.strip().lower() for s in scenes.split(",") if s.strip()]
    only_list = [k.strip().lower() for k in only.split(",") if k.strip()] if only else None
    return lambda: format_track_report(run_track_bench(scene_list, frames=frames, repeats=repeats, only=only_list,
                                                       mot_dir=mot_dir, accuracy=accuracy, seed=seed))



@bench_command("arm")
def bench_arm(
    duration: Annotated[float, typer.Option("--duration", help="Sequence length in seconds.")] = 8.0,
    fps: Annotated[float, typer.Option("--fps", help="Frames per second of the sequence.")] = 30.0,
    seed: NoiseSeed = 0,
    threads: Annotated[int, typer.Option("--threads", help="OpenCV threads while timing.")] = 1,
) -> Report:
    """Joint-angle error per joint (median, p95, max; degrees) vs truth and fps: joint fit vs per-link poses."""
    from robosight.bench.arm import format_arm_report, run_arm_bench
    from robosight.errors import InputError

    check_sequence(duration, fps, max_fps=120.0)
    if threads < 1:
        raise InputError(f"--threads must be >= 1, got {threads}")
    return lambda: format_arm_report(run_arm_bench(duration_s=duration, fps=fps, seed=seed, threads=threads))


@bench_command("stream")
def bench_stream(
    seconds: Annotated[float, typer.Option("--seconds", help="Counted seconds of each sender -> pipeline -> live page run (0-600).")] = 5.0,
    repeats: Annotated[int, typer.Option("--repeats", help="Alternations of WebSocketSource and the bare websockets loop, 2 s each (>= 1).")] = 5,
) -> Report:
    """640x480 JPEG over loopback WebSocket: the source vs a bare websockets loop; sender -> markers -> live page rate and latency; a stalled browser."""
    import sys

    from robosight.bench.stream import format_stream_report, run_stream_bench
    from robosight.errors import InputError

    if not 0 < seconds <= 600:
        raise InputError(f"--seconds must be in (0, 600], got {seconds:g}")
    if repeats < 1:
        raise InputError(f"--repeats must be >= 1, got {repeats}")

    def progress(text: str) -> None:
        print(f"bench stream: {text}", file=sys.stderr)

    return lambda: format_stream_report(run_stream_bench(seconds, repeats, progress=progress))


def _whole(flag: str, value: int, lo: int, hi: int | None = None) -> None:
    """:class:`InputError` naming ``flag`` unless ``lo <= value`` (and ``<= hi``): the bench functions check
    their parameters too, but their messages name parameters, not flags."""
    from robosight.errors import InputError

    if value < lo or (hi is not None and value > hi):
        bound = f"in {lo}..{hi}" if hi is not None else f">= {lo}"
        raise InputError(f"{flag} must be {bound}, got {value}")


@bench_command("joint-stream", TABLE_HELP)
def bench_joint_stream(
    messages: Annotated[int, typer.Option("--messages", help="Messages sent to each server (>= 10).")] = 2000,
    stalled: Annotated[int, typer.Option("--stalled", help="Clients that connect and never read (1-63).")] = 8,
    payload_bytes: Annotated[int, typer.Option("--payload-bytes", help="Padding per message, bytes (0-500000).")] = 20_000,
) -> Report:
    """Joint-stream send time with stalled clients against a server without them (same run, loopback)."""
    _whole("--messages", messages, 10)
    _whole("--stalled", stalled, 1, 63)
    _whole("--payload-bytes", payload_bytes, 0, 500_000)
    from robosight.bench.joint_stream import (
        format_joint_stream_report,
        run_joint_stream_bench,
    )

    return lambda: format_joint_stream_report(run_joint_stream_bench(messages, stalled, payload_bytes))


@bench_command("bag", TABLE_HELP)
def bench_bag(
    images: Annotated[int, typer.Option("--images", help="Synthetic images per bag (>= 10).")] = 300,
    repeat: Annotated[int, typer.Option("--repeat", help="Reads of each bag by each reader, alternating; the best counts.")] = 3,
) -> Report:
    """ROS bag reading: BagSource against rosbags' bare AnyReader loop on the same bags (same run)."""
    _whole("--images", images, 10)
    _whole("--repeat", repeat, 1)
    from robosight.bench.ros import format_bag_report, run_bag_bench

    return lambda: format_bag_report(run_bag_bench(images, repeat=repeat))


@bench_command("dds", TABLE_HELP)
def bench_dds(
    rate: Annotated[float, typer.Option("--rate", help="Paced run: images per second.")] = 30.0,
    duration: Annotated[float, typer.Option("--duration", help="Paced run: seconds.")] = 10.0,
    count: Annotated[int, typer.Option("--count", help="Unpaced run: images (>= 2).")] = 1000,
    domain: Annotated[int, typer.Option("--domain", help="ROS 2 / DDS domain id of the runs (loopback only).")] = 0,
) -> Report:
    """640x480 sensor_msgs/Image between two processes over Cyclone DDS on loopback: latency and rate."""
    from robosight.bench.ros import format_dds_report, run_dds_bench
    from robosight.errors import InputError

    if not (rate > 0 and duration > 0 and rate * duration <= 100_000):
        raise InputError("--rate and --duration must be > 0 (at most 100,000 images)")
    if not 0 <= domain <= 232:
        raise InputError(f"--domain must be a DDS domain id 0..232, got {domain}")
    return lambda: format_dds_report(run_dds_bench(rate, duration, count, domain_id=domain))


@bench_command("run", TABLE_HELP)
def bench_run(
    frames: Annotated[int, typer.Option("--frames", help="Rendered frames per run (>= 5).")] = 60,
    repeats: Annotated[int, typer.Option("--repeats", help="Runs of each path, alternating.")] = 5,
) -> Report:
    """Per-frame cost of the config path (robosight run) against the direct API, same run."""
    _whole("--frames", frames, 5)
    _whole("--repeats", repeats, 1)
    from robosight.bench.compose import format_compose_report, run_compose_bench

    return lambda: format_compose_report(run_compose_bench(frames, repeats))


@bench_command("track-cv")
def bench_track_cv(
    mot_dir: MotDir = None,
    workers: Annotated[int, typer.Option("--workers", help="Processes scoring configurations.")] = 2,
    cache_dir: Annotated[Optional[Path], typer.Option("--cache-dir", help="Cache of per-sequence scores (clear it when the tracker changes).")] = None,
    ablation: Annotated[Optional[list[str]], typer.Option("--ablation", help="Instead: the cross-validated ablation of these ideas (repeatable; 'all' for every one): biou, hmiou, second-stage, confident-birth, confidence-death, oru, ocm.")] = None,
    link: Annotated[bool, typer.Option("--link", help="Instead: the cross-validated choice of the offline mode's tracklet linking.")] = False,
) -> Report:
    """Leave-one-sequence-out cross-validation of the tracker's settings on MOT15-train, with the offline
    mode and ablations (minutes: 96 configurations x 11 sequences); with --ablation, the ablation table;
    with --link, the tracklet linking's."""
    if link:
        from robosight.bench.track_link import format_link_report, run_link_cv

        return lambda: format_link_report(run_link_cv(mot_dir, workers=workers, cache_dir=cache_dir))
    if ablation:
        from robosight.bench.track_ablation import ABLATION_GRIDS, ablation_report
        from robosight.errors import InputError

        names = None if "all" in ablation else [a.strip().lower() for a in ablation]
        bad = [n for n in names or () if n not in ABLATION_GRIDS]
        if bad:
            raise InputError(f"--ablation must be all or one of {', '.join(ABLATION_GRIDS)}, got '{bad[0]}'")
        return lambda: ablation_report(mot_dir, names, workers=workers, cache_dir=cache_dir)
    from robosight.bench.track_cv import format_track_cv_report, run_track_cv

    return lambda: format_track_cv_report(run_track_cv(mot_dir, workers=workers, cache_dir=cache_dir))
