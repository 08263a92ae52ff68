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
