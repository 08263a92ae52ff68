"""A marker-tracked arm rendered through a known joint trajectory, with exact ground truth.

Each link is drawn as a box of flat cards (:class:`LinkBox`, in the link frame). A marker mounted on a box
face (``T_link_marker`` of the arm description) is a printed sticker on that face: the face is tiled into
the sticker and grey filler cards around it, so no two cards of a face overlap and the renderer's
far-to-near order never paints the body over its own marker. Faces turned away from the camera are not
drawn. Occluders are grey cards held a few centimetres in front of each marker of one link for a time
window. Everything is rendered by :class:`~robosight.synth.render.Renderer` (supersampled ray tracing
through the lens, sensor noise and blur), over :func:`~robosight.synth.scenes.cluttered_background`.

Frames follow :mod:`robosight.robot`: ``T_cam_base`` maps base coordinates into the camera frame, link
frames are the DH frames, ``q`` the joint readings (radians). Truth marker corners are the analytic
projection of the arm model's corners, so they are exactly what a perfect detector would report.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robosight.camera import CameraModel
from robosight.errors import InputError
from robosight.geometry import Transform
from robosight.robot.arm import ArmDescription
from robosight.robot.library import desktop_4dof
from robosight.synth.arm_boxes import (  # noqa: F401  (LinkBox and the box helpers are part of this module's API)
    STICKER_QUIET_ZONE_CELLS,
    Card,
    LinkBox,
    desktop_4dof_boxes,
    face_cards,
    inside_quad,
    marker_bounding_boxes,
)
from robosight.synth.render import Imaging, Placement, Renderer
from robosight.synth.scenes import cluttered_background, demo_camera, facing_rotation
from robosight.synth.targets import (
    PlanarTarget,
    flat_target,
    marker_target,
)

#: A marker is "visible" in the truth when at least this share of its sticker is unoccluded, every corner
#: is in the image, it is seen within MAX_VIEW_ANGLE_DEG of face-on and its sides are MIN_SIDE_PX or more.
MIN_VISIBLE_FRACTION = 0.98
MAX_VIEW_ANGLE_DEG = 75.0
MIN_SIDE_PX = 8.0
#: How far in front of each hidden marker an occluding card is held, metres (towards the camera).
OCCLUDER_STANDOFF_M = 0.05

Trajectory = Callable[[float], NDArray[np.float64]]


def default_trajectory(arm: ArmDescription) -> Trajectory:
    """Smooth, incommensurate sinusoids per joint inside the joint limits (for the desktop arm: base yaw
    -20..40 deg, shoulder -10..40, elbow 20..80, wrist -55..15; peak speed ~60 deg/s)."""
    n = arm.n_joints
    if arm.name == "desktop_4dof" and n == 4:
        centre = np.radians([10.0, 15.0, 50.0, -20.0])
        amp = np.radians([30.0, 25.0, 30.0, 35.0])
        period = np.array([6.0, 5.0, 4.2, 3.6])
        phase = np.array([0.0, 1.1, 2.3, 0.7])
    else:
        lo, hi = arm.chain.q_min, arm.chain.q_max
        lo = np.maximum(lo, -math.pi)
        hi = np.minimum(hi, math.pi)
        centre = 0.5 * (lo + hi)
        amp = 0.25 * (hi - lo)
        period = 4.0 + 0.7 * np.arange(n)
        phase = 0.9 * np.arange(n)

    def q(t: float) -> NDArray[np.float64]:
        return centre + amp * np.sin(2 * np.pi * float(t) / period + phase)

    return q


def look_at_T_cam_base(target_base: ArrayLike, distance_m: float, azimuth_deg: float,
                       elevation_deg: float) -> Transform:
    """``T_cam_base`` of a camera ``distance_m`` from ``target_base`` (base frame, z up), at the given
    azimuth (from +x towards +y) and elevation, looking at the target with its image x horizontal."""
    tgt = np.asarray(target_base, dtype=np.float64).reshape(3)
    az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
    pos = tgt + distance_m * np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    z = tgt - pos
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R_base_cam = np.column_stack([x, y, z])
    return Transform.from_rt(R_base_cam, pos, "base", "cam").inverse()


@dataclass(frozen=True)
class ArmTruth:
    """Ground truth of one rendered arm frame.

    ``q_true`` (n,) joint readings; ``T_cam_base``; ``T_base_links`` (n+1, 4, 4); ``end_effector_base_m``
    (3,) the end-effector origin in the base frame (``T_base_end``, (4, 4), in full); ``marker_corners_px``
    ``{id: (4, 2)}`` analytic distorted pixels of every drawn (front-facing) marker; ``visible_ids`` the
    markers a detector should find (see :data:`MIN_VISIBLE_FRACTION`); ``visible_fraction`` per drawn
    marker; ``view_angle_deg`` per drawn marker the angle between its normal and the line of sight
    (corner accuracy of any detector degrades towards grazing views); ``occluded_links`` the links whose markers an occluder card is covering.
    """

    index: int
    t: float
    q_true: NDArray[np.float64]
    T_cam_base: Transform
    T_base_links: NDArray[np.float64]
    T_base_end: NDArray[np.float64]
    marker_corners_px: dict[int, NDArray[np.float64]]
    visible_ids: tuple[int, ...]
    visible_fraction: dict[int, float]
    view_angle_deg: dict[int, float] = field(default_factory=dict)
    occluded_links: tuple[str, ...] = ()

    @property
    def end_effector_base_m(self) -> NDArray[np.float64]:
        return self.T_base_end[:3, 3].copy()

    @property
    def T_cam_end(self) -> NDArray[np.float64]:
        return self.T_cam_base.matrix @ self.T_base_end


@dataclass(frozen=True)
class ArmRender:
    """``image`` (H, W, 3) uint8 BGR and its :class:`ArmTruth`: what ``ArmScene.frame`` returns, the shape
    :class:`~robosight.io.SyntheticSource` reads (so ``SyntheticSource(ArmScene(...))`` feeds a pipeline,
    ``Frame.truth`` being the frame's :class:`ArmTruth`)."""

    image: NDArray[np.uint8]
    truth: ArmTruth


@dataclass
class ArmScene:
    """An arm moving through a known trajectory in front of a static camera.

    ``arm``: default :func:`~robosight.robot.library.desktop_4dof`. ``trajectory``: ``"default"``
    (:func:`default_trajectory`) or a function ``t (s) -> q (n,)``. ``camera_distance_m`` (0.3..3 m) from
    ``look_at_base`` (base frame) at ``azimuth_deg`` / ``elevation_deg``. ``occlusions``:
    ``[(link_name, t0_s, t1_s), ...]``: during ``t0 <= t < t1`` a grey card hides each marker of that link.
    ``imaging``: ``None`` = the default sensor (noise 2 grey levels + shot noise, blur 0.6 px, mild
    lighting ramp), or a fixed :class:`Imaging`. ``link_boxes``: the bodies (default: the desktop arm's, or
    the markers' bounding boxes for another arm). ``render(i)`` is deterministic for a given ``seed``.
    """

    arm: ArmDescription | None = None
    trajectory: str | Trajectory = "default"
    duration_s: float = 10.0
    fps: float = 30.0
    camera_distance_m: float = 1.0
    occlusions: Sequence[tuple[str, float, float]] = ()
    seed: int = 0
    camera: CameraModel | None = None
    azimuth_deg: float = -60.0
    elevation_deg: float = 35.0
    look_at_base: tuple[float, float, float] = (0.06, 0.0, 0.14)
    imaging: Imaging | None = None
    supersample: int = 3
    link_boxes: Sequence[LinkBox] | None = None
    _cards: list[Card] = field(default_factory=list, init=False, repr=False)
    _renderer: Renderer | None = field(default=None, init=False, repr=False)
    _background: NDArray[np.float32] | None = field(default=None, init=False, repr=False)
    _q: Trajectory | None = field(default=None, init=False, repr=False)
    _occluder: PlanarTarget | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:  # noqa: C901
        if self.arm is None:
            self.arm = desktop_4dof()
        if not isinstance(self.arm, ArmDescription):
            raise InputError("ArmScene.arm must be an ArmDescription")
        if self.camera is None:
            self.camera = demo_camera()
        if not (0 < self.duration_s <= 3600 and 0 < self.fps <= 1000):
            raise InputError(f"duration_s must be in (0, 3600] and fps in (0, 1000], got {self.duration_s}, {self.fps}")
        if not 0.3 <= self.camera_distance_m <= 3.0:
            raise InputError(f"camera_distance_m must be in [0.3, 3] m, got {self.camera_distance_m}")
        if self.trajectory == "default":
            self._q = default_trajectory(self.arm)
        elif callable(self.trajectory):
            self._q = self.trajectory
        else:
            raise InputError(f"trajectory must be 'default' or a function t -> q, got {self.trajectory!r}")
        occ = []
        for item in self.occlusions:
            try:
                link, t0, t1 = item
            except (TypeError, ValueError):
                raise InputError(f"occlusions must be (link_name, t0_s, t1_s) triples, got {item!r}") from None
            if link not in self.arm.link_names:
                raise InputError(f"occlusion link '{link}' is not a link of '{self.arm.name}' ({', '.join(self.arm.link_names)})")
            if not float(t1) > float(t0):
                raise InputError(f"occlusion window must have t1 > t0, got ({t0}, {t1})")
            occ.append((str(link), float(t0), float(t1)))
        self.occlusions = tuple(occ)
        boxes = self.link_boxes
        if boxes is None:
            boxes = desktop_4dof_boxes() if self.arm.name == "desktop_4dof" else marker_bounding_boxes(self.arm)
        self.link_boxes = tuple(boxes)
        stickers = {int(m): marker_target(self.arm.dictionary, int(m), self.arm.marker_length_m(int(m)),
                                          quiet_zone_cells=STICKER_QUIET_ZONE_CELLS)
                    for m in self.arm.marker_ids}
        used: set[int] = set()
        cards: list[Card] = []
        for k, box in enumerate(self.link_boxes):
            if box.link not in self.arm.link_names:
                raise InputError(f"link box names unknown link '{box.link}'")
            cards += face_cards(self.arm, box, stickers, used, seed=1000 * (self.seed + 1) + 100 * k)
        # Markers on no box face: free-standing stickers.
        for m in self.arm.marker_ids:
            if int(m) not in used:
                li = self.arm.link_names.index(self.arm.link_of(int(m)))
                cards.append(Card(li, stickers[int(m)], self.arm.T_link_marker(int(m)).matrix.copy(), (int(m),)))
        self._cards = cards
        self._occluder = flat_target("occluder", 0.08, 0.08, level=70, seed=self.seed + 5)

    # ----- scene description ---------------------------------------------------------------------
    @property
    def n_frames(self) -> int:
        return max(1, int(round(self.duration_s * self.fps)))

    @property
    def renderer(self) -> Renderer:
        if self._renderer is None:
            assert self.camera is not None
            self._renderer = Renderer(self.camera, self.supersample)
        return self._renderer

    @property
    def background(self) -> NDArray[np.float32]:
        if self._background is None:
            assert self.camera is not None
            self._background = cluttered_background(self.camera.size, self.seed)
        return self._background

    @property
    def T_cam_base(self) -> Transform:
        """The (static) camera's view of the base."""
        return look_at_T_cam_base(self.look_at_base, self.camera_distance_m, self.azimuth_deg, self.elevation_deg)

    def q_at(self, t: float) -> NDArray[np.float64]:
        """True joint readings at ``t`` seconds, clipped to the joint limits."""
        assert self._q is not None and self.arm is not None
        q = np.asarray(self._q(float(t)), dtype=np.float64).reshape(-1)
        if q.shape != (self.arm.n_joints,) or not np.all(np.isfinite(q)):
            raise InputError(f"trajectory must return {self.arm.n_joints} finite joint values, got {q}")
        return self.arm.chain.clip(q)

    def occluded_links(self, t: float) -> tuple[str, ...]:
        return tuple(link for link, t0, t1 in self.occlusions if t0 <= t < t1)  # type: ignore[misc]

    def imaging_at(self, t: float) -> Imaging:
        if self.imaging is not None:
            return self.imaging
        return Imaging(
            gain=0.95 + 0.1 * math.sin(2 * math.pi * t / 7.0),
            gradient=(0.15 * math.cos(2 * math.pi * t / 11.0), 0.1 * math.sin(2 * math.pi * t / 13.0)),
            blur_sigma_px=0.6,
            noise_sigma=2.0,
            shot_noise=0.12,
        )

    # ----- rendering -----------------------------------------------------------------------------
    def placements(self, q: ArrayLike, T_cam_base: Transform, occluded: Sequence[str] = ()
                   ) -> tuple[list[Placement], list[Card | None], NDArray[np.float64]]:
        """Front-facing cards (and occluders) placed at joints ``q``, the card behind each placement
        (``None`` for an occluder), and ``T_base_links`` (n+1, 4, 4)."""
        assert self.arm is not None and self._occluder is not None
        arm = self.arm
        T_bl = arm.fk(q)
        T_cl = T_cam_base.matrix @ T_bl  # (n+1, 4, 4)
        out: list[Placement] = []
        cards: list[Card | None] = []
        hidden_centres = []
        occluded_idx = {arm.link_names.index(x) for x in occluded}
        for card in self._cards:
            T = T_cl[card.link_index] @ card.T_link_card
            centre, normal = T[:3, 3], T[:3, 2]
            if normal @ centre >= -1e-9:  # facing away (or edge-on)
                continue
            out.append(Placement(card.target, Transform.of_rigid(T, "cam", card.target.name)))
            cards.append(card)
            if card.link_index in occluded_idx:
                Tl = T_cl[card.link_index]
                hidden_centres += [Tl[:3, :3] @ arm.T_link_marker(m).matrix[:3, 3] + Tl[:3, 3] for m in card.marker_ids]
        for p in hidden_centres:
            dist = float(np.linalg.norm(p))
            pc = p * (dist - OCCLUDER_STANDOFF_M) / dist
            out.append(Placement(self._occluder, Transform.from_rt(facing_rotation(pc), pc, "cam", "occluder")))
            cards.append(None)
        return out, cards, T_bl

    def _marker_truth(self, placements: list[Placement], cards: list[Card | None], T_cam_links: NDArray[np.float64]
                      ) -> tuple[dict[int, NDArray[np.float64]], dict[int, float], dict[int, float], list[int]]:
        """Corners, unoccluded share and the visible ids of every drawn marker, in the renderer's draw order
        (far to near by card-centre depth: a card drawn later covers what it overlaps)."""
        assert self.arm is not None and self.camera is not None
        arm, cam = self.arm, self.camera
        order = sorted(range(len(placements)), key=lambda k: -placements[k].T_cam_target.translation[2])
        rank = {k: r for r, k in enumerate(order)}
        quads: list[NDArray[np.float64] | None] = []
        for pl in placements:
            w, h = pl.target.width_m / 2, pl.target.height_m / 2
            P = pl.T_cam_target.apply(np.array([[-w, h, 0], [w, h, 0], [w, -h, 0], [-w, -h, 0]], dtype=np.float64))
            quads.append(cam.project(P) if np.all(P[:, 2] > 1e-3) else None)
        g = (np.arange(6) + 0.5) / 6 - 0.5
        gx, gy = np.meshgrid(g, g)
        grid = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])  # in marker-length units
        corners: dict[int, NDArray[np.float64]] = {}
        frac: dict[int, float] = {}
        angle: dict[int, float] = {}
        visible: list[int] = []
        cos_max = math.cos(math.radians(MAX_VIEW_ANGLE_DEG))
        w_img, h_img = cam.size
        for k, card in enumerate(cards):
            if card is None:
                continue
            Tl = T_cam_links[card.link_index]
            later = [j for j in order[rank[k] + 1:] if quads[j] is not None]
            for mid in card.marker_ids:
                T = Tl @ arm.T_link_marker(mid).matrix
                Pc = arm.marker_corners_in_link(mid) @ Tl[:3, :3].T + Tl[:3, 3]
                if np.any(Pc[:, 2] <= 1e-3):
                    continue
                uv = cam.project(Pc)
                corners[mid] = uv
                pts = cam.project((grid * arm.marker_length_m(mid)) @ T[:3, :3].T + T[:3, 3])
                hidden = np.zeros(len(pts), dtype=bool)
                for j in later:
                    hidden |= inside_quad(pts, quads[j])  # type: ignore[arg-type]
                frac[mid] = float(1.0 - hidden.mean())
                centre = T[:3, 3]
                cos_view = float(-T[:3, 2] @ centre / np.linalg.norm(centre))
                angle[mid] = math.degrees(math.acos(min(max(cos_view, -1.0), 1.0)))
                side = float(np.min(np.linalg.norm(uv - np.roll(uv, -1, axis=0), axis=1)))
                in_view = bool(np.all((uv[:, 0] >= 0) & (uv[:, 0] <= w_img - 1) & (uv[:, 1] >= 0) & (uv[:, 1] <= h_img - 1)))
                if in_view and frac[mid] >= MIN_VISIBLE_FRACTION and cos_view >= cos_max and side >= MIN_SIDE_PX:
                    visible.append(mid)
        return corners, frac, angle, sorted(visible)

    def render(self, index: int) -> tuple[NDArray[np.uint8], ArmTruth]:
        """Frame ``index`` (t = index / fps): the BGR image and its :class:`ArmTruth`."""
        assert self.arm is not None and self.camera is not None
        if not 0 <= int(index):
            raise InputError(f"frame index must be >= 0, got {index}")
        t = int(index) / self.fps
        q = self.q_at(t)
        T_cb = self.T_cam_base
        occluded = self.occluded_links(t)
        placements, cards, T_bl = self.placements(q, T_cb, occluded)
        rng = np.random.default_rng([self.seed, int(index)])
        res = self.renderer.render(placements, self.background, self.imaging_at(t), rng)
        corners, frac, angle, visible = self._marker_truth(placements, cards, T_cb.matrix @ T_bl)
        truth = ArmTruth(
            index=int(index), t=t, q_true=q, T_cam_base=T_cb, T_base_links=T_bl, T_base_end=self.arm.fk_end(q),
            marker_corners_px=corners, visible_ids=tuple(visible), visible_fraction=frac,
            view_angle_deg=angle, occluded_links=occluded,
        )
        return res.image, truth

    def frame(self, index: int) -> tuple[float, ArmRender]:
        """``(t, ArmRender)``: the interface :class:`~robosight.io.SyntheticSource` consumes."""
        image, truth = self.render(index)
        return truth.t, ArmRender(image, truth)

    def describe(self) -> str:
        assert self.arm is not None and self.camera is not None
        cam = self.camera
        L = sorted({self.arm.marker_length_m(int(m)) for m in self.arm.marker_ids})
        occ = ", ".join(f"{link} {t0:g}–{t1:g} s" for link, t0, t1 in self.occlusions) or "none"  # type: ignore[misc]
        return (
            f"Scene: arm '{self.arm.name}' ({self.arm.n_joints} joints, {len(self.arm.marker_ids)} markers "
            f"{self.arm.dictionary}, {', '.join(f'{x * 1000:g}' for x in L)} mm) on the default trajectory, "
            f"{self.n_frames} frames at {self.fps:g} fps; camera {cam.width}x{cam.height}, fx {cam.fx:g} px, "
            f"{self.camera_distance_m:g} m away (azimuth {self.azimuth_deg:g}°, elevation {self.elevation_deg:g}°); "
            f"sensor noise, 0.6 px blur, {self.supersample}x{self.supersample} supersampling; occlusions: {occ}. "
            f"Seed {self.seed}."
        )


__all__ = [
    "ArmRender",
    "ArmScene",
    "ArmTruth",
    "LinkBox",
    "default_trajectory",
    "desktop_4dof_boxes",
    "look_at_T_cam_base",
    "marker_bounding_boxes",
]


def demo_arm_scene(
    duration_s: float,
    fps: float,
    seed: int = 0,
    occlusions: Sequence[tuple[str, float, float]] | None = None,
    camera_distance_m: float = 1.0,
) -> tuple[ArmDescription, ArmScene]:
    """The scene of ``robosight arm demo`` and ``bench arm``: the desktop 4-DoF arm on its default
    trajectory; ``occlusions`` default: the forearm hidden for 1 s from 40 % of the duration (none for
    scenes shorter than 2 s). Returns the arm and the scene."""
    from robosight.robot import desktop_4dof

    arm = desktop_4dof()
    if occlusions is None:
        t0 = round(0.4 * duration_s, 3)
        occlusions = [("forearm", t0, t0 + 1.0)] if duration_s >= 2.0 else []
    scene = ArmScene(arm, duration_s=duration_s, fps=fps, seed=seed, occlusions=list(occlusions),
                     camera_distance_m=camera_distance_m)
    return arm, scene
