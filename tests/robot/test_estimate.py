"""Joint angles from link markers against synthetic ground truth: corners projected through FK(q_true) and a
known camera pose with the demo camera (distortion included), plus pixel noise."""

from __future__ import annotations

import math

import numpy as np
import pytest
from robot_scenes import look_at

from robosight.camera import CameraModel
from robosight.geometry import Transform
from robosight.markers import MarkerDetections, solve_marker_pose
from robosight.robot import (
    ArmDescription,
    ArmFitter,
    ArmNotVisibleError,
    DHChain,
    DHLink,
    MarkerMount,
    desktop_4dof,
    joints_from_link_poses,
    link_poses_from_markers,
    observations_from_detections,
    project_arm_markers,
    ur5e,
)
from robosight.synth.scenes import demo_camera

NOISE_PX = 0.2


# About 1.1 m from the arm, on its right (-y) side and above: the side faces of the pitch links face it.
T_CAM_BASE = look_at((0.35, -0.9, 0.55), (0.1, 0.0, 0.18))
Q_LO = np.radians([-40.0, -60.0, -90.0, -80.0])
Q_HI = -Q_LO


@pytest.fixture(scope="module")
def arm() -> ArmDescription:
    return desktop_4dof()


@pytest.fixture(scope="module")
def camera() -> CameraModel:
    return demo_camera()


def noisy(obs, rng, sigma=NOISE_PX):
    return {k: v + rng.normal(0.0, sigma, v.shape) for k, v in obs.items()}


def true_end(arm, q, T_cam_base=T_CAM_BASE):
    return (T_cam_base.matrix @ arm.fk_end(q))[:3, 3]


# ----- method (a) ------------------------------------------------------------------------------------
def _exact_link_poses(arm, q, T_cam_base):
    T = arm.fk(q)
    return {name: Transform(T_cam_base.matrix @ T[i], "cam", name) for i, name in enumerate(arm.link_names)}


@pytest.mark.parametrize("build", [desktop_4dof, ur5e], ids=["desktop_4dof", "ur5e"])
def test_relative_method_is_exact_on_exact_link_poses(build):
    arm = build().replace(joint_zero_offsets=np.linspace(-0.05, 0.05, build().n_joints))
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = rng.uniform(arm.chain.q_min * 0.9, arm.chain.q_max * 0.9)
        est = joints_from_link_poses(arm, _exact_link_poses(arm, q, T_CAM_BASE))
        assert est.method == "relative" and est.valid.all()
        # UR joints turn +-360 degrees: a pose only fixes each angle modulo a full turn.
        np.testing.assert_allclose(np.remainder(est.q - q + np.pi, 2 * np.pi) - np.pi, 0.0, atol=1e-9)
        assert np.all((est.q >= arm.chain.q_min) & (est.q <= arm.chain.q_max))


def test_relative_method_is_exact_for_modified_dh_and_prismatic_joints():
    links = (DHLink("yaw", 0.0, 0.0, 0.2), DHLink("lift", 0.05, -math.pi / 2, 0.1, 0.3, "prismatic", 0.0, 0.4),
             DHLink("pitch", 0.1, math.pi / 2, 0.0, -0.4, q_min=-2.0, q_max=2.0))
    arm = ArmDescription(DHChain("mixed", links, "modified"), "6x6_250", (), allow_unmarked=("yaw", "lift", "pitch"))
    rng = np.random.default_rng(4)
    for _ in range(10):
        q = np.array([rng.uniform(-3, 3), rng.uniform(0, 0.4), rng.uniform(-2, 2)])
        est = joints_from_link_poses(arm, _exact_link_poses(arm, q, T_CAM_BASE))
        np.testing.assert_allclose(est.q, q, atol=1e-9)


def test_relative_method_needs_both_neighbours_of_a_joint(arm):
    q = np.radians([10.0, -20.0, 30.0, 15.0])
    poses = _exact_link_poses(arm, q, T_CAM_BASE)
    del poses["base"], poses["forearm"]
    est = joints_from_link_poses(arm, poses)
    np.testing.assert_array_equal(est.valid, [False, True, False, False])
    np.testing.assert_allclose(est.q[1], q[1], atol=1e-9)
    assert np.isnan(est.q[[0, 2, 3]]).all()
    # Joint 1 from a known camera pose instead of base markers.
    est = joints_from_link_poses(arm, poses, T_cam_base=T_CAM_BASE)
    np.testing.assert_array_equal(est.valid, [True, True, False, False])
    np.testing.assert_allclose(est.q[0], q[0], atol=1e-9)


def test_relative_method_from_noisy_marker_poses_is_reasonable(arm, camera):
    rng = np.random.default_rng(2)
    errors = []
    for _ in range(20):
        q = rng.uniform(Q_LO, Q_HI)
        obs = noisy(project_arm_markers(arm, camera, q, T_CAM_BASE), rng)
        poses = [solve_marker_pose(c, arm.marker_length_m(k), camera, k) for k, c in obs.items()]
        links = link_poses_from_markers(arm, poses)
        est = joints_from_link_poses(arm, links)
        errors.append(np.degrees(np.abs(est.q - q))[est.valid])
    e = np.concatenate(errors)
    assert len(e) > 60
    assert np.median(e) < 1.0 and np.percentile(e, 90) < 2.5


# ----- method (b) ------------------------------------------------------------------------------------
def test_joint_fit_meets_the_accuracy_targets(arm, camera):
    rng = np.random.default_rng(3)
    errors, end_errors, z = [], [], []
    for _ in range(25):
        q = rng.uniform(Q_LO, Q_HI)
        obs = noisy(project_arm_markers(arm, camera, q, T_CAM_BASE), rng)
        fit = ArmFitter(arm, camera).fit(obs)  # cold start every time
        assert fit.success and fit.observable.all() and not fit.warm_started
        errors.append(np.degrees(np.abs(fit.q - q)))
        end_errors.append(np.linalg.norm(fit.T_cam_end.translation - true_end(arm, q)))
        z.append((fit.q - q) / fit.q_std)
        assert fit.rms_px < 2 * NOISE_PX
    assert np.median(errors) < 0.3
    assert np.max(errors) < 1.5
    assert np.median(end_errors) < 2e-3 and np.max(end_errors) < 4e-3
    # The reported standard deviations are honest: normalised errors have an RMS near 1.
    assert 0.5 < np.sqrt(np.mean(np.square(z))) < 2.0


def test_joint_fit_is_exact_without_noise(arm, camera):
    q = np.radians([25.0, -30.0, 50.0, -20.0])
    fit = ArmFitter(arm, camera).fit(project_arm_markers(arm, camera, q, T_CAM_BASE))
    np.testing.assert_allclose(fit.q, q, atol=1e-6)
    dt, ang = fit.T_cam_base.distance_to(T_CAM_BASE)
    assert dt < 1e-6 and ang < 1e-6
    assert fit.rms_px < 1e-4
    assert (fit.T_cam_base.to_frame, fit.T_cam_base.from_frame) == ("cam", "base")
    np.testing.assert_allclose(fit.T_cam_link("forearm").matrix, T_CAM_BASE.matrix @ arm.fk(q)[3], atol=1e-6)


def test_warm_start_gives_the_same_answer_with_fewer_evaluations(arm, camera):
    rng = np.random.default_rng(5)
    fitter = ArmFitter(arm, camera)
    cold_nfev, warm_nfev = [], []
    q = np.radians([10.0, 10.0, -20.0, 30.0])
    for step in range(12):
        q = q + np.radians([1.0, -1.0, 1.5, -1.0])
        obs = noisy(project_arm_markers(arm, camera, q, T_CAM_BASE), rng)
        warm = fitter.fit(obs)
        cold = ArmFitter(arm, camera).fit(obs)
        assert warm.warm_started == (step > 0)
        np.testing.assert_allclose(warm.q, cold.q, atol=1e-5)
        if step > 0:
            warm_nfev.append(warm.nfev)
            cold_nfev.append(cold.nfev + 1)  # + the IPPE / method (a) start it needs first
    assert np.mean(warm_nfev) <= np.mean(cold_nfev)


def test_hidden_middle_link_leaves_every_joint_observable(arm, camera):
    rng = np.random.default_rng(6)
    q = np.radians([15.0, 20.0, -40.0, 30.0])
    obs = noisy(project_arm_markers(arm, camera, q, T_CAM_BASE), rng)
    full = ArmFitter(arm, camera).fit(obs)
    hidden = {k: v for k, v in obs.items() if arm.link_of(k) != "forearm"}
    assert len(hidden) < len(obs)
    part = ArmFitter(arm, camera).fit(hidden)
    assert part.observable.all()
    assert np.degrees(np.abs(part.q - full.q)).max() < 2.0


def test_hidden_last_link_flags_its_joint_and_holds_it(arm, camera):
    rng = np.random.default_rng(7)
    q = np.radians([15.0, 20.0, -40.0, 30.0])
    obs = noisy(project_arm_markers(arm, camera, q, T_CAM_BASE), rng)
    fitter = ArmFitter(arm, camera)
    full = fitter.fit(obs)
    hidden = {k: v for k, v in obs.items() if arm.link_of(k) != "hand"}
    part = fitter.fit(hidden)  # warm: joint 4 is held at the previous frame's value
    np.testing.assert_array_equal(part.observable, [True, True, True, False])
    assert part.q[3] == full.q[3]
    assert np.isnan(part.q_std[3]) and np.isfinite(part.q_std[:3]).all()
    assert np.degrees(np.abs(part.q[:3] - full.q[:3])).max() < 2.0


def test_joint_one_needs_base_markers_or_a_known_camera(arm, camera):
    rng = np.random.default_rng(8)
    q = np.radians([20.0, 20.0, -40.0, 30.0])
    obs = noisy(project_arm_markers(arm, camera, q, T_CAM_BASE), rng)
    no_base = {k: v for k, v in obs.items() if arm.link_of(k) != "base"}
    fit = ArmFitter(arm, camera).fit(no_base, q0=np.zeros(4), T_cam_base0=T_CAM_BASE)
    np.testing.assert_array_equal(fit.observable, [False, True, True, True])
    assert fit.q[0] == 0.0  # held: the base yaw is indistinguishable from the camera pose
    assert np.degrees(np.abs(fit.q[1:] - q[1:])).max() < 1.0
    fixed = ArmFitter(arm, camera, T_cam_base_fixed=T_CAM_BASE).fit(no_base)
    assert fixed.observable.all()
    assert np.degrees(np.abs(fixed.q - q)).max() < 1.0
    assert fixed.T_cam_base == T_CAM_BASE or fixed.T_cam_base.distance_to(T_CAM_BASE)[0] < 1e-12


def test_robust_loss_shrugs_off_a_bad_corner(arm, camera):
    rng = np.random.default_rng(9)
    q = np.radians([-15.0, 30.0, -60.0, 20.0])
    obs = noisy(project_arm_markers(arm, camera, q, T_CAM_BASE), rng)
    mid = sorted(k for k in obs if arm.link_of(k) == "upper_arm")[0]
    obs[mid] = obs[mid].copy()
    obs[mid][2] += [25.0, -18.0]  # one corner 30 px off
    plain = ArmFitter(arm, camera, loss="linear").fit(obs)
    fit = ArmFitter(arm, camera).fit(obs)  # soft_l1
    assert np.degrees(np.abs(plain.q - q)).max() > 3.0
    assert np.degrees(np.abs(fit.q - q)).max() < 1.0
    assert fit.per_marker_rms_px[mid] > 5.0
    hard = ArmFitter(arm, camera, loss="cauchy").fit(obs)
    assert np.degrees(np.abs(hard.q - q)).max() < 0.5


def test_fisheye_camera(arm):
    fish = CameraModel.from_intrinsics(380.0, 380.0, 320.0, 240.0, 640, 480, dist=[0.05, -0.01, 0.002, 0.0],
                                       model="fisheye")
    rng = np.random.default_rng(10)
    T_cb = look_at((0.3, -0.6, 0.45), (0.1, 0.0, 0.18))
    q = np.radians([10.0, 25.0, -50.0, 30.0])
    obs = noisy(project_arm_markers(arm, fish, q, T_cb), rng, 0.1)
    fit = ArmFitter(arm, fish).fit(obs)
    assert np.degrees(np.abs(fit.q - q)).max() < 1.0


def test_no_visible_marker_and_bad_corners_raise(arm, camera):
    fitter = ArmFitter(arm, camera)
    with pytest.raises(ArmNotVisibleError):
        fitter.fit({200: np.zeros((4, 2))})  # not an arm marker: ignored, nothing left
    with pytest.raises(ValueError):
        fitter.fit({3: np.zeros((3, 2))})


# ----- projection helper and detections ----------------------------------------------------------------
def test_projection_keeps_only_markers_facing_the_camera(arm, camera):
    q = np.radians([0.0, 0.0, 0.0, 0.0])
    seen = project_arm_markers(arm, camera, q, T_CAM_BASE)
    everything = project_arm_markers(arm, camera, q, T_CAM_BASE, visible_only=False)
    assert set(seen) < set(everything) == set(range(16))
    # The camera is on the -y side: the +z faces of the pitch links (normals along -y) are seen, the -z not.
    assert {7, 10, 13} <= set(seen) and not {8, 11, 14} & set(seen)
    corners_base = arm.marker_corners_in_base(q, [7])[0]
    np.testing.assert_allclose(everything[7], camera.project(T_CAM_BASE.apply(corners_base)), atol=1e-9)


def test_observations_from_detections_drop_duplicated_ids():
    det = MarkerDetections(np.array([3, 5, 3]), np.arange(24, dtype=float).reshape(3, 4, 2))
    obs = observations_from_detections(det)
    assert list(obs) == [5] and obs[5].shape == (4, 2)


def test_body_mount_markers_are_used_by_the_fit(camera):
    from robosight.markers import MarkerBody
    from robosight.robot import BodyMount

    base = desktop_4dof()
    cube = MarkerBody("cube", "6x6_250", {
        40: (Transform.from_rpy(0.0, 0.0, 0.0, [0.0, 0.0, 0.025]), 0.04),
        41: (Transform.from_rpy(math.pi / 2, 0.0, 0.0, [0.0, -0.025, 0.0]), 0.04),
    })
    mounts = tuple(m for m in base.mounts if not (isinstance(m, MarkerMount) and m.link == "hand"))
    arm = base.replace(mounts=mounts + (BodyMount("hand", cube, Transform.from_rt(np.eye(3), [-0.03, 0.0, 0.0])),))
    q = np.radians([5.0, 20.0, -40.0, 35.0])
    obs = project_arm_markers(arm, camera, q, T_CAM_BASE)
    assert {40, 41} & set(obs)
    fit = ArmFitter(arm, camera).fit(noisy(obs, np.random.default_rng(11)))
    assert fit.observable[3] and np.degrees(np.abs(fit.q - q)).max() < 1.0


def test_a_singular_arm_pose_holds_and_flags_a_joint():
    """UR5e with q5 = 0 lines up the wrist axes with the three parallel shoulder/elbow/wrist axes: from the
    base and the last link's markers only the combination is seen. The fit must say so (hold and flag a
    joint) instead of reporting every joint observable; away from the singularity all six are observable."""
    from robosight.robot import ArmFitter, project_arm_markers, ur5e
    from robosight.synth.arm import look_at_T_cam_base
    from robosight.synth.scenes import demo_camera

    arm, cam = ur5e(), demo_camera()
    T = look_at_T_cam_base((0, 0, 0.4), 2.0, -60, 30)
    keep = set(arm.markers_on("base")) | set(arm.markers_on("wrist_3"))
    rng = np.random.default_rng(0)
    for q5, expect_all in ((0.0, False), (0.8, True)):
        q = np.array([0.3, -1.2, 1.0, -0.5, q5, 0.4])
        obs = {k: v + rng.normal(0, 0.3, (4, 2)) for k, v in project_arm_markers(arm, cam, q, T).items()
               if k in keep}
        fit = ArmFitter(arm, cam).fit(obs, q0=q + 0.05, T_cam_base0=T)
        assert bool(fit.observable.all()) == expect_all, (q5, fit.observable)
        if not expect_all:
            assert np.isnan(fit.q_std[~fit.observable]).all()


# ----- every frame survives: what the markers cannot fix is held and flagged (issue 12) -------------------
# Observations are the renderer's exact marker corners (ArmScene truth) for the markers it reports visible,
# cut down to each case.
@pytest.fixture(scope="module")
def rendered():
    from robosight.synth.arm import ArmScene

    arm = desktop_4dof()
    scene = ArmScene(arm, duration_s=0.3, fps=10.0, seed=1)
    return arm, scene.camera, [scene.render(i)[1] for i in range(3)]


def truth_obs(arm, truth, links=None):
    """``{id: corners}`` of the truth's visible markers on ``links`` (default: all)."""
    return {m: truth.marker_corners_px[m].copy() for m in truth.visible_ids
            if links is None or arm.link_of(m) in links}


def angle_err_deg(q, q_true):
    return np.degrees(np.abs(q - q_true))


@pytest.mark.parametrize("fixed_camera", [False, True], ids=["free_camera", "fixed_camera"])
def test_only_base_markers_fit_the_camera_and_hold_every_joint(rendered, fixed_camera):
    arm, cam, truths = rendered
    fitter = ArmFitter(arm, cam, T_cam_base_fixed=truths[0].T_cam_base if fixed_camera else None)
    full = fitter.fit(truth_obs(arm, truths[0]))
    assert full.observable.all()
    part = fitter.fit(truth_obs(arm, truths[1], {"base"}))  # raised on reshape(-1, 0) before
    assert part.held.all() and not part.observable.any()
    np.testing.assert_array_equal(part.q, full.q)  # held at the last solution, exactly
    assert np.isnan(part.q_std).all()
    assert part.T_cam_base.distance_to(truths[1].T_cam_base)[0] < 1e-3
    assert set(part.marker_ids) <= set(arm.markers_on("base")) and part.rms_px < 1e-3


def test_no_marker_at_all_raises_not_visible_and_keeps_the_last_solution(rendered):
    arm, cam, truths = rendered
    fitter = ArmFitter(arm, cam)
    full = fitter.fit(truth_obs(arm, truths[0]))
    with pytest.raises(ArmNotVisibleError):
        fitter.fit({})
    assert fitter.last is full
    again = fitter.fit(truth_obs(arm, truths[1]))
    assert again.warm_started and angle_err_deg(again.q, truths[1].q_true).max() < 0.01


def test_link_markers_without_the_base_hold_joint_one(rendered):
    arm, cam, truths = rendered
    fitter = ArmFitter(arm, cam)
    full = fitter.fit(truth_obs(arm, truths[0]))
    part = fitter.fit(truth_obs(arm, truths[1], {"turret", "upper_arm", "forearm", "hand"}))
    np.testing.assert_array_equal(part.held, [True, False, False, False])
    assert part.q[0] == full.q[0]  # the base yaw cannot be told from the camera pose: held, not guessed
    assert angle_err_deg(part.q[1:], truths[1].q_true[1:]).max() < 0.01


def test_one_marker_per_link_fixes_every_joint_from_a_cold_start(rendered):
    arm, cam, truths = rendered
    for truth in truths:
        obs = truth_obs(arm, truth)
        one = {}
        for m in sorted(obs):
            one.setdefault(arm.link_of(m), m)
        assert len(one) == 5
        fit = ArmFitter(arm, cam).fit({m: obs[m] for m in one.values()})
        assert fit.observable.all() and not fit.warm_started
        assert angle_err_deg(fit.q, truth.q_true).max() < 0.01


def test_a_single_marker_on_the_last_link_holds_every_joint(rendered):
    arm, cam, truths = rendered
    obs = truth_obs(arm, truths[0], {"hand"})
    fit = ArmFitter(arm, cam).fit({min(obs): obs[min(obs)]})
    assert fit.held.all() and np.isfinite(fit.q).all() and fit.rms_px < 1e-3  # only the camera pose moves


def _nan_corner(c):
    c[1, 0] = np.nan
    return c


def _inf_corner(c):
    c[2, 1] = np.inf
    return c


def _collinear(c):
    return np.column_stack([np.linspace(c[0, 0], c[2, 0], 4), np.linspace(c[0, 1], c[2, 1], 4)])


def _coincident(c):
    return np.repeat(c[:1], 4, axis=0)


def _far_outside(c):
    return c + 1e12


@pytest.mark.parametrize("corrupt", [_nan_corner, _inf_corner, _collinear, _coincident, _far_outside],
                         ids=["nan", "inf", "collinear", "coincident", "far_outside"])
def test_unusable_corners_are_set_aside_named_and_the_rest_fitted(rendered, corrupt):
    arm, cam, truths = rendered
    obs = truth_obs(arm, truths[0])
    bad = min(m for m in obs if arm.link_of(m) == "base")
    clean = ArmFitter(arm, cam).fit({m: c for m, c in obs.items() if m != bad})
    obs[bad] = corrupt(obs[bad])
    fit = ArmFitter(arm, cam).fit(obs)
    assert fit.rejected_ids == (bad,) and bad not in fit.marker_ids
    np.testing.assert_allclose(fit.q, clean.q, atol=1e-9)
    assert angle_err_deg(fit.q, truths[0].q_true).max() < 0.01


def test_only_unusable_corners_raise_not_visible_naming_why(rendered):
    arm, cam, truths = rendered
    obs = {m: np.full((4, 2), np.nan) for m in truth_obs(arm, truths[0])}
    with pytest.raises(ArmNotVisibleError, match="not finite"):
        ArmFitter(arm, cam).fit(obs)


def test_screen_observations_splits_usable_from_rejected(rendered):
    from robosight.robot.estimate import screen_observations

    arm, cam, truths = rendered
    obs = truth_obs(arm, truths[0])
    a, b = sorted(obs)[:2]
    obs[a] = _collinear(obs[a])
    obs[b] = _nan_corner(obs[b])
    obs[200] = np.zeros((4, 2))  # not on the arm: somebody else's marker, dropped without a word
    usable, rejected = screen_observations(arm, cam, obs)
    assert set(usable) == set(obs) - {a, b, 200}
    assert set(rejected) == {a, b} and "collinear" in rejected[a] and "finite" in rejected[b]
    with pytest.raises(ValueError):
        screen_observations(arm, cam, {a: np.zeros((3, 2))})


def test_a_non_finite_start_is_refused(rendered):
    arm, cam, truths = rendered
    with pytest.raises(ValueError, match="q0"):
        ArmFitter(arm, cam).fit(truth_obs(arm, truths[0]), q0=[0.0, np.nan, 0.0, 0.0])
