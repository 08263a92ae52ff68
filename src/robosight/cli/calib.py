"""`robosight calibrate | undistort | handeye`."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from robosight.cli import common
from robosight.cli.app import app


@app.command()
def calibrate(
    inputs: Annotated[list[str], typer.Argument(help="Images, folders of images, videos, or camera:N (live).")],
    out: Annotated[Path, typer.Option("--out", help="Camera file to write (.yaml: OpenCV; use --flavour ros|json).")],
    square_mm: Annotated[float, typer.Option("--square-mm", help="Square side in millimetres, as printed (measure it: it scales every extrinsic).")],
    pattern: Annotated[str, typer.Option("--pattern", help="chessboard or charuco.")] = "chessboard",
    cols: Annotated[int, typer.Option("--cols", help="Chessboard: inner corners across.")] = 9,
    rows: Annotated[int, typer.Option("--rows", help="Chessboard: inner corners down.")] = 6,
    squares_x: Annotated[Optional[int], typer.Option("--squares-x", help="ChArUco: chessboard squares across.")] = None,
    squares_y: Annotated[Optional[int], typer.Option("--squares-y", help="ChArUco: chessboard squares down.")] = None,
    marker_mm: Annotated[Optional[float], typer.Option("--marker-mm", help="ChArUco: marker side in millimetres.")] = None,
    dictionary: Annotated[str, typer.Option("--dict", help="ChArUco: marker dictionary.")] = "6x6_250",
    camera_model: Annotated[Optional[str], typer.Option("--camera-model", help="pinhole (default) or fisheye.")] = None,
    n_dist: Annotated[Optional[int], typer.Option("--dist-terms", help="Pinhole distortion terms: 0 (none), 4, 5 (default), 8, 12 or 14.")] = None,
    sb: Annotated[bool, typer.Option("--sb/--no-sb", help="Chessboard: use findChessboardCornersSB.")] = False,
    every: Annotated[int, typer.Option("--every", help="Video: use every N-th frame.")] = 10,
    max_views: Annotated[Optional[int], typer.Option("--max-views", help="Keep at most N views, chosen for image coverage and tilt (default: every view found that is not clearly blurred; from a video, only views that add coverage or tilt, at most 40).")] = None,
    reject_outliers: Annotated[bool, typer.Option("--reject-outliers/--keep-outliers", help="Drop outlier views and re-solve.")] = False,
    flavour: Annotated[str, typer.Option("--flavour", help="Camera file flavour: opencv, ros or json.")] = "opencv",
    report: Annotated[Optional[Path], typer.Option("--report", help="Folder for report.md, coverage.png, view_errors.png (default: OUT_report beside --out, e.g. cam_report for cam.yaml).", show_default=False)] = None,
    overwrite: common.Overwrite = False,
    old_squares: Annotated[Optional[str], common.old_flag("--squares")] = None,
    old_model: Annotated[Optional[str], common.old_flag("--model")] = None,
) -> None:
    """Calibrate camera intrinsics from chessboard or ChArUco views, with an honest error report."""
    from robosight.apps.calibrate import run_calibrate
    from robosight.calib.report import dropped_views, spell_options
    from robosight.errors import InputError

    if pattern not in ("chessboard", "charuco"):
        raise InputError(f"--pattern must be chessboard or charuco, got '{pattern}'")
    model = common.renamed_flag("--camera-model", camera_model, "--model", old_model, default="pinhole")
    if old_squares is not None:  # the old spelling: both counts in one value, COLSxROWS
        try:
            sx, sy = (int(v) for v in old_squares.lower().split("x"))
        except ValueError:
            raise InputError(f"--squares must look like 5x7, got '{old_squares}' (use --squares-x 5 --squares-y 7)") from None
        given = None if squares_x is None and squares_y is None else f"{squares_x}x{squares_y}"
        squares_x, squares_y = (int(v) for v in common.renamed_flag(
            "--squares-x/--squares-y", given, "--squares", f"{sx}x{sy}").split("x"))
    square_m = common.check_flag("--square-mm", square_mm, "square_length_m", scale=1e-3, unit="mm")
    marker_m = (None if marker_mm is None
                else common.check_flag("--marker-mm", marker_mm, "marker_length_m", scale=1e-3, unit="mm"))
    if max_views is not None:
        common.check_flag("--max-views", max_views, "max_views")
    if every < 1:
        raise InputError(f"--every must be >= 1 (use every N-th video frame), got {every}")
    # The library's names in its messages -> this command's flags (cols/rows are the squares for ChArUco).
    names = {**common.FLAGS, "cols": "--cols", "rows": "--rows"}
    if pattern == "charuco":
        if squares_x is None or squares_y is None or marker_mm is None:
            raise InputError("--pattern charuco needs --squares-x, --squares-y and --marker-mm")
        if marker_mm >= square_mm:  # said in millimetres and flags here, not in the board's metres
            raise InputError(f"--marker-mm ({marker_mm:g} mm) must be smaller than --square-mm ({square_mm:g} mm): "
                             "the marker sits inside a white square")
        cols, rows = squares_x, squares_y
        names.update(cols="--squares-x", rows="--squares-y", marker_m="--marker-mm")
    report_dir = report if report is not None else out.parent / f"{out.stem}_report"
    result = run_calibrate(
        list(inputs), pattern=pattern, cols=cols, rows=rows,  # type: ignore[arg-type]
        square_m=square_m, marker_m=marker_m,
        dictionary=dictionary if pattern == "charuco" else None, model=model, n_dist=n_dist,  # type: ignore[arg-type]
        every=every, max_views=max_views, reject_outliers=reject_outliers, out_path=out, report_dir=report_dir,
        flavour=flavour, sb=sb, overwrite=overwrite, option_names=names,
    )
    cam = result.camera
    found = result.n_views_found
    typer.echo(f"RMS {result.rms_px:.3f} px over {result.n_views_used} of {found} views found; fx {cam.fx:.2f} "
               f"fy {cam.fy:.2f} cx {cam.cx:.2f} cy {cam.cy:.2f} px; worst view {result.worst_view}")
    if result.no_pattern:  # images that gave no view: not in "N of M views found", so said here
        shown = ", ".join(result.no_pattern[:4]) + (f" and {len(result.no_pattern) - 4} more" if len(result.no_pattern) > 4 else "")
        typer.echo(f"pattern found in {found} of {result.n_images} images; not in {shown}")
    if result.dropped:  # one line; the report's view table has every view's reason
        typer.echo(spell_options(f"dropped {len(result.dropped)} of {found} views: {dropped_views(result)}",
                                 names))
    for w in result.warnings:
        typer.echo(f"warning: {spell_options(w, names)}")
    if result.ill_conditioned:
        typer.echo("warning: the solve is ILL-CONDITIONED: the intrinsics are not trustworthy (see the report)")
    typer.echo(f"wrote {out} and the report in {report_dir}")


@app.command()
@common.pipeline_options(omit=("width", "height", "fps", "max_frames", "duration"))
def undistort(
    source: Annotated[str, typer.Argument(help="An image, a folder of images, a video, a live camera camera:0, a stream ws://… / http://… (MJPEG) / rtsp://…, a ROS bag bag:PATH, or a ROS 2 topic dds:/camera/image_raw.")],
    camera: Annotated[Path, typer.Option("--camera", help="Camera model file.")],
    out: Annotated[Path, typer.Option("--out", help="Output folder.")] = Path("robosight-undistorted"),
    *,
    opts: common.RunOptions,
) -> None:
    """Resample images or a video into the ideal pinhole camera (same K, no distortion)."""
    from robosight.apps.compose import UndistortStageConfig
    from robosight.io.sinks import ImageFolderSink

    src_cfg = opts.source(source, camera)
    config = opts.config(src_cfg, [UndistortStageConfig()], opts.sinks(src_cfg, out, None, "_undistorted"))
    if opts.print_yaml(config):
        return
    summary = common.run_and_report(config, out, opts.progress, "undistort")
    stats = summary.stats
    typer.echo(f"undistorted {stats.frames_processed} frames (skipped {stats.frames_skipped})")
    # The images are undistorted, not annotated (what finish_run would call them): named here, the
    # other sinks (a video, the live view) are left to finish_run.
    folders = [s for s in summary.pipeline.sinks if isinstance(s, ImageFolderSink)]
    images = [p for s in folders for p in s.written]
    if images:
        typer.echo(f"wrote {len(images)} undistorted image{'s' * (len(images) != 1)} in {out}")
    common.finish_run(stats, [s for s in summary.pipeline.sinks if s not in folders], source, out)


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
    overwrite: common.Overwrite = False,
) -> None:
    """Hand-eye calibration (AX = XB) from robot poses and images of a board, with per-pose residuals."""
    from robosight.calib import run_hand_eye
    from robosight.camera import load_camera
    from robosight.errors import InputError
    from robosight.imagefile import IMAGE_SUFFIXES
    from robosight.markers import load_body

    if not images.is_dir():
        raise InputError(f"--images must be a folder of images, got {images}")
    files = sorted(p for p in images.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    result = run_hand_eye(robot, images=files, board=load_body(board), camera=load_camera(camera),
                          setup=setup, method=method, out_path=out, unit=unit, rotation=rotation, overwrite=overwrite)  # type: ignore[arg-type]
    typer.echo(result.table())
    typer.echo(handeye_answer(result))
    for w in result.warnings:
        typer.echo(f"warning: {w}")
    typer.echo(f"wrote {out}")


def handeye_answer(result) -> str:
    """The answer itself, on one line, in the units of the edges: ``T_gripper_cam`` (eye-in-hand) or
    ``T_base_cam`` (eye-to-hand) as translation in mm and roll/pitch/yaw in degrees (intrinsic Z-Y-X)."""
    import numpy as np

    name = "T_gripper_cam" if result.setup == "eye_in_hand" else "T_base_cam"
    T = result.transform
    xyz = " ".join(f"{v:.2f}" for v in T.translation * 1e3)
    rpy = " ".join(f"{v:.3f}" for v in np.degrees(T.as_rpy()))
    return f"{name} ({result.method}): xyz {xyz} mm, rpy {rpy} deg (roll pitch yaw, intrinsic Z-Y-X)"

