"""`robosight records validate | schema`: check a JSONL record file against its format, print a format's
JSON Schema. The formats are declared in :mod:`robosight.io.records`."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

records_app = typer.Typer(
    help="JSONL record files (poses, detections, arm): validate a file against its format, print a format's JSON Schema.",
    no_args_is_help=True,
)

FORMAT_HELP = "robosight.poses, robosight.detections or robosight.arm_track (the prefix may be left out)."


@records_app.command("validate")
def records_validate(
    file: Annotated[Path, typer.Argument(help="A record file: poses.jsonl, detections.jsonl, tracks.jsonl or arm.jsonl.")],
) -> None:
    """Check every record of a file against its format; print one summary line (exit 2 at the first invalid line).

    The format is the one its header names. The summary gives the format, version, records and whether the
    last line was cut off mid-write (dropped). An invalid record prints its line number and field."""
    import warnings

    from robosight.io.records import TruncatedRecordWarning, read_records

    reader = read_records(file)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TruncatedRecordWarning)  # reported in the summary line instead
        for _ in reader:
            pass
    for message in reader.warnings:
        if reader.truncated_line is None or f"line {reader.truncated_line} is cut off" not in message:
            typer.echo(f"warning: {message}", err=True)
    fmt = reader.format
    read_as = f" (read as version {fmt.version})" if reader.version != fmt.version else ""
    cut = f"yes (line {reader.truncated_line}, dropped)" if reader.truncated else "no"
    typer.echo(f"{file}: {fmt.name} version {reader.version}{read_as}, {reader.count} records, "
               f"truncated last line: {cut}")


@records_app.command("schema")
def records_schema(
    name: Annotated[str, typer.Argument(metavar="FORMAT", help=FORMAT_HELP)],
) -> None:
    """Print the JSON Schema of one line of a record format (the file shipped with robosight)."""
    from robosight.io.records import find_format, shipped_schema_text

    typer.echo(shipped_schema_text(find_format(name)), nl=False)
