"""Synthetic scenes with exact ground truth, for the demo, tests and benchmarks."""

from robosight.synth.render import Imaging, Placement, Renderer, RenderResult, TargetTruth
from robosight.synth.rgbd import Cuboid, DepthNoise, RgbdFrame, random_rgbd_scene, render_rgbd
from robosight.synth.scenes import MarkerScene, demo_camera, demo_scene
from robosight.synth.targets import PlanarTarget, chessboard_target, flat_target, marker_target

__all__ = [
    "Cuboid",
    "DepthNoise",
    "RgbdFrame",
    "random_rgbd_scene",
    "render_rgbd",
    "Imaging",
    "MarkerScene",
    "Placement",
    "PlanarTarget",
    "RenderResult",
    "Renderer",
    "TargetTruth",
    "chessboard_target",
    "demo_camera",
    "demo_scene",
    "flat_target",
    "marker_target",
]
