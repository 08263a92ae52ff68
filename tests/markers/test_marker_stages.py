"""Pipeline stages: detection only, and per-physical-marker state in video mode (two copies of one id)."""

from __future__ import annotations

import numpy as np
import pytest

from robosight.errors import InputError
from robosight.frames import Frame, Result
from robosight.markers import AmbiguityResolver, MarkerDetections, MarkerDetector
from robosight.markers.stage import MarkerDetectStage, MarkerPoseStage, physical_keys, poses_by_row
from robosight.synth import Imaging, Placement, Renderer, marker_target
from robosight.synth.scenes import MarkerMotion, cluttered_background, demo_camera

CAM = demo_camera()
LENGTH_M = 0.05
# Two printed copies of id 5, left and right, nearly frontal at ~1 m (where the two IPPE solutions are
# hard to tell apart, so the ambiguity resolver's history matters), moving and tilting differently.
MOTIONS = [
    MarkerMotion(direction=(-0.2, 0.0), distance_range_m=(0.9, 1.0), distance_period_s=3, distance_phase=0,
                 tilt_max_rad=np.radians(12), tilt_period_s=2, tilt_phase=0, tilt_axis_rate=0.5, spin_rate=0.3,
                 spin_phase=0),
    MarkerMotion(direction=(0.2, 0.05), distance_range_m=(1.0, 1.1), distance_period_s=4, distance_phase=1,
                 tilt_max_rad=np.radians(15), tilt_period_s=2.5, tilt_phase=2, tilt_axis_rate=-0.4,
                 spin_rate=-0.2, spin_phase=1),
]
N_FRAMES = 30


def _frames(which: list[int]) -> list[Frame]:
    """The video with the copies ``which`` (indices into MOTIONS) in view; identical noise per frame."""
    renderer = Renderer(CAM)
    bg = cluttered_background(CAM.size, 3)
    target = marker_target("6x6_250", 5, LENGTH_M)
    frames = []
    for i in range(N_FRAMES):
        t = i / 30
        placements = [Placement(target, MOTIONS[k].pose(t)) for k in which]
        res = renderer.render(placements, bg, Imaging(blur_sigma_px=0.7, noise_sigma=2.5), np.random.default_rng([9, i]))
        frames.append(Frame(res.image, t, i, CAM, truth=res.truth, source="two_copies.mp4"))
    return frames


@pytest.fixture(scope="module")
def videos():
    return {"both": _frames([0, 1]), "left": _frames([0]), "right": _frames([1])}


class _TrackedDetector(MarkerDetector):
    """A full-frame detector that keys each marker by its side of the image, standing in for track ids
    (left copy 0, right copy 1): MarkerTracker may or may not fill ``track_ids`` itself."""

    def __call__(self, image, camera=None, rois=None, second_chance=None):  # type: ignore[override]
        det = super().__call__(image, camera)
        tids = (det.corners[:, :, 0].mean(axis=1) > CAM.width / 2).astype(np.int64)
        return MarkerDetections(det.ids, det.corners, det.undecoded, tids)


def _run(stage, frames):
    out = []
    for f in frames:
        r = Result()
        stage(f, r)
        out.append(r)
    return out


def test_detect_stage_reports_ids_and_corners_of_both_copies_without_camera_or_length(videos):
    frame = videos["both"][0]
    stage = MarkerDetectStage(MarkerDetector("6x6_250"))
    r = Result()
    stage(Frame(frame.image, 0.0, 0), r)  # no camera anywhere
    assert r.markers.ids.tolist() == [5, 5] and r.marker_poses == []
    truth = sorted((t.keypoints_px for t in frame.truth), key=lambda q: q[:, 0].mean())
    found = sorted(r.markers.corners, key=lambda q: q[:, 0].mean())
    for q, tq in zip(found, truth):
        assert np.abs(q - tq).max() < 0.5


def test_each_copy_of_one_id_gets_the_resolved_and_smoothed_pose_it_gets_alone(videos):
    both = _run(MarkerPoseStage(_TrackedDetector("6x6_250"), LENGTH_M, video=True, smooth=True), videos["both"])
    for side, name in ((0, "left"), (1, "right")):
        alone = _run(MarkerPoseStage(_TrackedDetector("6x6_250"), LENGTH_M, video=True, smooth=True), videos[name])
        for rb, ra, f in zip(both, alone, videos[name]):
            assert len(rb.marker_poses) == 2 and len(ra.marker_poses) == 1
            pb = next(p for p in rb.marker_poses if rb.markers.track_ids[p.detection_index] == side)
            pa = ra.marker_poses[0]
            assert np.abs(rb.markers.corners[pb.detection_index] - ra.markers.corners[0]).max() < 1e-6
            assert np.allclose(pb.T_cam_marker.matrix, pa.T_cam_marker.matrix, atol=1e-6)
            assert pb.ambiguous == pa.ambiguous
            dt, _ = f.truth[0].T_cam_target.distance_to(pb.T_cam_marker)
            assert dt < 0.02  # and it is that copy's pose, not the other's


def test_without_track_ids_copies_of_one_id_keep_no_history_and_unique_ids_do():
    T = np.eye(4)
    dets = MarkerDetections([5, 5, 7], np.zeros((3, 4, 2)))
    from robosight.geometry import Transform
    from robosight.markers.pose import MarkerPose

    poses = [MarkerPose(int(i), Transform(T), 0.1, False, detection_index=k) for k, i in enumerate(dets.ids)]
    assert physical_keys(dets, poses) == [None, None, (7, None)]
    tracked = MarkerDetections(dets.ids, dets.corners, track_ids=[3, 4, 9])
    assert physical_keys(tracked, poses) == [(5, 3), (5, 4), (7, 9)]
    assert poses_by_row(dets, poses) == {0: poses[0], 1: poses[1], 2: poses[2]}


def test_ambiguity_resolver_keys_keep_separate_histories_and_must_match_the_poses():
    from robosight.bench.scenes import frontal_sequence

    near = {i: p for i, _, p in frontal_sequence(0.8, n_frames=30, seed=0)}
    far = {i: p for i, _, p in frontal_sequence(1.2, n_frames=30, seed=1)}
    joint, a, b = AmbiguityResolver(), AmbiguityResolver(), AmbiguityResolver()
    for i in sorted(set(near) & set(far)):
        out = joint.update([near[i], far[i]], i, keys=[(5, 0), (5, 1)])  # two copies of id 5
        assert out[0] == a.update([near[i]], i)[0]
        assert out[1] == b.update([far[i]], i)[0]
    with pytest.raises(InputError, match="keys"):
        joint.update([near[0]], 99, keys=[])
    with pytest.raises(InputError, match="repeats"):
        joint.update([near[0], far[0]], 99, keys=["x", "x"])
    # Default keys (the ids): an id seen twice in a frame gets no history rather than a mixed one.
    p = near[0]
    assert AmbiguityResolver().update([p, p], 0) == [p, p]
