"""`robosight demo`: the embedded synthetic marker scene."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from robosight.cli.app import app
from robosight.cli.common import (
    CornerRefinementOption,
    Overwrite,
    Progress,
    check_flag,
    check_sequence,
    corner_refinement_choice,
    old_flag,
    renamed_flag,
)


@app.command()
def demo(
    out: Annotated[Path, typer.Option("--out", help="Output folder for demo.mp4, poses.jsonl, summary.md, camera.yaml.")] = Path(
        "robosight-demo"
    ),
    duration: Annotated[float, typer.Option("--duration", help="Scene length in seconds (0 < s <= 600).")] = 10.0,
    fps: Annotated[float, typer.Option("--fps", help="Frames per second of the scene (0 < fps <= 240).")] = 30.0,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the scene's noise and motion.")] = 0,
    video: Annotated[bool, typer.Option("--video/--no-video", help="Write the annotated MP4.")] = True,
    progress: Progress = True,
    corner_refinement: CornerRefinementOption = None,
    video_mode: Annotated[
        bool, typer.Option("--video-mode/--no-video-mode", help="Track regions and resolve pose ambiguity over time.")
    ] = True,
    overwrite: Overwrite = False,
    old_corners: Annotated[Optional[str], old_flag("--corners")] = None,
) -> None:
    """Render a synthetic marker scene with ground truth, run the pose pipeline on it, report accuracy."""
    from rich import box
    from rich.console import Console
    from rich.table import Table

    from robosight.apps.demo import TABLE_COLUMNS, run_demo, table_rows
    from robosight.errors import InputError
    from robosight.viz import annotate_markers

    corners = corner_refinement_choice(
        renamed_flag("--corner-refinement", corner_refinement, "--corners", old_corners, default="edges"))
    check_sequence(duration, fps, max_fps=240.0)
    check_flag("--seed", seed, "seed")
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
        corner_refinement=corners,
        video_mode=video_mode,
        overwrite=overwrite,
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
        f"rendering {summary.render_ms_per_frame:.1f} ms/frame, wall {summary.wall_time_s:.1f} s",
        soft_wrap=True,  # one line, never broken inside a figure (the terminal wraps it if it must)
    )
    outputs = [folder / o for o in ["poses.jsonl", "summary.md"] + (["demo.mp4"] if video else []) + ["camera.yaml"]]
    console.print("wrote " + ", ".join(str(p) for p in outputs if p.exists()), soft_wrap=True)
    if summary.interrupted:
        signum = int(summary.signal or 2)
        typer.echo(f"robosight: interrupted after {summary.frames} frame(s); the files written hold those frames",
                   err=True)
        raise typer.Exit(128 + signum)
