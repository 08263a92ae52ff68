"""The arm tracking stage: :class:`ArmTrackStage` and the :class:`ArmFrameResult` it writes on every frame
(see :mod:`robosight.apps.arm` for frames, units and held joints)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from robosight.camera import CameraModel
from robosight.errors import FrameError, InputError
from robosight.frames import Frame, Result
from robosight.geometry import Transform
from robosight.markers.detect import MarkerDetector
from robosight.markers.tracking import MarkerTracker
from robosight.robot import (
    ArmDescription,
    ArmFitter,
    ArmNotVisibleError,
    joints_from_link_poses,
    link_poses_from_markers,
    observations_from_detections,
)
from robosight.robot.dh import BASE_LINK
from robosight.robot.observations import (
    marker_poses_from_observations,
    screen_observations,
)

Method = Literal["fit", "relative", "both"]
METHODS: tuple[str, ...] = ("fit", "relative", "both")

#: The Result field the stage writes (``result.arm``); kept for callers of the string key.
ARM_KEY = "arm"


@dataclass(frozen=True, eq=False)
class ArmFrameResult:
    """The arm in one frame.

    ``q`` (n,) joint readings (radians; from the fit, or from method (a) with ``method="relative"``);
    ``held`` (n,) the joints *not* estimated from this frame's markers: their ``q`` is the last estimated
    value of the stream (NaN if there was none; always NaN in image mode, where frames are unrelated);
    ``q_std`` (n,) 1-sigma (radians; NaN for held joints); ``observable`` (n,) which joints this frame's
    markers constrain (today ``held == ~observable``, the default when ``held`` is not given);
    ``T_cam_base`` / ``T_cam_end`` (None when unknown); ``T_base_links`` (n+1, 4, 4) at ``q`` (None if
    some joint is NaN); ``n_markers`` / ``marker_ids`` the arm markers used (0 / () when none was usable);
    ``rejected_ids`` arm markers detected but set aside (unusable corners, see
    :func:`~robosight.robot.observations.screen_observations`); ``rms_px`` the fit's corner RMS (NaN for method
    (a) and when nothing was fitted); ``q_relative`` / ``relative_valid`` method (a)'s answer when it ran;
    ``warm_started`` whether the fit began from the last frame.
    """

    q: NDArray[np.float64]
    q_std: NDArray[np.float64]
    observable: NDArray[np.bool_]
    T_cam_base: Transform | None
    T_cam_end: Transform | None
    T_base_links: NDArray[np.float64] | None
    method: str
    n_markers: int
    marker_ids: tuple[int, ...]
    rms_px: float
    q_relative: NDArray[np.float64] | None = None
    relative_valid: NDArray[np.bool_] | None = None
    warm_started: bool = False
    joint_names: tuple[str, ...] = ()
    link_names: tuple[str, ...] = ()
    held: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=bool))
    rejected_ids: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        if self.held.size == 0:  # not given: a joint the markers do not constrain is a held one
            object.__setattr__(self, "held", ~np.asarray(self.observable, dtype=bool))

    @property
    def estimated(self) -> bool:
        """Whether this frame estimated any joint (False: every joint is held)."""
        return not bool(self.held.all())

    @property
    def T_base_end(self) -> NDArray[np.float64] | None:
        """End-effector pose in the base frame (4, 4), or None."""
        if self.T_cam_end is None or self.T_cam_base is None:
            return None
        return np.linalg.inv(self.T_cam_base.matrix) @ self.T_cam_end.matrix


class ArmTrackStage:
    """Pipeline stage ``"arm"``: fills ``result.markers`` (the arm's dictionary) and
    ``result.arm`` (an :class:`ArmFrameResult`) on every frame. A frame without any arm marker
    (counted in :attr:`frames_without_markers`) or whose arm markers fix no joint (only base markers,
    unusable corners, no start pose: :attr:`frames_failed`) still gets one, with every joint held (see the
    module docstring); neither is fatal.

    ``method``: ``"fit"`` (b, default), ``"relative"`` (a) or ``"both"`` (``q`` from the fit, ``q_relative``
    from (a)). ``video``: frames are one stream in order (ROI tracking, warm starts); off for unrelated
    images (each frame is fitted from scratch). ``camera``: wins over the frame's. ``detector``: default
    ``MarkerDetector(arm.dictionary, "edges")``. ``T_cam_base_fixed``: a known, fixed camera pose.
    """

    name = "arm"

    def __init__(
        self,
        arm: ArmDescription,
        camera: CameraModel | None = None,
        method: str = "fit",
        video: bool = True,
        detector: MarkerDetector | None = None,
        T_cam_base_fixed: Transform | None = None,
    ) -> None:
        if not isinstance(arm, ArmDescription):
            raise InputError("ArmTrackStage needs an ArmDescription (see robosight.robot.load_arm)")
        if method not in METHODS:
            raise InputError(f"method must be one of {', '.join(METHODS)}, got '{method}'")
        if arm.chain.prismatic.any():
            # Records, plots, the viewer and the TCP stream give joint angles in degrees.
            raise InputError(f"arm '{arm.chain.name}' has prismatic joints; arm tracking handles revolute joints only")
        self.arm = arm
        self.camera = camera
        self.method = method
        self.video = bool(video)
        self.detector = detector or MarkerDetector(arm.dictionary, "edges")
        self._tracker = MarkerTracker(self.detector) if video else None
        self.T_cam_base_fixed = T_cam_base_fixed
        self._fitters: dict[int, ArmFitter] = {}
        self.joint_names = tuple(f"q{i + 1}" for i in range(arm.n_joints))
        self.frames = 0
        self.frames_without_markers = 0
        self.frames_failed = 0
        # The last estimated value of each joint in this stream: what a held joint reports.
        self._last_q = np.full(arm.n_joints, np.nan)

    def _fitter(self, camera: CameraModel) -> ArmFitter:
        key = id(camera)
        f = self._fitters.get(key)
        if f is None or f.camera is not camera:
            f = ArmFitter(self.arm, camera, T_cam_base_fixed=self.T_cam_base_fixed)
            self._fitters = {key: f}
            # A new fitter has no previous solution to hold joints at; the stage's memory must agree with
            # it, or a held joint would report a value the fit did not use.
            self._last_q = np.full(self.arm.n_joints, np.nan)
        return f

    def __call__(self, frame: Frame, result: Result) -> None:
        camera = self.camera or frame.camera
        if camera is None:
            raise InputError("the arm tracker needs a camera model: pass --camera cam.yaml")
        if frame.image is None:
            raise FrameError("no image")
        if frame.image.shape[:2] != (camera.height, camera.width):
            raise FrameError(
                f"image is {frame.image.shape[1]}x{frame.image.shape[0]}, camera is {camera.width}x{camera.height}"
            )
        self.frames += 1
        find = self._tracker if self._tracker is not None else self.detector
        det = find(frame.image, camera)
        result.markers = det
        obs = {k: v for k, v in observations_from_detections(det).items() if self.arm.has_marker(k)}
        if not obs:
            self.frames_without_markers += 1
            result.arm = self.held_estimate(camera)
            return
        try:
            est = self.estimate(obs, camera)
        except ArmNotVisibleError:
            rejected = screen_observations(self.arm, camera, obs)[1]
            est = self.held_estimate(camera, tuple(sorted(rejected)))
        if not est.estimated:  # arm markers seen, but none fixes a joint (only the base's, unusable corners)
            self.frames_failed += 1
        result.arm = est

    def held_estimate(self, camera: CameraModel, rejected_ids: tuple[int, ...] = ()) -> ArmFrameResult:
        """The estimate of a frame that fixes no joint: every joint held at its last value (NaN if none),
        the camera pose only if it is known and fixed (``T_cam_base_fixed``), no markers used."""
        if not self.video:
            self._last_q = np.full(self.arm.n_joints, np.nan)
        nothing = np.zeros(self.arm.n_joints, dtype=bool)
        return self._result(self._last_q.copy(), nothing, np.full(self.arm.n_joints, np.nan),
                            self.T_cam_base_fixed, (), float("nan"), rejected_ids=rejected_ids)

    def _result(self, q_est: NDArray[np.float64], estimated: NDArray[np.bool_], q_std: NDArray[np.float64],
                T_cam_base: Transform | None, marker_ids: tuple[int, ...], rms_px: float, **more: Any
                ) -> ArmFrameResult:
        """An :class:`ArmFrameResult` with the joints not ``estimated`` held at the stream's last value,
        and that memory updated; link and end poses at the reported ``q`` when every joint has a value."""
        arm = self.arm
        q = np.where(estimated, q_est, self._last_q)
        self._last_q = q.copy()
        T_bl = T_end = None
        if np.all(np.isfinite(q)):
            T_bl = arm.fk(q)
            if T_cam_base is not None:
                T_end = Transform.of_rigid(T_cam_base.matrix @ arm.fk_end(q), "cam", "end")
        return ArmFrameResult(
            q=q, q_std=np.where(estimated, q_std, np.nan), observable=estimated.copy(), T_cam_base=T_cam_base,
            T_cam_end=T_end, T_base_links=T_bl, method=self.method, n_markers=len(marker_ids),
            marker_ids=marker_ids, rms_px=rms_px, joint_names=self.joint_names, link_names=arm.link_names,
            held=~estimated, **more,
        )

    def estimate(self, obs: dict[int, NDArray[np.float64]], camera: CameraModel) -> ArmFrameResult:
        """Joints from ``obs`` ``{marker_id: corners (4, 2) px}`` (arm markers only) with this stage's method;
        joints ``obs`` cannot fix are held (see :class:`ArmFrameResult`). Markers with unusable corners are
        set aside (``rejected_ids``). Raises :class:`~robosight.robot.ArmNotVisibleError` when the fit finds
        nothing usable (:meth:`__call__` then holds every joint) and :class:`InputError` on corner arrays
        that are not 4 (u, v) points."""
        arm = self.arm
        if not self.video:
            self._last_q = np.full(arm.n_joints, np.nan)  # unrelated images: nothing to hold
        q_rel = valid = None
        T_cam_base_rel: Transform | None = None
        usable, rejected = screen_observations(arm, camera, obs)
        rejected_ids = tuple(sorted(rejected))
        if self.method in ("relative", "both"):
            links = link_poses_from_markers(arm, marker_poses_from_observations(arm, camera, usable))
            est = joints_from_link_poses(arm, links, self.T_cam_base_fixed)
            q_rel, valid = est.q, est.valid
            T_cam_base_rel = links.get(BASE_LINK, self.T_cam_base_fixed)
        if self.method == "relative":
            assert q_rel is not None and valid is not None
            return self._result(q_rel, valid, np.full(arm.n_joints, np.nan), T_cam_base_rel, tuple(sorted(usable)),
                                float("nan"), q_relative=q_rel, relative_valid=valid, rejected_ids=rejected_ids)
        fitter = self._fitter(camera)
        if not self.video:
            fitter.reset()
        fit = fitter.fit(usable)
        return self._result(fit.q, fit.observable, fit.q_std, fit.T_cam_base, fit.marker_ids, fit.rms_px,
                            q_relative=q_rel, relative_valid=valid, warm_started=fit.warm_started,
                            rejected_ids=rejected_ids)
