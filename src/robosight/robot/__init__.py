"""Robot arms as data: DH chains, forward kinematics, marker mounts, joint angles from link markers.

API summary (frames ``T_a_b`` map frame ``b`` into ``a``; metres and radians; ``q`` (n,) joint readings)
-----------------------------------------------------------------------------------------------------
``robosight.robot.dh``
    ``DHLink(name, a, alpha, d, theta_offset=0.0, joint_type="revolute"|"prismatic", q_min=-pi, q_max=pi)``
    ``DHChain(name, links, convention="standard"|"modified", T_world_base=identity, T_last_end=identity)``
        ``.n_joints``, ``.link_names`` (``("base", link_1..link_n)``), ``.link_index(name)``,
        ``.fk(q) -> (..., n+1, 4, 4)`` = ``T_base_link_i`` (index 0 = identity), vectorized over ``q (..., n)``;
        ``.fk_end(q) -> (..., 4, 4)``; ``.joint_axes(q) -> (points, directions)`` each (..., n, 3) in the base
        frame; ``.jacobian(q) -> (..., 6, n)``; ``.clip(q)``; ``.q_min``, ``.q_max``, ``.prismatic``.
        Standard: ``T_{i-1,i} = Rz(theta) Tz(d) Tx(a) Rx(alpha)``; modified (Craig):
        ``Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_i) Tz(d_i)``; revolute ``theta = q + theta_offset``,
        prismatic ``d = q + d``.
``robosight.robot.arm``
    ``MarkerMount(link, marker_id, marker_length_m, T_link_marker)``, ``BodyMount(link, body, T_link_body)``
    ``ArmDescription(chain, dictionary, mounts=(), joint_zero_offsets=zeros(n), allow_unmarked=())``
        ``.markers_on(link) -> tuple[int]``, ``.marker_ids -> (M,)``, ``.link_of(id) -> str``,
        ``.T_link_marker(id)``, ``.marker_length_m(id)``, ``.marker_corners_in_link(id) -> (4, 3)``
        (TL, TR, BR, BL; marker frame x right, y up, z out), ``.marker_corners_in_base(q, ids=None)``,
        ``.fk(q)`` / ``.fk_end(q)`` (with ``joint_zero_offsets`` added), ``.replace(**fields)``.
``robosight.robot.arm_file`` (the arm YAML format; its names are also importable from ``robosight.robot.arm``)
    ``load_arm(path, require_markers=True) -> ArmDescription``, ``save_arm(arm, path) -> Path``, ``arm_to_fields(arm)``
``robosight.robot.library``
    ``desktop_4dof()``, ``ur5e()``, ``puma560()``, ``data_path(name) -> Path`` (shipped YAML), ``ARM_NAMES``.
``robosight.robot.estimate`` (method (a) in ``robot.relative``, marker screening in ``robot.observations``,
projection in ``robot.projection``; every name below is also importable from ``robosight.robot.estimate``)
    ``link_poses_from_markers(arm, marker_poses) -> dict[link, T_cam_link]``
    ``joints_from_link_poses(arm, T_cam_link, T_cam_base=None) -> JointEstimate(q, valid, method)``
    ``project_arm_markers(arm, camera, q, T_cam_base, visible_only=True) -> {id: (4, 2) px}``
    ``observations_from_detections(detections) -> {id: (4, 2)}``
    ``ArmFitter(arm, camera, T_cam_base_fixed=None, loss="soft_l1", f_scale_px=1.5)``
        ``.fit(observations, q0=None, T_cam_base0=None) -> ArmFit``; ``.reset()``; ``.last``.
    ``ArmFit``: ``q``, ``q_cov``, ``q_std``, ``observable``, ``T_cam_base``, ``T_cam_end``, ``T_base_link``,
        ``T_cam_link(name)``, ``rms_px``, ``per_marker_rms_px``, ``n_markers``, ``marker_ids``, ``nfev``,
        ``success``, ``warm_started``. ``ArmNotVisibleError`` when no arm marker is observed.
``robosight.robot.calibrate``
    ``calibrate_mounts(arm, frames=[(q_known, {id: corners})], camera, fixed_camera=True,
    T_cam_base0=None, calibrate_offsets=True, fixed_markers=None (= the base's markers))
    -> CalibrationResult(arm, T_cam_base, rms_px, rms_px_before, offsets_calibrated, n_observations, ...)``;
    ``save_arm(result.arm, path)`` writes it. The last joint's zero offset is only estimated when a marker
    on the last link is in ``fixed_markers`` (otherwise that link's mounts absorb it exactly).
"""

from robosight.robot.arm import ArmDescription, BodyMount, MarkerMount
from robosight.robot.arm_file import load_arm, save_arm
from robosight.robot.calibrate import CalibrationResult, calibrate_mounts
from robosight.robot.dh import DHChain, DHLink
from robosight.robot.estimate import (
    ArmFit,
    ArmFitter,
    ArmNotVisibleError,
    JointEstimate,
    joints_from_link_poses,
    link_poses_from_markers,
    observations_from_detections,
    project_arm_markers,
)
from robosight.robot.library import data_path, desktop_4dof, puma560, ur5e

__all__ = [
    "ArmDescription",
    "ArmFit",
    "ArmFitter",
    "ArmNotVisibleError",
    "BodyMount",
    "CalibrationResult",
    "DHChain",
    "DHLink",
    "JointEstimate",
    "MarkerMount",
    "calibrate_mounts",
    "data_path",
    "desktop_4dof",
    "joints_from_link_poses",
    "link_poses_from_markers",
    "load_arm",
    "observations_from_detections",
    "project_arm_markers",
    "puma560",
    "save_arm",
    "ur5e",
]
