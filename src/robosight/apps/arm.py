"""The arm tracker: markers on a robot arm -> joint angles, camera pose and end-effector pose, per frame.

:class:`ArmTrackStage` detects the arm's markers (video mode: :class:`~robosight.markers.MarkerTracker`)
and estimates joints by (b) :class:`~robosight.robot.ArmFitter` (all corners at once, warm-started), by (a)
:func:`~robosight.robot.joints_from_link_poses` (per-marker IPPE poses, relative link poses), or both.
Sinks: :func:`arm_record` for :class:`~robosight.io.JsonlSink`, :class:`ArmViewerSink` (rerun),
:class:`JointStreamSink` (TCP NDJSON). :func:`run_arm_demo` runs the synthetic sequence
(:class:`~robosight.synth.arm.ArmScene`) and scores it against the truth (:class:`ArmScorer`).

Frames as in :mod:`robosight.robot`: ``T_cam_base`` maps base coordinates into the camera frame; angles
are radians inside, degrees only in records and reports (named ``*_deg``).

Every frame the stage sees gets an estimate, whatever its markers: a joint this frame's markers cannot
fix (its link or the link before it hidden, only the base seen, no arm marker at all, markers with unusable
corners) is *held* at its last estimated value in the stream (NaN before it was ever estimated) and flagged
in :attr:`ArmFrameResult.held` and in the record's ``held`` list; nothing raises and no frame is dropped.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from robosight.camera import CameraModel
from robosight.environment import environment
from robosight.errors import FrameError, InputError
from robosight.frames import Frame, Result
from robosight.geometry import Transform
from robosight.markers.detect import MarkerDetector
from robosight.markers.tracking import MarkerTracker
from robosight.pipeline import RunStats, run_pipeline
from robosight.robot import (
    ArmDescription,
    ArmFitter,
    ArmNotVisibleError,
    joints_from_link_poses,
    link_poses_from_markers,
    observations_from_detections,
)
from robosight.robot.dh import BASE_LINK
from robosight.robot.estimate import marker_poses_from_observations, screen_observations
from robosight.tables import finite_percentile, format_cell

Method = Literal["fit", "relative", "both"]
METHODS: tuple[str, ...] = ("fit", "relative", "both")

#: Result key the stage writes (``result.extras[ARM_KEY]``).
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
    :func:`~robosight.robot.estimate.screen_observations`); ``rms_px`` the fit's corner RMS (NaN for method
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
    ``result.extras["arm"]`` (an :class:`ArmFrameResult`) on every frame. A frame without any arm marker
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
            result.extras[ARM_KEY] = self.held_estimate(camera)
            return
        try:
            est = self.estimate(obs, camera)
        except ArmNotVisibleError:
            rejected = screen_observations(self.arm, camera, obs)[1]
            est = self.held_estimate(camera, tuple(sorted(rejected)))
        if not est.estimated:  # arm markers seen, but none fixes a joint (only the base's, unusable corners)
            self.frames_failed += 1
        result.extras[ARM_KEY] = est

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
                T_end = Transform(T_cam_base.matrix @ arm.fk_end(q), "cam", "end", _validated=True)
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


# ----- records and sinks ---------------------------------------------------------------------------
def _pose_fields(T: NDArray[np.float64] | None, prefix: str) -> dict[str, Any]:
    if T is None:
        return {prefix: None}
    t = Transform(T, _validated=True)
    return {prefix: np.round(T, 9).tolist(), f"{prefix}_xyz_m": np.round(t.translation, 9).tolist(),
            f"{prefix}_quat_xyzw": np.round(t.as_quaternion(), 9).tolist()}


def _nan_list(a: NDArray[np.float64] | None, digits: int) -> list[float | None] | None:
    if a is None:
        return None
    return [round(float(x), digits) if math.isfinite(float(x)) else None for x in a]


def arm_record(frame: Frame, result: Result) -> dict[str, Any]:
    """The JSONL record (format ``robosight.arm_track``) of one frame: ``t``, ``index`` and ``arm``, an
    object on every frame the arm stage processed (``null`` only when no arm stage ran), with

    * ``q_rad``, ``q_deg``: joint readings; ``held`` (list of bools, one per joint): ``true`` where the
      joint was *not* estimated from this frame's markers and ``q`` repeats its last estimated value
      (``null`` if it never had one); a frame without arm markers has every joint held, ``n_markers`` 0;
    * ``q_std_deg`` (1-sigma, null where held), ``observable`` (the joints this frame's markers constrain),
      ``joint_names``, ``method``, ``n_markers``, ``marker_ids`` (used), ``rejected_marker_ids`` (arm
      markers detected but set aside: unusable corners), ``rms_px``, ``warm_started``;
    * ``T_cam_base`` (4x4, + ``_xyz_m`` / ``_quat_xyzw``), ``T_cam_end``, ``T_base_end`` (end-effector pose
      in the base frame), and ``q_relative_deg`` when method (a) ran.

    Unknown numbers are ``null``."""
    arm: ArmFrameResult | None = result.extras.get(ARM_KEY)
    rec: dict[str, Any] = {"t": round(float(frame.t), 6), "index": int(frame.index), "arm": None}
    if arm is None:
        return rec
    entry: dict[str, Any] = {
        "method": arm.method,
        "q_rad": _nan_list(arm.q, 9),
        "q_deg": _nan_list(np.degrees(arm.q), 6),
        "q_std_deg": _nan_list(np.degrees(arm.q_std), 6),
        "held": [bool(x) for x in arm.held],
        "observable": [bool(x) for x in arm.observable],
        "joint_names": list(arm.joint_names),
        "n_markers": arm.n_markers,
        "marker_ids": list(arm.marker_ids),
        "rejected_marker_ids": list(arm.rejected_ids),
        "rms_px": round(arm.rms_px, 6) if math.isfinite(arm.rms_px) else None,
        "warm_started": arm.warm_started,
    }
    entry.update(_pose_fields(None if arm.T_cam_base is None else arm.T_cam_base.matrix, "T_cam_base"))
    entry.update(_pose_fields(None if arm.T_cam_end is None else arm.T_cam_end.matrix, "T_cam_end"))
    entry.update(_pose_fields(arm.T_base_end, "T_base_end"))
    if arm.q_relative is not None:
        entry["q_relative_deg"] = _nan_list(np.degrees(arm.q_relative), 6)
    rec["arm"] = entry
    return rec


def _quality(arm: ArmFrameResult) -> dict[str, Any]:
    return {"rms_px": arm.rms_px, "n_markers": float(arm.n_markers), "q_std_deg": np.degrees(arm.q_std)}


class ArmViewerSink:
    """Logs every frame with an arm estimate to an :class:`~robosight.viz.viewer.ArmViewer` (3-D arm,
    camera, image, joint series, quality); frames that estimated no joint (all held) or whose joints are not
    all known are left out (the viewer keeps showing the last one). The camera image goes with every
    ``image_every``-th frame (0: never; raw images make recordings ~0.5 MB a frame). Closes the viewer."""

    def __init__(self, viewer: Any, image_every: int = 1) -> None:
        if image_every < 0:
            raise InputError("image_every must be >= 0")
        self.viewer = viewer
        self.image_every = int(image_every)
        self.logged = 0

    def write(self, frame: Frame, result: Result) -> None:
        arm: ArmFrameResult | None = result.extras.get(ARM_KEY)
        if arm is None or arm.T_base_links is None or not arm.estimated:
            return
        self.viewer.log_frame(
            frame.index, frame.t, arm.T_base_links, arm.q,
            image_bgr=frame.image if self.image_every and frame.index % self.image_every == 0 else None,
            T_cam_base=None if arm.T_cam_base is None else arm.T_cam_base.matrix,
            quality=_quality(arm),
        )
        self.logged += 1

    def close(self) -> None:
        self.viewer.close()


class JointStreamSink:
    """Sends each frame's joints as one NDJSON message (:func:`~robosight.io.joint_stream.joint_message`)
    through a :class:`~robosight.io.joint_stream.JointStreamServer`; frames that estimated no joint, or
    with a joint that never had a value, are not sent (a reader keeps its last good state); ``quality.held``
    flags the joints repeated from earlier frames. Closes the server on close when ``owns_server``."""

    def __init__(self, server: Any, owns_server: bool = True) -> None:
        self.server = server
        self.owns_server = owns_server
        self.sent = 0

    def write(self, frame: Frame, result: Result) -> None:
        from robosight.io.joint_stream import joint_message

        arm: ArmFrameResult | None = result.extras.get(ARM_KEY)
        if arm is None or not arm.estimated or not np.all(np.isfinite(arm.q)):
            return
        T_be = arm.T_base_end
        quality = {"rms_px": arm.rms_px if math.isfinite(arm.rms_px) else None, "n_markers": arm.n_markers,
                   "observable": [bool(x) for x in arm.observable], "held": [bool(x) for x in arm.held],
                   "q_std_deg": _nan_list(np.degrees(arm.q_std), 6)}
        self.server.send(joint_message(
            frame.t, frame.index, arm.q, arm.joint_names,
            T_cam_base=None if arm.T_cam_base is None else arm.T_cam_base.matrix,
            end_effector_xyz_m=None if T_be is None else T_be[:3, 3], quality=quality,
        ))
        self.sent += 1

    def close(self) -> None:
        if self.owns_server:
            self.server.close()


# ----- scoring against the synthetic truth ------------------------------------------------------------
def scored_joints(arm: ArmDescription, visible_ids: Sequence[int]) -> NDArray[np.bool_]:
    """Joints whose markers are visible in a frame: joint j (1-based) is scored when a fully visible marker
    lies on a link it moves (link >= j) and another on a link it does not move (link < j)."""
    li = np.array([arm.link_names.index(arm.link_of(int(m))) for m in visible_ids], dtype=np.intp)
    j = np.arange(1, arm.n_joints + 1)
    if li.size == 0:
        return np.zeros(arm.n_joints, dtype=bool)
    return np.asarray((li[None, :] >= j[:, None]).any(axis=1) & (li[None, :] < j[:, None]).any(axis=1), dtype=bool)


@dataclass
class ArmScorer:
    """A sink that compares each frame's estimate (``q``, and ``q_relative`` when present) with
    ``frame.truth`` (an :class:`~robosight.synth.arm.ArmTruth`). Held joints are not estimates: they count
    as not estimated (NaN), as does the end effector of a frame with any held joint; a frame that estimated
    no joint counts in :attr:`frames_without_estimate`."""

    arm: ArmDescription
    index: list[int] = field(default_factory=list)
    t: list[float] = field(default_factory=list)
    q_true: list[NDArray[np.float64]] = field(default_factory=list)
    q_est: list[NDArray[np.float64]] = field(default_factory=list)
    q_rel: list[NDArray[np.float64]] = field(default_factory=list)
    scored: list[NDArray[np.bool_]] = field(default_factory=list)
    ee_base_err_mm: list[float] = field(default_factory=list)
    ee_cam_err_mm: list[float] = field(default_factory=list)
    occluded: list[tuple[str, ...]] = field(default_factory=list)
    frames_without_estimate: int = 0

    def write(self, frame: Frame, result: Result) -> None:
        truth = frame.truth
        arm_res: ArmFrameResult | None = result.extras.get(ARM_KEY)
        n = self.arm.n_joints
        self.index.append(frame.index)
        self.t.append(frame.t)
        self.q_true.append(np.asarray(truth.q_true, dtype=np.float64))
        self.scored.append(scored_joints(self.arm, truth.visible_ids))
        self.occluded.append(tuple(truth.occluded_links))
        if arm_res is None or not arm_res.estimated:
            self.frames_without_estimate += 1
            self.q_est.append(np.full(n, np.nan))
            self.q_rel.append(np.full(n, np.nan))
            self.ee_base_err_mm.append(float("nan"))
            self.ee_cam_err_mm.append(float("nan"))
            return
        q = np.where(arm_res.held, np.nan, arm_res.q)
        self.q_est.append(q)
        self.q_rel.append(arm_res.q_relative.copy() if arm_res.q_relative is not None else np.full(n, np.nan))
        if np.all(np.isfinite(q)):
            p = self.arm.fk_end(q)[:3, 3]
            self.ee_base_err_mm.append(1000.0 * float(np.linalg.norm(p - truth.end_effector_base_m)))
        else:
            self.ee_base_err_mm.append(float("nan"))
        if arm_res.T_cam_end is not None and np.all(np.isfinite(q)):
            pc = arm_res.T_cam_end.translation
            self.ee_cam_err_mm.append(1000.0 * float(np.linalg.norm(pc - truth.T_cam_end[:3, 3])))
        else:
            self.ee_cam_err_mm.append(float("nan"))

    def close(self) -> None:
        pass

    def errors_deg(self, relative: bool = False) -> NDArray[np.float64]:
        """(frames, n) absolute joint errors in degrees (wrapped to +-180); NaN where not estimated."""
        est = np.array(self.q_rel if relative else self.q_est).reshape(-1, self.arm.n_joints)
        tru = np.array(self.q_true).reshape(-1, self.arm.n_joints)
        d = np.degrees(np.abs(np.remainder(est - tru + np.pi, 2 * np.pi) - np.pi))
        return d

    def occlusion_jumps_deg(self, relative: bool = False) -> dict[str, NDArray[np.float64]]:
        """Per occluded link: the largest |frame-to-frame change of the estimate - change of the truth| per
        joint (degrees, (n,)) over the frames inside its occlusion window and the first frame after it."""
        est = np.array(self.q_rel if relative else self.q_est).reshape(-1, self.arm.n_joints)
        tru = np.array(self.q_true).reshape(-1, self.arm.n_joints)
        jump = np.degrees(np.abs(np.diff(est, axis=0) - np.diff(tru, axis=0)))  # (F-1, n): frame k -> k+1
        out: dict[str, NDArray[np.float64]] = {}
        links = sorted({x for occ in self.occluded for x in occ})
        for link in links:
            inside = np.array([link in occ for occ in self.occluded])
            # change into frame k+1 counts if frame k+1 or frame k is inside the window (entry and exit)
            sel = inside[1:] | inside[:-1]
            with warnings.catch_warnings():  # a joint never estimated in the window gives NaN, not a warning
                warnings.simplefilter("ignore", RuntimeWarning)
                out[link] = np.nanmax(np.where(sel[:, None], jump, np.nan), axis=0) if sel.any() else np.full(
                    self.arm.n_joints, np.nan)
        return out


@dataclass
class JointRow:
    joint: str
    frames: int
    estimated: int
    median_deg: float
    p95_deg: float
    max_deg: float


@dataclass
class ArmSummary:
    """Accuracy and speed of one run: per joint (frames scored, median / p95 / max error in degrees),
    end-effector errors (mm, base frame from ``q`` and camera frame), fps of the stage alone."""

    method: str
    frames: int
    rows: list[JointRow]
    relative_rows: list[JointRow] | None
    ee_base_median_mm: float
    ee_base_p95_mm: float
    ee_cam_median_mm: float
    ee_cam_p95_mm: float
    frames_without_markers: int
    frames_without_estimate: int
    occlusion_jumps_deg: dict[str, list[float]]
    pipeline_fps: float
    pipeline_ms_per_frame: float
    render_ms_per_frame: float
    wall_time_s: float
    frames_skipped: int
    interrupted: bool
    signal: int | None = None  # SIGINT or SIGTERM when interrupted
    environment: dict[str, str] = field(default_factory=dict)


def joint_rows(scorer: ArmScorer, relative: bool) -> list[JointRow]:
    """One :class:`JointRow` per joint from ``scorer``'s errors (``relative``: the relative-rotation
    method's), degrees."""
    err = scorer.errors_deg(relative)
    scored = np.array(scorer.scored).reshape(-1, scorer.arm.n_joints)
    rows = []
    for j in range(scorer.arm.n_joints):
        e = err[scored[:, j], j]
        fin = e[np.isfinite(e)]
        rows.append(JointRow(f"q{j + 1} ({scorer.arm.link_names[j + 1]})", int(scored[:, j].sum()), int(fin.size),
                             finite_percentile(fin, 50), finite_percentile(fin, 95), float(fin.max()) if fin.size else float("nan")))
    return rows


def summarize_arm(scorer: ArmScorer, stats: RunStats, stage: ArmTrackStage, render_time_s: float) -> ArmSummary:
    n = max(stats.frames_processed, 1)
    ee_b = np.array(scorer.ee_base_err_mm)
    ee_c = np.array(scorer.ee_cam_err_mm)
    jumps = {k: [round(float(x), 4) for x in v] for k, v in scorer.occlusion_jumps_deg().items()}
    return ArmSummary(
        method=stage.method,
        frames=stats.frames_processed,
        rows=joint_rows(scorer, relative=stage.method == "relative"),
        relative_rows=joint_rows(scorer, relative=True) if stage.method == "both" else None,
        ee_base_median_mm=finite_percentile(ee_b, 50), ee_base_p95_mm=finite_percentile(ee_b, 95),
        ee_cam_median_mm=finite_percentile(ee_c, 50), ee_cam_p95_mm=finite_percentile(ee_c, 95),
        frames_without_markers=stage.frames_without_markers,
        frames_without_estimate=scorer.frames_without_estimate,
        occlusion_jumps_deg=jumps,
        pipeline_fps=stats.pipeline_fps,
        pipeline_ms_per_frame=1000.0 * stats.processing_time_s / n,
        render_ms_per_frame=1000.0 * render_time_s / max(stats.frames_read, 1),
        wall_time_s=stats.wall_time_s,
        frames_skipped=stats.frames_skipped,
        interrupted=stats.interrupted,
        signal=stats.signal,
        environment=environment(),
    )


TABLE_COLUMNS = ("joint", "frames", "estimated", "median °", "p95 °", "max °")


def table_rows(rows: list[JointRow]) -> list[tuple[str, ...]]:
    return [(r.joint, str(r.frames), str(r.estimated), format_cell(r.median_deg, 2), format_cell(r.p95_deg, 2), format_cell(r.max_deg, 2))
            for r in rows]


def summary_markdown(summary: ArmSummary, scene_text: str) -> str:
    lines = ["# robosight arm demo — joint angles against ground truth", "", scene_text, ""]
    blocks = [(f"method {summary.method}" + (" (b: joint fit)" if summary.method != "relative" else " (a)"),
               summary.rows)]
    if summary.relative_rows is not None:
        blocks.append(("method relative (a: per-link poses)", summary.relative_rows))
    for title, rows in blocks:
        lines += [f"## {title}", "", "| " + " | ".join(TABLE_COLUMNS) + " |", "|" + "---|" * len(TABLE_COLUMNS)]
        lines += ["| " + " | ".join(r) + " |" for r in table_rows(rows)]
        lines.append("")
    lines += [
        f"- end effector (from q, base frame): median {format_cell(summary.ee_base_median_mm, 2)} mm, p95 "
        f"{format_cell(summary.ee_base_p95_mm, 2)} mm; in the camera frame (with T_cam_base): median "
        f"{format_cell(summary.ee_cam_median_mm, 2)} mm, p95 {format_cell(summary.ee_cam_p95_mm, 2)} mm",
        "- a joint is scored in frames where a fully visible marker lies on a link it moves and another on a"
        " link it does not; 'estimated' counts the frames with a finite estimate",
        f"- frames: {summary.frames} (skipped {summary.frames_skipped}), without arm markers "
        f"{summary.frames_without_markers}, without an estimate {summary.frames_without_estimate}"
        + (" — interrupted" if summary.interrupted else ""),
    ]
    for link, jumps in summary.occlusion_jumps_deg.items():
        lines.append(f"- occlusion of {link}: largest frame-to-frame jump beyond the truth's, per joint: "
                     + ", ".join(f"q{j + 1} {format_cell(x, 2)}°" for j, x in enumerate(jumps)))
    lines += [
        f"- arm stage (detection + estimate): {summary.pipeline_ms_per_frame:.1f} ms/frame = "
        f"{summary.pipeline_fps:.0f} frames/s; rendering {summary.render_ms_per_frame:.1f} ms/frame; wall "
        f"{summary.wall_time_s:.1f} s",
        "- " + ", ".join(f"{k} {v}" for k, v in summary.environment.items()),
        "",
    ]
    return "\n".join(lines)


def run_arm_demo(
    out_dir: str | Path | None = "robosight-arm-demo",
    duration_s: float = 10.0,
    fps: float = 30.0,
    seed: int = 0,
    viewer_factory: Callable[[tuple[str, ...], NDArray[np.float64]], Any] | None = None,
    image_every: int = 10,
    method: str = "fit",
    occlusions: Sequence[tuple[str, float, float]] | None = None,
    annotate: Callable[[Frame, Result], NDArray[np.uint8]] | None = None,
    write_video: bool = True,
    progress: bool = False,
    camera_distance_m: float = 1.0,
    extra_sinks: Sequence[Any] = (),
    overwrite: bool = False,
) -> tuple[ArmSummary, Path | None]:
    """Render the synthetic arm sequence (:class:`~robosight.synth.arm.ArmScene`, desktop 4-DoF arm, camera
    ``camera_distance_m`` away), track it with :class:`ArmTrackStage` and score it against the truth.

    ``occlusions``: default hides the forearm's markers for 1 s from t = 40 % of the duration (pass ``[]``
    for none). Writes ``arm.jsonl``, ``summary.md`` and (``write_video``) ``arm.mp4`` in ``out_dir``
    (``None``: write nothing). ``viewer_factory(link_names, K)``: makes a 3-D viewer (e.g.
    :class:`robosight.viz.viewer.ArmViewer`; apps do not import viz) logged through :class:`ArmViewerSink`
    with the camera image on every ``image_every``-th frame. Returns the summary and the output folder.
    Existing outputs are refused before anything runs unless ``overwrite``; files are written atomically.
    """
    from robosight.files import atomic_write, check_all_writable
    from robosight.io import JsonlSink, SyntheticSource, VideoSink

    if out_dir is not None:
        check_all_writable([Path(out_dir) / n for n in ["arm.jsonl", "summary.md"] + (["arm.mp4"] if write_video else [])],
                           overwrite, make_parents=True)
    from robosight.synth.arm import demo_arm_scene

    arm, scene = demo_arm_scene(duration_s, fps, seed, occlusions, camera_distance_m)
    assert scene.camera is not None
    source = SyntheticSource(scene)
    stage = ArmTrackStage(arm, scene.camera, method=method, video=True)
    scorer = ArmScorer(arm)
    sinks: list[Any] = [scorer, *extra_sinks]
    out = None if out_dir is None else Path(out_dir)
    if out is not None:
        cam = scene.camera
        sinks.append(JsonlSink(out / "arm.jsonl", arm_record, header={
            "format": "robosight.arm_track", "arm": arm.name, "method": method,
            "joint_names": list(stage.joint_names), "units": {"q_rad": "rad", "q_deg": "deg", "xyz_m": "m"},
            "camera": {"K": cam.K.tolist(), "dist": cam.dist.tolist(), "size": list(cam.size)}}, overwrite=overwrite))
        if write_video:
            sinks.append(VideoSink(out / "arm.mp4", fps, annotate, overwrite=overwrite))
    if viewer_factory is not None:
        try:
            v = viewer_factory(tuple(arm.link_names), scene.camera.K)
        except BaseException:
            for sink in sinks:  # nothing was processed: the files made above write nothing
                getattr(sink, "discard", getattr(sink, "close", lambda: None))()
            raise
        sinks.append(ArmViewerSink(v, image_every=image_every))
    stats = run_pipeline(source, [stage], sinks, progress=progress, description="arm demo")
    summary = summarize_arm(scorer, stats, stage, source.render_time_s)
    if out is not None and stats.frames_processed:
        atomic_write(out / "summary.md", summary_markdown(summary, scene.describe()), overwrite)
    return summary, out
