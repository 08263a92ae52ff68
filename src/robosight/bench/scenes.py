"""Fixed-seed benchmark renders: 5 cm markers at 0.3-2 m and 0-70 deg tilt, with noise, blur and motion
blur; crowds of small markers with repeated ids; short videos for the video-mode speed bench."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.camera import CameraModel
from robosight.errors import InputError
from robosight.geometry import Transform
from robosight.synth import Imaging, Placement, PlanarTarget, Renderer, TargetTruth, marker_target
from robosight.synth.scenes import MarkerMotion, MarkerScene, cluttered_background, viewed_pose


@dataclass(frozen=True)
class BenchView:
    """One render: BGR ``image``, one :class:`TargetTruth` per placed target, and the length in pixels
    of the motion-blur streak applied to the whole image (0 = sharp)."""

    image: NDArray[np.uint8]
    truth: tuple[TargetTruth, ...]
    motion_blur_px: float = 0.0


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
    motion_blur_share: float = 0.0,
    motion_blur_range_px: tuple[float, float] = (3.0, 9.0),
) -> Iterator[BenchView]:
    """``n_views`` renders, each with ``markers_per_view`` markers in separate image columns at
    independent uniform distances and tilts; noise 2-3 grey levels, blur 0.4-1.0 px, gain 0.6-1.1.

    ``motion_blur_share`` (0-1) of the views, spread evenly over the sequence (views ``k`` where
    ``floor((k + 1) * share)`` steps up), also get a linear motion blur of uniform random length in
    ``motion_blur_range_px`` and uniform random direction. Those draws come from their own generator, so
    poses, lighting and noise are the same for every share, and share 0 gives the renders of before.
    """
    if not 0.0 <= motion_blur_share <= 1.0:
        raise InputError(f"motion_blur_share must be within 0-1, got {motion_blur_share!r}")
    rng = np.random.default_rng([seed, 11])
    blur_rng = np.random.default_rng([seed, 13])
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
        length = float(blur_rng.uniform(*motion_blur_range_px))
        angle = float(blur_rng.uniform(0.0, np.pi))  # the streak is symmetric: 0-pi covers every direction
        if np.floor((k + 1) * motion_blur_share + 1e-9) <= np.floor(k * motion_blur_share + 1e-9):
            length = 0.0
        imaging = Imaging(
            gain=float(rng.uniform(0.6, 1.1)),
            gradient=(float(rng.uniform(-0.3, 0.3)), float(rng.uniform(-0.2, 0.2))),
            blur_sigma_px=float(rng.uniform(0.4, 1.0)),
            noise_sigma=float(rng.uniform(2.0, 3.0)),
            shot_noise=0.15,
            motion_blur_px=length,
            motion_blur_angle_rad=angle if length else 0.0,
        )
        res = renderer.render(placements, bg, imaging, np.random.default_rng([seed, k]))
        yield BenchView(res.image, res.truth, length)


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


def crowd_camera(width: int = 1280, height: int = 720, f: float = 900.0) -> CameraModel:
    """1280x720, f = 900 px (a 71 deg wide-angle view), mild barrel distortion: the crowd bench's camera."""
    return CameraModel.from_intrinsics(f, f, (width - 1) / 2, (height - 1) / 2, width, height,
                                       [-0.06, 0.015, 0.0, 0.0, 0.0])


def _grown_quad(quad: NDArray, margin_px: float) -> NDArray[np.float32]:
    """``quad`` (4, 2) with every vertex pushed ``margin_px`` further from the centroid (convex: a margin
    of at least ``margin_px * sin(half the corner angle)`` all round)."""
    c = quad.mean(axis=0)
    d = quad - c
    return (quad + margin_px * d / np.linalg.norm(d, axis=1, keepdims=True)).astype(np.float32)


def _crowd_placements(
    rng: np.random.Generator,
    camera: CameraModel,
    targets: list[PlanarTarget],
    grid: tuple[int, int],
    side_range_px: tuple[float, float],
    max_tilt_rad: float,
    margin_px: float,
    attempts: int = 60,
) -> list[Placement]:
    """One pose per target on a jittered ``grid`` (cols, rows) of image cells, each kept only when all 4
    sides of its projected black square are within ``side_range_px``, its whole printed square (quiet zone
    included) lies inside the image and does not come within ~``margin_px`` of one placed before."""
    cols, rows = grid
    w, h = camera.size
    cw, ch = w / cols, h / rows
    cells = rng.choice(cols * rows, size=len(targets), replace=False)
    lo, hi = side_range_px
    placed: list[Placement] = []
    outlines: list[NDArray[np.float32]] = []
    for target, cell in zip(targets, cells):
        cu, cv = (cell % cols + 0.5) * cw, (cell // cols + 0.5) * ch
        for _ in range(attempts):
            uv = np.array([[cu + rng.uniform(-0.3, 0.3) * cw, cv + rng.uniform(-0.3, 0.3) * ch]])
            x, y = camera.normalize(uv)[0]
            tilt = rng.uniform(0.0, max_tilt_rad)
            # The long side is about f L / z; the foreshortened one about cos(tilt) of it.
            side = rng.uniform(min(max(lo / max(np.cos(tilt), 1e-3), lo), hi), hi)
            assert target.marker_length_m is not None  # marker targets
            dist = camera.fx * float(target.marker_length_m) / side * float(np.sqrt(1 + x * x + y * y))
            T = random_marker_pose(rng, dist, tilt, (float(x), float(y)))
            corners = camera.project(T.apply(target.keypoints_m))
            sides = np.linalg.norm(corners - np.roll(corners, -1, axis=0), axis=1)
            if sides.min() < lo or sides.max() > hi:
                continue
            outline = _grown_quad(camera.project(T.apply(target.outline_m(1))), margin_px)
            if outline[:, 0].min() < 1 or outline[:, 1].min() < 1 or outline[:, 0].max() > w - 2 or \
                    outline[:, 1].max() > h - 2:
                continue
            if any(cv2.intersectConvexConvex(outline, o)[0] > 0 for o in outlines):
                continue
            placed.append(Placement(target, T))
            outlines.append(outline)
            break
    return placed


def crowd_views(
    n_views: int,
    seed: int = 0,
    dictionary: str = "apriltag_36h11",
    camera: CameraModel | None = None,
    n_markers: int = 36,
    distinct_ids: int = 12,
    side_range_px: tuple[float, float] = (15.0, 40.0),
    max_tilt_deg: float = 60.0,
    marker_length_m: float = 0.05,
    grid: tuple[int, int] = (10, 6),
    margin_px: float = 4.0,
    supersample: int = 3,
) -> Iterator[BenchView]:
    """``n_views`` renders of a crowd of small markers (e.g. tags on parcels across a warehouse floor).

    Each view: about ``n_markers`` markers (a marker is dropped only when no pose fitting its cell was
    found) with apparent sides of ``side_range_px`` pixels (every side of the projected black square),
    tilted 0-``max_tilt_deg`` away from the line of sight, on a jittered ``grid`` of cells (cols, rows),
    never overlapping (their printed squares, quiet zone included, stay ~``margin_px`` apart). Their ids
    are drawn with repetition from ``distinct_ids`` ids of ``dictionary``, so several physical markers
    share an id. Lighting is uneven: gain 0.7-1.0, a strong linear ramp (+-0.5-0.8 across the width,
    +-0.3-0.5 down the height) and an off-centre vignette (0.3-0.45) that darkens one side; noise 2-4 grey
    levels plus shot noise, optical blur 0.5-0.9 px, the cluttered backdrop. Default camera:
    :func:`crowd_camera`. Fixed seeds: the same arguments give the same images.
    """
    from robosight.markers import get_dictionary

    camera = camera or crowd_camera()
    if distinct_ids < 1 or n_markers < 1 or n_markers > grid[0] * grid[1]:
        raise InputError(f"crowd_views needs 1 <= n_markers <= {grid[0] * grid[1]} grid cells and distinct_ids >= 1")
    n_dict = get_dictionary(dictionary).bytesList.shape[0]
    rng = np.random.default_rng([seed, 17])
    renderer = Renderer(camera, supersample)
    bg = cluttered_background(camera.size, seed)
    pool = rng.choice(n_dict, size=min(distinct_ids, n_dict), replace=False)
    targets_by_id = {int(i): marker_target(dictionary, int(i), marker_length_m) for i in pool}
    for k in range(n_views):
        ids = pool[rng.integers(0, len(pool), n_markers)]
        targets = [targets_by_id[int(i)] for i in ids]
        placements = _crowd_placements(rng, camera, targets, grid, side_range_px, np.radians(max_tilt_deg),
                                       margin_px)
        sign = rng.choice([-1.0, 1.0], 2)
        imaging = Imaging(
            gain=float(rng.uniform(0.7, 1.0)),
            gradient=(float(sign[0] * rng.uniform(0.5, 0.8)), float(sign[1] * rng.uniform(0.3, 0.5))),
            vignette=float(rng.uniform(0.3, 0.45)),
            vignette_centre=(float(rng.uniform(0.2, 0.8)), float(rng.uniform(0.2, 0.8))),
            blur_sigma_px=float(rng.uniform(0.5, 0.9)),
            noise_sigma=float(rng.uniform(2.0, 4.0)),
            shot_noise=0.15,
        )
        res = renderer.render(placements, bg, imaging, np.random.default_rng([seed, 17, k]))
        yield BenchView(res.image, res.truth)


#: Lines of sight (normalised image coordinates) of the video-speed bench's markers, used in this order.
_VIDEO_DIRECTIONS = ((0.0, 0.0), (-0.3, -0.2), (0.3, 0.2), (0.3, -0.2), (-0.3, 0.2))


def video_speed_scenes(
    n_frames: int = 200,
    seed: int = 0,
    dictionary: str = "apriltag_36h11",
    counts: tuple[int, ...] = (1, 2, 3, 4, 5),
    marker_length_m: float = 0.05,
    fps: float = 30.0,
) -> list[MarkerScene]:
    """640x480 videos (:func:`bench_camera`, f = 600 px) for the video-mode speed bench: one sequence
    per entry of ``counts`` with that many moving ``marker_length_m`` markers (1-5), ``n_frames`` frames
    in all (split evenly, the last sequence takes the remainder) at ``fps``.

    Each marker sweeps 0.7-1.3 m and 0-45 deg tilt, spins and drifts across the image (wobble 0.05 in
    normalised coordinates, ~1-2 px per frame); lighting, blur (0.4-1.0 px) and noise (2.5 grey levels
    plus shot noise) are :meth:`MarkerScene.imaging`'s. Returns a list of
    :class:`~robosight.synth.scenes.MarkerScene`.
    """
    if not counts or min(counts) < 1 or max(counts) > len(_VIDEO_DIRECTIONS):
        raise InputError(f"counts must be within 1-{len(_VIDEO_DIRECTIONS)} markers per sequence")
    if n_frames < len(counts):
        raise InputError(f"n_frames must be >= {len(counts)} (one per sequence), got {n_frames}")
    camera = bench_camera()
    per = n_frames // len(counts)
    scenes = []
    for s, count in enumerate(counts):
        rng = np.random.default_rng([seed, 23, s])
        markers = []
        for j in range(count):
            motion = MarkerMotion(
                direction=_VIDEO_DIRECTIONS[j], distance_range_m=(0.7, 1.3),
                distance_period_s=float(rng.uniform(3, 6)), distance_phase=float(rng.uniform(0, 2 * np.pi)),
                tilt_max_rad=np.radians(45.0), tilt_period_s=float(rng.uniform(3, 6)),
                tilt_phase=float(rng.uniform(0, 2 * np.pi)), tilt_axis_rate=float(rng.uniform(-0.5, 0.5)),
                spin_rate=float(rng.uniform(-0.6, 0.6)), spin_phase=float(rng.uniform(0, 2 * np.pi)),
                wobble=0.05, wobble_period_s=float(rng.uniform(3, 5)),
            )
            markers.append((marker_target(dictionary, 3 + 7 * j, marker_length_m), motion))
        frames = per if s < len(counts) - 1 else n_frames - per * (len(counts) - 1)
        scenes.append(MarkerScene(camera=camera, dictionary=dictionary, marker_length_m=marker_length_m,
                                  markers=markers, fps=fps, n_frames=frames, seed=seed * 100 + s, occluder=None))
    return scenes
