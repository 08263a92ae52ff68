"""Joint angles of a marker-tracked arm, method (a) of :mod:`robosight.robot.estimate` — *relative*: each
link's pose from its own markers (:func:`link_poses_from_markers`), then joint ``i`` from the relative pose of
links ``i-1`` and ``i`` projected on the joint's axis. Closed form, needs no camera pose, but every joint needs
both of its neighbouring links seen (joint 1 needs the base: a base marker or a known ``T_cam_base``).

Frames: ``T_cam_link`` is link frame -> camera frame; link frames are the DH frames of
:mod:`robosight.robot.dh`; ``q`` are joint readings (see :mod:`robosight.robot.arm` for the zero offsets).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from robosight.errors import InputError
from robosight.geometry import Transform
from robosight.markers.pose import MarkerPose
from robosight.robot.arm import ArmDescription
from robosight.robot.dh import BASE_LINK


@dataclass(frozen=True)
class JointEstimate:
    """Joint readings ``q`` (n,) (radians / metres), ``valid`` (n,) which of them could be computed, and
    the ``method`` that made them. Invalid entries are NaN."""

    q: NDArray[np.float64]
    valid: NDArray[np.bool_]
    method: str = "relative"


def _rotation_mean(rotations: list[NDArray[np.float64]]) -> NDArray[np.float64]:
    if len(rotations) == 1:
        return rotations[0]
    return Rotation.from_matrix(np.array(rotations)).mean().as_matrix()


def link_poses_from_markers(arm: ArmDescription, marker_poses: Sequence[MarkerPose]) -> dict[str, Transform]:
    """``T_cam_link`` for every link with at least one marker in ``marker_poses``.

    Each marker gives ``T_cam_marker @ T_link_marker^-1``; a link's candidates are averaged (chordal
    rotation mean, mean translation). For a marker whose IPPE solutions are ``ambiguous``, the solution
    whose link rotation agrees best with the link's unambiguous markers is used (with none, the better
    one). Poses of ids not on the arm are ignored; so is a second pose of the same id.
    """
    by_link: dict[int, list[tuple[MarkerPose, NDArray[np.float64]]]] = {}
    seen: set[int] = set()
    for mp in marker_poses:
        if not isinstance(mp, MarkerPose):
            raise InputError(f"marker_poses must be MarkerPose objects, got {type(mp).__name__}")
        mid = int(mp.marker_id)
        if mid in seen or not arm.has_marker(mid):
            continue
        seen.add(mid)
        inv = np.asarray(arm.T_link_marker(mid).inverse().matrix, dtype=np.float64)
        by_link.setdefault(arm.marker_link_indices[arm.marker_row(mid)], []).append((mp, inv))
    out: dict[str, Transform] = {}
    for li, items in sorted(by_link.items()):
        firm = [mp.T_cam_marker.matrix @ inv for mp, inv in items if not (mp.ambiguous and mp.alternative is not None)]
        ref = _rotation_mean([m[:3, :3] for m in firm]) if firm else None
        cands = []
        for mp, inv in items:
            best = mp.T_cam_marker.matrix @ inv
            if mp.ambiguous and mp.alternative is not None:
                if ref is None:
                    ref = best[:3, :3]
                alt = mp.alternative.matrix @ inv
                if np.trace(ref.T @ alt[:3, :3]) > np.trace(ref.T @ best[:3, :3]):
                    best = alt
            cands.append(best)
        R = _rotation_mean([c[:3, :3] for c in cands])
        t = np.mean([c[:3, 3] for c in cands], axis=0)
        name = arm.link_names[li]
        out[name] = Transform.from_rt(R, t, "cam", name)
    return out


def _wrap_into(q: float, lo: float, hi: float) -> float:
    """``q`` moved by whole turns to lie in ``[lo, hi]`` if it can, else next to the limits' centre."""
    centre = 0.5 * (lo + hi)
    q = centre + math.remainder(q - centre, 2 * math.pi)
    for cand in (q, q - 2 * math.pi, q + 2 * math.pi):
        if lo <= cand <= hi:
            return cand
    return q


def joint_from_relative_pose(arm: ArmDescription, joint: int, T_prev_link: NDArray[np.float64]) -> float:
    """Joint reading ``q_joint`` (``joint`` 0-based) from ``T_{i-1,i}`` (4, 4): the pose of link ``i``
    in link ``i-1``, measured. The rotation is projected on the joint axis (least-squares angle:
    standard ``N = R Rx(alpha)^T``, modified ``N = Rx(alpha)^T R``, ``theta = atan2(N10 - N01, N00 + N11)``);
    a prismatic joint reads its slide from the translation along that axis."""
    link = arm.chain.links[joint]
    ca, sa = math.cos(link.alpha), math.sin(link.alpha)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, ca, -sa], [0.0, sa, ca]])
    R, t = T_prev_link[:3, :3], T_prev_link[:3, 3]
    off = float(arm.joint_zero_offsets[joint])
    if link.joint_type == "prismatic":
        dz = t[2] if arm.chain.convention == "standard" else (rx.T @ t)[2]
        return float(dz - link.d - off)
    N = R @ rx.T if arm.chain.convention == "standard" else rx.T @ R
    theta = math.atan2(N[1, 0] - N[0, 1], N[0, 0] + N[1, 1])
    return _wrap_into(theta - link.theta_offset - off, link.q_min, link.q_max)


def joints_from_link_poses(
    arm: ArmDescription, T_cam_link: Mapping[str, Transform], T_cam_base: Transform | None = None
) -> JointEstimate:
    """Method (a): joint readings from link poses in the camera frame (``T_cam_link[name]``).

    Joint ``i`` (1-based) is computed exactly when the poses of link ``i-1`` and link ``i`` are both
    given, from ``T_{i-1,i} = T_cam_link[i-1]^-1 @ T_cam_link[i]``; link 0 is ``"base"``, which may come
    from ``T_cam_link["base"]`` (base markers) or from ``T_cam_base``. No other joint is involved, so a
    hidden link only costs the joints on either side of it; the camera pose is never needed. Exact
    for exact poses; with noisy poses the rotation is projected on the joint axis (least squares).
    """
    poses = dict(T_cam_link)
    if BASE_LINK not in poses and T_cam_base is not None:
        poses[BASE_LINK] = T_cam_base
    n = arm.n_joints
    q = np.full(n, np.nan)
    valid = np.zeros(n, dtype=bool)
    names = arm.link_names
    for j in range(n):
        a, b = poses.get(names[j]), poses.get(names[j + 1])
        if a is None or b is None:
            continue
        rel = np.linalg.inv(a.matrix) @ b.matrix
        q[j] = joint_from_relative_pose(arm, j, rel)
        valid[j] = True
    return JointEstimate(q, valid, "relative")
