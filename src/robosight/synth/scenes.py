"""Synthetic scenes with ground truth: the marker scene behind ``robosight demo``, tests and benches."""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from robosight.camera import CameraModel
from robosight.geometry import Transform
from robosight.synth.render import Imaging, Placement, Renderer, RenderResult
from robosight.synth.targets import PlanarTarget, flat_target, marker_target


def demo_camera() -> CameraModel:
    """640x480, f = 600 px, principal point near the centre, mild barrel distortion (5 coefficients)."""
    return CameraModel.from_intrinsics(
        600.0, 600.0, 319.5, 239.5, 640, 480, dist=[-0.08, 0.02, 0.0005, -0.0003, 0.0]
    )


def facing_rotation(position_cam: NDArray) -> NDArray:
    """Rotation of a target at ``position_cam`` whose face (+z) points back at the camera, x roughly
    along the camera's x and y roughly up (against the camera's y)."""
    z = -np.asarray(position_cam, dtype=np.float64)
    z /= np.linalg.norm(z)
    x = np.array([1.0, 0.0, 0.0]) - z[0] * z
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.column_stack([x, y, z])


def _axis_angle(axis: ArrayLike, angle: float) -> NDArray:
    return cv2.Rodrigues(np.asarray(axis, dtype=np.float64) * angle)[0]


def viewed_pose(direction: tuple[float, float], distance_m: float, tilt_rad: float = 0.0,
                tilt_axis_rad: float = 0.0, spin_rad: float = 0.0) -> Transform:
    """``T_cam_target`` of a target ``distance_m`` away along ``direction`` (normalised image coordinates),
    first facing the camera, then tilted by ``tilt_rad`` about the in-plane axis at ``tilt_axis_rad`` (so
    ``tilt_rad`` is the angle between its normal and the line of sight) and spun ``spin_rad`` in-plane."""
    d = np.array([direction[0], direction[1], 1.0])
    p = distance_m * d / np.linalg.norm(d)
    r = facing_rotation(p) @ _axis_angle([np.cos(tilt_axis_rad), np.sin(tilt_axis_rad), 0.0], tilt_rad) @ \
        _axis_angle([0.0, 0.0, 1.0], spin_rad)
    return Transform.from_rt(r, p, "cam", "target")


@dataclass(frozen=True)
class MarkerMotion:
    """Smooth motion of one marker: its line of sight ``direction`` (normalised image coordinates)
    wobbles; its distance and tilt sweep sinusoidally between the given limits; it spins in-plane."""

    direction: tuple[float, float]
    distance_range_m: tuple[float, float]
    distance_period_s: float
    distance_phase: float
    tilt_max_rad: float
    tilt_period_s: float
    tilt_phase: float
    tilt_axis_rate: float  # rad/s at which the tilt axis turns in the marker plane
    spin_rate: float  # rad/s in-plane rotation
    spin_phase: float
    wobble: float = 0.02
    wobble_period_s: float = 7.0

    def pose(self, t: float) -> Transform:
        lo, hi = self.distance_range_m
        dist = lo + (hi - lo) * 0.5 * (1 - np.cos(2 * np.pi * t / self.distance_period_s + self.distance_phase))
        a = 2 * np.pi * t / self.wobble_period_s + self.distance_phase
        d = (self.direction[0] + self.wobble * np.cos(a), self.direction[1] + self.wobble * np.sin(a))
        tilt = self.tilt_max_rad * 0.5 * (1 - np.cos(2 * np.pi * t / self.tilt_period_s + self.tilt_phase))
        return viewed_pose(d, dist, tilt, self.tilt_axis_rate * t + self.tilt_phase,
                           self.spin_phase + self.spin_rate * t)


@dataclass
class MarkerScene:
    """Markers moving in front of a static, cluttered background, plus an occluding card.

    ``frame(i)`` renders frame ``i`` (deterministic for a given ``seed``) with its ground truth.
    """

    camera: CameraModel
    dictionary: str
    marker_length_m: float
    markers: list[tuple[PlanarTarget, MarkerMotion]]
    fps: float
    n_frames: int
    seed: int = 0
    occluder: PlanarTarget | None = None
    occlusion_window_s: tuple[float, float] = (4.0, 5.5)
    occluded_direction: tuple[float, float] = (-0.27, -0.19)
    supersample: int = 4
    _renderer: Renderer | None = field(default=None, repr=False)
    _background: NDArray | None = field(default=None, repr=False)

    @property
    def renderer(self) -> Renderer:
        if self._renderer is None:
            self._renderer = Renderer(self.camera, self.supersample)
        return self._renderer

    @property
    def background(self) -> NDArray:
        if self._background is None:
            self._background = cluttered_background(self.camera.size, self.seed)
        return self._background

    def placements(self, t: float) -> list[Placement]:
        out = [Placement(target, motion.pose(t)) for target, motion in self.markers]
        if self.occluder is not None:
            t0, t1 = self.occlusion_window_s
            if t0 <= t <= t1:
                # A card 0.25 m from the camera sweeps across the line of sight of one marker.
                s = (t - t0) / (t1 - t0)
                dx, dy = self.occluded_direction
                x = dx - 0.2 + 0.4 * s
                z = 0.25
                p = np.array([x * z, dy * z, z])
                out.append(Placement(self.occluder, Transform.from_rt(facing_rotation(p), p, "cam", "target")))
        return out

    def imaging(self, t: float) -> Imaging:
        """Lighting dims and brightens (gain 0.55-1.15) with a moving illumination ramp; optical blur
        varies 0.4-1.0 px; sensor noise 2.5 grey levels plus shot noise."""
        return Imaging(
            gain=0.85 + 0.30 * np.sin(2 * np.pi * t / 9.0),
            gradient=(0.3 * np.cos(2 * np.pi * t / 11.0), 0.2 * np.sin(2 * np.pi * t / 13.0)),
            blur_sigma_px=0.7 + 0.3 * np.sin(2 * np.pi * t / 5.0),
            noise_sigma=2.5,
            shot_noise=0.15,
        )

    def frame(self, index: int) -> tuple[float, RenderResult]:
        t = index / self.fps
        rng = np.random.default_rng([self.seed, index])
        res = self.renderer.render(self.placements(t), self.background, self.imaging(t), rng)
        return t, res


def cluttered_background(size: tuple[int, int], seed: int = 0) -> NDArray[np.float32]:
    """A grey, low-contrast, cluttered backdrop (smooth blobs, a few dark bars and boxes)."""
    w, h = size
    rng = np.random.default_rng([seed, 99])
    bg = cv2.GaussianBlur(rng.normal(0, 1, (h, w)).astype(np.float32), (0, 0), 25)
    bg = 120 + 35 * bg / (np.abs(bg).max() + 1e-6)
    for _ in range(12):
        x0, y0 = int(rng.integers(0, w)), int(rng.integers(0, h))
        x1, y1 = x0 + int(rng.integers(10, 120)), y0 + int(rng.integers(5, 80))
        level = float(rng.uniform(40, 200))
        if rng.random() < 0.5:
            cv2.rectangle(bg, (x0, y0), (x1, y1), level, -1)
        else:
            cv2.line(bg, (x0, y0), (x1, y1), level, int(rng.integers(1, 4)))
    return cv2.GaussianBlur(bg, (0, 0), 1.0)


def demo_scene(duration_s: float = 10.0, fps: float = 30.0, seed: int = 0) -> MarkerScene:
    """The ``robosight demo`` scene: 5 markers (5 cm, DICT_6X6_250) sweeping 0.3-2 m and 0-65 deg tilt,
    spinning in-plane, one of them crossed by a card between t = 4.0 s and 5.5 s."""
    ids = [3, 17, 42, 101, 230]
    directions = [(-0.27, -0.19), (0.27, -0.19), (-0.27, 0.19), (0.27, 0.19), (0.0, 0.0)]
    periods = [10.0, 7.0, 8.5, 6.0, 9.0]
    rng = np.random.default_rng([seed, 7])
    markers = []
    for mid, d, period in zip(ids, directions, periods):
        motion = MarkerMotion(
            direction=d,
            distance_range_m=(0.3, 2.0),
            distance_period_s=period,
            distance_phase=float(rng.uniform(0, 2 * np.pi)),
            tilt_max_rad=np.radians(65.0),
            tilt_period_s=float(rng.uniform(3.0, 6.0)),
            tilt_phase=float(rng.uniform(0, 2 * np.pi)),
            tilt_axis_rate=float(rng.uniform(-0.6, 0.6)),
            spin_rate=float(rng.uniform(-0.8, 0.8)),
            spin_phase=float(rng.uniform(0, 2 * np.pi)),
        )
        markers.append((marker_target("6x6_250", mid, 0.05), motion))
    return MarkerScene(
        camera=demo_camera(),
        dictionary="6x6_250",
        marker_length_m=0.05,
        markers=markers,
        fps=fps,
        n_frames=int(round(duration_s * fps)),
        seed=seed,
        occluder=flat_target("occluder", 0.02, 0.06, level=90, seed=seed),
    )
