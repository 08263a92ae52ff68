"""The one camera API: :class:`CameraModel` (pinhole with OpenCV distortion, or fisheye).

Pixels follow the library convention (``(0, 0)`` is the centre of the top-left pixel, as OpenCV), points
are in the camera frame (x right, y down, z forward), metres.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from robosight.checks import NumberCheck, check_number, principal_point_check
from robosight.errors import InputError, ParameterError
from robosight.geometry import pixels_to_rays

CameraModelName = Literal["pinhole", "fisheye"]

#: Valid numbers of distortion coefficients per model. Pinhole uses OpenCV's order
#: ``(k1, k2, p1, p2[, k3[, k4, k5, k6[, s1, s2, s3, s4[, tau_x, tau_y]]]])``; fisheye is ``(k1..k4)``.
DISTORTION_LENGTHS: dict[str, tuple[int, ...]] = {
    "pinhole": (0, 4, 5, 8, 12, 14),
    "fisheye": (4,),
}

MAX_DISTORTION = 1e6
"""Largest magnitude accepted for a distortion coefficient: far beyond any calibration's (rational-model
coefficients of wide lenses reach the hundreds); larger ones overflow undistortion."""

# Iterate undistortion to convergence: OpenCV's default is a fixed 5 iterations, which leaves
# sub-pixel error towards the image corners.
_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)


@dataclass(frozen=True, eq=False)
class CameraModel:
    """Intrinsics ``K`` (3x3), distortion coefficients, image size in pixels and model name.

    Raises :class:`~robosight.errors.ParameterError` (naming the field: ``K``, ``dist``, ``width``,
    ``height`` or ``model``) on a wrong K shape, non-finite values, a focal length or image size outside
    its range in :data:`robosight.checks.NUMBERS` (``fx``, ``fy`` in (0, 1e7] px; ``width``, ``height``
    whole numbers in 1..65535 px), a principal point more than one image size outside the image
    (:func:`robosight.checks.principal_point_check`: ``-width <= cx <= 2 width``, likewise ``cy``), a K
    that is not upper-triangular with ``K[2, 2] = 1``, or a distortion length the model does not know.
    """

    K: NDArray[np.float64]
    dist: NDArray[np.float64]
    width: int
    height: int
    model: CameraModelName = "pinhole"
    # init=False: dataclasses.replace() must not hand the old camera's cached maps to the new one.
    _maps: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.model not in DISTORTION_LENGTHS:
            raise ParameterError(
                "model", f"unknown camera model '{self.model}' (valid: {', '.join(DISTORTION_LENGTHS)})"
            )
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
                raise ParameterError(name, f"must be an integer number of pixels, got {v!r}")
            object.__setattr__(self, name, int(check_number(name, int(v))))
        try:
            k = np.array(self.K, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ParameterError("K", f"not a numeric matrix ({exc})") from None
        if k.shape != (3, 3):
            if k.size == 9:
                k = k.reshape(3, 3)
            else:
                raise ParameterError("K", f"must be 3x3 (9 numbers), got shape {k.shape}")
        if not np.all(np.isfinite(k)):
            raise ParameterError("K", "contains non-finite values")
        _check_k_entry("fx", k[0, 0])
        _check_k_entry("fy", k[1, 1])
        if abs(k[1, 0]) > 0 or abs(k[2, 0]) > 0 or abs(k[2, 1]) > 0 or abs(k[2, 2] - 1.0) > 1e-9:
            raise ParameterError("K", "must be upper-triangular with K[2, 2] = 1")
        _check_k_entry("cx", k[0, 2], principal_point_check(self.width))
        _check_k_entry("cy", k[1, 2], principal_point_check(self.height))
        try:
            d = np.array(self.dist if self.dist is not None else [], dtype=np.float64).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise ParameterError("dist", f"not a numeric vector ({exc})") from None
        if d.size not in DISTORTION_LENGTHS[self.model]:
            raise ParameterError(
                "dist",
                f"{d.size} coefficients is not a valid length for the {self.model} model "
                f"(valid: {DISTORTION_LENGTHS[self.model]})",
            )
        if not np.all(np.isfinite(d)):
            raise ParameterError("dist", "contains non-finite values")
        if d.size and float(np.abs(d).max()) > MAX_DISTORTION:
            raise ParameterError("dist", f"coefficient {float(d[np.abs(d).argmax()]):g} is beyond ±{MAX_DISTORTION:g}: "
                                 "no lens gives that (a unit or copy error?)")
        k.setflags(write=False)
        d.setflags(write=False)
        object.__setattr__(self, "K", k)
        object.__setattr__(self, "dist", d)

    # ----- convenience ---------------------------------------------------------------------------
    @classmethod
    def from_intrinsics(
        cls,
        fx: float,
        fy: float,
        cx: float,
        cy: float,
        width: int,
        height: int,
        dist: ArrayLike = (),
        model: CameraModelName = "pinhole",
    ) -> CameraModel:
        """A camera from focal lengths and principal point (pixels), image size and optional ``dist``.

        >>> cam = CameraModel.from_intrinsics(500.0, 500.0, 320.0, 240.0, 640, 480)
        >>> cam.K.tolist(), cam.size, cam.has_distortion
        ([[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]], (640, 480), False)
        """
        k = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
        return cls(k, np.asarray(dist, dtype=np.float64), width, height, model)

    @property
    def fx(self) -> float:
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        return float(self.K[1, 1])

    @property
    def cx(self) -> float:
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        return float(self.K[1, 2])

    @property
    def size(self) -> tuple[int, int]:
        """``(width, height)`` in pixels, OpenCV's order."""
        return self.width, self.height

    @property
    def has_distortion(self) -> bool:
        v = self._maps.get("has_distortion")  # cached: asked for on every marker fit of every frame
        if v is None:
            v = self._maps["has_distortion"] = bool(np.any(self.dist != 0))
        return v

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, CameraModel):
            return NotImplemented
        return (
            self.model == other.model
            and self.size == other.size
            and np.array_equal(self.K, other.K)
            and np.array_equal(self.dist, other.dist)
        )

    __hash__ = object.__hash__

    def dist_for_opencv(self) -> NDArray[np.float64]:
        """The distortion coefficients as OpenCV's pinhole functions take them (``zeros(4)`` for none)."""
        return self.dist if self.dist.size else np.zeros(4)

    # ----- projection ----------------------------------------------------------------------------
    def project(self, points_cam: ArrayLike) -> NDArray[np.float64]:
        """Project camera-frame points (N, 3) metres to distorted pixels (N, 2).

        Points must be in front of the camera (z > 0); others raise :class:`InputError`.

        A point 0.1 m right of and 0.05 m above the optical axis (y is down), 1 m away, lands at
        ``(cx + 500 * 0.1, cy - 500 * 0.05)``:

        >>> cam = CameraModel.from_intrinsics(500.0, 500.0, 320.0, 240.0, 640, 480)
        >>> cam.project([[0.1, -0.05, 1.0]]).tolist()
        [[370.0, 215.0]]
        """
        p = _points3(points_cam)
        if p.shape[0] == 0:
            return np.zeros((0, 2))
        if np.any(p[:, 2] <= 0):
            raise InputError("cannot project points with z <= 0 (behind the camera)")
        zero = np.zeros(3)
        if self.model == "fisheye":
            uv, _ = cv2.fisheye.projectPoints(p.reshape(-1, 1, 3), zero, zero, self.K, self.dist)
        else:
            uv, _ = cv2.projectPoints(p, zero, zero, self.K, self.dist_for_opencv())
        return uv.reshape(-1, 2).astype(np.float64)

    def normalize(self, uv: ArrayLike) -> NDArray[np.float64]:
        """Distorted pixels (N, 2) -> undistorted normalised image coordinates ``(x/z, y/z)`` (N, 2)."""
        q = _points2(uv)
        if q.shape[0] == 0:
            return np.zeros((0, 2))
        if self.model == "fisheye":
            crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14)
            xy = cv2.fisheye.undistortPoints(q.reshape(-1, 1, 2), self.K, self.dist, criteria=crit)
        else:
            xy = cv2.undistortPoints(
                q.reshape(-1, 1, 2), self.K, self.dist_for_opencv(), criteria=_UNDISTORT_CRITERIA
            )
        return xy.reshape(-1, 2).astype(np.float64)

    def unproject(self, uv: ArrayLike, depth: ArrayLike | None = None) -> NDArray[np.float64]:
        """Distorted pixels (N, 2) -> camera-frame rays (N, 3) with z = 1, or points at ``depth``.

        ``depth`` (N,) or scalar, metres along z (not along the ray).

        >>> cam = CameraModel.from_intrinsics(500.0, 500.0, 320.0, 240.0, 640, 480)
        >>> cam.unproject([[370.0, 215.0]]).round(9).tolist()  # the ray of project()'s example
        [[0.1, -0.05, 1.0]]
        >>> cam.unproject([[370.0, 215.0]], depth=2.0).round(9).tolist()
        [[0.2, -0.1, 2.0]]
        """
        xy = self.normalize(uv)
        rays = np.column_stack([xy, np.ones(len(xy))])
        if depth is None:
            return rays
        return rays * np.asarray(depth, dtype=np.float64).reshape(-1, 1)

    def pixel_rays(self, uv: ArrayLike, undistort: bool = True, unit: bool = False) -> NDArray[np.float64]:
        """Pixels (N, 2) -> camera-frame rays (N, 3) through them: z = 1, or unit length with ``unit``.

        Pixels follow the library convention: ``(u, v)`` = (column, row), ``(0, 0)`` the centre of the
        top-left pixel. Without distortion (or with ``undistort=False``, for pixels of the ideal
        pinhole camera with this ``K``) the rays are ``K^-1 [u, v, 1]`` exactly
        (:func:`robosight.geometry.pixels_to_rays`: subtract and divide, skew ``K[0, 1]`` included);
        through a lens they are :meth:`unproject`'s (OpenCV's iterated undistortion, which like
        :meth:`project` reads only fx, fy, cx, cy). A single (2,) pixel is taken as (1, 2); any other
        shape raises :class:`InputError`.
        """
        q = _points2(uv)
        if undistort and self.has_distortion:
            rays = self.unproject(q)
        else:
            rays = pixels_to_rays(q, self.K)
        if unit:
            rays /= np.linalg.norm(rays, axis=1, keepdims=True)
        return rays

    def pixel_centre_xy(
        self, rows: ArrayLike | None = None, cols: ArrayLike | None = None
    ) -> NDArray[np.float64]:
        """Undistorted normalised coordinates ``(x/z, y/z)`` (M, 2) of the centres of the pixels at
        integer ``rows``, ``cols`` (M,) each, or of every pixel in row-major order when both are None.

        Without distortion exactly :meth:`pixel_rays`; through a lens read from the cached float32
        :meth:`normalized_grid` (so whole images cost one lookup). Indices must lie inside the image.
        """
        if (rows is None) != (cols is None):
            raise InputError("pixel_centre_xy needs both rows and cols, or neither")
        if self.has_distortion:
            g = self.normalized_grid()
            if rows is None:
                return g.reshape(-1, 2).astype(np.float64)
            return g[np.asarray(rows), np.asarray(cols)].astype(np.float64)
        if rows is None:
            u, v = np.meshgrid(np.arange(self.width, dtype=np.float64), np.arange(self.height, dtype=np.float64))
            uv = np.column_stack([u.ravel(), v.ravel()])
        else:
            uv = np.column_stack([np.asarray(cols, dtype=np.float64), np.asarray(rows, dtype=np.float64)])
        return self.pixel_rays(uv)[:, :2]

    def undistort_points(self, uv: ArrayLike, new_K: ArrayLike | None = None) -> NDArray[np.float64]:
        """Distorted pixels (N, 2) -> pixels of the ideal pinhole camera ``new_K`` (default: ``K``).

        With ``k1 = -0.2`` the point at normalised ``(0.2, 0.1)`` (``r^2 = 0.05``) is drawn at
        ``(1 - 0.2 * 0.05) * (0.2, 0.1)``, i.e. pixel (419, 289.5); undistorting gives back (420, 290):

        >>> cam = CameraModel.from_intrinsics(500.0, 500.0, 320.0, 240.0, 640, 480, dist=[-0.2, 0, 0, 0, 0])
        >>> cam.project([[0.2, 0.1, 1.0]]).round(6).tolist()
        [[419.0, 289.5]]
        >>> cam.undistort_points([[419.0, 289.5]]).round(6).tolist()
        [[420.0, 290.0]]
        """
        xy = self.normalize(uv)
        k = self.K if new_K is None else np.asarray(new_K, dtype=np.float64)
        return xy @ k[:2, :2].T + k[:2, 2]

    def undistort_image(
        self, image: NDArray, new_K: ArrayLike | None = None, interpolation: int = cv2.INTER_LINEAR
    ) -> NDArray:
        """Resample ``image`` (this camera's size) into the ideal pinhole camera ``new_K`` (default K).

        The remap tables are computed once per ``new_K`` and cached on this model.
        """
        if image.shape[:2] != (self.height, self.width):
            raise InputError(
                f"image is {image.shape[1]}x{image.shape[0]}, camera is {self.width}x{self.height}"
            )
        k = self.K if new_K is None else np.asarray(new_K, dtype=np.float64)
        key = ("undistort", k.tobytes())
        maps = self._maps.get(key)
        if maps is None:
            if self.model == "fisheye":
                maps = cv2.fisheye.initUndistortRectifyMap(
                    self.K, self.dist, np.eye(3), k, self.size, cv2.CV_32FC1
                )
            else:
                maps = cv2.initUndistortRectifyMap(
                    self.K, self.dist_for_opencv(), np.eye(3), k, self.size, cv2.CV_32FC1
                )
            self._maps[key] = maps
        return cv2.remap(image, maps[0], maps[1], interpolation, borderMode=cv2.BORDER_CONSTANT)

    def normalized_grid(self) -> NDArray[np.float32]:
        """Undistorted normalised coordinates of every pixel centre, shape (H, W, 2), float32; cached.

        A lookup table for per-pixel ray directions (e.g. back-projecting a whole depth image).
        """
        grid = self._maps.get("normalized_grid")
        if grid is None:
            u, v = np.meshgrid(np.arange(self.width, dtype=np.float64), np.arange(self.height, dtype=np.float64))
            xy = self.normalize(np.column_stack([u.ravel(), v.ravel()]))
            grid = xy.reshape(self.height, self.width, 2).astype(np.float32)
            grid.setflags(write=False)
            self._maps["normalized_grid"] = grid
        return grid

    def pnp_inputs(self, uv: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(points, dist)`` to hand to OpenCV's pinhole PnP solvers with this camera's ``K``: the pixels
        and distortion as they are for a pinhole model; for fisheye (which those solvers cannot model)
        the pixels undistorted into the ideal pinhole camera with the same ``K``, and no distortion."""
        q = _points2(uv)
        if self.model == "fisheye":
            return self.undistort_points(q), np.zeros(4)
        return q, self.dist_for_opencv()

    def normalize_fast(self, uv: ArrayLike) -> NDArray[np.float64]:
        """:meth:`normalize` by bilinear lookup in :meth:`normalized_grid` (exact at pixel centres; for
        the mild-to-moderate distortion of real lenses the interpolation error is far below 1e-4 px).
        Much faster for many points; points outside the image fall back to :meth:`normalize`."""
        q = _points2(uv)
        if not self.has_distortion:
            return self.pixel_rays(q)[:, :2]
        flat = self._maps.get("normalized_flat")
        if flat is None:
            g = self.normalized_grid().astype(np.float64)
            flat = (np.ascontiguousarray(g[..., 0]).ravel(), np.ascontiguousarray(g[..., 1]).ravel())
            self._maps["normalized_flat"] = flat
        u, v = q[:, 0], q[:, 1]
        inside = (u >= 0) & (u < self.width - 1) & (v >= 0) & (v < self.height - 1)
        iu = np.floor(np.where(inside, u, 0.0)).astype(np.intp)
        iv = np.floor(np.where(inside, v, 0.0)).astype(np.intp)
        fu, fv = u - iu, v - iv
        i00 = iv * self.width + iu
        out = np.empty((len(q), 2))
        for c, g in enumerate(flat):
            top = g[i00] * (1 - fu) + g[i00 + 1] * fu
            bottom = g[i00 + self.width] * (1 - fu) + g[i00 + self.width + 1] * fu
            out[:, c] = top * (1 - fv) + bottom * fv
        if not inside.all():
            out[~inside] = self.normalize(q[~inside])
        return out


    def ideal_correction_field(self) -> NDArray[np.float32]:
        """(H, W, 2) float32: at each pixel, ideal (distortion-free pinhole, same ``K``) minus distorted
        pixel coordinates. Computed once per camera (exact at pixel centres) and cached; read-only."""
        field = self._maps.get("ideal_correction")
        if field is None:
            xy = self.normalized_grid().astype(np.float64)
            u, v = np.meshgrid(np.arange(self.width, dtype=np.float64), np.arange(self.height, dtype=np.float64))
            k = self.K
            field = np.stack([k[0, 0] * xy[..., 0] + k[0, 1] * xy[..., 1] + k[0, 2] - u,
                              k[1, 1] * xy[..., 1] + k[1, 2] - v], axis=-1).astype(np.float32)
            field.setflags(write=False)
            self._maps["ideal_correction"] = field
        return field

    def ideal_pixels_fast(self, uv: ArrayLike) -> NDArray[np.float64]:
        """Distorted pixels (M, 2) to the pixels of the ideal (distortion-free) pinhole camera with the
        same ``K``, by one OpenCV lookup of :meth:`ideal_correction_field`.

        For speed where many points are moved at once (marker edge fitting). OpenCV's bilinear
        lookup places samples to 1/32 px, so the error is at most |gradient of the field| / 64 px:
        below 0.002 px for the distortion of ordinary lenses, more only near the edge of a strong
        fisheye. Points outside the image fall back to the exact :meth:`normalize`."""
        q = _points2(uv)
        if not self.has_distortion:
            return q.copy()
        # remap's maps must stay under 32767 in each dimension: rows of 1024 points.
        m = len(q)
        rows = max(-(-m // 1024), 1)
        mx = np.zeros(rows * 1024, np.float32)
        my = np.zeros(rows * 1024, np.float32)
        mx[:m], my[:m] = q[:, 0], q[:, 1]
        fix = cv2.remap(self.ideal_correction_field(), mx.reshape(rows, 1024), my.reshape(rows, 1024),
                        cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        out = q + fix.reshape(-1, 2)[:m]
        inside = (q[:, 0] >= 0) & (q[:, 0] <= self.width - 1) & (q[:, 1] >= 0) & (q[:, 1] <= self.height - 1)
        if not inside.all():
            xy = self.normalize(q[~inside])
            k = self.K
            out[~inside] = np.column_stack([k[0, 0] * xy[:, 0] + k[0, 1] * xy[:, 1] + k[0, 2], k[1, 1] * xy[:, 1] + k[1, 2]])
        return out

    def distort_ideal_pixels(self, uv_ideal: ArrayLike) -> NDArray[np.float64]:
        """Inverse of :meth:`ideal_pixels_fast`, exact: pixels of the ideal pinhole camera with this
        ``K`` (M, 2) to distorted pixels (M, 2)."""
        p = self.pixel_rays(uv_ideal, undistort=False).reshape(-1, 1, 3)
        zero = np.zeros(3)
        if self.model == "fisheye":
            uv, _ = cv2.fisheye.projectPoints(p, zero, zero, self.K, self.dist)
        else:
            uv, _ = cv2.projectPoints(p, zero, zero, self.K, self.dist_for_opencv())
        return uv.reshape(-1, 2).astype(np.float64)


def _check_k_entry(name: str, value: float, check: NumberCheck | None = None) -> None:
    """:func:`check_number` on one entry of K (``fx``, ``fy``, ``cx``, ``cy``); its ParameterError is
    re-raised for the field ``K``, the entry named in the problem."""
    try:
        check_number(name, float(value), check)
    except ParameterError as exc:
        raise ParameterError("K", f"{name} {exc.problem}") from None


def _points(points: ArrayLike, dim: int, what: str) -> NDArray[np.float64]:
    """``points`` as an (N, dim) float64 array; a single (dim,) point becomes (1, dim)."""
    p = np.asarray(points, dtype=np.float64)
    if p.shape == (dim,):
        p = p.reshape(1, dim)
    if p.ndim != 2 or p.shape[1] != dim:
        raise InputError(f"{what} must have shape (N, {dim}), got {p.shape}")
    return p


def _points3(points: ArrayLike) -> NDArray[np.float64]:
    return _points(points, 3, "points")


def _points2(points: ArrayLike) -> NDArray[np.float64]:
    return _points(points, 2, "pixel coordinates")
