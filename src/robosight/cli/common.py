"""What several commands share: flags to pipeline configs, parsing lists, serving a viewer, messages
that name flags, and how a run ends (exit codes, the files written)."""

from __future__ import annotations

import functools
import inspect
import typing
from collections.abc import Callable
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Annotated, Any, Optional, TypeVar

import typer

from robosight.cli.app import EXIT_FAILED

if typing.TYPE_CHECKING:
    from robosight.markers.detect import CornerRefinement


def split_classes(classes: Optional[str]) -> Optional[list[str]]:
    """The ``--classes`` names (None: every class); :class:`InputError` for a value that names none
    (``''``, ``',,'``), which would otherwise mean every class."""
    if classes is None:
        return None
    names = [c.strip() for c in classes.split(",") if c.strip()]
    if not names:
        from robosight.errors import InputError

        raise InputError(f"--classes names no class, got {classes!r} (leave it out to keep every class)")
    return names


def make_tracker_factory(name: str, cmc: bool = False):
    """A zero-argument factory of fresh trackers for a CLI tracker name (see TRACKER_CHOICES)."""
    from robosight.errors import InputError
    from robosight.track.factory import TRACKER_CHOICES, make_tracker

    if name.strip().lower() not in TRACKER_CHOICES:
        raise InputError(f"--tracker must be one of {', '.join(TRACKER_CHOICES)}, got '{name}'")
    return lambda: make_tracker(name, cmc)


def print_arm_table(title: str, rows) -> None:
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



def keep_serving(what: str, url: str, stop) -> None:
    """Keep a server up after the run (its data is complete) until Ctrl-C, then ``stop()`` it."""
    import time

    typer.echo(f"the {what} keeps serving {url}; press Ctrl-C to stop it")
    try:
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        stop()


def serve_until_interrupted(viewers: list) -> None:
    """Keep a live 3-D viewer's web server up after the run until Ctrl-C."""
    for v in viewers:
        if getattr(v, "web_url", None):
            keep_serving("viewer", v.web_url, v.shutdown)


def serve_live_until_interrupted(sinks: list) -> None:
    """Keep the live view's page up after the run (its sink's ``keep_serving``) until Ctrl-C."""
    for sink in sinks:
        server = getattr(sink, "server", None)
        if getattr(sink, "keep_serving", False) and server is not None and getattr(server, "running", False):
            keep_serving("live view", sink.url, server.stop)


OVERWRITE_HELP = "Replace existing output files (without it, a command refuses before doing any work)."

# Options every pipeline command takes (one declaration each).
LiveWidth = Annotated[Optional[int], typer.Option("--width", help="Live camera: frame width to ask for.")]
LiveHeight = Annotated[Optional[int], typer.Option("--height", help="Live camera: frame height to ask for.")]
LiveFps = Annotated[Optional[float], typer.Option("--fps", help="Live camera: frame rate to ask for.")]
MaxFrames = Annotated[Optional[int], typer.Option("--max-frames", help="Stop after this many frames.")]
Duration = Annotated[Optional[float], typer.Option("--duration", help="Stop after this many seconds of source time.")]
Progress = Annotated[bool, typer.Option("--progress/--no-progress", help="Show a progress bar.")]
Overwrite = Annotated[bool, typer.Option("--overwrite", help=OVERWRITE_HELP)]
PrintConfig = Annotated[bool, typer.Option("--print-config", help="Print the pipeline YAML of this command (for robosight run) and exit.")]
Live = Annotated[bool, typer.Option("--live/--no-live", help="Watch the run in a browser: serve the live view (annotated video, records, counters) on 127.0.0.1.")]
LivePort = Annotated[int, typer.Option("--live-port", help="Live view: TCP port (0: a free one, printed).")]
LiveHost = Annotated[str, typer.Option("--live-host", help="Live view: address to bind; any but 127.0.0.1 needs --live-token.")]
LiveToken = Annotated[Optional[str], typer.Option("--live-token", help="Live view: a secret the page must present (?token=...).", envvar="ROBOSIGHT_LIVE_TOKEN")]

# Options several commands declare alike.
DetectorModel = Annotated[str, typer.Option("--model", help="An .onnx file (YOLO/YOLOX), an ultralytics .pt, 'hog', or 'color:red,green'.")]
ImageSize = Annotated[Optional[int], typer.Option("--imgsz", help="Network input size for models with a dynamic input.")]
NoiseSeed = Annotated[int, typer.Option("--seed", help="Seed of the noise.")]
CornerRefinementOption = Annotated[Optional[str], typer.Option(
    "--corner-refinement", help="Corner method: edges (robosight, default), or OpenCV's none, subpix, contour, apriltag.")]


def corner_refinement_choice(value: str) -> CornerRefinement:
    """``value`` of ``--corner-refinement`` as a :data:`~robosight.markers.detect.CornerRefinement`;
    :class:`~robosight.errors.InputError` listing the choices for any other."""
    from robosight.errors import InputError
    from robosight.markers.detect import CornerRefinement as Choices

    choices = typing.get_args(Choices)
    if value not in choices:
        raise InputError(f"--corner-refinement must be one of {', '.join(choices)}, got '{value}'")
    return typing.cast("CornerRefinement", value)


# ---- options shared by several commands: declared once, appended to each command's own flags ----------

CommandT = TypeVar("CommandT", bound=Callable[..., Any])


def extend_signature(wrapper: Callable[..., Any], command: Callable[..., Any], options: dict[str, tuple[Any, Any]],
                     drop: str | None = None) -> Any:
    """Give ``wrapper`` (a :func:`functools.wraps` of ``command``) the signature typer reads: the command's
    own parameters (less ``drop``), then ``options`` (parameter name -> (``Annotated`` typer type,
    default)) as keyword-only ones, so ``--help`` lists them after the command's own flags."""
    hints = typing.get_type_hints(command, include_extras=True)
    own = [p.replace(annotation=hints.get(p.name, p.annotation))
           for p in inspect.signature(command).parameters.values() if p.name != drop]
    added = [inspect.Parameter(key, inspect.Parameter.KEYWORD_ONLY, annotation=kind, default=default)
             for key, (kind, default) in options.items()]
    parameters = own + added
    wrapper.__signature__ = inspect.Signature(parameters)  # type: ignore[attr-defined]
    wrapper.__annotations__ = {p.name: p.annotation for p in parameters}
    return wrapper


@dataclass(frozen=True)
class RunOptions:
    """The flags every pipeline command shares (see :func:`pipeline_options`): the size and rate a live
    camera is asked for, when to stop, the progress bar, ``--overwrite``, ``--print-config`` and the live
    view. A command that leaves some out gets their defaults."""

    width: Optional[int] = None
    height: Optional[int] = None
    fps: Optional[float] = None
    max_frames: Optional[int] = None
    duration: Optional[float] = None
    progress: bool = True
    overwrite: bool = False
    print_config: bool = False
    live: bool = False
    live_host: str = "127.0.0.1"
    live_port: int = 0
    live_token: Optional[str] = None

    def source(self, source: str, camera: Path | None = None):
        """The :class:`~robosight.apps.compose.SourceConfig` of ``source`` and these flags (validated)."""
        return source_config(source, camera, self.width, self.height, self.fps, self.max_frames, self.duration)

    def sinks(self, src_cfg, out: Path, records_name: str | None, tag: str) -> list:
        """The sinks of ``--out`` (see :func:`output_sinks`), then the live view's (with ``--live``)."""
        return (output_sinks(src_cfg, out, records_name, tag)
                + live_sinks(self.live, self.live_host, self.live_port, self.live_token))

    def config(self, src_cfg, stages: list, sinks: list):
        """The :class:`~robosight.apps.compose.PipelineConfig` of a command (with ``--overwrite``)."""
        from robosight.apps.compose import PipelineConfig

        return PipelineConfig(source=src_cfg, stages=stages, sinks=sinks, overwrite=self.overwrite)

    def print_yaml(self, config) -> bool:
        """With ``--print-config``: print the config's YAML (for ``robosight run``) and return True: the
        command then ends without running it."""
        if self.print_config:
            typer.echo(config.to_yaml(), nl=False)
        return self.print_config


#: The typer type of each :class:`RunOptions` field, in the order ``--help`` lists them.
RUN_OPTIONS: dict[str, Any] = {
    "width": LiveWidth, "height": LiveHeight, "fps": LiveFps, "max_frames": MaxFrames, "duration": Duration,
    "progress": Progress, "overwrite": Overwrite, "print_config": PrintConfig, "live": Live,
    "live_host": LiveHost, "live_port": LivePort, "live_token": LiveToken,
}


def pipeline_options(omit: tuple[str, ...] = ()) -> Callable[[CommandT], CommandT]:
    """Append the shared pipeline flags (:data:`RUN_OPTIONS`, less the fields named in ``omit``) to a
    command's own (see :func:`extend_signature`); the command takes their values as one keyword-only
    ``opts: RunOptions`` (a field left out keeps its default)."""
    defaults = {f.name: f.default for f in fields(RunOptions)}
    unknown = set(omit) - set(defaults)
    if unknown:
        raise TypeError(f"pipeline_options: no such option {', '.join(sorted(unknown))}")
    options = {key: (kind, defaults[key]) for key, kind in RUN_OPTIONS.items() if key not in omit}

    def decorate(command: CommandT) -> CommandT:
        @functools.wraps(command)
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            opts = RunOptions(**{key: kwargs.pop(key) for key in options})
            return command(*args, **kwargs, opts=opts)

        return extend_signature(wrapper, command, options, drop="opts")

    return decorate


# ---- renamed flags: the old spelling still works (hidden), with one warning line ----------------------


def old_flag(flag: str):
    """The hidden option of a renamed flag's old spelling (default None: not given); merge it with
    :func:`renamed_flag`."""
    return typer.Option(flag, hidden=True)


def warn_renamed(old: str, new: str) -> None:
    """The one stderr line a deprecated spelling prints."""
    import sys

    print(f"robosight: warning: {old} is deprecated, use {new}", file=sys.stderr)


def renamed_flag(new: str, value, old: str, old_value, default=None):
    """The value of a renamed flag: ``value`` of its new spelling ``new`` (None: not given), else
    ``old_value`` of the old spelling ``old`` (a hidden :func:`old_flag`; None or False: not given;
    prints :func:`warn_renamed`'s line), else ``default``. Both given with different values is an
    :class:`~robosight.errors.InputError`."""
    if old_value is None or old_value is False:
        return default if value is None else value
    if value is not None and value != old_value:
        from robosight.errors import InputError

        raise InputError(f"{old} is the deprecated spelling of {new}: give only {new} "
                         f"(got {new} {value} and {old} {old_value})")
    warn_renamed(old, new)
    return old_value


def live_sinks(live: bool, host: str, port: int, token: str | None) -> list:
    """The live sink config of the --live flags (an empty list without --live)."""
    from robosight.apps.compose import LiveSinkConfig

    if not live:
        if host != "127.0.0.1" or port or token:
            from robosight.errors import InputError

            raise InputError("--live-host, --live-port and --live-token need --live")
        return []
    if not 0 <= port <= 65535:
        from robosight.errors import InputError

        raise InputError(f"--live-port must be a port number 0..65535, got {port}")
    check_server_flags(host, token, "--live-host", "--live-token", "ROBOSIGHT_LIVE_TOKEN", "the live view",
                       "the page must present it (?token=...)")
    return [LiveSinkConfig(host=host, port=port, token=token)]


def check_server_flags(host: str, token: str | None, host_flag: str, token_flag: str, env_var: str, what: str,
                       use: str) -> None:
    """Before any work, in the command's own flags: a given token is a usable secret, and a host off
    loopback has one (the server configs would say the same naming their fields). ``what``: the server
    ("the live view"); ``use``: how its clients use the token."""
    from robosight.errors import InputError
    from robosight.io.joint_stream import check_token, is_loopback_host

    if token is not None:
        try:
            check_token(token)
        except InputError:
            raise InputError(f"{token_flag} (or {env_var}) must be a printable string of 16 to 256 characters "
                             f"(e.g. secrets.token_urlsafe()); {use}") from None
    elif not is_loopback_host(host):
        raise InputError(f"{host_flag} {host!r} is not a loopback address, so {what} needs {token_flag} (a shared "
                         f"secret of 16 to 256 printable characters, or {env_var}); binding 127.0.0.1, ::1 or "
                         "localhost needs none")


# ---- messages: API parameter names -> this CLI's flags (the library never names flags) ---------------

#: Parameter names of the library and the flag that sets each (where the CLI has one).
FLAGS: dict[str, str] = {
    "overwrite": "--overwrite",
    "reject_outliers": "--reject-outliers",
    "marker_length_m": "--marker-mm",
    "square_length_m": "--square-mm",
    "depth_scale_m": "--depth-scale",
    "max_views": "--max-views",
    "max_frames": "--max-frames",
    "seed": "--seed",
    "confidence": "--conf",
    "min_confidence": "--conf",
    "min_conf": "--conf",
    "iou_threshold": "--iou",
    "benchmark": "--benchmark",
    "dictionary": "--dict",
    "full_frame_every": "--full-frame-every",
    "sequences": "--sequences",
    "token": "--token",
    "margin_mm": "--margin-mm",
    "length_mm": "--marker-mm",
    "squares_x": "--squares-x",
    "squares_y": "--squares-y",
    "corner_refinement": "--corner-refinement",
    "dpi": "--dpi",
}


def user_message(exc: BaseException) -> str:
    """The error's message with API parameter names replaced by this CLI's flags: a
    :class:`~robosight.errors.ParameterError`'s leading ``field:`` and phrases such as
    ``overwrite=True`` (see :data:`FLAGS`)."""
    import re

    text = str(exc)
    field = getattr(exc, "field", None)
    if field in FLAGS and text.startswith(f"{field}:") and not getattr(exc, "path", None):
        text = FLAGS[field] + text[len(field):]
    first = text.split(" ", 1)[0]
    if first in FLAGS and not getattr(exc, "path", None):  # "margin_mm must be ..."
        text = FLAGS[first] + text[len(first):]
    for name, flag in FLAGS.items():
        text = re.sub(rf"\b(pass |with |use )?{name}=True\b", lambda m: (m.group(1) or "") + flag, text)  # noqa: B023 (re.sub calls it at once)
    return text


def check_flag(flag: str, value, parameter: str, scale: float = 1.0, unit: str = ""):
    """Check a flag's value (in the flag's unit, ``scale`` times the parameter's) against the library's
    table :data:`robosight.checks.NUMBERS` for ``parameter``; the error names the flag and its unit.
    Returns the value in the parameter's unit (metres for ``--marker-mm``)."""
    from robosight.checks import NUMBERS, NumberCheck, check_number
    from robosight.errors import InputError, ParameterError

    spec = NUMBERS[parameter]
    flag_spec = NumberCheck(
        lo=None if spec.lo is None else spec.lo / scale, hi=None if spec.hi is None else spec.hi / scale,
        lo_open=spec.lo_open, hi_open=spec.hi_open, integer=spec.integer, unit=unit or spec.unit,
    )
    try:
        check_number(parameter, value, flag_spec)
    except ParameterError as exc:
        raise InputError(f"{flag} {exc.problem}") from None
    return check_number(parameter, value * scale if scale != 1.0 else value)


def check_sequence(duration: float, fps: float, max_fps: float) -> None:
    """``--duration`` (s, at most 600) and ``--fps`` (at most ``max_fps``) of a synthetic sequence: both
    finite and positive, and at least one frame long."""
    from robosight.checks import NumberCheck
    from robosight.errors import InputError

    check_flag("--duration", duration, "duration_s")
    try:
        from robosight.checks import check_number

        check_number("fps", fps, NumberCheck(lo=0.0, lo_open=True, hi=max_fps, unit="frames/s"))
    except InputError as exc:
        raise InputError(f"--fps {getattr(exc, 'problem', exc)}") from None
    if duration * fps < 1:
        raise InputError(f"--duration {duration:g} s at --fps {fps:g} is less than one frame")


def check_out(out: Path | None, overwrite: bool) -> None:
    """Before a (long) run: the ``--out`` table file can be written (refused if it exists without
    ``--overwrite``)."""
    from robosight.files import check_writable

    if out is not None:
        check_writable(out, overwrite)


def print_table(text: str, out: Path | None, overwrite: bool) -> None:
    """Print a report and, with ``--out``, write it there atomically."""
    from robosight.files import atomic_write

    typer.echo(text)
    if out is not None:
        atomic_write(out, text if text.endswith("\n") else text + "\n", overwrite)
        typer.echo(f"wrote {out}")


# ---- pipeline commands: flags -> robosight.apps.compose config ----------------------------------------


def source_config(source: str, camera, width, height, fps, max_frames, duration):
    """The :class:`~robosight.apps.compose.SourceConfig` of a command's input flags (validated)."""
    from robosight.apps.compose import SourceConfig

    if max_frames is not None:
        check_flag("--max-frames", max_frames, "max_frames")
    if duration is not None:
        check_flag("--duration", duration, "duration_s")
    for flag, value, name in (("--width", width, "width"), ("--height", height, "height"), ("--fps", fps, "fps")):
        if value is not None:
            check_flag(flag, value, name)
    if (width or height or fps) and not source.startswith("camera:"):
        from robosight.errors import InputError

        raise InputError("--width, --height and --fps are for live cameras (camera:N); a file has its own")
    return SourceConfig(input=source, camera=camera, width=width, height=height, fps=fps, max_frames=max_frames,
                        duration_s=duration)


def output_sinks(src_cfg, out: Path, records_name: str | None, tag: str) -> list:
    """The sinks every pipeline command writes into ``--out``: the JSONL records ``records_name`` (None:
    none) and the annotated video (for a video file or a live camera: ``STEM{tag}.mp4``) or images
    (``NAME{tag}.png`` per input)."""
    from robosight.apps.compose import (
        ImagesSinkConfig,
        RecordsSinkConfig,
        VideoSinkConfig,
    )
    from robosight.errors import InputError
    from robosight.imagefile import VIDEO_SUFFIXES

    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out} exists and is not a folder")
    kind = src_cfg.kind
    path = Path(src_cfg.input.split(":", 1)[1] if kind == "bag" else src_cfg.input)
    video = kind != "file" or path.suffix.lower() in VIDEO_SUFFIXES
    if kind == "camera":
        stem = "camera" + "".join(c for c in src_cfg.input.split(":", 1)[1] if c.isalnum())
    else:
        stem = {"stream": "stream", "dds": "topic"}.get(kind, path.stem)
    annotated = (VideoSinkConfig(path=out / f"{stem}{tag}.mp4") if video
                 else ImagesSinkConfig(folder=out, suffix=f"{tag}.png"))
    return ([] if records_name is None else [RecordsSinkConfig(path=out / records_name)]) + [annotated]


def run_and_report(config, out: Path, progress: bool, description: str):
    """Run a pipeline config (see :func:`robosight.apps.compose.run_config`)."""
    from robosight.apps.compose import run_config

    summary = run_config(config, progress=progress, description=description, on_ready=announce_servers)
    report_stream(summary.pipeline.source)
    return summary


def report_stream(source) -> None:
    """One line of a network stream source's counts (``stats``: received, dropped, corrupt, ...), if any."""
    stats = getattr(source, "stats", None)
    if not isinstance(stats, dict) or "received" not in stats:
        return
    parts = [f"received {stats['received']}", f"delivered {stats.get('delivered', 0)}",
             f"dropped {stats.get('dropped', 0)} (a newer frame came first)"]
    parts += [f"{k} {stats[k]}" for k in ("corrupt", "oversize", "reconnects") if stats.get(k)]
    typer.echo("stream: " + ", ".join(parts))


def announce_servers(pipe) -> None:
    """Print the address of each server a pipeline's sinks opened (live view, Foxglove), before it runs."""
    for name, url in pipe.extras.get("servers", []):
        typer.echo(f"{name}: {url}")


# ---- how a run ends -----------------------------------------------------------------------------------


def frames_line(stats) -> str:
    """``frames N (skipped M: {reason: count})``: how a pipeline command's summary line begins."""
    reasons = f": {dict(stats.skip_reasons)}" if stats.skip_reasons else ""
    return f"frames {stats.frames_processed} (skipped {stats.frames_skipped}{reasons})"


def written_files(sinks) -> list[Path]:
    """Files the sinks actually wrote (a sink that got no frame wrote none), the 3-D viewer's recording
    included (see :func:`recording_written`)."""
    return [p for s in sinks for p in [*getattr(s, "written", []), *recording_written(s)]]


def recording_written(sink) -> list[Path]:
    """The ``.rrd`` recording of an arm viewer sink (its ``viewer``): :func:`viewer_recording`."""
    return viewer_recording(getattr(sink, "viewer", None))


def viewer_recording(viewer) -> list[Path]:
    """The ``.rrd`` recording of an :class:`~robosight.viz.viewer.ArmViewer` if this run wrote it: after
    the viewer closed, it logged a frame and the file is there. A viewer that logged no frame writes no
    file (an old one at the path was kept, and is not this run's)."""
    path = getattr(viewer, "recording_path", None)
    if path is None or not getattr(viewer, "frames_logged", 0) or not Path(path).is_file():
        return []
    return [Path(path)]


def describe_written(sinks, out: Path, images_are: str = "annotated") -> str | None:
    """``wrote A, B and N annotated images in OUT`` for what exists (``images_are``: what the images are,
    e.g. ``undistorted``), or None if nothing was written."""
    files = written_files(sinks)
    if not files:
        return None
    singles = [str(p) for p in files if p.suffix.lower() not in (".png", ".jpg", ".jpeg")]
    images = [p for p in files if p.suffix.lower() in (".png", ".jpg", ".jpeg")]
    parts = singles + ([f"{len(images)} {images_are} image{'s' * (len(images) != 1)} in {out}"] if images else [])
    return "wrote " + ", ".join(parts)


def finish_run(stats, sinks, source, out: Path, images_are: str = "annotated") -> None:
    """Print what was written (only files that exist), then end the command: exit 130/143 if a signal
    interrupted the run ("interrupted after N frames"), 1 if no frame could be processed, else return."""
    import sys

    message = describe_written(sinks, out, images_are)
    if message:
        typer.echo(message)
    if any(getattr(s, "codec", None) == "mp4v" and getattr(s, "written", None) for s in sinks):
        typer.echo("video: mp4v, which browsers do not play (pip install 'robosight[video]' for H.264)")
    if stats.interrupted:
        signum = int(stats.signal or 2)
        name = "SIGTERM" if signum == 15 else "Ctrl-C" if signum == 2 else f"signal {signum}"
        held = "; the files written hold those frames" if written_files(sinks) else ""
        print(f"robosight: interrupted ({name}) after {stats.frames_processed} frame(s){held}", file=sys.stderr)
        raise typer.Exit(128 + signum)
    if stats.frames_processed == 0:
        reasons = "; ".join(f"{k}: {v}" for k, v in stats.skip_reasons.items())
        print(f"robosight: error: no frame of {source} could be processed ({stats.frames_skipped} skipped"
              + (f": {reasons}" if reasons else "") + "); nothing was written", file=sys.stderr)
        raise typer.Exit(EXIT_FAILED)
    serve_live_until_interrupted(list(sinks))
