"""The ``robosight`` Typer app and its command groups (the commands register themselves on import)."""

from __future__ import annotations

import signal
from typing import Annotated, Any, Optional

import typer
from typer.core import TyperGroup

from robosight import __version__
from robosight.cli.bag import bag_app
from robosight.cli.ros2 import ros2_app
from robosight.cli.stream import stream_app


class SignalExit(Exception):
    """A signal that ended a command outside a pipeline (SIGINT's KeyboardInterrupt, or SIGTERM's
    :class:`~robosight.pipeline.Terminated`), carried past Typer, which would make either a silent exit
    130; :func:`robosight.cli.main` says it and exits 128 + ``signum``."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


class _RootGroup(TyperGroup):
    def invoke(self, ctx: Any) -> Any:
        try:
            return super().invoke(ctx)
        except KeyboardInterrupt as exc:
            raise SignalExit(int(getattr(exc, "signum", signal.SIGINT))) from exc


app = typer.Typer(
    cls=_RootGroup,
    name="robosight",
    help="Robot vision from camera pixels to 6-DoF poses: offline, fast, honest about accuracy.",
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)

EXIT_FAILED = 1  # ran, but processed nothing or failed
EXIT_USER_ERROR = 2  # bad usage or input
EXIT_INTERRUPTED = 130  # SIGINT (128 + 2); SIGTERM gives 143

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


markers_app = typer.Typer(help="Fiducial markers: detect and estimate poses, generate printable sheets.",
                           no_args_is_help=True)
bench_app = typer.Typer(help="Benchmarks: our figures against named baselines, measured in the same run.",
                        no_args_is_help=True)
app.add_typer(markers_app, name="markers")
app.add_typer(bench_app, name="bench")
train_app = typer.Typer(help="Custom detectors: turn annotations into a YOLO data set, then train offline (training needs the ultralytics extra).",
                         no_args_is_help=True)
app.add_typer(train_app, name="train")
track_app = typer.Typer(help="Multi-object tracking: detect + track a video, score trackers on MOTChallenge data.",
                        no_args_is_help=True)
app.add_typer(track_app, name="track")
arm_app = typer.Typer(help="Robot arms: joint angles from markers on the links (track a video or camera, synthetic demo).",
                      no_args_is_help=True)
app.add_typer(arm_app, name="arm")
app.add_typer(bag_app, name="bag")
app.add_typer(ros2_app, name="ros2")
app.add_typer(stream_app, name="stream")
