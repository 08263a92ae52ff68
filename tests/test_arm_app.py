"""The arm tracker on the synthetic 4-DoF sequence: accuracy goals, occlusions, missing markers, sinks."""

from __future__ import annotations

import numpy as np
import pytest

from robosight.apps.arm import ARM_KEY, ArmTrackStage, JointStreamSink, arm_record, run_arm_demo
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


def test_frames_without_arm_markers_are_counted_not_fatal():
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
            records.append((arm_record(frame, result), result.extras[ARM_KEY]))

        def close(self):
            pass

    stats = run_pipeline(frames, [stage], [Collect()])
    assert stats.frames_processed == 7 and stats.frames_skipped == 0
    assert stage.frames_without_markers == 3
    assert [r["arm"] is None for r, _ in records] == [False, False, True, True, True, False, False]
    rec = records[-1][0]["arm"]
    assert len(rec["q_deg"]) == 4 and len(rec["T_cam_base"]) == 4 and len(rec["T_base_end_xyz_m"]) == 3
    assert rec["observable"] == [True] * 4 and rec["q_std_deg"][0] is not None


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
    est = result.extras[ARM_KEY]
    assert est.T_cam_base.to_frame == "cam" and est.T_cam_base.from_frame == "base"
    assert np.linalg.norm(est.T_cam_base.translation - truth.T_cam_base.translation) < 0.01
    assert np.degrees(np.abs(est.q - truth.q_true)).max() < 1.0
