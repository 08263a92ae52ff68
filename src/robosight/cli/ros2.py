"""`robosight ros2 node --config pipeline.yaml`: a pipeline's stages as a ROS 2 node (needs rclpy, which
comes with ROS 2; see :mod:`robosight.io.ros.node`)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

ros2_app = typer.Typer(help="ROS 2 with rclpy (a sourced ROS 2 install): run a pipeline as a node.",
                       no_args_is_help=True)


@ros2_app.command("node", context_settings={"allow_extra_args": True, "ignore_unknown_options": True})
def ros2_node_command(
    ctx: typer.Context,
    config: Annotated[Path, typer.Option("--config", help="Pipeline YAML: its stages run on the image topic (its source is replaced by the topic; source.camera and source.max_frames are read; sinks are not run).")],
    set_: Annotated[Optional[list[str]], typer.Option("--set", help="Override a config value, e.g. --set stages[0].model=color:red (repeatable).")] = None,
    name: Annotated[str, typer.Option("--name", help="The node's name.")] = "robosight",
) -> None:
    """Run a pipeline's stages as a ROS 2 node on an image topic.

    Publishes vision_msgs/Detection2DArray, a PoseStamped per marker and (publish_tf) tf. Node parameters (image_topic, camera_info_topic, detections_topic, topic_prefix, frame_id, publish_tf, hsv.<colour>.lower/upper) go after --ros-args: -p image_topic:=/cam/image_raw. Stops on Ctrl-C or after source.max_frames images."""  # noqa: E501 (one line per paragraph: typer keeps line breaks)
    from robosight.errors import FileFormatError, InputError
    from robosight.io.ros.node import import_rclpy, run_node

    import_rclpy()  # first: without ROS 2 nothing else matters
    extra = list(ctx.args)
    if extra and extra[0] != "--ros-args":
        raise InputError(f"unexpected argument {extra[0]!r}: ROS arguments follow --ros-args")
    from robosight.apps.compose import load_config

    try:
        cfg = load_config(config, set_ or [])
    except FileFormatError as exc:
        if exc.field not in ("source", "source.input"):
            raise
        cfg = load_config(config, [*(set_ or []), "source.input=ros2"])  # a node config needs no source
    node = run_node(cfg, ros_args=extra, name=name)
    typer.echo(f"images {node.received}, processed {node.processed}, skipped {sum(node.skipped.values())}"
               + (f": {dict(node.skipped)}" if node.skipped else ""))
