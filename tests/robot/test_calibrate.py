"""Mount calibration against ground truth: a 'true' arm whose markers sit a few mm / degrees off the
nominal description and whose joints have zero offsets of a few degrees; frames at known joint readings
are projected through the true arm and calibrated from the nominal one."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from robot_scenes import look_at
from scipy.spatial.transform import Rotation

from robosight.errors import InputError
from robosight.geometry import Transform
from robosight.robot import MarkerMount, calibrate_mounts, desktop_4dof, load_arm, project_arm_markers, save_arm
from robosight.synth.scenes import demo_camera

TRUE_OFFSETS_DEG = np.array([3.0, -2.5, 2.0, -3.0])
# Base markers define the base frame; marker 13 (hand side) defines the hand's zero. Both are exact.
REFERENCE = (0, 1, 2, 3, 13)
Q_LO = np.radians([-40.0, -60.0, -90.0, -80.0])


T_CAM_BASE = look_at((0.25, -0.6, 0.45), (0.1, 0.0, 0.2))  # ~0.7 m away


def _true_arm(rng):
    nominal = desktop_4dof()
    mounts = []
    for m in nominal.mounts:
        assert isinstance(m, MarkerMount)
        if m.marker_id in REFERENCE:
            mounts.append(m)
            continue
        rot = Rotation.from_rotvec(rng.normal(0, 1, 3) * np.radians(2.0)).as_matrix()
        d = Transform.from_rt(rot, rng.normal(0, 0.003, 3))
        mounts.append(MarkerMount(m.link, m.marker_id, m.marker_length_m,
                                  Transform((m.T_link_marker @ d).matrix, m.link, f"marker_{m.marker_id}")))
    return nominal, nominal.replace(mounts=tuple(mounts), joint_zero_offsets=np.radians(TRUE_OFFSETS_DEG))


def _frames(arm, camera, rng, n, T_cam_base=None, noise_px=0.2):
    frames, cams = [], []
    for _ in range(n):
        q = rng.uniform(Q_LO, -Q_LO)
        T = T_cam_base if T_cam_base is not None else look_at(
            (0.25 + rng.normal(0, 0.1), -0.6 + rng.normal(0, 0.1), 0.45 + rng.normal(0, 0.1)), (0.1, 0.0, 0.2))
        obs = project_arm_markers(arm, camera, q, T)
        frames.append((q, {k: v + rng.normal(0, noise_px, v.shape) for k, v in obs.items()}))
        cams.append(T)
    return frames, cams


@pytest.fixture(scope="module")
def fixed_camera_case():
    rng = np.random.default_rng(0)
    nominal, true = _true_arm(rng)
    camera = demo_camera()
    frames, _ = _frames(true, camera, rng, 40, T_CAM_BASE)
    result = calibrate_mounts(nominal, frames, camera, fixed_camera=True, fixed_markers=REFERENCE)
    return nominal, true, result


def test_fixed_camera_calibration_recovers_mounts_and_zero_offsets(fixed_camera_case):
    nominal, true, result = fixed_camera_case
    assert result.success and result.fixed_camera
    assert result.rms_px_before > 1.0 and result.rms_px < 0.25
    assert result.offsets_calibrated.all()
    np.testing.assert_allclose(np.degrees(result.arm.joint_zero_offsets), TRUE_OFFSETS_DEG, atol=0.2)
    checked = 0
    for mid in nominal.marker_ids:
        if mid in REFERENCE or result.n_observations.get(int(mid), 0) < 10:
            continue  # markers seen in a handful of oblique views are reported, not promised
        dt, ang = result.arm.T_link_marker(mid).distance_to(true.T_link_marker(mid))
        assert dt < 0.5e-3 and np.degrees(ang) < 0.2, (mid, dt, np.degrees(ang))
        checked += 1
    assert checked >= 6
    dt, ang = result.T_cam_base[0].distance_to(T_CAM_BASE)
    assert dt < 1e-3 and np.degrees(ang) < 0.2


def test_unseen_and_reference_mounts_are_held(fixed_camera_case):
    nominal, _, result = fixed_camera_case
    for mi, m in enumerate(nominal.mounts):
        seen = m.marker_id in result.n_observations
        assert result.mounts_calibrated[mi] == (seen and m.marker_id not in REFERENCE)
        if not result.mounts_calibrated[mi]:
            assert result.arm.mounts[mi] == m


def test_calibrated_arm_saves_and_reloads(fixed_camera_case, tmp_path: Path):
    _, _, result = fixed_camera_case
    back = load_arm(save_arm(result.arm, tmp_path / "calibrated.yaml"))
    np.testing.assert_allclose(back.joint_zero_offsets, result.arm.joint_zero_offsets, atol=1e-12)
    for mid in back.marker_ids:
        np.testing.assert_allclose(back.T_link_marker(mid).matrix, result.arm.T_link_marker(mid).matrix, atol=1e-12)
    assert "zero offset" in result.report()


def test_moving_camera_calibration(tmp_path: Path):
    rng = np.random.default_rng(1)
    nominal, true = _true_arm(rng)
    camera = demo_camera()
    frames, cams = _frames(true, camera, rng, 30)
    result = calibrate_mounts(nominal, frames, camera, fixed_camera=False, fixed_markers=REFERENCE)
    assert len(result.T_cam_base) == 30 and result.rms_px < 0.25
    np.testing.assert_allclose(np.degrees(result.arm.joint_zero_offsets), TRUE_OFFSETS_DEG, atol=0.3)
    for mid in nominal.marker_ids:
        if mid in REFERENCE or result.n_observations.get(int(mid), 0) < 10:
            continue
        dt, ang = result.arm.T_link_marker(mid).distance_to(true.T_link_marker(mid))
        assert dt < 1e-3 and np.degrees(ang) < 0.6, (mid, dt, np.degrees(ang))
    assert max(T.distance_to(c)[0] for T, c in zip(result.T_cam_base, cams)) < 3e-3


def test_default_gauge_holds_the_last_joint_offset():
    # Without a held marker on the hand, the hand's mounts absorb its zero offset exactly: it is held.
    rng = np.random.default_rng(2)
    nominal, true = _true_arm(rng)
    camera = demo_camera()
    frames, _ = _frames(true, camera, rng, 15, T_CAM_BASE, noise_px=0.0)
    result = calibrate_mounts(nominal, frames, camera)
    np.testing.assert_array_equal(result.offsets_calibrated, [True, True, True, False])
    assert result.arm.joint_zero_offsets[3] == 0.0
    np.testing.assert_allclose(np.degrees(result.arm.joint_zero_offsets[:3]), TRUE_OFFSETS_DEG[:3], atol=0.05)
    assert result.rms_px < 0.02


def test_bad_frames_raise():
    arm = desktop_4dof()
    camera = demo_camera()
    with pytest.raises(InputError):
        calibrate_mounts(arm, [], camera)
    with pytest.raises(InputError, match="q_known"):
        calibrate_mounts(arm, [(np.zeros(3), {0: np.zeros((4, 2))})], camera)
    with pytest.raises(InputError, match="at least 2"):
        calibrate_mounts(arm, [(np.zeros(4), {0: np.zeros((4, 2))})], camera, fixed_camera=False)
