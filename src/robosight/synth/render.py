"""Ray-traced rendering of planar targets through a :class:`CameraModel`, with exact ground truth.

Each output pixel is supersampled ``S x S`` times; every sample's ray is traced through the lens
(undistorted exactly by :meth:`CameraModel.normalized_grid`, interpolated between pixel centres),
intersected with the target plane, and the texture is sampled bilinearly there. The pixel is the mean of
its samples, so edges are area-weighted and unbiased under the pixel-centre convention. Ground-truth
keypoints are the analytic projection :meth:`CameraModel.project` of the same 3-D points.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.camera import CameraModel
from robosight.checks import as_bgr
from robosight.errors import InputError
from robosight.geometry import Transform
from robosight.markers.align import motion_blur_kernel
from robosight.synth.targets import PlanarTarget


@dataclass(frozen=True)
class Placement:
    """A target placed in the scene at ``T_cam_target`` (the target's pose in the camera frame)."""

    target: PlanarTarget
    T_cam_target: Transform


@dataclass(frozen=True)
class Imaging:
    """Sensor and lighting effects, applied after geometry, in this order: lighting, motion blur,
    optical blur, noise.

    ``gain`` scales all light; ``gradient`` = (gx, gy) adds a linear illumination ramp (fraction of the
    image width/height); ``vignette`` darkens the light by ``1 - vignette * r^2`` (floored at 0.05), ``r``
    the distance from ``vignette_centre`` (fractions of the image width and height; off-centre it makes a
    dark side or corner) in units of the image's half diagonal.

    ``motion_blur_px`` is the length in pixels of a linear motion-blur streak (the camera moving during
    the exposure) and ``motion_blur_angle_rad`` its direction in the image (0 = +u, pi/2 = +v). The
    whole canvas is convolved with a box along the streak that is centred on the pixel, so the ground
    truth (keypoints projected at the pose of mid-exposure) stays the analytic projection: edges widen
    by the streak's length but a symmetric kernel moves no 50 % crossing and no intensity centroid.

    ``blur_sigma_px`` is a Gaussian optical blur; ``noise_sigma`` is additive Gaussian sensor noise in
    grey levels (0-255); ``shot_noise`` scales signal-dependent noise ``sqrt(level)``.
    """

    gain: float = 1.0
    gradient: tuple[float, float] = (0.0, 0.0)
    blur_sigma_px: float = 0.0
    noise_sigma: float = 0.0
    shot_noise: float = 0.0
    motion_blur_px: float = 0.0
    motion_blur_angle_rad: float = 0.0
    vignette: float = 0.0
    vignette_centre: tuple[float, float] = (0.5, 0.5)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.motion_blur_px) and self.motion_blur_px >= 0):
            raise InputError(f"motion_blur_px must be a finite length >= 0 px, got {self.motion_blur_px!r}")
        if not np.isfinite(self.motion_blur_angle_rad):
            raise InputError("motion_blur_angle_rad must be finite (radians)")
        if not (np.isfinite(self.vignette) and 0 <= self.vignette <= 1):
            raise InputError(f"vignette must be within 0-1, got {self.vignette!r}")


@dataclass(frozen=True)
class TargetTruth:
    """Ground truth of one placed target in one rendered image."""

    name: str
    marker_id: int | None
    T_cam_target: Transform
    keypoints_px: NDArray[np.float64]  # (K, 2) distorted pixels, analytic
    visible_fraction: float  # share of the target's rendered area not hidden by nearer targets
    in_view: bool  # every keypoint is inside the image
    distance_m: float  # |t| of T_cam_target
    tilt_rad: float  # angle between the target normal and the line of sight to its centre

    @property
    def min_side_px(self) -> float:
        """Shortest side of the keypoint polygon in pixels (for quads such as marker corners)."""
        k = self.keypoints_px
        if len(k) < 2:
            return 0.0
        return float(np.min(np.linalg.norm(k - np.roll(k, -1, axis=0), axis=1)))


@dataclass(frozen=True)
class RenderResult:
    image: NDArray[Any]  # (H, W, 3) uint8 BGR
    truth: tuple[TargetTruth, ...]


class Renderer:
    """Renders :class:`Placement` lists through one camera. Holds the per-camera ray table (cached)."""

    def __init__(self, camera: CameraModel, supersample: int = 4) -> None:
        if supersample < 1:
            raise InputError("supersample must be >= 1")
        self.camera = camera
        self.supersample = int(supersample)
        w, h = camera.size
        # Undistorted normalised coordinates on pixel centres, padded by one pixel on every side so that
        # samples up to half a pixel outside the image still interpolate rather than extrapolate.
        u, v = np.meshgrid(np.arange(-1, w + 1, dtype=np.float64), np.arange(-1, h + 1, dtype=np.float64))
        xy = camera.normalize(np.column_stack([u.ravel(), v.ravel()]))
        self._grid = xy.reshape(h + 2, w + 2, 2)
        self._samples: tuple[NDArray[np.float32], NDArray[np.float32]] | None = None
        self._textures: dict[int, tuple[NDArray, NDArray[np.float32]]] = {}

    # ------------------------------------------------------------------------------------------
    def _sample_grid(self) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """Normalised ray coordinates (x, y) of every sub-sample of the image, (H*S, W*S) each; cached.

        Pixel (u, v) owns the block [v*S, v*S+S) x [u*S, u*S+S); its samples' offsets from the pixel centre
        lie in (-0.5, 0.5) and average to zero. Values are bilinear between pixel centres of the exact
        (iterated) undistortion, which is smooth at this scale.
        """
        if self._samples is None:
            s = self.supersample
            w, h = self.camera.size
            # Sheared ("n-rooks") sample pattern: the S*S samples of a pixel take S*S distinct offsets in
            # u and in v, so an axis-aligned edge is resolved to 1/S^2 px instead of 1/S px.
            a, b = np.meshgrid(np.arange(s), np.arange(s), indexing="ij")  # a: row, b: column in block
            du = (b * s + a + 0.5) / (s * s) - 0.5
            dv = (a * s + b + 0.5) / (s * s) - 0.5
            gu = (np.arange(w)[None, :, None, None] + du[None, None]).transpose(0, 2, 1, 3)
            gv = (np.arange(h)[:, None, None, None] + dv[None, None]).transpose(0, 2, 1, 3)
            gu = np.broadcast_to(gu, (h, s, w, s)).reshape(h * s, w * s) + 1.0  # +1: padded grid
            gv = np.broadcast_to(gv, (h, s, w, s)).reshape(h * s, w * s) + 1.0
            iu = np.clip(np.floor(gu).astype(np.intp), 0, self._grid.shape[1] - 2)
            iv = np.clip(np.floor(gv).astype(np.intp), 0, self._grid.shape[0] - 2)
            fu = (gu - iu)[..., None]
            fv = (gv - iv)[..., None]
            g = self._grid
            top = g[iv, iu] * (1 - fu) + g[iv, iu + 1] * fu
            bottom = g[iv + 1, iu] * (1 - fu) + g[iv + 1, iu + 1] * fu
            xy = (top * (1 - fv) + bottom * fv).astype(np.float32)
            self._samples = (np.ascontiguousarray(xy[..., 0]), np.ascontiguousarray(xy[..., 1]))
        return self._samples

    def _roi(self, placement: Placement) -> tuple[int, int, int, int] | None:
        pts = placement.T_cam_target.apply(placement.target.outline_m(16))
        if np.any(pts[:, 2] <= 1e-3):
            return None  # crosses the camera plane: not supported, skip rather than draw garbage
        uv = self.camera.project(pts)
        w, h = self.camera.size
        u0 = int(np.floor(uv[:, 0].min())) - 2
        v0 = int(np.floor(uv[:, 1].min())) - 2
        u1 = int(np.ceil(uv[:, 0].max())) + 3
        v1 = int(np.ceil(uv[:, 1].max())) + 3
        u0, v0, u1, v1 = max(u0, 0), max(v0, 0), min(u1, w), min(v1, h)
        if u1 <= u0 or v1 <= v0:
            return None
        return u0, v0, u1, v1

    def _draw(self, placement: Placement, roi: tuple[int, int, int, int]) -> tuple[NDArray, NDArray]:
        """(premultiplied grey, coverage alpha) of one target over its ROI, float32 (h, w)."""
        u0, v0, u1, v1 = roi
        s = self.supersample
        tgt = placement.target
        gx, gy = self._sample_grid()
        rx = gx[v0 * s : v1 * s, u0 * s : u1 * s]
        ry = gy[v0 * s : v1 * s, u0 * s : u1 * s]
        r = placement.T_cam_target.rotation.astype(np.float32)
        # In the target frame: ray direction a = R^T (x, y, 1); the camera centre sits at -b, b = R^T t.
        b = (placement.T_cam_target.rotation.T @ placement.T_cam_target.translation).astype(np.float32)
        az = r[0, 2] * rx + r[1, 2] * ry + r[2, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            lam = b[2] / az
        X = lam * (r[0, 0] * rx + r[1, 0] * ry + r[2, 0]) - b[0]
        Y = lam * (r[0, 1] * rx + r[1, 1] * ry + r[2, 1]) - b[1]
        hw, hh = tgt.width_m / 2, tgt.height_m / 2
        inside = (lam > 0) & (np.abs(X) <= hw) & (np.abs(Y) <= hh)
        th, tw = tgt.texture.shape
        # Texture pixel centres are integers; the texture spans [-0.5, tw - 0.5] like an image.
        col = np.where(inside, (X + hw) * (tw / tgt.width_m) - 0.5, -1.0).astype(np.float32)
        row = np.where(inside, (hh - Y) * (th / tgt.height_m) - 0.5, -1.0).astype(np.float32)
        tex = self._texture_f32(tgt)
        # remap quantises positions to 1/32 texel; texels are far smaller than a pixel, so this is
        # ~0.01 px at most and unbiased. BORDER_REPLICATE: the texture ends exactly at its border.
        val = cv2.remap(tex, col, row, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        val *= inside
        h, w = v1 - v0, u1 - u0
        color = cv2.resize(val, (w, h), interpolation=cv2.INTER_AREA)
        alpha = cv2.resize(inside.astype(np.float32), (w, h), interpolation=cv2.INTER_AREA)
        return color, alpha

    def _texture_f32(self, target: PlanarTarget) -> NDArray[np.float32]:
        key = id(target.texture)
        tex = self._textures.get(key)
        if tex is None or tex[0] is not target.texture:
            tex = (target.texture, target.texture.astype(np.float32))
            self._textures[key] = tex
        return tex[1]

    # ------------------------------------------------------------------------------------------
    def render(
        self,
        placements: list[Placement],
        background: NDArray | float = 128.0,
        imaging: Imaging = Imaging(),
        rng: np.random.Generator | None = None,
    ) -> RenderResult:
        """Render ``placements`` (drawn far to near, by centre depth) over ``background``.

        ``background``: a grey level or an (H, W) float/uint8 grey image. Returns a BGR ``uint8`` image
        and one :class:`TargetTruth` per placement, in the order given.
        """
        w, h = self.camera.size
        if isinstance(background, (int, float, np.number)):
            canvas = np.full((h, w), float(background), dtype=np.float32)
        else:
            bg = np.asarray(background)
            if bg.shape != (h, w):
                raise InputError(f"background must be {h}x{w} grey, got {bg.shape}")
            canvas = bg.astype(np.float32).copy()
        order = sorted(range(len(placements)), key=lambda i: -placements[i].T_cam_target.translation[2])
        drawn: dict[int, tuple[tuple[int, int, int, int], NDArray]] = {}
        for i in order:
            roi = self._roi(placements[i])
            if roi is None:
                continue
            color, alpha = self._draw(placements[i], roi)
            u0, v0, u1, v1 = roi
            view = canvas[v0:v1, u0:u1]
            view *= 1.0 - alpha
            view += color
            drawn[i] = (roi, alpha)
        truth = tuple(self._truth(placements, i, order, drawn) for i in range(len(placements)))
        image = _apply_imaging(canvas, imaging, rng)
        return RenderResult(as_bgr(image), truth)

    def _truth(self, placements, i, order, drawn) -> TargetTruth:
        p = placements[i]
        T = p.T_cam_target
        kp3 = T.apply(p.target.keypoints_m) if len(p.target.keypoints_m) else np.zeros((0, 3))
        if len(kp3) and np.all(kp3[:, 2] > 0):
            kp = self.camera.project(kp3)
        else:
            kp = np.full((len(kp3), 2), np.nan)
        w, h = self.camera.size
        in_view = bool(
            len(kp) > 0
            and np.all(np.isfinite(kp))
            and np.all((kp[:, 0] >= 0) & (kp[:, 0] <= w - 1) & (kp[:, 1] >= 0) & (kp[:, 1] <= h - 1))
        )
        visible = 0.0
        if i in drawn:
            (u0, v0, u1, v1), alpha = drawn[i]
            seen = alpha.astype(np.float64).copy()
            for j in order[order.index(i) + 1 :]:  # drawn after i: nearer, may cover it
                if j not in drawn:
                    continue
                (a0, b0, a1, b1), aj = drawn[j]
                x0, y0, x1, y1 = max(u0, a0), max(v0, b0), min(u1, a1), min(v1, b1)
                if x1 <= x0 or y1 <= y0:
                    continue
                seen[y0 - v0 : y1 - v0, x0 - u0 : x1 - u0] *= 1.0 - aj[y0 - b0 : y1 - b0, x0 - a0 : x1 - a0]
            total = float(alpha.sum())
            visible = float(seen.sum()) / total if total > 0 else 0.0
        t = T.translation
        dist = float(np.linalg.norm(t))
        normal = T.rotation[:, 2]
        cos_tilt = float(np.clip(-normal @ t / max(dist, 1e-12), -1.0, 1.0))
        return TargetTruth(
            name=p.target.name,
            marker_id=p.target.marker_id,
            T_cam_target=T,
            keypoints_px=kp,
            visible_fraction=visible,
            in_view=in_view,
            distance_m=dist,
            tilt_rad=float(np.arccos(cos_tilt)),
        )


def _apply_imaging(canvas: NDArray, imaging: Imaging, rng: np.random.Generator | None) -> NDArray:
    h, w = canvas.shape
    img = canvas
    gx, gy = imaging.gradient
    if imaging.gain != 1.0 or gx or gy or imaging.vignette:
        ramp = 1.0 + gx * (np.arange(w, dtype=np.float32) / w - 0.5)[None, :]
        ramp = ramp + gy * (np.arange(h, dtype=np.float32) / h - 0.5)[:, None]
        if imaging.vignette:
            cu, cv = imaging.vignette_centre[0] * (w - 1), imaging.vignette_centre[1] * (h - 1)
            r2 = ((np.arange(w, dtype=np.float32)[None, :] - cu) ** 2 +
                  (np.arange(h, dtype=np.float32)[:, None] - cv) ** 2) / np.float32((w * w + h * h) / 4)
            ramp = ramp * np.maximum(1.0 - imaging.vignette * r2, 0.05)
        img = img * (imaging.gain * ramp)
    if imaging.motion_blur_px > 0:
        # Camera motion during the exposure moves the whole image; the kernel is centred (odd size,
        # anchor at its middle) and symmetric, so filter2D's correlation equals the convolution.
        kernel = motion_blur_kernel(imaging.motion_blur_px, imaging.motion_blur_angle_rad)
        img = cv2.filter2D(np.asarray(img, np.float32), cv2.CV_32F, kernel, borderType=cv2.BORDER_REFLECT)
    if imaging.blur_sigma_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), imaging.blur_sigma_px, borderType=cv2.BORDER_REFLECT)
    if imaging.noise_sigma > 0 or imaging.shot_noise > 0:
        if rng is None:
            raise InputError("noise needs an explicit numpy Generator (rng) so renders are reproducible")
        sigma = imaging.noise_sigma + imaging.shot_noise * np.sqrt(np.clip(img, 0, None))
        img = img + rng.standard_normal(img.shape, dtype=np.float32) * sigma
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)
