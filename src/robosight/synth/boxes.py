"""Synthetic multi-object scenes with ground-truth identities, for tracking tests and benchmarks.

A :class:`BoxScene` simulates N objects on a flat "world" plane seen top-down by a camera that may pan,
rotate (roll) and shake. Objects move at constant velocity with acceleration noise and random turns,
enter from the edges of the view and leave it, can be set to cross each other's paths, and are hidden by
occluders (static pillars in the world, nearer objects, and scripted occlusions). Everything is computed
at construction, vectorized over objects; per-frame queries are indexing.

- :meth:`BoxScene.truth` gives a frame's ground truth (:class:`FrameTruth`: boxes, ids, classes,
  visibility, the camera's frame-to-frame affine);
- :func:`detections_for` turns it into a noisy detector's output (misses, false positives, box noise,
  scores) as :class:`~robosight.detect.Detections` with ``data["truth_id"]`` (-1 for false positives);
- :meth:`BoxScene.render_frame` draws the frame: a large seeded textured background the camera pans
  across, objects as textured rectangles, pillars in front; so trackers, single-object trackers and
  camera-motion compensation can be tested on pixels with exact truth.

Coordinates: boxes are ``xyxy`` in :class:`~robosight.detect.Detections`' convention ((0, 0) = top-left
image *corner*), clipped to the image. The world plane uses the same units (1 world unit = 1 pixel; the
camera does not zoom). ``camera_affine`` maps the previous frame's pixel coordinates to the current
frame's, as :class:`robosight.track.cmc.CameraMotionEstimator` estimates it. When the camera rolls, an
object's image is a rotated rectangle and its truth box is the axis-aligned box enclosing it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, NamedTuple

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.detect.detections import Detections
from robosight.errors import InputError, require_int


@dataclass(frozen=True)
class FrameTruth:
    """Ground truth of one frame: the M objects at least partly in view.

    ``xyxy`` (M, 4) float32 image pixels (clipped to the image); ``ids`` (M,) int64 (stable over the
    sequence, from 1); ``class_id`` (M,) int32; ``visibility`` (M,) float32 in [0, 1], the fraction of the
    object not hidden by an occluder (approximate where several occluders overlap one object: the largest
    single pillar/object coverage, or the sum over pillars); ``image_size`` (width, height);
    ``camera_affine`` (2, 3) maps the previous frame's pixels to this one's (identity on frame 0).
    """

    index: int
    xyxy: NDArray[np.float32]
    ids: NDArray[np.int64]
    class_id: NDArray[np.int32]
    visibility: NDArray[np.float32]
    image_size: tuple[int, int]
    camera_affine: NDArray[np.float64] = field(default_factory=lambda: np.eye(2, 3))

    def __len__(self) -> int:
        return int(self.ids.shape[0])

    def visible(self, min_visibility: float = 0.5) -> FrameTruth:
        """Only the objects with ``visibility >= min_visibility``."""
        keep = self.visibility >= min_visibility
        return FrameTruth(
            self.index, self.xyxy[keep], self.ids[keep], self.class_id[keep], self.visibility[keep],
            self.image_size, self.camera_affine,
        )


class BoxFrame(NamedTuple):
    """One rendered frame: ``image`` (H, W, 3) uint8 BGR, the truth ``xyxy`` (M, 4) and ``ids`` (M,) of the
    objects in view (occluded ones included; see :meth:`BoxScene.truth` for visibility) and the
    ``camera_affine`` (2, 3) from the previous frame's pixels to this one's."""

    image: NDArray[np.uint8]
    xyxy: NDArray[np.float32]
    ids: NDArray[np.int64]
    camera_affine: NDArray[np.float64]


def _rot(theta: NDArray[np.float64]) -> NDArray[np.float64]:
    """(..., 2, 2) rotation matrices."""
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


def _h(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """(2, 3) affine -> (3, 3)."""
    return np.vstack([a, [0.0, 0.0, 1.0]])


def _corner_to_centre(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """An affine between corner-convention coordinates as the pixel-centre one cv2.warpAffine uses."""
    t = np.array([[1.0, 0.0, 0.5], [0.0, 1.0, 0.5], [0.0, 0.0, 1.0]])
    return (np.linalg.inv(t) @ _h(a) @ t)[:2]


def _overlap_fraction(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Fraction of each box ``a`` (..., 4) covered by box ``b`` (..., 4) (broadcast)."""
    w = np.clip(np.minimum(a[..., 2], b[..., 2]) - np.maximum(a[..., 0], b[..., 0]), 0, None)
    h = np.clip(np.minimum(a[..., 3], b[..., 3]) - np.maximum(a[..., 1], b[..., 1]), 0, None)
    area = (a[..., 2] - a[..., 0]) * (a[..., 3] - a[..., 1])
    return np.asarray(np.where(area > 0, w * h / np.maximum(area, 1e-12), 0.0))


class BoxScene:
    """A seeded multi-object scene (see the module docstring). All lengths are pixels, rates per frame.

    Objects: ``n_objects`` in total; ``initial_fraction`` of them are in view on frame 0, the rest enter
    from a random edge at random frames (``boundary="leave"``: objects that leave the view are retired and
    never return; ``"bounce"``: nobody enters or leaves, all start in view and reflect off the view's
    edges). Speeds are drawn from ``speed_px``; each frame the velocity gets Gaussian noise
    ``accel_noise_px`` and, with probability ``turn_prob``, turns by ``turn_deg`` (a range, random sign).
    Sizes: widths from ``width_px``, heights from ``height_px``. ``n_crossing_pairs`` extra pairs are sent
    head-on towards a common point. ``n_classes`` classes are assigned at random.

    Occlusion: ``n_occluders`` static vertical pillars (widths ``occluder_width_px``) stand in the world in
    front of every object; objects are layered by a random depth (nearer ones hide farther ones); and
    ``occlusions`` scripts hiding: ``(truth_id, first_frame, n_frames)`` sets that object's visibility to 0
    for those frames (rendered as a grey occluder patch over it).

    Camera: it starts centred on the world origin region, moves ``camera_velocity_px`` (vx, vy) per frame
    in the world, rolls ``camera_rotation_deg`` per frame and shakes with Gaussian ``camera_shake_px``
    (per frame, not accumulated). ``min_inside_fraction``: an object is in a frame's truth when at least
    that fraction of its box lies inside the image.

    Raises :class:`InputError` on invalid parameters.
    """

    def __init__(  # noqa: C901
        self,
        n_objects: int = 10,
        n_frames: int = 200,
        *,
        image_size: tuple[int, int] = (640, 480),
        seed: int = 0,
        speed_px: tuple[float, float] = (1.0, 5.0),
        accel_noise_px: float = 0.1,
        turn_prob: float = 0.01,
        turn_deg: tuple[float, float] = (30.0, 120.0),
        width_px: tuple[float, float] = (24.0, 60.0),
        height_px: tuple[float, float] = (40.0, 120.0),
        n_classes: int = 1,
        initial_fraction: float = 0.5,
        boundary: Literal["leave", "bounce"] = "leave",
        n_crossing_pairs: int = 0,
        n_occluders: int = 0,
        occluder_width_px: tuple[float, float] = (30.0, 60.0),
        occlusions: Sequence[tuple[int, int, int]] = (),
        camera_velocity_px: tuple[float, float] = (0.0, 0.0),
        camera_rotation_deg: float = 0.0,
        camera_shake_px: float = 0.0,
        min_inside_fraction: float = 0.25,
        render_noise_sigma: float = 0.0,
    ) -> None:
        n_single = require_int("n_objects", n_objects, 0)
        self.n_frames = require_int("n_frames", n_frames, 1)
        n_pairs = require_int("n_crossing_pairs", n_crossing_pairs, 0)
        self.n_classes = require_int("n_classes", n_classes, 1)
        require_int("n_occluders", n_occluders, 0)
        if boundary not in ("leave", "bounce"):
            raise InputError(f"boundary must be 'leave' or 'bounce', got '{boundary}'")
        for name, rng_ in (("speed_px", speed_px), ("width_px", width_px), ("height_px", height_px),
                           ("turn_deg", turn_deg), ("occluder_width_px", occluder_width_px)):
            if len(rng_) != 2 or not 0 <= rng_[0] <= rng_[1]:
                raise InputError(f"{name} must be a range (low, high) with 0 <= low <= high, got {rng_}")
        if not 0.0 <= initial_fraction <= 1.0 or not 0.0 < min_inside_fraction <= 1.0:
            raise InputError("initial_fraction must be in [0, 1] and min_inside_fraction in (0, 1]")
        w_img, h_img = (int(v) for v in image_size)
        if w_img < 16 or h_img < 16:
            raise InputError(f"image_size must be at least 16x16, got {image_size}")
        self.image_size = (w_img, h_img)
        self.seed = int(seed)
        self.boundary = boundary
        self.render_noise_sigma = float(render_noise_sigma)
        rng = np.random.default_rng(seed)
        nf = self.n_frames
        size_img = np.array([w_img, h_img], float)

        # --- camera: world -> image affine per frame (corner coordinates) ---------------------------------
        frames = np.arange(nf)
        theta = np.deg2rad(camera_rotation_deg) * frames
        centre = size_img / 2 + np.outer(frames, camera_velocity_px) + rng.normal(0, 1, (nf, 2)) * camera_shake_px
        rt = np.transpose(_rot(theta), (0, 2, 1))  # R^T: world -> camera-aligned axes
        trans = size_img / 2 - np.einsum("fij,fj->fi", rt, centre)
        self._w2i = np.concatenate([rt, trans[:, :, None]], axis=2)  # (F, 2, 3)
        self._i2w_rot = _rot(theta)  # (F, 2, 2)
        self._centre = centre

        # --- objects ----------------------------------------------------------------------------------------
        n = n_single + 2 * n_pairs
        self.n_objects = n
        size = np.column_stack([rng.uniform(*width_px, n), rng.uniform(*height_px, n)])
        speed = rng.uniform(*speed_px, n)
        heading = rng.uniform(0, 2 * np.pi, n)
        birth = np.zeros(n, dtype=np.int64)
        spawn_img = rng.uniform(0.1, 0.9, (n, 2)) * size_img  # image coords at birth
        vel_img = speed[:, None] * np.column_stack([np.cos(heading), np.sin(heading)])
        no_turn_until = np.zeros(n, dtype=np.int64)
        if boundary == "leave" and n_single:
            entering = rng.random(n_single) >= initial_fraction
            k = int(entering.sum())
            birth[:n_single][entering] = rng.integers(1, max(2, int(0.8 * nf)), k)
            edge = rng.integers(0, 4, k)
            along = rng.uniform(0.1, 0.9, k)
            half = size[:n_single][entering] / 2 + 1
            sp = np.column_stack([along * w_img, along * h_img])
            sp[edge == 0, 0] = -half[edge == 0, 0]  # left
            sp[edge == 1, 0] = w_img + half[edge == 1, 0]  # right
            sp[edge == 2, 1] = -half[edge == 2, 1]  # top
            sp[edge == 3, 1] = h_img + half[edge == 3, 1]  # bottom
            spawn_img[:n_single][entering] = sp
            aim = rng.uniform(0.3, 0.7, (k, 2)) * size_img - sp
            aim /= np.linalg.norm(aim, axis=1, keepdims=True)
            vel_img[:n_single][entering] = speed[:n_single][entering, None] * aim
        for p in range(n_pairs):
            a, b = n_single + 2 * p, n_single + 2 * p + 1
            meet = rng.uniform(0.35, 0.65, 2) * size_img
            lead = int(rng.integers(25, 50))
            start = int(rng.integers(0, max(1, nf - lead)))
            u = rng.normal(size=2)
            u /= np.linalg.norm(u)
            dist = min(float(speed[a]) * lead, 0.35 * float(size_img.min()))
            birth[[a, b]] = start
            spawn_img[a], spawn_img[b] = meet - u * dist, meet + u * dist
            vel_img[a], vel_img[b] = u * dist / lead, -u * dist / lead
            no_turn_until[[a, b]] = start + lead + 10
        # image coords at birth -> world
        w2i_b = self._w2i[birth]
        rot_b = self._i2w_rot[birth]
        pos0 = np.einsum("nij,nj->ni", rot_b, spawn_img - w2i_b[:, :, 2])
        vel = np.einsum("nij,nj->ni", rot_b, vel_img)
        v_lo, v_hi = 0.5 * speed_px[0], 1.5 * speed_px[1] + 1e-9
        pos = np.empty((nf, n, 2))
        pos[0] = pos0
        half = size / 2
        turn_lo, turn_hi = np.deg2rad(turn_deg[0]), np.deg2rad(turn_deg[1])
        for f in range(1, nf):
            moving = f > birth
            vel = vel + rng.normal(0, accel_noise_px, (n, 2)) * moving[:, None]
            turn = moving & (rng.random(n) < turn_prob) & (f > no_turn_until)
            if turn.any():
                ang = rng.uniform(turn_lo, turn_hi, n) * rng.choice([-1.0, 1.0], n) * turn
                vel = np.einsum("nij,nj->ni", _rot(ang), vel)
            sp_ = np.linalg.norm(vel, axis=1, keepdims=True)
            vel = np.where(sp_ > 0, vel * np.clip(sp_, v_lo, v_hi) / np.maximum(sp_, 1e-12), vel)
            nxt = pos[f - 1] + vel * moving[:, None]
            if boundary == "bounce":
                # reflect in the view's axes: to image coords, reflect, back
                a_f = self._w2i[f]
                p_img = nxt @ a_f[:, :2].T + a_f[:, 2]
                v_img = vel @ a_f[:, :2].T
                lo, hi = half, size_img - half
                out_lo, out_hi = p_img < lo, p_img > hi
                v_img = np.where(out_lo, np.abs(v_img), np.where(out_hi, -np.abs(v_img), v_img))
                p_img = np.clip(p_img, lo, np.maximum(hi, lo))
                nxt = (p_img - a_f[:, 2]) @ self._i2w_rot[f].T
                vel = v_img @ self._i2w_rot[f].T
            pos[f] = np.where((f >= birth)[:, None], nxt, pos0)
        self._pos = pos  # (F, N, 2) world centres
        self._size = size
        self._birth = birth
        self.class_ids = rng.integers(0, self.n_classes, n).astype(np.int32)
        self._depth = rng.permutation(n)  # larger = nearer

        # --- image boxes, presence ---------------------------------------------------------------------
        centre_img = np.einsum("fij,fnj->fni", self._w2i[:, :, :2], pos) + self._w2i[:, None, :, 2]
        ext = np.einsum("fij,nj->fni", np.abs(self._w2i[:, :, :2]), half)  # AABB half-extent of rotated box
        raw = np.concatenate([centre_img - ext, centre_img + ext], axis=2)  # (F, N, 4)
        img_box = np.array([0.0, 0.0, w_img, h_img])
        inside = _overlap_fraction(raw, img_box)
        alive = frames[:, None] >= birth[None, :]
        present = alive & (inside >= min_inside_fraction)
        if boundary == "leave":
            seen = np.cumsum(present, axis=0) > 0
            gone = seen & (inside <= 0)
            retired = np.cumsum(gone, axis=0) > 0
            present &= ~retired
        self._present = present
        self._xyxy = np.concatenate(
            [np.clip(raw[..., :2], 0, size_img), np.clip(raw[..., 2:], 0, size_img)], axis=2
        ).astype(np.float32)

        # --- occlusion --------------------------------------------------------------------------------
        world_box = np.concatenate([pos - half, pos + half], axis=2)  # (F, N, 4)
        corners = np.array([[0, 0], [w_img, 0], [0, h_img], [w_img, h_img]], float)
        inv = np.linalg.inv(np.array([_h(a) for a in self._w2i]))[:, :2]
        view_world = np.einsum("fij,kj->fki", inv[:, :, :2], corners) + inv[:, None, :, 2]
        lo_w = view_world.reshape(-1, 2).min(axis=0) - 64
        hi_w = view_world.reshape(-1, 2).max(axis=0) + 64
        self._world_origin = np.floor(lo_w)
        self._world_size = (int(np.ceil(hi_w[0] - self._world_origin[0])), int(np.ceil(hi_w[1] - self._world_origin[1])))
        pillars: list[list[float]] = []
        if n_occluders:
            xs = np.sort(rng.uniform(lo_w[0] + 64, hi_w[0] - 64, n_occluders))
            widths = rng.uniform(*occluder_width_px, n_occluders)
            for x, pw in zip(xs, widths):
                if pillars and x - pw / 2 < pillars[-1][2]:
                    continue  # keep pillars disjoint, so their coverage adds up
                pillars.append([x - pw / 2, lo_w[1], x + pw / 2, hi_w[1]])
        self._pillars = np.array(pillars, float).reshape(-1, 4)
        hidden = np.zeros((nf, n))
        if len(self._pillars):
            hidden = _overlap_fraction(world_box[:, :, None, :], self._pillars[None, None]).sum(axis=2)
        if n > 1:
            cover = _overlap_fraction(world_box[:, :, None, :], world_box[:, None, :, :])  # (F, N, N): i by j
            nearer = self._depth[None, :] > self._depth[:, None]  # j nearer than i
            cover = np.where(nearer[None] & present[:, None, :], cover, 0.0)
            hidden = np.maximum(hidden, cover.max(axis=2))
        self._scripted = np.zeros((nf, n), dtype=bool)
        for tid, first, count in occlusions:
            if not 1 <= int(tid) <= n:
                raise InputError(f"occlusions: truth id {tid} out of range 1..{n}")
            self._scripted[max(0, int(first)) : max(0, int(first) + int(count)), int(tid) - 1] = True
        hidden = np.where(self._scripted, 1.0, hidden)
        self._visibility = np.clip(1.0 - hidden, 0.0, 1.0).astype(np.float32)
        self._background: NDArray[np.uint8] | None = None
        self._patches: list[NDArray[np.uint8]] | None = None

    # --- ground truth ---------------------------------------------------------------------------------

    def __len__(self) -> int:
        return self.n_frames

    def _check_index(self, i: int) -> int:
        if not 0 <= int(i) < self.n_frames:
            raise InputError(f"frame index {i} out of range 0..{self.n_frames - 1}")
        return int(i)

    def camera_affine(self, i: int) -> NDArray[np.float64]:
        """(2, 3) affine from frame ``i - 1``'s pixels to frame ``i``'s (identity for ``i = 0``)."""
        i = self._check_index(i)
        if i == 0:
            return np.eye(2, 3)
        return (_h(self._w2i[i]) @ np.linalg.inv(_h(self._w2i[i - 1])))[:2]

    def world_to_image(self, i: int) -> NDArray[np.float64]:
        """(2, 3) affine from world coordinates to frame ``i``'s pixels."""
        return self._w2i[self._check_index(i)].copy()

    def truth(self, i: int) -> FrameTruth:
        """Ground truth of frame ``i`` (objects in view, occluded ones included; see :class:`FrameTruth`)."""
        i = self._check_index(i)
        sel = np.flatnonzero(self._present[i])
        return FrameTruth(
            index=i,
            xyxy=self._xyxy[i, sel].copy(),
            ids=(sel + 1).astype(np.int64),
            class_id=self.class_ids[sel].copy(),
            visibility=self._visibility[i, sel].copy(),
            image_size=self.image_size,
            camera_affine=self.camera_affine(i),
        )

    def detections(self, i: int, rng: np.random.Generator, **kwargs: Any) -> Detections:
        """:func:`detections_for` on frame ``i``'s truth (keyword arguments passed on)."""
        kwargs.setdefault("n_classes", self.n_classes)
        return detections_for(self.truth(i), rng, **kwargs)

    # --- rendering --------------------------------------------------------------------------------------

    def _prepare_render(self) -> None:
        rng = np.random.default_rng([self.seed, 7])
        w, h = self._world_size
        # background: coarse colour blobs + fine noise + random shapes (texture for LK / trackers)
        coarse = rng.uniform(40, 215, (max(2, h // 48), max(2, w // 48), 3)).astype(np.float32)
        bg = np.asarray(cv2.resize(coarse, (w, h), interpolation=cv2.INTER_CUBIC), dtype=np.float32)
        fine = cv2.GaussianBlur(rng.normal(0, 1, (h, w)).astype(np.float32), (0, 0), 1.5)
        bg += (fine * (40.0 / max(float(fine.std()), 1e-6)))[:, :, None]
        img = np.clip(bg, 0, 255).astype(np.uint8)
        n_shapes = int(w * h / 4000)
        for _ in range(n_shapes):
            colour = tuple(int(c) for c in rng.integers(0, 256, 3))
            x, y = int(rng.integers(0, w)), int(rng.integers(0, h))
            r = int(rng.integers(3, 18))
            kind = rng.integers(0, 3)
            if kind == 0:
                cv2.circle(img, (x, y), r, colour, -1, cv2.LINE_AA)
            elif kind == 1:
                cv2.rectangle(img, (x, y), (x + r, y + int(rng.integers(3, 18))), colour, -1)
            else:
                cv2.line(img, (x, y), (x + int(rng.integers(-30, 30)), y + int(rng.integers(-30, 30))), colour, 2, cv2.LINE_AA)
        self._background = img
        patches = []
        for k in range(self.n_objects):
            pw, ph = (int(np.ceil(v)) + 1 for v in self._size[k])
            base = np.array([rng.uniform(0, 255), rng.uniform(0, 255), rng.uniform(0, 255)], np.float32)
            cells = rng.normal(0, 60, (max(2, ph // 6), max(2, pw // 6), 3)).astype(np.float32)
            tex = cv2.resize(cells, (pw, ph), interpolation=cv2.INTER_NEAREST) + base
            tex[:3], tex[-3:], tex[:, :3], tex[:, -3:] = 20, 20, 20, 20  # dark outline
            patches.append(np.clip(tex, 0, 255).astype(np.uint8))
        self._patches = patches
        pillar = np.full((h, 32, 3), 90, np.uint8)
        pillar[::8] = 140
        pillar[:, ::16] = 60
        self._pillar_patch = pillar

    def _paste(self, frame: NDArray[np.uint8], patch: NDArray[np.uint8], patch_to_image: NDArray[np.float64]) -> None:
        """Draw ``patch`` into ``frame`` through the corner-convention affine ``patch_to_image``."""
        ph, pw = patch.shape[:2]
        corners = np.array([[0, 0], [pw, 0], [0, ph], [pw, ph]], float) @ patch_to_image[:, :2].T + patch_to_image[:, 2]
        h, w = frame.shape[:2]
        x0, y0 = np.floor(corners.min(axis=0)).astype(int)
        x1, y1 = np.ceil(corners.max(axis=0)).astype(int)
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
        if x1 <= x0 or y1 <= y0:
            return
        shifted = patch_to_image.copy()
        shifted[:, 2] -= (x0, y0)
        roi = frame[y0:y1, x0:x1].copy()
        cv2.warpAffine(patch, _corner_to_centre(shifted), (x1 - x0, y1 - y0), dst=roi,
                       flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_TRANSPARENT)
        frame[y0:y1, x0:x1] = roi

    def render_frame(self, i: int) -> BoxFrame:
        """Frame ``i`` drawn (``image_size``, BGR uint8) with its truth boxes, ids and camera affine.

        The first call builds the background and object textures (tens of ms); a frame then costs about a
        millisecond plus a fraction per object."""
        i = self._check_index(i)
        if self._background is None or self._patches is None:
            self._prepare_render()
        assert self._background is not None and self._patches is not None
        a = self._w2i[i]
        origin = self._world_origin
        canvas_to_image = a.copy()
        canvas_to_image[:, 2] += a[:, :2] @ origin
        frame: NDArray[np.uint8] = np.asarray(
            cv2.warpAffine(self._background, _corner_to_centre(canvas_to_image), self.image_size,
                           flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT),
            dtype=np.uint8,
        )
        sel = np.flatnonzero(self._present[i])
        for k in sel[np.argsort(self._depth[sel])]:
            patch = self._patches[k]
            ph, pw = patch.shape[:2]
            scale = np.diag(self._size[k] / (pw, ph))
            top_left = self._pos[i, k] - self._size[k] / 2
            m = np.hstack([a[:, :2] @ scale, (a[:, :2] @ top_left + a[:, 2])[:, None]])
            self._paste(frame, patch, m)
        for x1, y1, x2, y2 in self._pillars:
            pp = self._pillar_patch
            scale = np.diag([(x2 - x1) / pp.shape[1], (y2 - y1) / pp.shape[0]])
            m = np.hstack([a[:, :2] @ scale, (a[:, :2] @ np.array([x1, y1]) + a[:, 2])[:, None]])
            self._paste(frame, pp, m)
        for k in np.flatnonzero(self._scripted[i] & self._present[i]):
            x1, y1, x2, y2 = self._xyxy[i, k]
            mx, my = 0.15 * (x2 - x1) + 2, 0.15 * (y2 - y1) + 2
            cv2.rectangle(frame, (int(x1 - mx), int(y1 - my)), (int(np.ceil(x2 + mx)), int(np.ceil(y2 + my))),
                          (128, 128, 128), -1)
        if self.render_noise_sigma > 0:
            noise = np.random.default_rng([self.seed, 11, i]).normal(0, self.render_noise_sigma, frame.shape)
            frame = np.clip(frame + noise, 0, 255).astype(np.uint8)
        t = self.truth(i)
        return BoxFrame(frame, t.xyxy, t.ids, t.camera_affine)


def detections_for(
    truth: FrameTruth,
    rng: np.random.Generator,
    *,
    miss_rate: float = 0.1,
    fp_rate: float = 0.2,
    box_noise_px: float = 2.0,
    min_visibility: float = 0.5,
    score_tp: tuple[float, float] = (8.0, 2.0),
    score_fp: tuple[float, float] = (2.0, 5.0),
    fp_size_px: tuple[float, float] = (20.0, 120.0),
    n_classes: int | None = None,
    class_names: Sequence[str] = (),
) -> Detections:
    """A simulated detector's output for one frame of ground truth.

    Each object with ``visibility >= min_visibility`` is detected with probability ``1 - miss_rate``; its
    box gets independent Gaussian noise of ``box_noise_px`` on each coordinate (then re-ordered and
    clipped to the image) and a score drawn from Beta(``score_tp``) scaled by ``0.5 + 0.5 * visibility``.
    A Poisson(``fp_rate``) number of false positives per frame get random boxes (sides from
    ``fp_size_px``), scores from Beta(``score_fp``), random classes among ``n_classes`` (default: one more
    than the largest true class, at least 1). Rows are shuffled. ``data["truth_id"]`` (int64) holds the
    true id, -1 for false positives. Raises :class:`InputError` on rates outside [0, 1] / negative.
    """
    if not 0.0 <= miss_rate <= 1.0 or fp_rate < 0 or box_noise_px < 0:
        raise InputError("miss_rate must be in [0, 1], fp_rate and box_noise_px >= 0")
    w, h = truth.image_size
    eligible = truth.visibility >= min_visibility
    hit = eligible & (rng.random(len(truth)) >= miss_rate)
    boxes = truth.xyxy[hit].astype(np.float64) + rng.normal(0, 1, (int(hit.sum()), 4)) * box_noise_px
    scores = rng.beta(*score_tp, len(boxes)) * (0.5 + 0.5 * truth.visibility[hit])
    ncls = int(n_classes) if n_classes else int(truth.class_id.max(initial=0)) + 1
    n_fp = int(rng.poisson(fp_rate))
    fp_wh = rng.uniform(*fp_size_px, (n_fp, 2))
    fp_xy = rng.uniform(0, 1, (n_fp, 2)) * (np.array([w, h]) - fp_wh).clip(1)
    boxes = np.concatenate([boxes, np.hstack([fp_xy, fp_xy + fp_wh])])
    boxes = np.hstack([np.minimum(boxes[:, :2], boxes[:, 2:]), np.maximum(boxes[:, :2], boxes[:, 2:])])
    boxes = np.clip(boxes, 0, np.array([w, h, w, h], float))
    scores = np.concatenate([scores, rng.beta(*score_fp, n_fp)])
    cls = np.concatenate([truth.class_id[hit], rng.integers(0, ncls, n_fp)])
    tid = np.concatenate([truth.ids[hit], np.full(n_fp, -1, np.int64)])
    order = rng.permutation(len(boxes))
    return Detections(
        xyxy=boxes[order].astype(np.float32),
        confidence=np.clip(scores[order], 0, 1).astype(np.float32),
        class_id=cls[order].astype(np.int32),
        data={"truth_id": tid[order].astype(np.int64)},
        class_names=tuple(class_names),
    )
