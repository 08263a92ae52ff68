"""The synthetic arm renders its markers where the arm model projects them."""

from __future__ import annotations

import numpy as np
import pytest

from robosight.errors import InputError
from robosight.markers import MarkerDetector
from robosight.robot import desktop_4dof, project_arm_markers
from robosight.synth.arm import ArmScene


@pytest.fixture(scope="module")
def scene():
    return ArmScene(duration_s=3.0, fps=10.0, seed=3)


def test_rendered_markers_are_detected_at_the_truth_corners(scene):
    det = MarkerDetector("6x6_250")
    errors, grazing, missed, expected = [], [], 0, 0
    arm_ids = set(scene.arm.marker_ids.tolist())
    for i in range(0, scene.n_frames, 3):
        image, truth = scene.render(i)
        assert image.shape == (480, 640, 3) and image.dtype == np.uint8
        d = det(image, scene.camera)
        found = {int(k): c for k, c in zip(d.ids, d.corners)}
        for mid in truth.visible_ids:
            expected += 1
            if mid not in found:
                missed += 1
                continue
            err = np.linalg.norm(found[mid] - truth.marker_corners_px[mid], axis=1)
            # Corner accuracy of the detector (not the render) degrades towards grazing views.
            (errors if truth.view_angle_deg[mid] <= 60.0 else grazing).append(err)
        # Every arm id found is at its true place. (Ids foreign to the arm, which the detector's second-chance
        # decoding occasionally reads in texture, are dropped by the arm tracker; they are the detector's.)
        for mid, c in found.items():
            if mid in arm_ids:
                assert mid in truth.marker_corners_px
                assert np.linalg.norm(c - truth.marker_corners_px[mid], axis=1).max() < 1.5
    e = np.concatenate(errors)
    assert expected >= 50 and missed <= 0.05 * expected
    assert len(e) >= 4 * 40
    assert np.median(e) < 0.2 and np.percentile(e, 95) < 0.5, (np.median(e), np.percentile(e, 95))
    assert np.concatenate(grazing).max() < 1.5


def test_truth_is_consistent_with_the_arm_model(scene):
    _, truth = scene.render(7)
    arm = desktop_4dof()
    np.testing.assert_allclose(truth.T_base_links, arm.fk(truth.q_true))
    np.testing.assert_allclose(truth.end_effector_base_m, arm.fk_end(truth.q_true)[:3, 3])
    proj = project_arm_markers(arm, scene.camera, truth.q_true, truth.T_cam_base, visible_only=False)
    for mid, c in truth.marker_corners_px.items():
        np.testing.assert_allclose(c, proj[mid], atol=1e-9)
    # Visible markers face the camera and lie in the image.
    assert set(truth.visible_ids) <= set(proj)
    assert len(truth.visible_ids) >= 6


def test_occluder_hides_exactly_the_chosen_link():
    scene = ArmScene(duration_s=2.0, fps=10.0, occlusions=[("upper_arm", 0.5, 1.5)])
    arm = scene.arm
    _, before = scene.render(2)
    _, during = scene.render(10)
    assert during.occluded_links == ("upper_arm",) and before.occluded_links == ()
    assert any(arm.link_of(m) == "upper_arm" for m in before.visible_ids)
    assert not any(arm.link_of(m) == "upper_arm" for m in during.visible_ids)
    assert any(arm.link_of(m) == "forearm" for m in during.visible_ids)


def test_rendering_is_deterministic_for_a_seed():
    a, _ = ArmScene(duration_s=1.0, fps=5.0, seed=1).render(2)
    b, _ = ArmScene(duration_s=1.0, fps=5.0, seed=1).render(2)
    assert np.array_equal(a, b)


@pytest.mark.parametrize("kwargs", [dict(camera_distance_m=0.1), dict(occlusions=[("elbow", 0, 1)]),
                                    dict(occlusions=[("hand", 2, 1)]), dict(trajectory="wiggle")])
def test_bad_scene_arguments_raise_input_errors(kwargs):
    with pytest.raises(InputError):
        ArmScene(**kwargs)
