"""Synthetic RGB-D frames of boxes in front of a wall, with exact ground truth and a realistic depth sensor.

An analytic ray caster: one ray through the centre of every pixel (no anti-aliasing), traced through
the lens of a :class:`~robosight.camera.CameraModel` (distortion included, via
:meth:`CameraModel.pixel_centre_xy`; exact in float64 for a pinhole camera), intersected with oriented
cuboids and a background plane. The nearest hit wins (a z-buffer), so objects may occlude each other
and every per-object truth (mask, box, visible fraction) describes what is really visible.

Frames: the camera frame is x right, y down, z forward; metres; ``depth`` is along z (not along the ray);
``0`` = no reading. Boxes ``xyxy`` follow :class:`~robosight.detect.Detections` (pixel *edges*: a
mask covering columns 10..19 has ``x1 = 10, x2 = 20``).

The depth sensor model (all optional, seeded by an explicit ``numpy.random.Generator``):

* **flying pixels** - at a depth step, a share of the pixels on either side read a mix of the two depths
  (what ToF and stereo sensors report where a pixel's footprint straddles an edge);
* **noise** - Gaussian, zero-mean, ``sigma(z) = base_sigma_m + quadratic_per_m * z**2`` (stereo and ToF
  error grows roughly with the square of the distance);
* **holes** - a share of the pixels that would have a reading read ``0`` instead, part in blobs (specular
  or dark patches, occlusion shadows) and the rest as scattered single pixels.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from robosight.camera import CameraModel
from robosight.errors import InputError
from robosight.geometry import Transform

if TYPE_CHECKING:
    from robosight.detect.detections import Detections

#: Direction towards the light, camera frame: above, left of and behind the camera.
LIGHT_DIR_CAM = np.array([-0.3, -0.5, -1.0]) / np.linalg.norm([-0.3, -0.5, -1.0])
_AMBIENT = 0.25
#: A depth step counts as an edge (for flying pixels) above this many metres plus this share of the depth.
_EDGE_STEP_M = 0.03
_EDGE_STEP_REL = 0.02


@dataclass(frozen=True)
class Cuboid:
    """An oriented box: ``T_cam_obj`` puts its centre and axes in the camera frame; ``size_m`` =
    ``(sx, sy, sz)`` edge lengths along its own x, y, z axes (metres); ``colour_bgr`` 0-255."""

    T_cam_obj: Transform
    size_m: tuple[float, float, float]
    class_id: int = 0
    colour_bgr: tuple[int, int, int] = (40, 140, 220)

    def __post_init__(self) -> None:
        if not isinstance(self.T_cam_obj, Transform):
            raise InputError(
                f"Cuboid.T_cam_obj must be a robosight Transform, got {type(self.T_cam_obj).__name__}"
            )
        size = np.asarray(self.size_m, dtype=np.float64).reshape(-1)
        if size.shape != (3,) or not np.all(np.isfinite(size)) or np.any(size <= 0):
            raise InputError(f"Cuboid.size_m must be 3 positive edge lengths in metres, got {self.size_m!r}")
        colour = np.asarray(self.colour_bgr).reshape(-1)
        if colour.shape != (3,) or np.any(colour < 0) or np.any(colour > 255):
            raise InputError(f"Cuboid.colour_bgr must be 3 values in 0..255, got {self.colour_bgr!r}")
        object.__setattr__(self, "size_m", tuple(float(s) for s in size))
        object.__setattr__(self, "colour_bgr", tuple(int(c) for c in colour))
        object.__setattr__(self, "class_id", int(self.class_id))

    @property
    def centre_cam(self) -> NDArray[np.float64]:
        """Centre (3,) in the camera frame, metres."""
        return self.T_cam_obj.translation.copy()

    def corners_cam(self) -> NDArray[np.float64]:
        """The 8 corners (8, 3) in the camera frame, metres."""
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64)
        return self.T_cam_obj.apply(signs * (np.asarray(self.size_m) / 2))


@dataclass(frozen=True)
class DepthNoise:
    """Zero-mean Gaussian depth noise with ``sigma(z) = base_sigma_m + quadratic_per_m * z**2`` metres
    (defaults: 1 mm + 2 mm/m² · z², i.e. 1.5 mm at 0.5 m, 9 mm at 2 m, 19 mm at 3 m)."""

    base_sigma_m: float = 0.001
    quadratic_per_m: float = 0.002

    def __post_init__(self) -> None:
        for name in ("base_sigma_m", "quadratic_per_m"):
            v = getattr(self, name)
            if not np.isfinite(v) or v < 0:
                raise InputError(f"DepthNoise.{name} must be finite and >= 0, got {v!r}")

    def sigma_m(self, z: ArrayLike) -> NDArray[np.float64]:
        """Standard deviation (metres) at depth ``z`` (metres)."""
        z = np.asarray(z, dtype=np.float64)
        return self.base_sigma_m + self.quadratic_per_m * z * z


@dataclass(frozen=True, eq=False)
class RgbdFrame:
    """One rendered RGB-D frame and the exact truth of its N objects (rows in the order of ``objects``).

    - ``image`` (H, W, 3) uint8 BGR; ``depth`` (H, W) float32 metres along z as the sensor reads it
      (0 = no reading); ``depth_true`` the same without any sensor effect; ``instance`` (H, W) int32:
      the object index seen at each pixel, -1 for background or nothing;
    - ``mask`` (N, H, W) bool: pixels where the object is *visible* (``instance == i``);
    - ``xyxy`` (N, 4) float32: bounding box of the visible mask, pixel edges (all 0 if not visible);
    - ``centre_cam`` (N, 3): cuboid centres; ``size_m`` (N, 3); ``T_cam_obj``: the poses;
    - ``surface_cam`` (N, 3): **the first point where the ray through the centre of the visible-mask box
      (``xyxy``) meets the object's cuboid** (other objects ignored, so an occluded centre still gives the
      object's own surface); NaN when the object is not visible or that ray misses its cuboid;
    - ``visible_px`` (N,): visible pixel count; ``visible_fraction`` (N,): visible share of the pixels
      the object would cover alone.
    """

    camera: CameraModel
    image: NDArray[np.uint8]
    depth: NDArray[np.float32]
    depth_true: NDArray[np.float32]
    instance: NDArray[np.int32]
    objects: tuple[Cuboid, ...]
    xyxy: NDArray[np.float32]
    mask: NDArray[np.bool_]
    class_id: NDArray[np.int32]
    centre_cam: NDArray[np.float64]
    surface_cam: NDArray[np.float64]
    T_cam_obj: tuple[Transform, ...]
    size_m: NDArray[np.float64]
    visible_px: NDArray[np.int64]
    visible_fraction: NDArray[np.float64]
    background_depth_m: float | None

    def __len__(self) -> int:
        return len(self.objects)

    def detections(self, *, with_mask: bool = True, min_visible_px: int = 1) -> Detections:
        """The truth as a :class:`~robosight.detect.Detections` (confidence 1) for the objects with at
        least ``min_visible_px`` visible pixels; ``data['object_index']`` maps rows back to ``objects``."""
        from robosight.detect.detections import Detections

        keep = np.flatnonzero(self.visible_px >= max(int(min_visible_px), 1))
        return Detections(
            xyxy=self.xyxy[keep],
            confidence=np.ones(len(keep), np.float32),
            class_id=self.class_id[keep],
            mask=self.mask[keep] if with_mask else None,
            data={"object_index": keep.astype(np.int64)},
        )


# ------------------------------------------------------------------------------------------------------
# ray casting


def ray_cuboid(rays_cam: ArrayLike, cuboid: Cuboid) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    """First intersection of camera rays (M, 3) (from the camera centre, z component 1) with ``cuboid``.

    Returns ``(t, face)``: ``t`` (M,) such that the hit point is ``t * ray`` (so ``t`` is the depth along
    z when ray z = 1), ``inf`` where the ray misses or the camera is inside the box; ``face`` (M,) in
    0..5 = ``2 * axis + (1 if the face is on the +axis side)``, -1 on a miss. Slab method, float64.
    """
    r = np.asarray(rays_cam, dtype=np.float64).reshape(-1, 3)
    R = cuboid.T_cam_obj.rotation
    half = np.asarray(cuboid.size_m) / 2
    o = -(R.T @ cuboid.T_cam_obj.translation)  # camera centre in the object frame
    d = r @ R  # ray directions in the object frame (R^T r, row-wise)
    d = np.where(d == 0.0, 1e-300, d)  # avoid 0 * inf on a slab boundary; gives +-huge t instead
    inv = 1.0 / d
    t1 = (-half - o) * inv
    t2 = (half - o) * inv
    tmin = np.minimum(t1, t2)
    tmax = np.maximum(t1, t2)
    axis = np.argmax(tmin, axis=1)
    t_near = np.take_along_axis(tmin, axis[:, None], axis=1)[:, 0]
    t_far = tmax.min(axis=1)
    hit = (t_near <= t_far) & (t_near > 0)
    d_axis = np.take_along_axis(d, axis[:, None], axis=1)[:, 0]
    face = 2 * axis + (d_axis < 0)  # moving towards -axis: entered through the +axis face
    return np.where(hit, t_near, np.inf), np.where(hit, face, -1).astype(np.intp)


def _candidate_rays(
    x_rays: NDArray[np.float64], y_rays: NDArray[np.float64], cuboid: Cuboid
) -> NDArray[np.intp]:
    """Indices of the rays that can hit ``cuboid``: inside the bounding box of its corners in normalised
    image coordinates (exact: rays with z = 1 are a pinhole projection), or all rays when a corner is not
    in front of the camera."""
    c = cuboid.corners_cam()
    if np.any(c[:, 2] <= 1e-9):
        return np.arange(len(x_rays))
    x, y = c[:, 0] / c[:, 2], c[:, 1] / c[:, 2]
    eps = 1e-9
    in_x = (x_rays >= x.min() - eps) & (x_rays <= x.max() + eps)
    in_x &= y_rays >= y.min() - eps
    in_x &= y_rays <= y.max() + eps
    return np.flatnonzero(in_x)


def _face_normals_cam(cuboid: Cuboid) -> NDArray[np.float64]:
    """Outward normals (6, 3) of faces 0..5 (see :func:`ray_cuboid`) in the camera frame."""
    R = cuboid.T_cam_obj.rotation
    return np.stack([s * R[:, a] for a in range(3) for s in (-1.0, 1.0)])


def _background(
    x: NDArray[np.float64], y: NDArray[np.float64], depth_m: float | None, tilt_rad: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """(t (M,), normal towards the camera (3,), in-plane coordinates a, b (M,) each) of the background
    plane for the rays (x, y, 1)."""
    m = len(x)
    if depth_m is None:
        return np.full(m, np.inf), np.array([0.0, 0.0, -1.0]), np.zeros(m), np.zeros(m)
    s, c = np.sin(tilt_rad), np.cos(tilt_rad)
    # Plane n . p = depth_m * c with n = (0, s, c), through (0, 0, depth_m).
    denom = s * y + c
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(denom > 1e-9, depth_m * c / denom, np.inf)
    t0 = np.where(np.isfinite(t), t, 0.0)
    # In-plane coordinates: along the camera x axis, and along (0, c, -s).
    a = x * t0
    b = (y * t0) * c - (t0 - depth_m) * s
    return t, -np.array([0.0, s, c]), a, b


def _lambert(normals: NDArray[np.float64]) -> NDArray[np.float64]:
    return _AMBIENT + (1.0 - _AMBIENT) * np.clip(normals @ LIGHT_DIR_CAM, 0.0, None)


# ------------------------------------------------------------------------------------------------------
# depth sensor effects


def _flying_pixels(z: NDArray[np.float64], share: float, rng: np.random.Generator) -> NDArray[np.float64]:
    """Replace ``share`` of the pixels next to a depth step by a random mix of the two depths."""
    pad = np.pad(z, 1, mode="edge")
    biggest = np.zeros_like(z)
    other = z.copy()  # the depth across the biggest step
    for nb in (pad[:-2, 1:-1], pad[2:, 1:-1], pad[1:-1, :-2], pad[1:-1, 2:]):
        step = np.abs(nb - z)
        step[nb <= 0] = 0.0
        better = step > biggest
        biggest[better] = step[better]
        other[better] = nb[better]
    edge = (z > 0) & (biggest > _EDGE_STEP_M + _EDGE_STEP_REL * z)
    idx = np.flatnonzero(edge)
    idx = idx[rng.random(len(idx)) < share]
    out = z.copy()
    flat, far = out.ravel(), other.ravel()
    flat[idx] += rng.random(len(idx)) * (far[idx] - flat[idx])
    return out


def _hole_mask(
    valid: NDArray[np.bool_], fraction: float, blob_share: float, rng: np.random.Generator
) -> NDArray[np.bool_]:
    """``round(fraction * valid.sum())`` of the valid pixels: ``blob_share`` of them in smooth blobs (the
    top quantile of blurred noise), the rest scattered single pixels."""
    n_valid = int(valid.sum())
    n_holes = int(round(fraction * n_valid))
    holes = np.zeros(valid.shape, dtype=bool)
    if n_holes == 0:
        return holes
    n_blob = int(round(blob_share * n_holes))
    if n_blob > 0:
        field = cv2.GaussianBlur(rng.standard_normal(valid.shape).astype(np.float32), (0, 0), 4.0)
        vals = field[valid]
        # The n_blob largest values among the valid pixels: exact count, blob-shaped.
        order = np.argpartition(-vals, n_blob - 1)[:n_blob]
        flat_valid = np.flatnonzero(valid)
        holes.ravel()[flat_valid[order]] = True
    rest = np.flatnonzero(valid & ~holes)
    n_single = min(n_holes - int(holes.sum()), len(rest))
    if n_single > 0:
        holes.ravel()[rng.choice(rest, size=n_single, replace=False)] = True
    return holes


# ------------------------------------------------------------------------------------------------------
# rendering


def render_rgbd(  # noqa: C901
    camera: CameraModel,
    objects: list[Cuboid] | tuple[Cuboid, ...],
    background_depth_m: float | None,
    *,
    background_tilt_rad: float = 0.0,
    holes: float = 0.0,
    hole_blob_share: float = 0.5,
    depth_noise: DepthNoise | None = None,
    flying_pixels: float = 0.0,
    image_noise: float = 0.0,
    max_range_m: float = 10.0,
    rng: np.random.Generator | None = None,
) -> RgbdFrame:
    """Render ``objects`` in front of a textured background plane through ``camera``.

    - ``background_depth_m``: the plane passes through ``(0, 0, background_depth_m)``; fronto-parallel
      when ``background_tilt_rad = 0``, else tilted about the camera x axis so that its depth is
      ``background_depth_m / (1 + tan(tilt) * y/z)`` (positive tilt: farther towards the top of the image,
      like a table seen from above). ``None``: no background (no reading there).
    - ``holes``: share (0..1) of the pixels with a reading that read 0 instead, ``hole_blob_share`` of
      them in blobs; ``depth_noise``: see :class:`DepthNoise`; ``flying_pixels``: share (0..1) of the
      pixels at depth steps (> 3 cm + 2 % of the depth) that read a random mix of the two depths;
      ``image_noise``: Gaussian grey-level sigma added to the BGR image.
    - readings beyond ``max_range_m`` are 0 (no reading) and not drawn.

    Any random effect needs ``rng`` (a ``numpy.random.Generator``) so frames are reproducible; an
    object that contains the camera is not drawn. Raises :class:`InputError` on bad arguments.
    """
    if not isinstance(camera, CameraModel):
        raise InputError(f"camera must be a robosight CameraModel, got {type(camera).__name__}")
    objs = tuple(objects)
    for o in objs:
        if not isinstance(o, Cuboid):
            raise InputError(f"objects must be Cuboid instances, got {type(o).__name__}")
    if background_depth_m is not None and not (np.isfinite(background_depth_m) and background_depth_m > 0):
        raise InputError(f"background_depth_m must be > 0 metres or None, got {background_depth_m!r}")
    if not (np.isfinite(background_tilt_rad) and abs(background_tilt_rad) < np.pi / 2):
        raise InputError(f"background_tilt_rad must be in (-pi/2, pi/2), got {background_tilt_rad!r}")
    for name, value in (
        ("holes", holes),
        ("hole_blob_share", hole_blob_share),
        ("flying_pixels", flying_pixels),
    ):
        if not (np.isfinite(value) and 0.0 <= value <= 1.0):
            raise InputError(f"{name} must be a share in [0, 1], got {value!r}")
    if not (np.isfinite(image_noise) and image_noise >= 0):
        raise InputError(f"image_noise must be >= 0 grey levels, got {image_noise!r}")
    if not (np.isfinite(max_range_m) and max_range_m > 0):
        raise InputError(f"max_range_m must be > 0 metres, got {max_range_m!r}")
    if depth_noise is not None and not isinstance(depth_noise, DepthNoise):
        raise InputError(f"depth_noise must be a DepthNoise or None, got {type(depth_noise).__name__}")
    random_effects = holes > 0 or depth_noise is not None or flying_pixels > 0 or image_noise > 0
    if random_effects and not isinstance(rng, np.random.Generator):
        raise InputError(
            "holes, noise and flying pixels need an explicit numpy Generator (rng) so frames are reproducible"
        )

    h, w = camera.height, camera.width
    # Rays (x, y, 1) through every pixel centre, row-major; x and y contiguous for the ray casts below.
    xy = camera.pixel_centre_xy()
    xr, yr = np.ascontiguousarray(xy[:, 0]), np.ascontiguousarray(xy[:, 1])
    m = len(xr)
    n = len(objs)

    best_t, bg_normal, bg_a, bg_b = _background(xr, yr, background_depth_m, background_tilt_rad)
    inst = np.full(m, -1, dtype=np.int32)
    face = np.full(m, -1, dtype=np.intp)
    alone_px = np.zeros(n, dtype=np.int64)
    for i, obj in enumerate(objs):
        cand = _candidate_rays(xr, yr, obj)
        t_i, f_i = ray_cuboid(np.column_stack([xr[cand], yr[cand], np.ones(len(cand))]), obj)
        hit = np.isfinite(t_i) & (t_i <= max_range_m)
        alone_px[i] = int(hit.sum())
        closer = hit & (t_i < best_t[cand])
        idx = cand[closer]
        best_t[idx] = t_i[closer]
        inst[idx] = i
        face[idx] = f_i[closer]
    seen = np.isfinite(best_t) & (best_t <= max_range_m)
    inst[~seen] = -1

    # Shading: Lambert per face (objects) and a low-contrast checker + smooth blotches (background).
    if background_depth_m is not None:
        cell = 0.1  # checker squares, metres on the plane
        checker = (np.floor(bg_a * (1 / cell)) + np.floor(bg_b * (1 / cell))).astype(np.int64) & 1
        level = ((140.0 + 20.0 * checker) * _lambert(bg_normal[None])[0]).astype(np.float32)
        level[~seen] = 0.0
        image = level[:, None] * np.array([0.92, 1.0, 1.05], dtype=np.float32)[None, :]
    else:
        image = np.zeros((m, 3), dtype=np.float32)
    for i, obj in enumerate(objs):
        sel = np.flatnonzero(inst == i)
        if not len(sel):
            continue
        shade = _lambert(_face_normals_cam(obj))[face[sel]]
        image[sel] = shade[:, None] * np.asarray(obj.colour_bgr, dtype=np.float64)[None, :]
    image = image.reshape(h, w, 3)
    if rng is not None and image_noise > 0:
        image += rng.standard_normal(image.shape, dtype=np.float32) * np.float32(image_noise)
    image_u8 = np.clip(np.rint(image), 0, 255).astype(np.uint8)

    z_true = np.where(seen, best_t, 0.0).reshape(h, w)
    z = z_true
    if rng is not None and flying_pixels > 0:
        z = _flying_pixels(z, flying_pixels, rng)
    if rng is not None and depth_noise is not None:
        valid = z > 0
        noisy = z + rng.standard_normal(z.shape) * depth_noise.sigma_m(z)
        z = np.where(valid, np.maximum(noisy, 1e-4), 0.0)
    if rng is not None and holes > 0:
        z = np.where(_hole_mask(z > 0, holes, hole_blob_share, rng), 0.0, z)

    instance = inst.reshape(h, w)
    masks = instance[None, :, :] == np.arange(n, dtype=np.int32)[:, None, None]
    xyxy = np.zeros((n, 4), dtype=np.float32)
    visible_px = masks.sum(axis=(1, 2)).astype(np.int64)
    surface = np.full((n, 3), np.nan)
    for i in np.flatnonzero(visible_px).tolist():
        cols = np.flatnonzero(masks[i].any(axis=0))
        rows = np.flatnonzero(masks[i].any(axis=1))
        xyxy[i] = (cols[0], rows[0], cols[-1] + 1, rows[-1] + 1)
        # Box centre in pixel-centre coordinates (Detections boxes are in pixel-edge coordinates).
        centre = np.array([[(xyxy[i, 0] + xyxy[i, 2]) / 2 - 0.5, (xyxy[i, 1] + xyxy[i, 3]) / 2 - 0.5]])
        ray = camera.unproject(centre)
        t, _ = ray_cuboid(ray, objs[i])
        if np.isfinite(t[0]):
            surface[i] = t[0] * ray[0]
    with np.errstate(divide="ignore", invalid="ignore"):
        visible_fraction = np.where(alone_px > 0, visible_px / np.maximum(alone_px, 1), 0.0)

    return RgbdFrame(
        camera=camera,
        image=image_u8,
        depth=z.astype(np.float32),
        depth_true=z_true.astype(np.float32),
        instance=instance,
        objects=objs,
        xyxy=xyxy,
        mask=masks,
        class_id=np.array([o.class_id for o in objs], dtype=np.int32),
        centre_cam=np.array([o.centre_cam for o in objs]).reshape(n, 3),
        surface_cam=surface,
        T_cam_obj=tuple(o.T_cam_obj for o in objs),
        size_m=np.array([o.size_m for o in objs], dtype=np.float64).reshape(n, 3),
        visible_px=visible_px,
        visible_fraction=visible_fraction.astype(np.float64),
        background_depth_m=None if background_depth_m is None else float(background_depth_m),
    )


def random_rgbd_scene(
    camera: CameraModel,
    n_objects: int,
    rng: np.random.Generator,
    *,
    distance_range: tuple[float, float] = (0.5, 3.0),
    size_range_m: tuple[float, float] = (0.05, 0.25),
    n_classes: int = 5,
    background_depth_m: float | None = None,
    holes: float = 0.1,
    depth_noise: DepthNoise | None = DepthNoise(),
    flying_pixels: float = 0.5,
    image_noise: float = 2.0,
    margin_px: float = 4.0,
    **render_kwargs: Any,
) -> RgbdFrame:
    """``n_objects`` random cuboids (centre depth z uniform in ``distance_range`` metres, edges uniform in
    ``size_range_m``, yaw uniform about the camera's y axis, i.e. turning about the image's vertical) that
    lie wholly inside the image (``margin_px`` from its border) and do not intersect in 3-D (bounding
    spheres apart); they may occlude each other in the image, the truth accounts for it. The wall is at
    ``background_depth_m`` (default: 1 m behind the far end of ``distance_range``). Depth effects as in
    :func:`render_rgbd` (defaults: 10 % holes, ``DepthNoise()``, half the edge pixels flying); extra
    keyword arguments go to :func:`render_rgbd`. Raises :class:`InputError` when the objects cannot be
    placed (too many or too large for the view).
    """
    if not isinstance(rng, np.random.Generator):
        raise InputError("rng must be a numpy.random.Generator (e.g. np.random.default_rng(seed))")
    if isinstance(n_objects, bool) or not isinstance(n_objects, (int, np.integer)) or n_objects < 0:
        raise InputError(f"n_objects must be an integer >= 0, got {n_objects!r}")
    z0, z1 = (float(v) for v in distance_range)
    s0, s1 = (float(v) for v in size_range_m)
    if not (0 < z0 <= z1 and np.isfinite(z1)):
        raise InputError(
            f"distance_range must be (near, far) metres with 0 < near <= far, got {distance_range!r}"
        )
    if not (0 < s0 <= s1 and np.isfinite(s1)):
        raise InputError(f"size_range_m must be (min, max) metres with 0 < min <= max, got {size_range_m!r}")
    if n_classes < 1:
        raise InputError(f"n_classes must be >= 1, got {n_classes!r}")
    bg = z1 + 1.0 if background_depth_m is None else float(background_depth_m)

    placed: list[Cuboid] = []
    spheres: list[tuple[NDArray[np.float64], float]] = []
    w, h = camera.size
    for _ in range(int(n_objects)):
        for _attempt in range(500):
            size = rng.uniform(s0, s1, 3)
            radius = float(np.linalg.norm(size) / 2)
            z = rng.uniform(z0, z1)
            uv = np.array([[rng.uniform(0, w - 1), rng.uniform(0, h - 1)]])
            centre = camera.unproject(uv, z)[0]
            if centre[2] - radius < 0.05 or centre[2] + radius >= bg:
                continue
            if any(np.linalg.norm(centre - c) < radius + r + 0.01 for c, r in spheres):
                continue
            rot = Rotation.from_euler("y", rng.uniform(-np.pi, np.pi)).as_matrix()
            colour = tuple(int(c) for c in rng.integers(40, 256, 3))
            obj = Cuboid(
                Transform.from_rt(rot, centre, "cam", "obj"),
                (float(size[0]), float(size[1]), float(size[2])),
                int(rng.integers(0, n_classes)),
                (colour[0], colour[1], colour[2]),
            )
            corners = camera.project(obj.corners_cam())
            if (
                corners[:, 0].min() < margin_px
                or corners[:, 1].min() < margin_px
                or corners[:, 0].max() > w - 1 - margin_px
                or corners[:, 1].max() > h - 1 - margin_px
            ):
                continue
            placed.append(obj)
            spheres.append((centre, radius))
            break
        else:
            raise InputError(
                f"could not place object {len(placed) + 1} of {n_objects} without overlap inside the view; "
                "ask for fewer or smaller objects or a wider distance_range"
            )
    return render_rgbd(
        camera,
        placed,
        bg,
        holes=holes,
        depth_noise=depth_noise,
        flying_pixels=flying_pixels,
        image_noise=image_noise,
        rng=rng,
        **render_kwargs,
    )
