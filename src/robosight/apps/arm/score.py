"""Scoring the arm stage against the synthetic truth (:class:`~robosight.synth.arm.ArmTruth`):
:class:`ArmScorer` (a sink) and its per-joint :class:`JointRow` tables."""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from robosight.apps.arm.stage import ArmFrameResult
from robosight.frames import Frame, Result
from robosight.robot import ArmDescription
from robosight.tables import finite_percentile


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
        arm_res: ArmFrameResult | None = result.arm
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
