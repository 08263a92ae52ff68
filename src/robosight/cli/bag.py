"""`robosight bag info PATH`: the topics, message types, counts, time span and image sizes of a ROS bag
(ROS 1 ``.bag``, ROS 2 folder, ``.mcap``, ``.db3``); needs the ``ros`` extra."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

bag_app = typer.Typer(help="ROS bags (ROS 1 .bag, ROS 2 sqlite3/mcap): show what a bag holds.", no_args_is_help=True)


@bag_app.command("info")
def bag_info_command(
    path: Annotated[Path, typer.Argument(help="A ROS 1 .bag, a ROS 2 bag folder, or a .mcap / .db3 file (bag:PATH, as a source takes it, works too).")],
) -> None:
    """Print the bag's storage, time span and message count, then one line per topic: name, type, count and, for image and CameraInfo topics, the first message's size and encoding."""  # one line: typer keeps line breaks
    from robosight.io.ros.info import bag_info

    text = str(path)
    if text.startswith("bag:") and not path.exists():  # the source syntax (markers detect bag:PATH)
        path = Path(text[len("bag:"):])
    info = bag_info(path)
    typer.echo(f"{info.path}: {info.storage}, {info.message_count} messages, {info.duration_s:.3f} s "
               f"(start {info.start_s:.6f} s)")
    rows = [(t.name, t.msgtype, str(t.count), t.size, t.encoding) for t in info.topics]
    header = ("topic", "type", "count", "size", "encoding")
    widths = [max(len(r[k]) for r in [header, *rows]) for k in range(len(header))]
    for row in [header, *rows]:
        cells = [row[0].ljust(widths[0]), row[1].ljust(widths[1]), row[2].rjust(widths[2]),
                 row[3].ljust(widths[3]), row[4]]
        typer.echo("  ".join(cells).rstrip())
