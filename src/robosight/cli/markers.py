"""`robosight markers detect | generate`."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Optional, cast

import typer

from robosight.cli import common
from robosight.cli.app import markers_app


@markers_app.command("detect")
@common.pipeline_options()
def markers_detect(
    source: Annotated[str, typer.Argument(help="An image, a folder of images, a video file, a live camera camera:0 / camera:/dev/video2, a stream ws://… / http://… (MJPEG) / rtsp://…, a ROS bag bag:PATH, or a ROS 2 topic dds:/camera/image_raw.")],
    camera: Annotated[Optional[Path], typer.Option("--camera", help="Camera model file (OpenCV YAML, ROS camera_info, JSON). With --marker-mm: poses; without both: ids and corners only.")] = None,
    marker_mm: Annotated[Optional[float], typer.Option("--marker-mm", help="Marker side (black square), millimetres; needs --camera.")] = None,
    dictionary: Annotated[str, typer.Option("--dict", help="Dictionary name, e.g. 6x6_250, apriltag_36h11, or a .yml file.")] = "6x6_250",
    out: Annotated[Path, typer.Option("--out", help="Output folder (annotated images or video, poses.jsonl).")] = Path("robosight-markers"),
    video_mode: Annotated[bool, typer.Option("--video-mode/--no-video-mode", help="For videos: ROI tracking and temporal disambiguation.")] = True,
    smooth: Annotated[bool, typer.Option("--smooth/--no-smooth", help="For videos: SE(3) smoothing of each marker's pose.")] = False,
    body: Annotated[Optional[list[Path]], typer.Option("--body", help="Rigid marker body YAML (repeatable): adds T_cam_body; needs --camera.")] = None,
    corner_refinement: common.CornerRefinementOption = None,
    old_length_mm: Annotated[Optional[float], common.old_flag("--length-mm")] = None,
    *,
    opts: common.RunOptions,
) -> None:
    """Detect markers (ids and corners) in images, a video or a live camera; with --camera and --marker-mm
    also their 6-DoF poses (T_cam_marker). Every printed marker is reported, also several copies of one id."""
    from robosight.apps.compose import MarkersStageConfig
    from robosight.errors import InputError

    def warn(message: str) -> None:
        typer.echo(f"robosight: warning: {message}", err=True)

    # Validate every input before anything is written.
    length_mm = common.renamed_flag("--marker-mm", marker_mm, "--length-mm", old_length_mm)
    if camera is not None and length_mm is None:
        raise InputError("--camera needs --marker-mm (the marker's black square side in mm) to solve poses; "
                         "leave both out to detect ids and corners only")
    own_camera = source.startswith("bag:")  # a bag carries its CameraInfo
    if length_mm is not None and camera is None and not own_camera:
        raise InputError("--marker-mm needs --camera (a camera model file) to solve poses; "
                         "leave both out to detect ids and corners only")
    if body and camera is None and not own_camera:
        raise InputError("--body needs --camera and --marker-mm (a body pose needs a camera model)")
    length_m: float | None = None
    if length_mm is not None:
        length_m = float(common.check_flag("--marker-mm", length_mm, "marker_length_m", scale=1e-3, unit="mm"))
        warning = marker_length_warning(length_mm)
        if warning:
            warn(warning)
        for mismatch in body_length_mismatches(body or [], length_m):
            warn(mismatch)
    # Given: into the stage's config (and --print-config's YAML); not given: the stage's default, edges.
    refinement: dict[str, Any] = {} if corner_refinement is None else {
        "corner_refinement": common.corner_refinement_choice(corner_refinement)}
    if smooth and length_m is None:
        warn("--smooth smooths poses: it has no effect without --camera and --marker-mm")
    src_cfg = opts.source(source, camera)
    stage = MarkersStageConfig(dictionary=dictionary, marker_length_m=length_m, video_mode=video_mode, smooth=smooth,
                               bodies=list(body or []), **refinement)
    config = opts.config(src_cfg, [stage], opts.sinks(src_cfg, out, "poses.jsonl", "_markers"))
    if opts.print_yaml(config):
        return
    summary = common.run_and_report(config, out, opts.progress, "markers")
    tally = summary.tally
    stats = summary.stats
    ids = ", ".join(f"{k}×{v}" for k, v in sorted(tally.markers.items())) or "none"
    typer.echo(f"{common.frames_line(stats)}; markers {ids}"
               + (f"; bodies {', '.join(f'{k}×{v}' for k, v in sorted(tally.bodies.items())) or 'none'}" if body else "")
               + ("" if length_m is not None else " (ids and corners only: no --camera/--marker-mm)"))
    if stats.frames_processed and not tally.markers and tally.undecoded:
        warn(f"no {dictionary} marker found, but {tally.undecoded} square candidate(s) with a marker-like border did "
             f"not decode: is --dict {dictionary} the dictionary of your markers?")
    common.finish_run(stats, summary.pipeline.sinks, source, out)


def marker_length_warning(length_mm: float) -> str | None:
    """The warning for a ``--marker-mm`` that looks like another unit (metres, centimetres), else None."""
    if length_mm < 1:
        return (f"--marker-mm {length_mm:g} is a {length_mm:g} mm marker: did you mean metres? "
                f"({length_mm:g} m = {length_mm * 1000:g} mm)")
    if length_mm < 10:  # a 5 mm marker is rare; a 5 cm one given as "5" is a common slip
        return (f"--marker-mm {length_mm:g} is a {length_mm:g} mm marker: did you mean centimetres? "
                f"({length_mm:g} cm = {length_mm * 10:g} mm)")
    if length_mm > 2000:
        return (f"--marker-mm {length_mm:g} is a {length_mm / 1000:g} m marker: the unit is millimetres "
                "(a 50 mm marker is --marker-mm 50); going on")
    return None


def body_length_mismatches(body_files: list[Path], length_m: float | None) -> list[str]:
    """One warning per body file whose markers have another side than ``--marker-mm``: their single-marker
    poses (T_cam_marker) use ``--marker-mm`` while the body pose uses the file's sides. Loading here also
    checks the files before anything is written (InputError for a bad one)."""
    from robosight.markers import load_body

    if length_m is None:
        return []
    warnings = []
    for path in body_files:
        body = load_body(path)
        sides = {int(mid): body.marker_length_m(int(mid)) for mid in body.ids}
        other = sorted(mid for mid, side in sides.items() if abs(side - length_m) > 1e-9 * max(side, length_m))
        if other:
            file_mm = ", ".join(sorted({f"{sides[mid] * 1000:g}" for mid in other}, key=float))
            warnings.append(
                f"{path} gives marker(s) {', '.join(map(str, other))} a {file_mm} mm side but --marker-mm is "
                f"{length_m * 1000:g}: their T_cam_marker poses use {length_m * 1000:g} mm, the body pose the "
                f"file's (pass --marker-mm {file_mm.split(', ')[0]} if that is your markers' size)")
    return warnings


@markers_app.command("generate")
def markers_generate(
    out: Annotated[Path, typer.Option("--out", help="Output file: .pdf, .svg or .png (the suffix picks the format).")],
    dictionary: Annotated[str, typer.Option("--dict", help="Dictionary name, e.g. 6x6_250.")] = "6x6_250",
    ids: Annotated[Optional[str], typer.Option("--ids", help="Marker ids, e.g. 0-19,25 (default: 0 on a sheet, 0..N-1 on a board of N markers; a cube needs six, for its faces +x, -x, +y, -y, +z, -z).")] = None,
    marker_mm: Annotated[Optional[float], typer.Option("--marker-mm", help="Marker side (black square), millimetres (default 50).")] = None,
    page: Annotated[str, typer.Option("--page", help="A4, A3, A5, letter, legal (turned to landscape where the layout fits only that way), or WxH in mm (e.g. 300x200, used as given).")] = "A4",
    layout: Annotated[str, typer.Option("--layout", help="sheet, grid, charuco or cube.")] = "sheet",
    dpi: Annotated[float, typer.Option("--dpi", help="Resolution of PNG output.")] = 300.0,
    markers_x: Annotated[Optional[int], typer.Option("--markers-x", help="grid: markers across.")] = None,
    markers_y: Annotated[Optional[int], typer.Option("--markers-y", help="grid: markers down.")] = None,
    squares_x: Annotated[Optional[int], typer.Option("--squares-x", help="charuco: chessboard squares across.")] = None,
    squares_y: Annotated[Optional[int], typer.Option("--squares-y", help="charuco: chessboard squares down.")] = None,
    separation_mm: Annotated[Optional[float], typer.Option("--separation-mm", help="grid: gap between markers.")] = None,
    square_mm: Annotated[Optional[float], typer.Option("--square-mm", help="charuco: chessboard square side.")] = None,
    cube_mm: Annotated[Optional[float], typer.Option("--cube-mm", help="cube: edge length of the cube.")] = None,
    margin_mm: Annotated[float, typer.Option("--margin-mm", help="Blank border of the page, millimetres.")] = 10.0,
    overwrite: common.Overwrite = False,
    old_length_mm: Annotated[Optional[float], common.old_flag("--length-mm")] = None,
    old_cols: Annotated[Optional[int], common.old_flag("--cols")] = None,
    old_rows: Annotated[Optional[int], common.old_flag("--rows")] = None,
) -> None:
    """Write printable markers at exact physical size (print at 100 %); a cube also gets its body file
    (the sheet's name with .yaml) for `markers detect --body`."""
    from robosight.errors import InputError
    from robosight.markers.generate import (
        CUBE_FACES,
        LayoutName,
        PageSpec,
        cube_marker_body,
        layout_sheets,
        page_size_mm,
        write_sheets,
    )

    length_mm = common.renamed_flag("--marker-mm", marker_mm, "--length-mm", old_length_mm, default=50.0)
    common.check_flag("--marker-mm", length_mm, "marker_length_m", scale=1e-3, unit="mm")
    # --cols/--rows were markers (grid) or squares (charuco) across/down; each layout now names its own.
    board = {"grid": ("--markers-x", "--markers-y", markers_x, markers_y, 1),
             "charuco": ("--squares-x", "--squares-y", squares_x, squares_y, 2)}
    cols = rows = None
    if layout in board:
        flag_x, flag_y, value_x, value_y, least = board[layout]
        cols = common.renamed_flag(flag_x, value_x, "--cols", old_cols)
        rows = common.renamed_flag(flag_y, value_y, "--rows", old_rows)
        if cols is None or rows is None:
            raise InputError(f"--layout {layout} needs {flag_x} and {flag_y}")
        for flag, value in ((flag_x, cols), (flag_y, rows)):
            if value < least:
                raise InputError(f"{flag} must be >= {least}, got {value}")
    # Lengths in the bounds of a marker's (a square's): 1e-300 or 1e300 mm is a typo, not a board.
    for flag, value, parameter in (("--separation-mm", separation_mm, "marker_length_m"),
                                   ("--square-mm", square_mm, "square_length_m"),
                                   ("--cube-mm", cube_mm, "marker_length_m")):
        if value is not None:
            common.check_flag(flag, value, parameter, scale=1e-3, unit="mm")
    common.check_flag("--dpi", dpi, "dpi")
    common.check_flag("--margin-mm", margin_mm, "margin_mm")
    page_spec: PageSpec = page
    if "x" in page.lower() and page.lower() not in ("a4", "a3", "a5", "letter", "legal"):
        try:
            w, h = (float(v) for v in page.lower().split("x"))
        except ValueError:
            raise InputError(f"--page '{page}' is neither a page name nor WxH in millimetres") from None
        page_spec = (w, h)
    if ids is None and layout == "cube":
        raise InputError(f"--layout cube needs --ids: six marker ids, for the faces {', '.join(CUBE_FACES)} "
                         "(e.g. --ids 0-5)")
    # Not given: marker 0 on a sheet; a board numbers its markers 0..N-1 itself.
    id_text = "0" if ids is None and layout == "sheet" else ids
    extra = {k: v for k, v in dict(cols=cols, rows=rows, separation_mm=separation_mm, square_mm=square_mm,
                                   cube_mm=cube_mm).items() if v is not None}
    # layout_sheets() checks the layout name (InputError for others); the ignore is for **extra (ints and floats).
    sheets = layout_sheets(dictionary, id_text, length_mm, cast(LayoutName, layout), page_spec,
                           margin_mm=margin_mm, **extra)  # type: ignore[arg-type]
    body = body_path = None
    if layout == "cube" and id_text is not None and cube_mm is not None:  # both checked by layout_sheets
        body_path = out.with_suffix(".yaml")
        body = cube_marker_body(dictionary, id_text, length_mm / 1000, cube_mm / 1000, name=out.stem or "cube")
    paths = write_sheets(sheets, out, dpi, overwrite=overwrite, body=body, body_path=body_path)
    width, height = page_size_mm(page_spec)
    turned = width != height and (sheets[0].width_mm, sheets[0].height_mm) == (height, width)
    typer.echo("wrote " + ", ".join(str(p) for p in paths)
               + (f" (page {page} turned to landscape: the layout does not fit it upright)" if turned else ""))
