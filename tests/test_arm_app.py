"""The arm tracker on the synthetic 4-DoF sequence: accuracy goals, occlusions, missing markers, sinks."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from robosight.apps.arm import ArmTrackStage, JointStreamSink, arm_record, run_arm_demo
from robosight.frames import Frame, Result
from robosight.pipeline import run_pipeline
from robosight.robot import desktop_4dof
from robosight.synth.arm import ArmScene
from robosight.synth.scenes import cluttered_background


@pytest.fixture(scope="module")
def demo():
    """4 s at 15 fps, camera 1 m, forearm hidden 1.6-2.6 s; both methods on the same frames."""
    summary, _ = run_arm_demo(None, duration_s=4.0, fps=15.0, seed=0, method="both")
    return summary


def test_demo_sequence_meets_the_joint_accuracy_goals(demo):
    assert demo.frames == 60 and demo.frames_skipped == 0
    for row in demo.rows:
        assert row.frames >= 40, row
        assert row.estimated == row.frames, row
        assert row.median_deg <= 0.5, row
        assert row.p95_deg <= 1.5, row


def test_demo_end_effector_error_is_within_3_mm_median(demo):
    assert demo.ee_base_median_mm <= 3.0
    assert demo.ee_cam_median_mm <= 3.0


def test_relative_method_runs_on_the_same_frames(demo):
    assert demo.relative_rows is not None
    for row in demo.relative_rows:
        assert row.estimated > 0 and np.isfinite(row.median_deg)


@pytest.mark.parametrize("link", ["base", "turret", "upper_arm", "forearm", "hand"])
def test_occluding_one_link_for_1s_never_makes_the_other_joints_jump(link):
    arm = desktop_4dof()
    summary, _ = run_arm_demo(None, duration_s=2.8, fps=15.0, seed=1, occlusions=[(link, 0.9, 1.9)])
    jumps = np.array(summary.occlusion_jumps_deg[link])
    k = arm.link_names.index(link)
    adjacent = {k - 1, k} & set(range(arm.n_joints))  # joint k moves the link, joint k+1 is at its far end
    others = [j for j in range(arm.n_joints) if j not in adjacent]
    assert np.all(jumps[others] <= 2.0), (link, jumps)
    assert np.all(np.isfinite(jumps[others]))


def test_frames_without_arm_markers_are_counted_and_hold_every_joint():
    arm = desktop_4dof()
    scene = ArmScene(arm, duration_s=0.4, fps=10.0)
    blank = np.repeat(cluttered_background(scene.camera.size, 4).astype(np.uint8)[..., None], 3, axis=2)
    frames = [Frame(scene.render(i)[0], i / 10, i, scene.camera) for i in range(2)]
    frames += [Frame(blank.copy(), (i + 2) / 10, i + 2, scene.camera) for i in range(3)]
    frames += [Frame(scene.render(i)[0], i / 10, i, scene.camera) for i in range(2, 4)]
    stage = ArmTrackStage(arm, scene.camera, video=True)
    records = []

    class Collect:
        def write(self, frame, result):
            records.append((arm_record(frame, result), result.arm))

        def close(self):
            pass

    stats = run_pipeline(frames, [stage], [Collect()])
    assert stats.frames_processed == 7 and stats.frames_skipped == 0
    assert stage.frames_without_markers == 3 and stage.frames_failed == 0
    # Every frame has a record with a per-joint flag; the blank ones hold frame 1's joints.
    assert [r["arm"]["held"] for r, _ in records] == [[False] * 4] * 2 + [[True] * 4] * 3 + [[False] * 4] * 2
    for rec, est in records[2:5]:
        a = rec["arm"]
        assert a["q_rad"] == records[1][0]["arm"]["q_rad"] and a["n_markers"] == 0 and a["marker_ids"] == []
        assert a["q_std_deg"] == [None] * 4 and a["observable"] == [False] * 4 and a["rms_px"] is None
        assert a["T_cam_base"] is None and not est.estimated
    rec = records[-1][0]["arm"]
    assert len(rec["q_deg"]) == 4 and len(rec["T_cam_base"]) == 4 and len(rec["T_base_end_xyz_m"]) == 3
    assert rec["observable"] == [True] * 4 and rec["q_std_deg"][0] is not None
    assert rec["rejected_marker_ids"] == []


# ----- every frame survives: held and flagged, from rendered frames (issue 12) -----------------------------
LINKS = ("turret", "upper_arm", "forearm", "hand")


@pytest.fixture(scope="module")
def occluded_run():
    """Frame 0 whole arm, frame 1 only the base (cards over every link's markers), frame 2 no base, frame 3
    whole arm again; tracked in video mode."""
    arm = desktop_4dof()
    occ = [(link, 0.1, 0.2) for link in LINKS] + [("base", 0.2, 0.3)]
    scene = ArmScene(arm, duration_s=0.4, fps=10.0, seed=3, occlusions=occ)
    stage = ArmTrackStage(arm, scene.camera, video=True)
    out = []
    for i in range(scene.n_frames):
        image, truth = scene.render(i)
        result = Result()
        frame = Frame(image, truth.t, i, scene.camera)
        stage(frame, result)
        out.append((truth, result.arm, arm_record(frame, result)))
    return arm, stage, out


def test_only_base_markers_hold_every_joint_at_the_last_value(occluded_run):
    arm, stage, out = occluded_run
    (_, e0, _), (t1, e1, r1) = out[0], out[1]
    assert not e0.held.any()
    assert set(e1.marker_ids) and set(e1.marker_ids) <= set(arm.markers_on("base"))
    assert e1.held.all() and not e1.estimated
    np.testing.assert_array_equal(e1.q, e0.q)
    assert r1["arm"]["held"] == [True] * 4 and r1["arm"]["q_rad"] == [round(float(x), 9) for x in e0.q]
    assert np.linalg.norm(e1.T_cam_base.translation - t1.T_cam_base.translation) < 0.01  # the base still fixes it
    assert stage.frames_failed >= 1


def test_link_markers_without_the_base_hold_joint_one_only(occluded_run):
    arm, _, out = occluded_run
    t2, e2, r2 = out[2]
    assert not set(e2.marker_ids) & set(arm.markers_on("base"))
    np.testing.assert_array_equal(e2.held, [True, False, False, False])
    assert e2.q[0] == out[1][1].q[0] == out[0][1].q[0]
    assert np.degrees(np.abs(e2.q[1:] - t2.q_true[1:])).max() < 1.0
    assert r2["arm"]["held"] == [True, False, False, False] and r2["arm"]["q_std_deg"][0] is None


def test_held_joints_are_not_scored_as_estimates(occluded_run):
    from robosight.apps.arm import ArmScorer

    arm, _, out = occluded_run
    scorer = ArmScorer(arm)
    for truth, est, _ in out:
        result = Result()
        result.arm = est
        scorer.write(Frame(np.zeros((2, 2, 3), np.uint8), truth.t, truth.index, truth=truth), result)
    assert scorer.frames_without_estimate == 1  # frame 1: nothing estimated
    assert np.isnan(scorer.q_est[2][0]) and np.isfinite(scorer.q_est[2][1:]).all()


def _paint_over(image, truth, keep):
    """``image`` with every drawn marker not in ``keep`` painted grey (a little beyond its outline)."""
    out = image.copy()
    for mid, c in truth.marker_corners_px.items():
        if mid not in keep:
            quad = c.mean(axis=0) + 1.4 * (c - c.mean(axis=0))
            cv2.fillConvexPoly(out, np.round(quad).astype(np.int32), (128, 128, 128))
    return out


def test_one_marker_per_link_estimates_every_joint_in_image_mode():
    arm = desktop_4dof()
    scene = ArmScene(arm, duration_s=0.2, fps=10.0, seed=3)
    stage = ArmTrackStage(arm, scene.camera, video=False)
    for i in range(scene.n_frames):
        image, truth = scene.render(i)
        keep = {}
        for m in truth.visible_ids:
            keep.setdefault(arm.link_of(m), m)
        assert len(keep) == 5
        result = Result()
        stage(Frame(_paint_over(image, truth, set(keep.values())), truth.t, i, scene.camera), result)
        est = result.arm
        assert est.marker_ids == tuple(sorted(keep.values())) and not est.held.any()
        assert np.degrees(np.abs(est.q - truth.q_true)).max() < 1.0


def test_image_mode_has_nothing_to_hold():
    arm = desktop_4dof()
    scene = ArmScene(arm, duration_s=0.2, fps=10.0, seed=3)
    stage = ArmTrackStage(arm, scene.camera, video=False)
    image, truth = scene.render(0)
    stage(Frame(image, 0.0, 0, scene.camera), Result())
    result = Result()
    base_only = _paint_over(image, truth, set(arm.markers_on("base")))
    stage(Frame(base_only, 0.1, 1, scene.camera), result)
    est = result.arm
    assert est.held.all() and np.isnan(est.q).all() and est.T_base_links is None  # unrelated images
    assert arm_record(Frame(base_only, 0.1, 1, scene.camera), result)["arm"]["q_rad"] == [None] * 4


class _Corrupting:
    """A detector that damages the corners of the markers it finds (``corrupt(ids, corners)``)."""

    def __init__(self, dictionary, corrupt):
        from robosight.markers.detect import MarkerDetector

        self.inner = MarkerDetector(dictionary, "edges")
        self.corrupt = corrupt

    def __call__(self, image, camera):
        from robosight.markers.detect import MarkerDetections

        det = self.inner(image, camera)
        corners = det.corners.copy()
        self.corrupt(det.ids, corners)
        return MarkerDetections(det.ids, corners)


def _nan_and_collinear(ids, corners):
    """A NaN corner on the lowest id found, the next one's corners on a line (both base markers: the
    base has more, so every joint stays fixed)."""
    a, b = np.argsort(ids)[:2]
    corners[a, 1] = np.nan
    corners[b] = np.linspace(corners[b, 0], corners[b, 2], 4)


def _all_nan(ids, corners):
    corners[:] = np.nan


@pytest.mark.parametrize("method", ["fit", "relative"])
def test_nan_and_degenerate_corners_are_set_aside_not_fatal(method):
    arm = desktop_4dof()
    scene = ArmScene(arm, duration_s=0.1, fps=10.0, seed=3)
    image, truth = scene.render(0)
    frame = Frame(image, 0.0, 0, scene.camera)
    some = ArmTrackStage(arm, scene.camera, method=method, video=False,
                         detector=_Corrupting(arm.dictionary, _nan_and_collinear))
    result = Result()
    some(frame, result)
    est = result.arm
    det = result.markers
    assert est.rejected_ids == tuple(sorted(int(i) for i in det.ids)[:2])
    assert set(est.rejected_ids) <= set(arm.markers_on("base")) and not set(est.rejected_ids) & set(est.marker_ids)
    assert not est.held.any() and np.degrees(np.abs(est.q - truth.q_true)).max() < 1.0
    assert arm_record(frame, result)["arm"]["rejected_marker_ids"] == list(est.rejected_ids)

    every = ArmTrackStage(arm, scene.camera, method=method, video=False,
                          detector=_Corrupting(arm.dictionary, _all_nan))
    result = Result()
    every(frame, result)
    est = result.arm
    assert est.held.all() and est.n_markers == 0 and len(est.rejected_ids) == len(result.markers)
    assert every.frames_failed == 1 and every.frames_without_markers == 0


def test_rrd_recording_holds_every_frames_transforms(tmp_path):
    pytest.importorskip("rerun")
    from robosight.viz.viewer import read_recording

    rrd = tmp_path / "arm.rrd"
    arm = desktop_4dof()
    truths = []

    class Truth:
        def write(self, frame, result):
            truths.append(frame.truth)

        def close(self):
            pass

    from robosight.viz.viewer import ArmViewer

    summary, _ = run_arm_demo(None, duration_s=1.0, fps=10.0, occlusions=[], extra_sinks=[Truth()],
                              viewer_factory=lambda names, K: ArmViewer(names, recording_path=rrd, camera_matrix=K))
    assert rrd.is_file() and summary.frames == 10
    rec = read_recording(rrd)
    paths = ["world/" + "/".join(arm.link_names[: i + 1]) for i in range(len(arm.link_names))]
    for i, tr in enumerate(truths):
        T = rec.T_base_links(paths, i)
        assert np.abs(T[:, :3, 3] - tr.T_base_links[:, :3, 3]).max() < 0.003  # metres
        assert abs(rec.scalars["joints/q1"][i] - np.degrees(tr.q_true[0])) < 0.5


def test_joint_stream_sink_sends_every_estimated_frame():
    from robosight.io.joint_stream import JointStreamReceiver, JointStreamServer

    server = JointStreamServer("127.0.0.1", 0)
    receiver = JointStreamReceiver("127.0.0.1", server.port, n_joints=4)
    try:
        assert receiver.wait_connected(5.0)
        summary, _ = run_arm_demo(None, duration_s=0.5, fps=10.0, occlusions=[],
                                  extra_sinks=[JointStreamSink(server, owns_server=False)])
        assert receiver.wait_for(5, 5.0)
        assert receiver.rejected == 0 and receiver.latest is not None and receiver.latest.index == 4
    finally:
        receiver.close()
        server.close()


def test_stage_rejects_unknown_methods():
    from robosight.errors import InputError

    with pytest.raises(InputError, match="method"):
        ArmTrackStage(desktop_4dof(), method="magic")


def test_stage_result_carries_poses_in_named_frames():
    arm = desktop_4dof()
    scene = ArmScene(arm, duration_s=0.2, fps=10.0)
    image, truth = scene.render(1)
    result = Result()
    ArmTrackStage(arm, scene.camera)(Frame(image, 0.1, 1, scene.camera), result)
    est = result.arm
    assert est.T_cam_base.to_frame == "cam" and est.T_cam_base.from_frame == "base"
    assert np.linalg.norm(est.T_cam_base.translation - truth.T_cam_base.translation) < 0.01
    assert np.degrees(np.abs(est.q - truth.q_true)).max() < 1.0
