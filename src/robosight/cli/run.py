"""`robosight run pipeline.yaml`: any pipeline from a config file (see :mod:`robosight.apps.compose`)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from robosight.cli.app import app
from robosight.cli.common import (
    Overwrite,
    Progress,
    announce_servers,
    finish_run,
    report_stream,
    serve_until_interrupted,
)


@app.command("run")
def run(
    config: Annotated[Path, typer.Argument(help="Pipeline YAML: source, stages, sinks (print one with --print-config on markers detect, detect, track run or arm track).")],
    set_: Annotated[Optional[list[str]], typer.Option("--set", help="Override a value, e.g. --set stages[0].conf=0.4 or --set source.input=camera:0 (repeatable).")] = None,
    dry_run: Annotated[bool, typer.Option("--dry-run", help="Validate the config and print the pipeline's graph; run nothing.")] = False,
    overwrite: Overwrite = False,
    progress: Progress = True,
) -> None:
    """Run the pipeline a YAML file describes: the same code path as the pipeline commands."""
    from robosight.apps.compose import dry_run_report, load_config, run_config
    from robosight.cli.arm import finish_arm_run

    cfg = load_config(config, set_ or [])
    if overwrite:
        cfg = cfg.model_copy(update={"overwrite": True})
    if dry_run:
        typer.echo(dry_run_report(cfg))
        return
    summary = run_config(cfg, progress=progress, description=config.stem, on_ready=announce_servers)
    report_stream(summary.pipeline.source)
    out = images_folder(summary.pipeline.sinks)
    if "arm_stage" in summary.pipeline.extras:  # the same summary (and viewers) as `arm track`
        serve_until_interrupted(finish_arm_run(summary, cfg.source.input, out))
        return
    stats = summary.stats
    tally = summary.tally
    found = []
    if tally.markers:
        found.append("markers " + ", ".join(f"{k}×{v}" for k, v in sorted(tally.markers.items())))
    if tally.objects:
        found.append("objects " + ", ".join(f"{k}×{v}" for k, v in tally.objects.most_common()))
    if tally.track_ids:
        found.append(f"tracks {len(tally.track_ids)}")
    typer.echo(f"frames {stats.frames_processed} (skipped {stats.frames_skipped}"
               + (f": {dict(stats.skip_reasons)}" if stats.skip_reasons else "") + ")"
               + ("; " + "; ".join(found) if found else ""))
    undistorting = any(s.type == "undistort" for s in cfg.stages)
    finish_run(stats, summary.pipeline.sinks, cfg.source.input, out, "undistorted" if undistorting else "annotated")


def images_folder(sinks: list) -> Path:
    """The folder an images sink wrote to (what "N annotated images in FOLDER" names), else the first
    file sink's folder, else the current one."""
    folders = [s.folder for s in sinks if getattr(s, "folder", None) is not None]
    files = [s.path.parent for s in sinks if isinstance(getattr(s, "path", None), Path)]
    return (folders or files or [Path(".")])[0]
