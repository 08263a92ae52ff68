"""Hand-eye data types: the per-pose target observations, one method's answer and the full result.

Frames and conventions: see the :mod:`robosight.calib.handeye` package docstring.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from robosight.camera import CameraModel
from robosight.errors import InputError
from robosight.geometry import Transform

Setup = Literal["eye_in_hand", "eye_to_hand"]

SETUPS: tuple[str, ...] = ("eye_in_hand", "eye_to_hand")


# ===================================================================================================
# Data types
# ===================================================================================================
@dataclass(frozen=True)
class TargetObservations:
    """Per-pose observations of the target for the joint reprojection refinement.

    ``object_points[i]`` (N_i, 3) metres in the target frame and ``image_points[i]`` (N_i, 2) distorted
    pixels of ``camera``, for pose ``i`` (same order as the poses handed to :func:`solve_hand_eye`).
    Raises :class:`InputError` on mismatched lengths or shapes.
    """

    camera: CameraModel
    object_points: tuple[NDArray[np.float64], ...]
    image_points: tuple[NDArray[np.float64], ...]

    def __post_init__(self) -> None:
        if not isinstance(self.camera, CameraModel):
            raise InputError(f"camera must be a CameraModel, got {type(self.camera).__name__}")
        if len(self.object_points) != len(self.image_points):
            raise InputError(
                f"{len(self.object_points)} object point sets but {len(self.image_points)} image point sets"
            )
        objs, imgs = [], []
        for i, (o, p) in enumerate(zip(self.object_points, self.image_points)):
            o = np.asarray(o, dtype=np.float64).reshape(-1, 3) if np.size(o) % 3 == 0 else np.asarray(o)
            p = np.asarray(p, dtype=np.float64).reshape(-1, 2) if np.size(p) % 2 == 0 else np.asarray(p)
            if o.ndim != 2 or o.shape[1] != 3 or p.ndim != 2 or p.shape[1] != 2 or len(o) != len(p):
                raise InputError(
                    f"pose {i}: object points must be (N, 3) and image points (N, 2) with the same N, "
                    f"got {np.shape(o)} and {np.shape(p)}"
                )
            if len(o) < 3 or not (np.all(np.isfinite(o)) and np.all(np.isfinite(p))):
                raise InputError(f"pose {i}: need at least 3 finite point correspondences, got {len(o)}")
            o.setflags(write=False)
            p.setflags(write=False)
            objs.append(o)
            imgs.append(p)
        object.__setattr__(self, "object_points", tuple(objs))
        object.__setattr__(self, "image_points", tuple(imgs))

    def __len__(self) -> int:
        return len(self.object_points)


@dataclass(frozen=True)
class MethodResult:
    """One method's answer: ``X`` (the unknown), ``Y`` (the fixed transform), per-pose loop residuals."""

    method: str
    X: Transform
    Y: Transform
    rotation_residual_deg: NDArray[np.float64]
    translation_residual_mm: NDArray[np.float64]
    reprojection_rms_px: float | None = None

    @property
    def median_rotation_deg(self) -> float:
        return float(np.median(self.rotation_residual_deg))

    @property
    def median_translation_mm(self) -> float:
        return float(np.median(self.translation_residual_mm))


@dataclass(frozen=True)
class HandEyeResult:
    """Result of :func:`solve_hand_eye`.

    * ``transform``: the unknown, ``T_gripper_cam`` (eye-in-hand) or ``T_base_cam`` (eye-to-hand), with
      frame names; ``target_transform``: ``T_base_target`` or ``T_gripper_target``.
    * ``method``: the method that gave ``transform`` (``"tsai"`` ... or ``"<method>+refined"``).
    * ``rotation_residual_deg`` / ``translation_residual_mm`` (n,): closed-loop residual of every pose.
    * ``inconsistent_poses``: indices of poses whose residuals stand out (see the package docstring).
    * ``warnings``: human-readable problems with the data (few poses, degenerate or small motion, ...).
    * ``methods``: every closed-form method that was run, by name (plus ``"refined"`` if refinement ran).
    * ``reprojection_rms_before_px`` / ``after``: RMS pixel distance over all observed points with the best
      closed-form answer and after the joint refinement (None without observations).
    * ``pose_names``: image name of each pose where known (:func:`run_hand_eye`); ``skipped``: pose/image
      pairs :func:`run_hand_eye` dropped because the board was not found, one line each.
    * ``axis_spread_deg``: the largest angle between the axes of the robot's relative rotations;
      ``max_relative_rotation_deg``: the largest relative rotation between two poses.
    """

    setup: str
    method: str
    transform: Transform
    target_transform: Transform
    rotation_residual_deg: NDArray[np.float64]
    translation_residual_mm: NDArray[np.float64]
    inconsistent_poses: tuple[int, ...]
    warnings: tuple[str, ...]
    methods: Mapping[str, MethodResult]
    reprojection_rms_before_px: float | None = None
    reprojection_rms_after_px: float | None = None
    axis_spread_deg: float = float("nan")
    max_relative_rotation_deg: float = float("nan")
    pose_names: tuple[str | None, ...] = field(default=())
    skipped: tuple[str, ...] = field(default=())

    @property
    def n_poses(self) -> int:
        return len(self.rotation_residual_deg)

    @property
    def refined(self) -> bool:
        return self.method.endswith("+refined")

    @property
    def T_gripper_cam(self) -> Transform:
        """The eye-in-hand answer; :class:`InputError` for an eye-to-hand result."""
        return self._named("eye_in_hand", self.transform, "T_gripper_cam")

    @property
    def T_base_target(self) -> Transform:
        return self._named("eye_in_hand", self.target_transform, "T_base_target")

    @property
    def T_base_cam(self) -> Transform:
        """The eye-to-hand answer; :class:`InputError` for an eye-in-hand result."""
        return self._named("eye_to_hand", self.transform, "T_base_cam")

    @property
    def T_gripper_target(self) -> Transform:
        return self._named("eye_to_hand", self.target_transform, "T_gripper_target")

    def _named(self, setup: str, value: Transform, name: str) -> Transform:
        if self.setup != setup:
            raise InputError(f"{name} is the {setup} unknown; this result is {self.setup}")
        return value

    def table(self) -> str:
        """A plain-text table comparing the methods: median and max loop residuals (rotation in degrees,
        translation in millimetres) and the reprojection RMS (pixels, "-" without observations); columns
        separated by ``|`` and right-aligned under their headers; ``*`` marks the answer (the best
        closed-form method, and the refinement started from it)."""
        heads = ("method", "rot med (deg)", "rot max (deg)", "trans med (mm)", "trans max (mm)", "reproj (px)")
        rows = []
        for name, m in self.methods.items():
            rp = "-" if m.reprojection_rms_px is None else f"{m.reprojection_rms_px:.3f}"
            mark = " *" if self.method.split("+")[0] == name or (name == "refined" and self.refined) else ""
            rows.append((name, f"{m.median_rotation_deg:.4f}", f"{m.rotation_residual_deg.max():.4f}",
                         f"{m.median_translation_mm:.3f}", f"{m.translation_residual_mm.max():.3f}", rp, mark))
        widths = [max(len(h), *(len(r[k]) for r in rows)) for k, h in enumerate(heads)]

        def line(cells) -> str:
            first = f"{cells[0]:<{widths[0]}}"
            return " | ".join([first] + [f"{c:>{w}}" for c, w in zip(cells[1:], widths[1:])])

        lines = [line(heads), "-+-".join("-" * w for w in widths)]
        lines += [line(r[:-1]) + r[-1] for r in rows]
        if any(r[-1] for r in rows):
            lines.append("* the answer: the chosen closed-form method and, if refined, the refinement from it")
        return "\n".join(lines)
