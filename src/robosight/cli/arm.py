"""`robosight arm track | demo`."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from robosight.cli import common
from robosight.cli.app import arm_app


def _check_rrd(rrd: Optional[Path], overwrite: bool) -> None:
    """Before any work: the ``--rrd`` recording can be written (its folder made if missing), and an
    existing one is refused without ``--overwrite`` (rerun's file sink would replace it in place)."""
    from robosight.errors import InputError
    from robosight.files import check_writable

    if rrd is None:
        return
    if rrd.is_dir():
        raise InputError(f"--rrd must name a file, not a folder: {rrd}")
    check_writable(rrd, overwrite, make_parents=True)


def check_tcp_options(tcp: int, host: str, token: Optional[str]) -> None:
    """Before any work: ``--tcp`` is a port, a ``--token`` is usable, and a ``--tcp-host`` off loopback has
    one; the errors name these flags (the config's own message names its fields)."""
    from robosight.errors import InputError

    if not 0 <= tcp <= 65535:
        raise InputError(f"--tcp must be a port number 0..65535, got {tcp}")
    common.check_server_flags(host, token, "--tcp-host", "--token", "ROBOSIGHT_STREAM_TOKEN", "the joint stream",
                              "the joint stream's clients send it first")


@arm_app.command("track")
@common.pipeline_options(omit=("width", "height", "fps", "duration"))
def arm_track(
    source: Annotated[str, typer.Argument(help="A video file, a folder of images, a live camera (camera:0, or just 0), a stream ws://… / http://… (MJPEG) / rtsp://…, a ROS bag bag:PATH, or a ROS 2 topic dds:/camera/image_raw.")],
    arm_file: Annotated[Path, typer.Option("--arm", help="Arm description YAML (DH table + marker mounts).")],
    camera: Annotated[Path, typer.Option("--camera", help="Camera model file (OpenCV YAML, ROS camera_info, JSON).")],
    method: Annotated[str, typer.Option("--method", help="fit (joint fit, default), relative (per-link poses) or both.")] = "fit",
    out: Annotated[Path, typer.Option("--out", help="Output folder (arm.jsonl, annotated video).")] = Path("robosight-arm"),
    viewer: Annotated[bool, typer.Option("--viewer/--no-viewer", help="Serve the live 3-D viewer (rerun web viewer on 127.0.0.1).")] = False,
    rrd: Annotated[Optional[Path], typer.Option("--rrd", help="Record the 3-D viewer's data to this .rrd file (image every 10th frame without --viewer).")] = None,
    tcp: Annotated[Optional[int], typer.Option("--tcp", help="Stream joint angles as NDJSON on this TCP port (127.0.0.1 unless --tcp-host).")] = None,
    tcp_host: Annotated[str, typer.Option("--tcp-host", help="Address the joint stream binds; anything but loopback needs --token.")] = "127.0.0.1",
    token: Annotated[Optional[str], typer.Option("--token", envvar="ROBOSIGHT_STREAM_TOKEN", help="Shared secret (16-256 printable characters) clients must send first; needed off loopback.")] = None,
    *,
    opts: common.RunOptions,
) -> None:
    """Track an arm's joints from its markers: arm.jsonl (q, T_cam_base, end effector, quality) + annotated video."""
    from robosight.apps.compose import (
        ArmStageConfig,
        JointStreamSinkConfig,
        ViewerSinkConfig,
        removing_new_empty_folders,
    )
    from robosight.errors import InputError

    if method not in ("fit", "relative", "both"):
        raise InputError(f"--method must be one of fit, relative, both, got '{method}'")
    if tcp is not None:
        check_tcp_options(tcp, tcp_host, token)
    src_cfg = opts.source(f"camera:{source}" if source.isdigit() else source, camera)
    sinks = opts.sinks(src_cfg, out, "arm.jsonl", "_arm")
    if viewer or rrd is not None:
        sinks.append(ViewerSinkConfig(serve=viewer, rrd=rrd, image_every=1 if viewer else 10))
    if tcp is not None:
        sinks.append(JointStreamSinkConfig(port=tcp, host=tcp_host, token=token))
    config = opts.config(src_cfg, [ArmStageConfig(arm=arm_file, method=method)], sinks)  # type: ignore[arg-type]
    if opts.print_yaml(config):
        return
    with removing_new_empty_folders(config):  # a run that wrote nothing leaves no new --out folder
        _check_rrd(rrd, opts.overwrite)  # before the source is opened or anything computed
        viewers = _run_arm(config, opts, source, out)
    common.serve_until_interrupted(viewers)


def arm_summary(stats, pipe) -> str:
    """The summary line of a pipeline with an arm stage (``arm track``, and ``robosight run`` of such a
    config): ``frames N (skipped M); arm estimated in K, no arm markers in L; F frames/s``."""
    stage = pipe.extras["arm_stage"]
    fitted = stats.frames_processed - stage.frames_without_markers - stage.frames_failed
    return (f"{common.frames_line(stats)}; arm estimated in {fitted}, "
            f"no arm markers in {stage.frames_without_markers}; {stats.pipeline_fps:.0f} frames/s")


def finish_arm_run(summary, source: str, out: Path) -> list:
    """Print what an arm pipeline did and wrote (see :func:`common.finish_run`); the viewers to keep
    serving. A failed or interrupted run shuts them down and ends the command: a viewer's child process
    must not outlive it."""
    pipe = summary.pipeline
    viewers = pipe.extras.get("viewers", [])
    typer.echo(arm_summary(summary.stats, pipe))
    try:
        common.finish_run(summary.stats, pipe.sinks, source, out)
    except typer.Exit:
        for v in viewers:
            v.shutdown()
        raise
    return viewers


def _run_arm(config, opts: common.RunOptions, source: str, out: Path) -> list:
    """Run ``arm track``'s pipeline (every server it opens is announced before the first frame, as by
    ``robosight run``) and print what it did; the viewers to keep serving."""
    summary = common.run_and_report(config, out, opts.progress, "arm")
    return finish_arm_run(summary, source, out)


@arm_app.command("demo")
def arm_demo(
    out: Annotated[Path, typer.Option("--out", help="Output folder for arm.mp4, arm.jsonl, summary.md.")] = Path("robosight-arm-demo"),
    duration: Annotated[float, typer.Option("--duration", help="Sequence length in seconds (0 < s <= 600).")] = 10.0,
    fps: Annotated[float, typer.Option("--fps", help="Frames per second (0 < fps <= 120).")] = 30.0,
    seed: common.NoiseSeed = 0,
    method: Annotated[str, typer.Option("--method", help="fit, relative or both.")] = "fit",
    viewer: Annotated[bool, typer.Option("--viewer/--no-viewer", help="Serve the live 3-D viewer (rerun web viewer on 127.0.0.1).")] = False,
    rrd: Annotated[Optional[Path], typer.Option("--rrd", help="Record the 3-D viewer's data to this .rrd file.")] = None,
    video: Annotated[bool, typer.Option("--video/--no-video", help="Write the annotated MP4.")] = True,
    progress: common.Progress = True,
    overwrite: common.Overwrite = False,
) -> None:
    """Track a synthetic 4-DoF arm (5 cm markers, camera 1 m) and print joint-angle accuracy vs truth."""
    from robosight.apps.arm import METHODS, run_arm_demo
    from robosight.errors import InputError
    from robosight.viz.draw import annotate_arm

    common.check_sequence(duration, fps, max_fps=120.0)
    common.check_flag("--seed", seed, "seed")
    if method not in METHODS:
        raise InputError(f"--method must be one of {', '.join(METHODS)}, got '{method}'")
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out} exists and is not a folder")
    _check_rrd(rrd, overwrite)
    made: list = []

    def make_viewer(link_names, K):
        from robosight.viz.viewer import ArmViewer

        v = ArmViewer(link_names, recording_path=rrd, serve_web=viewer, web_port=0 if viewer else 9090,
                      grpc_port=0 if viewer else None, camera_matrix=K, keep_serving=viewer, overwrite=overwrite)
        if v.web_url:
            typer.echo(f"viewer: {v.web_url}")
        made.append(v)
        return v

    summary, folder = run_arm_demo(
        out, duration_s=duration, fps=fps, seed=seed, method=method, annotate=annotate_arm, write_video=video,
        progress=progress, viewer_factory=make_viewer if (viewer or rrd is not None) else None,
        image_every=1 if viewer else 10, overwrite=overwrite,
    )
    common.print_arm_table(f"Joint angles vs ground truth (method {method}; degrees)", summary.rows)
    if summary.relative_rows is not None:
        common.print_arm_table("Method relative (a) on the same frames", summary.relative_rows)
    typer.echo(f"end effector: median {summary.ee_base_median_mm:.2f} mm, p95 {summary.ee_base_p95_mm:.2f} mm "
               f"(from q); camera frame median {summary.ee_cam_median_mm:.2f} mm")
    for link, jumps in summary.occlusion_jumps_deg.items():
        typer.echo(f"{link} occluded 1 s: largest jump beyond the truth's: "
                   + ", ".join(f"q{j + 1} {x:.2f}°" for j, x in enumerate(jumps)))
    typer.echo(f"frames {summary.frames} (skipped {summary.frames_skipped}, no arm markers "
               f"{summary.frames_without_markers}); arm stage {summary.pipeline_ms_per_frame:.1f} ms/frame "
               f"({summary.pipeline_fps:.0f} fps), rendering {summary.render_ms_per_frame:.1f} ms/frame")
    outputs = [out / o for o in ["arm.jsonl", "summary.md"] + (["arm.mp4"] if video else []) + ["camera.yaml"]]
    written = [p for p in outputs if p.exists()] + [p for v in made for p in common.viewer_recording(v)]
    typer.echo("wrote " + ", ".join(str(p) for p in written))  # as `arm track` says it (the .rrd if written)
    if summary.interrupted:
        for v in made:
            v.shutdown()
        typer.echo(f"robosight: interrupted after {summary.frames} frame(s); the files written hold those frames",
                   err=True)
        raise typer.Exit(128 + int(summary.signal or 2))
    common.serve_until_interrupted(made if viewer else [])
