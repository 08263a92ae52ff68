"""Fixed-seed benchmark renders: 5 cm markers at 0.3-2 m and 0-70 deg tilt, with noise and blur."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from robosight.camera import CameraModel
from robosight.geometry import Transform
from robosight.synth import Imaging, Placement, Renderer, TargetTruth, marker_target
from robosight.synth.scenes import cluttered_background, viewed_pose


@dataclass(frozen=True)
class BenchView:
    image: NDArray[np.uint8]
    truth: tuple[TargetTruth, ...]


def bench_camera(width: int = 640, height: int = 480, f: float = 600.0, distortion: bool = True) -> CameraModel:
    dist = [-0.08, 0.02, 0.0005, -0.0003, 0.0] if distortion else []
    return CameraModel.from_intrinsics(f, f, (width - 1) / 2, (height - 1) / 2, width, height, dist)


def random_marker_pose(rng: np.random.Generator, distance_m: float, tilt_rad: float,
                       direction: tuple[float, float]) -> Transform:
    """A marker at ``distance_m`` along ``direction`` (normalised image coords), tilted by ``tilt_rad``
    about a random in-plane axis away from facing the camera, with a random in-plane spin."""
    axis = rng.uniform(0, 2 * np.pi)
    T = viewed_pose(direction, distance_m, tilt_rad, axis, rng.uniform(0, 2 * np.pi))
    return Transform(T.matrix, "cam", "marker")


def marker_views(
    camera: CameraModel,
    dictionary: str,
    n_views: int,
    seed: int = 0,
    marker_length_m: float = 0.05,
    markers_per_view: int = 3,
    distance_range_m: tuple[float, float] = (0.3, 2.0),
    max_tilt_deg: float = 70.0,
) -> Iterator[BenchView]:
    """``n_views`` renders, each with ``markers_per_view`` markers in separate image columns at
    independent uniform distances and tilts; noise 2-3 grey levels, blur 0.4-1.0 px, gain 0.6-1.1."""
    rng = np.random.default_rng([seed, 11])
    renderer = Renderer(camera, 4)
    bg = cluttered_background(camera.size, seed)
    ids = list(range(markers_per_view))
    targets = [marker_target(dictionary, 3 + 7 * i, marker_length_m) for i in ids]
    half_fov = (camera.width / 2) / camera.fx
    cols = np.linspace(-0.55, 0.55, markers_per_view) * half_fov if markers_per_view > 1 else [0.0]
    for k in range(n_views):
        placements = []
        for target, x in zip(targets, cols):
            dist = rng.uniform(*distance_range_m)
            tilt = np.radians(rng.uniform(0.0, max_tilt_deg))
            y = rng.uniform(-0.25, 0.25) * (camera.height / 2) / camera.fy
            placements.append(Placement(target, random_marker_pose(rng, dist, tilt, (float(x), float(y)))))
        imaging = Imaging(
            gain=float(rng.uniform(0.6, 1.1)),
            gradient=(float(rng.uniform(-0.3, 0.3)), float(rng.uniform(-0.2, 0.2))),
            blur_sigma_px=float(rng.uniform(0.4, 1.0)),
            noise_sigma=float(rng.uniform(2.0, 3.0)),
            shot_noise=0.15,
        )
        res = renderer.render(placements, bg, imaging, np.random.default_rng([seed, k]))
        yield BenchView(res.image, res.truth)


def tracking_scene(n_frames: int = 150, fps: float = 30.0, seed: int = 0):
    """A 1280x720 video of 10 markers (6x6_250, 5 cm) moving at 0.4-1.2 m, for the tracking-mode bench."""
    from robosight.synth.scenes import MarkerMotion, MarkerScene

    camera = CameraModel.from_intrinsics(900.0, 900.0, 639.5, 359.5, 1280, 720, [-0.06, 0.015, 0.0, 0.0, 0.0])
    rng = np.random.default_rng([seed, 3])
    markers = []
    xs = np.linspace(-0.5, 0.5, 5)
    ys = (-0.2, 0.2)
    for k in range(10):
        d = (float(xs[k % 5]), float(ys[k // 5]))
        motion = MarkerMotion(
            direction=d, distance_range_m=(0.4, 1.2), distance_period_s=float(rng.uniform(4, 8)),
            distance_phase=float(rng.uniform(0, 2 * np.pi)), tilt_max_rad=np.radians(50.0),
            tilt_period_s=float(rng.uniform(3, 6)), tilt_phase=float(rng.uniform(0, 2 * np.pi)),
            tilt_axis_rate=float(rng.uniform(-0.5, 0.5)), spin_rate=float(rng.uniform(-0.6, 0.6)),
            spin_phase=float(rng.uniform(0, 2 * np.pi)), wobble=0.03, wobble_period_s=float(rng.uniform(4, 7)),
        )
        markers.append((marker_target("6x6_250", 10 + k, 0.05), motion))
    scene = MarkerScene(camera=camera, dictionary="6x6_250", marker_length_m=0.05, markers=markers, fps=fps,
                        n_frames=n_frames, seed=seed, occluder=None)
    return scene


def frontal_sequence(distance_m: float, n_frames: int = 90, seed: int = 0, dictionary: str = "6x6_250"):
    """A nearly frontal 5 cm marker (tilt 0-10 deg, slowly spinning) at ``distance_m`` for ``n_frames``
    at 30 fps: the case where a single square's two IPPE poses are hardest to tell apart.

    Yields ``(index, T_cam_marker_true, MarkerPose)`` for the frames in which the marker is detected."""
    from robosight.markers import MarkerDetector, solve_marker_pose
    from robosight.synth.scenes import MarkerMotion

    camera = bench_camera()
    renderer = Renderer(camera)
    bg = cluttered_background(camera.size, seed)
    target = marker_target(dictionary, 5, 0.05)
    motion = MarkerMotion(direction=(0.02, -0.01), distance_range_m=(distance_m, distance_m + 0.05),
                          distance_period_s=7, distance_phase=0, tilt_max_rad=np.radians(10), tilt_period_s=4,
                          tilt_phase=0, tilt_axis_rate=0.4, spin_rate=0.3, spin_phase=0)
    det = MarkerDetector(dictionary)
    imaging = Imaging(gain=0.9, blur_sigma_px=0.7, noise_sigma=2.5, shot_noise=0.15)
    for i in range(n_frames):
        T = motion.pose(i / 30)
        res = renderer.render([Placement(target, T)], bg, imaging, np.random.default_rng([seed, i]))
        d = det(res.image, camera)
        if len(d) == 1:
            yield i, T, solve_marker_pose(d.corners[0], 0.05, camera, int(d.ids[0]))
