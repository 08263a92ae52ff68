"""The ``robosight`` command line. User errors print one line and exit non-zero; never a traceback."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Optional, cast

import typer

from robosight import __version__
from robosight.errors import RobosightError

if TYPE_CHECKING:
    from robosight.markers.detect import CornerRefinement

app = typer.Typer(
    name="robosight",
    help="Robot vision from camera pixels to 6-DoF poses: offline, fast, honest about accuracy.",
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)

EXIT_USER_ERROR = 2
EXIT_INTERRUPTED = 130


def _version(value: bool) -> None:
    if value:
        typer.echo(f"robosight {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        Optional[bool],
        typer.Option("--version", callback=_version, is_eager=True, help="Print the version and exit."),
    ] = None,
) -> None:
    """robosight: acquire, calibrate, detect, track, estimate pose, act."""


@app.command()
def demo(
    out: Annotated[Path, typer.Option("--out", help="Output folder for demo.mp4, poses.jsonl, summary.md.")] = Path(
        "robosight-demo"
    ),
    duration: Annotated[float, typer.Option("--duration", help="Scene length in seconds (0 < s <= 600).")] = 10.0,
    fps: Annotated[float, typer.Option("--fps", help="Frames per second of the scene (0 < fps <= 240).")] = 30.0,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the scene's noise and motion.")] = 0,
    video: Annotated[bool, typer.Option("--video/--no-video", help="Write the annotated MP4.")] = True,
    progress: Annotated[bool, typer.Option("--progress/--no-progress", help="Show a progress bar.")] = True,
    corners: Annotated[
        str,
        typer.Option("--corners", help="Corner method: edges (robosight), or OpenCV's none, subpix, contour, apriltag."),
    ] = "edges",
    video_mode: Annotated[
        bool, typer.Option("--video-mode/--no-video-mode", help="Track regions and resolve pose ambiguity over time.")
    ] = True,
) -> None:
    """Render a synthetic marker scene with ground truth, run the pose pipeline on it, report accuracy."""
    from rich import box
    from rich.console import Console
    from rich.table import Table

    from robosight.apps.demo import TABLE_COLUMNS, run_demo, table_rows
    from robosight.errors import InputError
    from robosight.viz import annotate_markers

    if not 0 < duration <= 600:
        raise InputError(f"--duration must be in (0, 600] seconds, got {duration}")
    if not 0 < fps <= 240:
        raise InputError(f"--fps must be in (0, 240], got {fps}")
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out} exists and is not a folder")
    console = Console()
    if not console.is_terminal:
        console = Console(width=110)  # piped or captured: don't wrap the table at 80 columns
    summary, folder = run_demo(
        out,
        duration_s=duration,
        fps=fps,
        seed=seed,
        annotate=lambda f, r: annotate_markers(f, r, 0.05),
        write_video=video,
        progress=progress,
        corner_refinement=cast("CornerRefinement", corners),  # validated by MarkerDetector
        video_mode=video_mode,
    )
    table = Table(title=f"Marker poses vs ground truth (5 cm markers, IPPE, corners: {corners})", box=box.SIMPLE_HEAD)
    for col in TABLE_COLUMNS:
        table.add_column(col, justify="right" if col != "distance" else "left", no_wrap=True)
    for row in table_rows(summary):
        table.add_row(*row)
    console.print(table)
    console.print(
        f"frames {summary.frames} (skipped {summary.frames_skipped}), false positives {summary.false_positives}, "
        f"pipeline {summary.pipeline_ms_per_frame:.1f} ms/frame ({summary.pipeline_fps:.0f} fps), "
        f"rendering {summary.render_ms_per_frame:.1f} ms/frame, wall {summary.wall_time_s:.1f} s"
    )
    outputs = ["poses.jsonl", "summary.md"] + (["demo.mp4"] if video else [])
    console.print(f"wrote {', '.join(str(folder / o) for o in outputs)}")
    if summary.interrupted:
        console.print("interrupted: outputs hold the frames processed so far")
        raise typer.Exit(EXIT_INTERRUPTED)


markers_app = typer.Typer(help="Fiducial markers: detect and estimate poses, generate printable sheets.",
                           no_args_is_help=True)
bench_app = typer.Typer(help="Benchmarks: our figures against named baselines, measured in the same run.",
                        no_args_is_help=True)
app.add_typer(markers_app, name="markers")
app.add_typer(bench_app, name="bench")


@markers_app.command("detect")
def markers_detect(
    source: Annotated[Path, typer.Argument(help="An image, a folder of images, or a video file.")],
    camera: Annotated[Optional[Path], typer.Option("--camera", help="Camera model file (OpenCV YAML, ROS camera_info, JSON). With --length-mm: poses; without both: ids and corners only.")] = None,
    length_mm: Annotated[Optional[float], typer.Option("--length-mm", help="Marker side (black square), millimetres; needs --camera.")] = None,
    dictionary: Annotated[str, typer.Option("--dict", help="Dictionary name, e.g. 6x6_250, apriltag_36h11, or a .yml file.")] = "6x6_250",
    out: Annotated[Path, typer.Option("--out", help="Output folder (annotated images or video, poses.jsonl).")] = Path("robosight-markers"),
    video_mode: Annotated[bool, typer.Option("--video-mode/--no-video-mode", help="For videos: ROI tracking and temporal disambiguation.")] = True,
    smooth: Annotated[bool, typer.Option("--smooth/--no-smooth", help="For videos: SE(3) smoothing of each marker's pose.")] = False,
    body: Annotated[Optional[list[Path]], typer.Option("--body", help="Rigid marker body YAML (repeatable): adds T_cam_body; needs --camera.")] = None,
    progress: Annotated[bool, typer.Option("--progress/--no-progress", help="Show a progress bar.")] = True,
) -> None:
    """Detect markers (ids and corners) in images or a video; with --camera and --length-mm also their
    6-DoF poses (T_cam_marker). Every printed marker is reported, also several copies of one id."""
    import math
    from collections import Counter

    from robosight.errors import InputError
    from robosight.io import JsonlSink, VideoSink
    from robosight.io.sinks import ImageFolderSink
    from robosight.markers import MarkerDetector
    from robosight.markers import load_body
    from robosight.markers.stage import BodyPoseStage, MarkerDetectStage, MarkerPoseStage
    from robosight.pipeline import run_pipeline
    from robosight.viz import annotate_markers

    def warn(message: str) -> None:
        typer.echo(f"warning: {message}", err=True)

    # Validate every input before anything is written.
    if camera is not None and length_mm is None:
        raise InputError("--camera needs --length-mm (the marker's black square side in mm) to solve poses; "
                         "leave both out to detect ids and corners only")
    if length_mm is not None and camera is None:
        raise InputError("--length-mm needs --camera (a camera model file) to solve poses; "
                         "leave both out to detect ids and corners only")
    if body and camera is None:
        raise InputError("--body needs --camera and --length-mm (a body pose needs a camera model)")
    length_m: float | None = None
    if length_mm is not None:
        if not (length_mm > 0 and math.isfinite(length_mm)):
            raise InputError(f"--length-mm must be a positive length in millimetres, got {length_mm}")
        if length_mm < 5:
            warn(f"--length-mm {length_mm:g} is a {length_mm:g} mm marker: did you mean metres? "
                 f"({length_mm:g} m = {length_mm * 1000:g} mm)")
        elif length_mm > 2000:
            warn(f"--length-mm {length_mm:g} is a {length_mm / 1000:g} m marker: the unit is millimetres "
                 "(a 50 mm marker is --length-mm 50); going on")
        length_m = length_mm / 1000.0
    if smooth and length_m is None:
        warn("--smooth smooths poses: it has no effect without --camera and --length-mm")
    detector = MarkerDetector(dictionary)
    bodies = [load_body(b) for b in body or []]
    src, cam, is_video = _open_input(source, camera)
    video = is_video and video_mode
    stages: list = ([MarkerPoseStage(detector, length_m, cam, video=video, smooth=is_video and smooth)]
                    if length_m is not None else [MarkerDetectStage(detector, cam, video=video)])
    if bodies:
        stages.append(BodyPoseStage(bodies, cam))

    def annotate(f, r):
        return annotate_markers(f, r, length_m)

    counts: Counter = Counter()
    body_counts: Counter = Counter()
    undecoded = 0

    class _Count:
        def write(self, frame, result):
            nonlocal undecoded
            if result.markers is not None:
                counts.update(result.markers.ids.tolist())  # every row: copies of one id count twice
                undecoded += result.markers.undecoded
            body_counts.update(b.body_name for b in result.body_poses)

        def close(self):
            pass

    image_sink = (VideoSink(out / f"{source.stem}_markers.mp4", getattr(src, "fps", 0) or 30.0, annotate)
                  if is_video else ImageFolderSink(out, annotate, suffix="_markers.png"))
    header = {"dictionary": dictionary, "poses": length_m is not None, "marker_length_m": length_m,
              "camera_file": str(camera) if camera is not None else None}
    stats = run_pipeline(src, stages, [JsonlSink(out / "poses.jsonl", header=header), image_sink, _Count()],  # type: ignore[arg-type]
                         progress=progress, description="markers")
    ids = ", ".join(f"{k}×{v}" for k, v in sorted(counts.items())) or "none"
    typer.echo(f"frames {stats.frames_processed} (skipped {stats.frames_skipped}"
               + (f": {dict(stats.skip_reasons)}" if stats.skip_reasons else "") + f"); markers {ids}"
               + (f"; bodies {', '.join(f'{k}×{v}' for k, v in sorted(body_counts.items())) or 'none'}" if body else "")
               + ("" if length_m is not None else " (ids and corners only: no --camera/--length-mm)"))
    if stats.frames_processed and not counts and undecoded:
        warn(f"no {dictionary} marker found, but {undecoded} square candidate(s) with a marker-like border did "
             f"not decode: is --dict {dictionary} the dictionary of your markers?")
    typer.echo(f"wrote {out / 'poses.jsonl'} and annotated {'video' if is_video else 'images'} in {out}")
    if stats.interrupted:
        raise typer.Exit(EXIT_INTERRUPTED)
    if stats.frames_processed == 0:
        typer.echo(f"robosight: error: no frame of {source} could be processed "
                   f"({stats.frames_skipped} skipped)", err=True)
        raise typer.Exit(1)


def _open_input(source: Path, camera: Path | None):
    """(source, camera model or None, is_video) for an image, folder or video and an optional camera
    file (checked against the input's image size, see :func:`_load_camera_for`)."""
    from robosight.errors import InputError
    from robosight.io import VideoSource, open_source

    if not source.exists():
        raise InputError(f"input not found: {source}")
    cam = _load_camera_for(camera, source) if camera is not None else None
    src = open_source(source, cam)
    return src, cam, isinstance(src, VideoSource)


def _first_image(source: Path):
    """(path, image) of the input's first frame: the image, the first image of a folder, or the first
    frame of a video; image None if it cannot be read."""
    import cv2

    first = source
    if source.is_dir():
        from robosight.io.sources import IMAGE_SUFFIXES

        files = sorted(p for p in source.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        first = files[0] if files else source
    img = cv2.imread(str(first)) if first.is_file() else None
    if img is None and first.is_file():  # not an image: try it as a video
        cap = cv2.VideoCapture(str(first))
        ok, frame = cap.read()
        cap.release()
        img = frame if ok else None
    return first, img


def _load_camera_for(camera: Path, source: Path):
    """Load the camera file; if it records no image size (OpenCV's sample files don't), take the size
    of the input's first frame. A camera made for another image size than the input's first frame is an
    :class:`InputError` naming both sizes (rather than every frame being skipped)."""
    from robosight.camera import load_camera
    from robosight.errors import CameraFileError, InputError

    try:
        cam = load_camera(camera)
    except CameraFileError as exc:
        if exc.field not in ("image_width", "image_height"):
            raise
        cam = None
    first, img = _first_image(source)
    if img is None:
        return cam if cam is not None else load_camera(camera)  # no size to check / the original error
    size = (img.shape[1], img.shape[0])
    if cam is None:
        return load_camera(camera, image_size=size)
    if cam.size != size:
        raise InputError(f"{camera} is for {cam.width}x{cam.height} images but {first} is {size[0]}x{size[1]}: "
                         "use the camera file calibrated at this resolution")
    return cam


@markers_app.command("generate")
def markers_generate(
    out: Annotated[Path, typer.Option("--out", help="Output file: .pdf, .svg or .png (the suffix picks the format).")],
    dictionary: Annotated[str, typer.Option("--dict", help="Dictionary name, e.g. 6x6_250.")] = "6x6_250",
    ids: Annotated[str, typer.Option("--ids", help="Marker ids, e.g. 0-19,25.")] = "0",
    length_mm: Annotated[float, typer.Option("--length-mm", help="Marker side (black square), millimetres.")] = 50.0,
    page: Annotated[str, typer.Option("--page", help="A4, A3, A5, letter, legal, or WxH in mm (e.g. 300x200).")] = "A4",
    layout: Annotated[str, typer.Option("--layout", help="sheet, grid, charuco or cube.")] = "sheet",
    dpi: Annotated[float, typer.Option("--dpi", help="Resolution of PNG output.")] = 300.0,
    cols: Annotated[Optional[int], typer.Option("--cols", help="grid: markers across; charuco: squares across.")] = None,
    rows: Annotated[Optional[int], typer.Option("--rows", help="grid: markers down; charuco: squares down.")] = None,
    separation_mm: Annotated[Optional[float], typer.Option("--separation-mm", help="grid: gap between markers.")] = None,
    square_mm: Annotated[Optional[float], typer.Option("--square-mm", help="charuco: chessboard square side.")] = None,
    cube_mm: Annotated[Optional[float], typer.Option("--cube-mm", help="cube: edge length of the cube.")] = None,
) -> None:
    """Write printable markers at exact physical size (print at 100 %)."""
    from robosight.errors import InputError
    from robosight.markers.generate import generate

    page_spec: object = page
    if "x" in page.lower() and page.lower() not in ("a4", "a3", "a5", "letter", "legal"):
        try:
            w, h = (float(v) for v in page.lower().split("x"))
        except ValueError:
            raise InputError(f"--page '{page}' is neither a page name nor WxH in millimetres") from None
        page_spec = (w, h)
    extra = {k: v for k, v in dict(cols=cols, rows=rows, separation_mm=separation_mm, square_mm=square_mm,
                                   cube_mm=cube_mm).items() if v is not None}
    paths = generate(dictionary, ids, length_mm, out, page=page_spec, dpi=dpi, layout=layout, **extra)  # type: ignore[arg-type]
    typer.echo("wrote " + ", ".join(str(p) for p in paths))


@bench_app.command("markers")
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
    out: Annotated[Optional[Path], typer.Option("--out", help="Also write the tables to this Markdown file.")] = None,
    force: Annotated[bool, typer.Option("--force", help="Replace an existing --out file.")] = False,
) -> None:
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
        write_report,
    )
    from robosight.errors import InputError

    if views < 1 or tracking_frames < 1 or ambiguity_frames < 1 or crowd_views < 1:
        raise InputError("--views, --tracking-frames, --ambiguity-frames and --crowd-views must be >= 1")
    if video_frames < 5:
        raise InputError("--video-frames must be >= 5 (one sequence each of 1-5 markers)")
    if not 0.0 <= motion_blur_share <= 1.0:
        raise InputError(f"--motion-blur-share must be within 0-1, got {motion_blur_share:g}")
    # Every input is checked before the (minutes-long) run, so a bad --out or --real fails at once.
    if out is not None:
        if out.is_dir():
            raise InputError(f"--out {out} is a folder; give a file name")
        if not out.parent.is_dir():
            raise InputError(f"--out {out}: folder {out.parent} does not exist")
        if out.exists() and not force:
            raise InputError(f"--out {out} exists; pass --force to replace it")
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
    typer.echo(text)
    if out is not None:
        write_report(out, text, overwrite=force)


def _split_classes(classes: Optional[str]) -> Optional[list[str]]:
    return [c.strip() for c in classes.split(",") if c.strip()] if classes else None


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
    if object_width_m is not None and not object_width_m > 0:
        raise InputError(f"--object-width-m must be positive, got {object_width_m}")
    detector = make_detector(model, imgsz=imgsz, conf=conf, iou=iou, classes=_split_classes(classes),
                             threads=threads, names=names)
    cam = _load_camera_for(camera, source) if camera is not None else None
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

    image_sink = (VideoSink(out / f"{source.stem}_detections.mp4", getattr(src, "fps", 0) or 30.0, annotate_detections)
                  if is_video else ImageFolderSink(out, annotate_detections, suffix="_detections.png"))
    header = {"format": "robosight.detections", "units": {"t": "s", "xyxy_px": "px", "position_cam_m": "m"},
              "model": str(model), "class_names": list(detector.class_names),
              "camera_file": str(camera) if camera else None}
    stats = run_pipeline(src, stages, [JsonlSink(out / "detections.jsonl", detection_record, header=header),
                                       image_sink, _Count()],  # type: ignore[arg-type]
                         progress=progress, description="detect")
    found = ", ".join(f"{k}×{v}" for k, v in counts.most_common()) or "none"
    typer.echo(f"frames {stats.frames_processed} (skipped {stats.frames_skipped}"
               + (f": {dict(stats.skip_reasons)}" if stats.skip_reasons else "") + f"); objects {found}")
    if lookup is not None and lookup.missing:
        typer.echo(f"warning: {lookup.missing} frame(s) had no matching depth image (no 3-D positions there)")
    typer.echo(f"wrote {out / 'detections.jsonl'} and annotated {'video' if is_video else 'images'} in {out}")
    if stats.interrupted:
        raise typer.Exit(EXIT_INTERRUPTED)


train_app = typer.Typer(help="Custom detectors: turn annotations into a YOLO data set, then train offline (training needs the ultralytics extra).",
                         no_args_is_help=True)
app.add_typer(train_app, name="train")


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
    from robosight.detect.training import coco_to_yolo, split_dataset, voc_to_yolo, write_data_yaml
    from robosight.errors import InputError

    if (voc is None) == (coco is None):
        raise InputError("give exactly one of --voc and --coco")
    if not images.is_dir():
        raise InputError(f"--images must be a folder of images, got {images}")
    labels = out / "all_labels"
    if labels.exists():
        import shutil

        shutil.rmtree(labels)  # labels of a previous run must not outlive their annotations
    if voc is not None:
        report = voc_to_yolo(voc, labels, class_names=_split_classes(classes))
    else:
        report = coco_to_yolo(coco, labels)  # type: ignore[arg-type]
    split = split_dataset(images, labels, out, val_fraction=val_fraction, seed=seed, overwrite=overwrite)
    data_yaml = write_data_yaml(out, report.class_names)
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


@bench_app.command("detect")
def bench_detect(
    model: Annotated[Path, typer.Option("--model", help="An .onnx detection model (Ultralytics export or YOLOX).")],
    image: Annotated[Optional[list[Path]], typer.Option("--image", help="Image(s) to time on (repeatable; default: ../shared/data/real/images).")] = None,
    runs: Annotated[int, typer.Option("--runs", help="Timed calls per image and implementation.")] = 50,
    warmup: Annotated[int, typer.Option("--warmup", help="Untimed calls first.")] = 5,
    threads: Annotated[int, typer.Option("--threads", help="Inference threads for both implementations.")] = 1,
    conf: Annotated[float, typer.Option("--conf")] = 0.25,
    iou: Annotated[Optional[float], typer.Option("--iou")] = None,
    compare: Annotated[bool, typer.Option("--compare/--no-compare", help="Also run ultralytics predict (when installed).")] = True,
    out: Annotated[Optional[Path], typer.Option("--out", help="Also write the tables to this Markdown file.")] = None,
) -> None:
    """Detector latency per stage and end to end vs ultralytics predict on the same model, and box agreement."""
    from robosight.bench.detect import format_detect_report, run_detect_bench
    from robosight.errors import InputError

    if runs < 1 or warmup < 0 or threads < 1:
        raise InputError("--runs and --threads must be >= 1 and --warmup >= 0")
    if not image:
        shared = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "real" / "images"
        image = sorted(shared.glob("*.jpg")) if shared.is_dir() else None
    text = format_detect_report(run_detect_bench(model, image, runs=runs, warmup=warmup, threads=threads,
                                                 conf=conf, iou=iou, compare=compare))
    typer.echo(text)
    if out is not None:
        out.write_text(text, encoding="utf-8")


track_app = typer.Typer(help="Multi-object tracking: detect + track a video, score trackers on MOTChallenge data.",
                        no_args_is_help=True)
app.add_typer(track_app, name="track")

TRACKER_CHOICES = ("botsort", "bytetrack", "sort", "ocsort")


def _make_tracker_factory(name: str, cmc: bool = False):
    """A zero-argument factory of fresh trackers for a CLI tracker name (see TRACKER_CHOICES)."""
    from robosight.errors import InputError
    from robosight.track import (
        OCSORT,
        SORT,
        BoTSORT,
        BoTSORTConfig,
        ByteTrack,
        ByteTrackConfig,
        OCSORTConfig,
        SORTConfig,
    )

    kinds = {"botsort": (BoTSORT, BoTSORTConfig), "bytetrack": (ByteTrack, ByteTrackConfig),
             "sort": (SORT, SORTConfig), "ocsort": (OCSORT, OCSORTConfig)}
    key = name.strip().lower()
    if key not in kinds:
        raise InputError(f"--tracker must be one of {', '.join(TRACKER_CHOICES)}, got '{name}'")
    cls, cfg_cls = kinds[key]
    config = cfg_cls(cmc="sparse_flow" if cmc else None)
    return lambda: cls(config)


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
    make_tracker = _make_tracker_factory(tracker, cmc)
    detector = make_detector(model, imgsz=imgsz, conf=conf, classes=_split_classes(classes))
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

    image_sink = (VideoSink(out / f"{source.stem}_tracks.mp4", getattr(src, "fps", 0) or 30.0, annotate)
                  if is_video else ImageFolderSink(out, annotate, suffix="_tracks.png"))
    header = {"format": "robosight.detections", "units": {"t": "s", "xyxy_px": "px"}, "model": str(model),
              "class_names": list(detector.class_names), "tracker": tracker.strip().lower(), "cmc": cmc}
    stats = run_pipeline(src, [DetectStage(detector), TrackStage(make_tracker())],  # type: ignore[list-item]
                         [JsonlSink(out / "tracks.jsonl", detection_record, header=header), image_sink, _Count()],  # type: ignore[list-item]
                         progress=progress, description="track")
    typer.echo(f"frames {stats.frames_processed} (skipped {stats.frames_skipped}"
               + (f": {dict(stats.skip_reasons)}" if stats.skip_reasons else "") + f"); tracks {len(ids_seen)}; "
               f"tracker {stats.stage_time_s.get('track', 0.0) * 1e3 / max(stats.frames_processed, 1):.2f} ms/frame")
    typer.echo(f"wrote {out / 'tracks.jsonl'} and annotated {'video' if is_video else 'images'} in {out}")
    if stats.interrupted:
        raise typer.Exit(EXIT_INTERRUPTED)


@track_app.command("eval")
def track_eval(
    data: Annotated[Path, typer.Option("--data", help="MOTChallenge folder of sequences (seqinfo.ini, det/det.txt, gt/gt.txt).")],
    tracker: Annotated[str, typer.Option("--tracker", help="botsort (default), bytetrack, sort or ocsort.")] = "botsort",
    sequences: Annotated[Optional[str], typer.Option("--sequences", help="Comma-separated sequence names (default: all).")] = None,
    benchmark: Annotated[str, typer.Option("--benchmark", help="TrackEval benchmark preprocessing: MOT15, MOT16, MOT17 or MOT20.")] = "MOT15",
    min_conf: Annotated[Optional[float], typer.Option("--min-conf", help="Drop detections below this score first.")] = None,
    out: Annotated[Optional[Path], typer.Option("--out", help="Also write the table to this file.")] = None,
) -> None:
    """Track the sequences' public detections and score them with TrackEval: HOTA, MOTA, IDF1, IDSW per sequence and combined."""
    from robosight.errors import MissingDependencyError
    from robosight.track.evaluate import evaluate_mot

    make_tracker = _make_tracker_factory(tracker)
    try:
        import trackeval  # noqa: F401
    except ImportError:
        raise MissingDependencyError("trackeval", extra="eval", purpose="Scoring trackers with HOTA / MOTA / IDF1") from None
    names = [s.strip() for s in sequences.split(",") if s.strip()] if sequences else None
    scores = evaluate_mot(data, make_tracker, names, benchmark=benchmark, min_confidence=min_conf,
                          name=tracker.strip().lower())
    text = (scores.table(("HOTA", "MOTA", "IDF1", "IDSW", "DetA", "AssA"))
            + f"\n\n{tracker.strip().lower()}: {scores.frames} frames, tracker-only {scores.fps:,.0f} fps")
    typer.echo(text)
    if out is not None:
        out.write_text(text + "\n", encoding="utf-8")


@bench_app.command("track")
def bench_track(
    scenes: Annotated[str, typer.Option("--scenes", help="Comma-separated: mot15, 10, 50, 200 (synthetic objects per frame), panning (CMC).")] = "mot15,10,50,200,panning",
    frames: Annotated[int, typer.Option("--frames", help="Frames per synthetic scene (MOT15 is always complete; panning at most 150).")] = 300,
    repeats: Annotated[int, typer.Option("--repeats", help="Timed passes per tracker and scene (round-robin).")] = 3,
    only: Annotated[Optional[str], typer.Option("--only", help="Comma-separated tracker keys, e.g. 'botsort,bytetrack,trackers-bytetrack' (ours: sort, bytetrack, botsort, ocsort; peers: sv-bytetrack, trackers-bytetrack, trackers-sort, trackers-botsort, trackers-ocsort).")] = None,
    mot_dir: Annotated[Optional[Path], typer.Option("--mot-dir", help="MOT15-train folder (default ../shared/data/mot/MOT15-train).")] = None,
    accuracy: Annotated[bool, typer.Option("--accuracy/--no-accuracy", help="Score MOT15 with TrackEval (when installed).")] = True,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the synthetic scenes.")] = 0,
    out: Annotated[Optional[Path], typer.Option("--out", help="Also write the tables to this Markdown file.")] = None,
) -> None:
    """Tracker-only speed vs supervision / Roboflow trackers (same run), MOT15 accuracy, ID switches, and CMC on a panning camera."""
    from robosight.bench.track import format_track_report, run_track_bench

    scene_list = [s.strip().lower() for s in scenes.split(",") if s.strip()]
    text = format_track_report(run_track_bench(scene_list, frames=frames, repeats=repeats,
                                               only=[k.strip().lower() for k in only.split(",") if k.strip()] if only else None,
                                               mot_dir=mot_dir, accuracy=accuracy, seed=seed))
    typer.echo(text)
    if out is not None:
        out.write_text(text, encoding="utf-8")


arm_app = typer.Typer(help="Robot arms: joint angles from markers on the links (track a video or camera, synthetic demo).",
                      no_args_is_help=True)
app.add_typer(arm_app, name="arm")


def _print_arm_table(title: str, rows) -> None:
    from rich import box
    from rich.console import Console
    from rich.table import Table

    from robosight.apps.arm import TABLE_COLUMNS, table_rows

    console = Console()
    if not console.is_terminal:
        console = Console(width=110)
    table = Table(title=title, box=box.SIMPLE_HEAD)
    for col in TABLE_COLUMNS:
        table.add_column(col, justify="left" if col == "joint" else "right", no_wrap=True)
    for row in table_rows(rows):
        table.add_row(*row)
    console.print(table)


@arm_app.command("track")
def arm_track(
    source: Annotated[str, typer.Argument(help="A video file, a folder of images, or a camera index (0, 1, ...).")],
    arm_file: Annotated[Path, typer.Option("--arm", help="Arm description YAML (DH table + marker mounts).")],
    camera: Annotated[Path, typer.Option("--camera", help="Camera model file (OpenCV YAML, ROS camera_info, JSON).")],
    method: Annotated[str, typer.Option("--method", help="fit (joint fit, default), relative (per-link poses) or both.")] = "fit",
    out: Annotated[Path, typer.Option("--out", help="Output folder (arm.jsonl, annotated video).")] = Path("robosight-arm"),
    viewer: Annotated[bool, typer.Option("--viewer/--no-viewer", help="Serve the live 3-D viewer (rerun web viewer on 127.0.0.1).")] = False,
    rrd: Annotated[Optional[Path], typer.Option("--rrd", help="Record the 3-D viewer's data to this .rrd file (image every 10th frame without --viewer).")] = None,
    tcp: Annotated[Optional[int], typer.Option("--tcp", help="Stream joint angles as NDJSON on this TCP port (127.0.0.1).")] = None,
    max_frames: Annotated[Optional[int], typer.Option("--max-frames", help="Stop after this many frames.")] = None,
    progress: Annotated[bool, typer.Option("--progress/--no-progress", help="Show a progress bar.")] = True,
) -> None:
    """Track an arm's joints from its markers: arm.jsonl (q, T_cam_base, end effector, quality) + annotated video."""
    from robosight.apps.arm import METHODS, ArmTrackStage, ArmViewerSink, JointStreamSink, arm_record
    from robosight.errors import InputError
    from robosight.io import JsonlSink, VideoSink
    from robosight.io.sinks import ImageFolderSink
    from robosight.pipeline import run_pipeline
    from robosight.robot import load_arm
    from robosight.viz.draw import annotate_arm

    if method not in METHODS:
        raise InputError(f"--method must be one of {', '.join(METHODS)}, got '{method}'")
    if tcp is not None and not 0 <= tcp <= 65535:
        raise InputError(f"--tcp must be a port number 0..65535, got {tcp}")
    if max_frames is not None and max_frames < 1:
        raise InputError("--max-frames must be >= 1")
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out} exists and is not a folder")
    arm = load_arm(arm_file)
    if source.isdigit():
        from robosight.camera import load_camera
        from robosight.io import CameraSource

        cam = load_camera(camera)
        src = CameraSource(int(source), cam, width=cam.width, height=cam.height)
        is_video, stem = True, f"camera{source}"
    else:
        src, cam, is_video = _open_input(Path(source), camera)
        stem = Path(source).stem
    sinks: list = []
    viewers: list = []
    try:
        stage = ArmTrackStage(arm, cam, method=method, video=is_video)
        header = {"format": "robosight.arm_track", "arm": arm.name, "arm_file": str(arm_file),
                  "camera_file": str(camera), "method": method, "joint_names": list(stage.joint_names),
                  "units": {"t": "s", "q_rad": "rad", "q_deg": "deg", "xyz_m": "m"}}
        sinks.append(JsonlSink(out / "arm.jsonl", arm_record, header=header))
        sinks.append(VideoSink(out / f"{stem}_arm.mp4", getattr(src, "fps", 0) or 30.0, annotate_arm) if is_video
                     else ImageFolderSink(out, annotate_arm, suffix="_arm.png"))
        if viewer or rrd is not None:
            from robosight.viz.viewer import ArmViewer

            v = ArmViewer(arm.link_names, recording_path=rrd, serve_web=viewer, web_port=0 if viewer else 9090,
                          grpc_port=0 if viewer else None, camera_matrix=cam.K, keep_serving=viewer)
            sinks.append(ArmViewerSink(v, image_every=1 if viewer else 10))
            viewers.append(v)
            if v.web_url:
                typer.echo(f"viewer: {v.web_url}")
        if tcp is not None:
            from robosight.io.joint_stream import JointStreamServer

            server = JointStreamServer("127.0.0.1", tcp)
            sinks.append(JointStreamSink(server))
            typer.echo(f"joint stream: tcp://127.0.0.1:{server.port} (NDJSON)")
    except BaseException:
        for s in sinks:
            s.close()
        src.close()
        raise
    stats = run_pipeline(src, [stage], sinks, max_frames=max_frames, progress=progress, description="arm")
    fitted = stats.frames_processed - stage.frames_without_markers - stage.frames_failed
    typer.echo(f"frames {stats.frames_processed} (skipped {stats.frames_skipped}"
               + (f": {dict(stats.skip_reasons)}" if stats.skip_reasons else "")
               + f"); arm estimated in {fitted}, no arm markers in {stage.frames_without_markers}; "
               f"{stats.pipeline_fps:.0f} frames/s")
    typer.echo(f"wrote {out / 'arm.jsonl'} and annotated {'video' if is_video else 'images'} in {out}"
               + (f"; recording {rrd}" if rrd is not None else ""))
    if stats.interrupted:
        for v in viewers:
            v.shutdown()
        raise typer.Exit(EXIT_INTERRUPTED)
    _serve_until_interrupted(viewers)


@arm_app.command("demo")
def arm_demo(
    out: Annotated[Path, typer.Option("--out", help="Output folder for arm.mp4, arm.jsonl, summary.md.")] = Path("robosight-arm-demo"),
    duration: Annotated[float, typer.Option("--duration", help="Sequence length in seconds (0 < s <= 600).")] = 10.0,
    fps: Annotated[float, typer.Option("--fps", help="Frames per second (0 < fps <= 120).")] = 30.0,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the noise.")] = 0,
    method: Annotated[str, typer.Option("--method", help="fit, relative or both.")] = "fit",
    viewer: Annotated[bool, typer.Option("--viewer/--no-viewer", help="Serve the live 3-D viewer (rerun web viewer on 127.0.0.1).")] = False,
    rrd: Annotated[Optional[Path], typer.Option("--rrd", help="Record the 3-D viewer's data to this .rrd file.")] = None,
    video: Annotated[bool, typer.Option("--video/--no-video", help="Write the annotated MP4.")] = True,
    progress: Annotated[bool, typer.Option("--progress/--no-progress", help="Show a progress bar.")] = True,
) -> None:
    """Track a synthetic 4-DoF arm (5 cm markers, camera 1 m) and print joint-angle accuracy vs truth."""
    from robosight.apps.arm import METHODS, run_arm_demo
    from robosight.errors import InputError
    from robosight.viz.draw import annotate_arm

    if not 0 < duration <= 600:
        raise InputError(f"--duration must be in (0, 600] seconds, got {duration}")
    if not 0 < fps <= 120:
        raise InputError(f"--fps must be in (0, 120], got {fps}")
    if method not in METHODS:
        raise InputError(f"--method must be one of {', '.join(METHODS)}, got '{method}'")
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out} exists and is not a folder")
    made: list = []

    def make_viewer(link_names, K):
        from robosight.viz.viewer import ArmViewer

        v = ArmViewer(link_names, recording_path=rrd, serve_web=viewer, web_port=0 if viewer else 9090,
                      grpc_port=0 if viewer else None, camera_matrix=K, keep_serving=viewer)
        if v.web_url:
            typer.echo(f"viewer: {v.web_url}")
        made.append(v)
        return v

    summary, folder = run_arm_demo(
        out, duration_s=duration, fps=fps, seed=seed, method=method, annotate=annotate_arm, write_video=video,
        progress=progress, viewer_factory=make_viewer if (viewer or rrd is not None) else None,
        image_every=1 if viewer else 10,
    )
    _print_arm_table(f"Joint angles vs ground truth (method {method}; degrees)", summary.rows)
    if summary.relative_rows is not None:
        _print_arm_table("Method relative (a) on the same frames", summary.relative_rows)
    typer.echo(f"end effector: median {summary.ee_base_median_mm:.2f} mm, p95 {summary.ee_base_p95_mm:.2f} mm "
               f"(from q); camera frame median {summary.ee_cam_median_mm:.2f} mm")
    for link, jumps in summary.occlusion_jumps_deg.items():
        typer.echo(f"{link} occluded 1 s: largest jump beyond the truth's: "
                   + ", ".join(f"q{j + 1} {x:.2f}°" for j, x in enumerate(jumps)))
    typer.echo(f"frames {summary.frames} (skipped {summary.frames_skipped}, no arm markers "
               f"{summary.frames_without_markers}); arm stage {summary.pipeline_ms_per_frame:.1f} ms/frame "
               f"({summary.pipeline_fps:.0f} fps), rendering {summary.render_ms_per_frame:.1f} ms/frame")
    outputs = ["arm.jsonl", "summary.md"] + (["arm.mp4"] if video else [])
    assert folder is not None
    typer.echo(f"wrote {', '.join(str(folder / o) for o in outputs)}" + (f"; recording {rrd}" if rrd else ""))
    if summary.interrupted:
        for v in made:
            v.shutdown()
        raise typer.Exit(EXIT_INTERRUPTED)
    _serve_until_interrupted(made if viewer else [])


@bench_app.command("arm")
def bench_arm(
    duration: Annotated[float, typer.Option("--duration", help="Sequence length in seconds.")] = 8.0,
    fps: Annotated[float, typer.Option("--fps", help="Frames per second of the sequence.")] = 30.0,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the noise.")] = 0,
    threads: Annotated[int, typer.Option("--threads", help="OpenCV threads while timing.")] = 1,
    out: Annotated[Optional[Path], typer.Option("--out", help="Also write the tables to this Markdown file.")] = None,
) -> None:
    """Joint-angle error per joint (median, p95, max; degrees) vs truth and fps: joint fit vs per-link poses."""
    from robosight.bench.arm import format_arm_report, run_arm_bench
    from robosight.errors import InputError

    if not 0 < duration <= 600 or not 0 < fps <= 120 or threads < 1:
        raise InputError("--duration must be in (0, 600], --fps in (0, 120] and --threads >= 1")
    text = format_arm_report(run_arm_bench(duration_s=duration, fps=fps, seed=seed, threads=threads))
    typer.echo(text)
    if out is not None:
        out.write_text(text, encoding="utf-8")


def _serve_until_interrupted(viewers: list) -> None:
    """Keep a live viewer's web server up after the run (its data is complete) until Ctrl-C."""
    import time

    for v in viewers:
        if getattr(v, "web_url", None):
            typer.echo(f"the viewer keeps serving {v.web_url}; press Ctrl-C to stop it")
            try:
                while True:
                    time.sleep(0.5)
            except KeyboardInterrupt:
                pass
            finally:
                v.shutdown()


@app.command()
def calibrate(
    inputs: Annotated[list[str], typer.Argument(help="Images, folders of images, videos, or camera:N (live).")],
    out: Annotated[Path, typer.Option("--out", help="Camera file to write (.yaml: OpenCV; use --flavour ros|json).")],
    pattern: Annotated[str, typer.Option("--pattern", help="chessboard or charuco.")] = "chessboard",
    cols: Annotated[int, typer.Option("--cols", help="Chessboard: inner corners across.")] = 9,
    rows: Annotated[int, typer.Option("--rows", help="Chessboard: inner corners down.")] = 6,
    squares: Annotated[Optional[str], typer.Option("--squares", help="ChArUco: squares as COLSxROWS, e.g. 5x7.")] = None,
    square_mm: Annotated[float, typer.Option("--square-mm", help="Square side in millimetres.")] = 25.0,
    marker_mm: Annotated[Optional[float], typer.Option("--marker-mm", help="ChArUco: marker side in millimetres.")] = None,
    dictionary: Annotated[str, typer.Option("--dict", help="ChArUco: marker dictionary.")] = "6x6_250",
    model: Annotated[str, typer.Option("--model", help="pinhole or fisheye.")] = "pinhole",
    n_dist: Annotated[Optional[int], typer.Option("--dist-terms", help="Pinhole distortion terms: 4, 5, 8, 12 or 14.")] = None,
    sb: Annotated[bool, typer.Option("--sb/--no-sb", help="Chessboard: use findChessboardCornersSB.")] = False,
    every: Annotated[int, typer.Option("--every", help="Video: use every N-th frame.")] = 10,
    max_views: Annotated[Optional[int], typer.Option("--max-views", help="Keep at most N views (blur/coverage selection).")] = None,
    reject_outliers: Annotated[bool, typer.Option("--reject-outliers/--keep-outliers", help="Drop outlier views and re-solve.")] = False,
    flavour: Annotated[str, typer.Option("--flavour", help="Camera file flavour: opencv, ros or json.")] = "opencv",
    report: Annotated[Optional[Path], typer.Option("--report", help="Folder for report.md, coverage.png, view_errors.png.")] = None,
) -> None:
    """Calibrate camera intrinsics from chessboard or ChArUco views, with an honest error report."""
    from robosight.calib import run_calibration
    from robosight.errors import InputError

    if pattern not in ("chessboard", "charuco"):
        raise InputError(f"--pattern must be chessboard or charuco, got '{pattern}'")
    if not square_mm > 0:
        raise InputError(f"--square-mm must be positive, got {square_mm}")
    if pattern == "charuco":
        if squares is None or marker_mm is None:
            raise InputError("--pattern charuco needs --squares COLSxROWS and --marker-mm")
        try:
            cols, rows = (int(v) for v in squares.lower().split("x"))
        except ValueError:
            raise InputError(f"--squares must look like 5x7, got '{squares}'") from None
    out.parent.mkdir(parents=True, exist_ok=True)
    report_dir = report if report is not None else out.parent / f"{out.stem}_report"
    result = run_calibration(
        list(inputs), pattern=pattern, cols=cols, rows=rows,  # type: ignore[arg-type]
        square_m=square_mm / 1000.0, marker_m=None if marker_mm is None else marker_mm / 1000.0,
        dictionary=dictionary if pattern == "charuco" else None, model=model, n_dist=n_dist,  # type: ignore[arg-type]
        every=every, max_views=max_views, reject_outliers=reject_outliers, out_path=out, report_dir=report_dir,
        flavour=flavour, sb=sb,
    )
    cam = result.camera
    typer.echo(f"RMS {result.rms_px:.3f} px over {result.n_views_used} views; fx {cam.fx:.2f} fy {cam.fy:.2f} "
               f"cx {cam.cx:.2f} cy {cam.cy:.2f} px; worst view {result.worst_view}")
    for w in result.warnings:
        typer.echo(f"warning: {w}")
    if result.ill_conditioned:
        typer.echo("warning: the solve is ILL-CONDITIONED: the intrinsics are not trustworthy (see the report)")
    typer.echo(f"wrote {out} and the report in {report_dir}")


@app.command()
def undistort(
    source: Annotated[Path, typer.Argument(help="An image, a folder of images, or a video.")],
    camera: Annotated[Path, typer.Option("--camera", help="Camera model file.")],
    out: Annotated[Path, typer.Option("--out", help="Output folder.")] = Path("robosight-undistorted"),
) -> None:
    """Resample images or a video into the ideal pinhole camera (same K, no distortion)."""
    from robosight.frames import Frame, Result
    from robosight.io import ImageFolderSink, VideoSink
    from robosight.pipeline import run_pipeline

    src, cam, is_video = _open_input(source, camera)

    def fix(frame: Frame, result: Result):
        return cam.undistort_image(frame.image)

    sink = (VideoSink(out / f"{source.stem}_undistorted.mp4", getattr(src, "fps", 0) or 30.0, fix) if is_video
            else ImageFolderSink(out, fix, suffix="_undistorted.png"))
    stats = run_pipeline(src, [], [sink])  # type: ignore[arg-type]
    typer.echo(f"undistorted {stats.frames_processed} frames (skipped {stats.frames_skipped}) into {out}")


@app.command()
def handeye(
    robot: Annotated[Path, typer.Option("--robot", help="Robot poses T_base_gripper (CSV or YAML).")],
    images: Annotated[Path, typer.Option("--images", help="Folder of board images, one per robot pose (name order).")],
    camera: Annotated[Path, typer.Option("--camera", help="Camera model file.")],
    board: Annotated[Path, typer.Option("--board", help="Marker body / board YAML (see robosight.markers.body).")],
    out: Annotated[Path, typer.Option("--out", help="Hand-eye result YAML.")] = Path("handeye.yaml"),
    setup: Annotated[str, typer.Option("--setup", help="eye_in_hand (camera on the gripper) or eye_to_hand.")] = "eye_in_hand",
    method: Annotated[str, typer.Option("--method", help="all, tsai, park, horaud, andreff, daniilidis, shah, li.")] = "all",
    unit: Annotated[Optional[str], typer.Option("--unit", help="Robot pose length unit: m or mm.")] = None,
    rotation: Annotated[Optional[str], typer.Option("--rotation", help="quat_xyzw, rotvec, rpy_deg or rpy_rad.")] = None,
) -> None:
    """Hand-eye calibration (AX = XB) from robot poses and images of a board, with per-pose residuals."""
    from robosight.calib import run_hand_eye
    from robosight.camera import load_camera
    from robosight.errors import InputError
    from robosight.io.sources import IMAGE_SUFFIXES
    from robosight.markers import load_body

    if not images.is_dir():
        raise InputError(f"--images must be a folder of images, got {images}")
    files = sorted(p for p in images.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    result = run_hand_eye(robot, images=files, board=load_body(board), camera=load_camera(camera),
                          setup=setup, method=method, out_path=out, unit=unit, rotation=rotation)  # type: ignore[arg-type]
    typer.echo(result.table())
    for w in result.warnings:
        typer.echo(f"warning: {w}")
    typer.echo(f"wrote {out}")


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the app, turning library errors into one line on stderr and exit code 2."""
    try:
        app(args=argv, prog_name="robosight", standalone_mode=False)
    except RobosightError as exc:
        print(f"robosight: error: {exc}", file=sys.stderr)
        return EXIT_USER_ERROR
    except typer.Exit as exc:
        return int(exc.exit_code or 0)
    except typer.Abort:
        print("robosight: aborted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except KeyboardInterrupt:
        print("robosight: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except OSError as exc:
        print(f"robosight: error: {exc.strerror or exc}: {exc.filename or ''}".rstrip(": "), file=sys.stderr)
        return EXIT_USER_ERROR
    except Exception as exc:
        # Typer vendors click; its usage errors carry format_message() and exit_code.
        if hasattr(exc, "format_message") and hasattr(exc, "exit_code"):
            if type(exc).__name__ == "NoArgsIsHelpError":
                exc.show()  # type: ignore[attr-defined]
                return 0
            print(f"robosight: error: {exc.format_message()} (see 'robosight --help')", file=sys.stderr)
            return int(exc.exit_code) or EXIT_USER_ERROR
        raise
    return 0


if __name__ == "__main__":
    sys.exit(main())
