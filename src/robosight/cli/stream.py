"""`robosight stream serve`: publish any source (video, images, camera) as JPEG frames over WebSocket."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

stream_app = typer.Typer(help="Network streams: serve a video, images or a camera as JPEG frames over WebSocket.",
                         no_args_is_help=True)


#: The option names of check_server_options' messages and the flag that sets each.
_FLAGS = {"scale": "--scale", "quality": "--quality", "fps": "--fps", "port": "--port"}


def check_flags(host: str, port: int, token: str | None, scale: float, quality: int, fps: float | None) -> None:
    """:func:`~robosight.io.streams.sender.check_server_options`, with its errors naming this command's
    flags (``--scale must be in (0, 1], got 2.0``; a host off loopback needs ``--token``)."""
    import re

    from robosight.errors import InputError
    from robosight.io.streams.sender import check_server_options

    try:
        check_server_options(host, port, token, scale, quality, fps)
    except InputError as exc:
        text = re.sub(r"^(scale|quality|fps|port) ", lambda m: _FLAGS[m.group(1)] + " ", str(exc))
        text = text.replace("give a token (", "give --token (").replace("host '", "--host '", 1)
        raise InputError(text) from None


@stream_app.command("serve")
def stream_serve(
    source: Annotated[str, typer.Argument(help="A video file, a folder of images, an image, or a live camera camera:0.")],
    port: Annotated[int, typer.Option("--port", help="TCP port to listen on (0 = any free port, printed).")] = 8765,
    host: Annotated[str, typer.Option("--host", help="Address to bind; anything but 127.0.0.1/::1/localhost needs --token.")] = "127.0.0.1",
    token: Annotated[Optional[str], typer.Option("--token", help="Shared secret (16-256 characters) clients must send: ws://HOST:PORT/?token=... or 'Authorization: Bearer ...'.")] = None,
    scale: Annotated[float, typer.Option("--scale", help="Resize frames by this factor (0, 1] before encoding.")] = 1.0,
    quality: Annotated[int, typer.Option("--quality", help="JPEG quality, 1-100.")] = 80,
    fps: Annotated[Optional[float], typer.Option("--fps", help="Frames per second to publish (default: the source's own rate; 0 = as fast as possible).")] = None,
    loop: Annotated[bool, typer.Option("--loop", help="Start the source again when it ends.")] = False,
    camera: Annotated[Optional[Path], typer.Option("--camera", help="Camera model file (checked against the images).")] = None,
) -> None:
    """Serve SOURCE at ws://HOST:PORT/ as binary messages (24-byte header + JPEG, see robosight.io.streams.wire) to every client, latest frame wins per client. Runs until the source ends (exit 0) or Ctrl-C (130)."""  # one line: typer keeps line breaks
    import signal
    import sys

    from robosight.apps.compose import SourceConfig, open_config_source
    from robosight.io.streams import StreamServer

    check_flags(host, port, token, scale, quality, fps)
    config = SourceConfig(input=source, camera=camera)
    first, _, _ = open_config_source(config)  # bad input is reported before anything listens
    opened = [first]

    def open_again():
        if opened:
            return opened.pop()
        return open_config_source(config)[0]

    try:
        server = StreamServer(open_again, host, port, token=token, scale=scale, quality=quality, fps=fps, loop=loop)
    except BaseException:
        first.close()
        raise
    try:
        server.start()  # inside: a Ctrl-C right after the port opens is a clean stop too
        typer.echo(f"serving {source} at {server.url}" + (" (clients need the token)" if token else "")
                   + "; Ctrl-C stops")
        sys.stdout.flush()
        while not server.wait(0.2):
            pass
    except KeyboardInterrupt as exc:  # SIGINT, or SIGTERM through raise_on_sigterm (Terminated)
        signum = int(getattr(exc, "signum", signal.SIGINT))
        server.stop()
        name = "SIGTERM" if signum == signal.SIGTERM else "Ctrl-C"
        print(f"robosight: interrupted ({name}) after publishing {server.stats['published']} frame(s)",
              file=sys.stderr)
        raise typer.Exit(128 + signum) from None
    finally:
        server.stop()
    stats = server.stats
    if server.error:
        from robosight.errors import RobosightError

        raise RobosightError(f"the source failed after {stats['published']} frame(s): {server.error}")
    typer.echo(f"sent {stats['published']} frame(s) to {len(stats['clients'])} client(s) "
               f"({stats['dropped']} dropped for slow clients)")
    if stats["published"] == 0 and stats["source_errors"]:
        from robosight.cli.app import EXIT_FAILED

        print(f"robosight: error: no frame of {source} could be served ({stats['source_errors']} unreadable, the "
              f"last: {server.last_source_error})", file=sys.stderr)
        raise typer.Exit(EXIT_FAILED)
