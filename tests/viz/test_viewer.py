"""ArmViewer writes a rerun recording whose entity tree is the kinematic chain, and reads back exactly."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from robosight.errors import InputError, MissingDependencyError, RobosightError
from robosight.files import OutputExistsError

needs_rerun = pytest.mark.skipif(
    importlib.util.find_spec("rerun") is None, reason="rerun-sdk not installed (pip install 'robosight[viewer]')"
)

LINKS = ["base", "link1", "link2", "link3", "link4", "tool0"]
N_FRAMES = 20


def _chain_poses(n_frames: int, n_links: int, seed: int = 7) -> np.ndarray:
    """(frames, n_links, 4, 4) T_base_link_i: a random but rigid chain per frame (base = identity)."""
    rng = np.random.default_rng(seed)
    T = np.tile(np.eye(4), (n_frames, n_links, 1, 1))
    for f in range(n_frames):
        for i in range(1, n_links):
            step = np.eye(4)
            step[:3, :3] = Rotation.from_rotvec(rng.normal(0.0, 0.8, 3)).as_matrix()
            step[:3, 3] = rng.uniform(-0.3, 0.3, 3)
            T[f, i] = T[f, i - 1] @ step
    return T


def _loopback_listeners(port: int) -> list[str]:
    """Local addresses (hex, as in /proc/net/tcp) listening on ``port``."""
    addrs = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        p = Path(table)
        if not p.exists():
            continue
        for line in p.read_text().splitlines()[1:]:
            fields = line.split()
            addr, hexport = fields[1].rsplit(":", 1)
            if int(hexport, 16) == port and fields[3] == "0A":  # 0A = LISTEN
                addrs.append(addr)
    return addrs


@needs_rerun
def test_recording_holds_every_links_transform_for_every_frame(tmp_path: Path) -> None:
    from robosight.viz.viewer import ArmViewer, read_recording, relative_transforms

    poses = _chain_poses(N_FRAMES, len(LINKS))
    rng = np.random.default_rng(1)
    qs = rng.uniform(-math.pi, math.pi, (N_FRAMES, len(LINKS) - 1))
    T_cam_base = np.eye(4)
    T_cam_base[:3, :3] = Rotation.from_euler("xyz", [0.1, -0.2, 0.3]).as_matrix()
    T_cam_base[:3, 3] = [0.1, -0.05, 1.2]
    path = tmp_path / "arm.rrd"
    with ArmViewer(LINKS, recording_path=path) as viewer:
        for f in range(N_FRAMES):
            viewer.log_frame(
                f,
                0.05 * f,
                poses[f],
                qs[f],
                image_bgr=np.zeros((24, 32, 3), np.uint8),
                T_cam_base=T_cam_base,
                quality={"reprojection_rms_px": 0.5 + f, "per_joint_sigma_deg": np.arange(5.0)},
            )
        paths = viewer.entity_paths
    assert paths == (
        "world/base",
        "world/base/link1",
        "world/base/link1/link2",
        "world/base/link1/link2/link3",
        "world/base/link1/link2/link3/link4",
        "world/base/link1/link2/link3/link4/tool0",
    )

    rec = read_recording(path)
    for f in range(N_FRAMES):
        # What was logged per entity: each link relative to its parent...
        expected_rel = relative_transforms(poses[f])
        for i, p in enumerate(paths):
            assert f in rec.transforms[p], f"frame {f} missing for {p}"
            np.testing.assert_allclose(rec.transforms[p][f], expected_rel[i], atol=1e-6)
        # ...and composed along the entity tree it is the chain's T_base_link_i again.
        np.testing.assert_allclose(rec.T_base_links(paths, f), poses[f], atol=1e-6)
        np.testing.assert_allclose(
            rec.transforms["world/base/camera"][f], np.linalg.inv(T_cam_base), atol=1e-6
        )
        for j in range(len(LINKS) - 1):
            assert rec.scalars[f"joints/q{j + 1}"][f] == pytest.approx(math.degrees(qs[f, j]), abs=1e-9)
        assert rec.scalars["quality/reprojection_rms_px"][f] == pytest.approx(0.5 + f)
        assert rec.scalars["quality/per_joint_sigma_deg/q3"][f] == pytest.approx(2.0)
    assert len(rec.transforms[paths[-1]]) == N_FRAMES
    assert {"camera/image", "world/base/camera/frustum", "world/base/skeleton"} <= rec.entity_paths


@needs_rerun
def test_unknown_joint_angle_is_a_gap_not_a_zero(tmp_path: Path) -> None:
    from robosight.viz.viewer import ArmViewer, read_recording

    path = tmp_path / "gap.rrd"
    with ArmViewer(["base", "a", "b"], recording_path=path, joint_names=["shoulder", "elbow"]) as v:
        v.log_frame(0, 0.0, np.tile(np.eye(4), (3, 1, 1)), [0.1, 0.2])
        v.log_frame(1, 0.1, np.tile(np.eye(4), (3, 1, 1)), [math.nan, 0.3])
    rec = read_recording(path)
    assert sorted(rec.scalars["joints/shoulder"]) == [0]
    assert sorted(rec.scalars["joints/elbow"]) == [0, 1]


@needs_rerun
def test_link_shapes_replace_the_default_box(tmp_path: Path) -> None:
    from robosight.viz.viewer import ArmViewer, read_recording

    path = tmp_path / "shapes.rrd"
    with ArmViewer(["base", "link1"], recording_path=path) as v:
        v.log_frame(0, 0.0, np.tile(np.eye(4), (2, 1, 1)), [0.0], link_shapes={"link1": ([0, 0, 0.1], [0.02] * 3)})
        with pytest.raises(InputError, match="unknown link"):
            v.log_frame(1, 0.1, np.tile(np.eye(4), (2, 1, 1)), [0.0], link_shapes={"nope": ([0] * 3, [1] * 3)})
    assert "world/base/link1/shape" in read_recording(path).entity_paths


@needs_rerun
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"link_names": ["base", "base"]}, "unique"),
        ({"link_names": []}, "unique"),
        ({"link_names": ["base", "camera"]}, "reserved"),
        ({"link_names": ["base", "l1"], "joint_names": ["a", "b"]}, "joint_names"),
        ({"link_names": ["base", "l1"], "camera_matrix": np.eye(2)}, "camera_matrix"),
    ],
)
def test_bad_viewer_arguments_raise_input_error(tmp_path: Path, kwargs: dict, match: str) -> None:
    from robosight.viz.viewer import ArmViewer

    with pytest.raises(InputError, match=match):
        ArmViewer(recording_path=tmp_path / "x.rrd", **kwargs)


@needs_rerun
def test_viewer_without_any_sink_is_refused() -> None:
    from robosight.viz.viewer import ArmViewer

    with pytest.raises(InputError, match="recording_path"):
        ArmViewer(["base", "l1"])


@needs_rerun
@pytest.mark.parametrize(
    ("T", "q", "match"),
    [
        (np.tile(np.eye(4), (2, 1, 1)), [0.0], "shape"),  # one transform short
        (np.full((3, 4, 4), np.nan), [0.0, 0.0], "finite"),
        (np.tile(np.eye(4), (3, 1, 1)), [0.0], "joint angles"),
    ],
)
def test_bad_frame_raises_input_error(tmp_path: Path, T: np.ndarray, q: list, match: str) -> None:
    from robosight.viz.viewer import ArmViewer

    with ArmViewer(["base", "l1", "l2"], recording_path=tmp_path / "x.rrd") as v:
        with pytest.raises(InputError, match=match):
            v.log_frame(0, 0.0, T, q)
        with pytest.raises(InputError, match="uint8"):
            v.log_frame(0, 0.0, np.tile(np.eye(4), (3, 1, 1)), [0, 0], image_bgr=np.zeros((4, 4)))  # type: ignore[arg-type]


@needs_rerun
@pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="needs Linux /proc/net/tcp")
def test_servers_listen_on_loopback_only(tmp_path: Path) -> None:
    from robosight.viz.viewer import ArmViewer

    with ArmViewer(["base", "l1"], serve_web=True, web_port=0, grpc_port=0) as v:
        assert v.web_url is not None and v.grpc_url is not None
        web_port = int(v.web_url.split("/")[2].split(":")[1])
        grpc_port = int(v.grpc_url.split("/")[2].split(":")[1])
        v.log_frame(0, 0.0, np.tile(np.eye(4), (2, 1, 1)), [0.0])
        for port in (web_port, grpc_port):
            listeners = _loopback_listeners(port)
            assert listeners, f"nothing listens on port {port}"
            assert all(a == "0100007F" for a in listeners), listeners  # 127.0.0.1 only
    with ArmViewer(["base", "l1"], grpc_port=0) as v:
        assert v.grpc_url is not None
        port = int(v.grpc_url.split("/")[2].split(":")[1])
        v.log_frame(0, 0.0, np.tile(np.eye(4), (2, 1, 1)), [0.0])
        listeners = _loopback_listeners(port)
        assert listeners and all(a == "0100007F" for a in listeners), listeners


def test_missing_rerun_names_the_viewer_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    from robosight.viz.viewer import ArmViewer

    monkeypatch.setitem(sys.modules, "rerun", None)  # import rerun -> ImportError
    with pytest.raises(MissingDependencyError, match=r"robosight\[viewer\]"):
        ArmViewer(["base", "l1"], recording_path="unused.rrd")


def test_viewer_module_imports_without_rerun(monkeypatch: pytest.MonkeyPatch) -> None:
    import importlib

    monkeypatch.setitem(sys.modules, "rerun", None)
    import robosight.viz.viewer as viewer

    importlib.reload(viewer)  # no import-time dependency on rerun
    assert viewer.relative_transforms(np.tile(np.eye(4), (2, 1, 1))).shape == (2, 4, 4)


@needs_rerun
def test_a_folder_as_recording_path_is_a_clear_error(tmp_path: Path) -> None:
    from robosight.viz.viewer import ArmViewer

    with pytest.raises(InputError, match="must name a file"):
        ArmViewer(["base", "l1"], recording_path=tmp_path)


@needs_rerun
def test_an_existing_recording_is_refused_without_overwrite_and_left_byte_for_byte(tmp_path: Path) -> None:
    from robosight.viz.viewer import ArmViewer

    path = tmp_path / "old.rrd"
    path.write_bytes(b"SENTINEL")
    with pytest.raises(OutputExistsError) as info:
        ArmViewer(["base", "l1"], recording_path=path, overwrite=False)
    assert info.value.path == path and "overwrite" in str(info.value)
    assert path.read_bytes() == b"SENTINEL"
    with ArmViewer(["base", "l1"], recording_path=path, overwrite=True) as v:
        v.log_frame(0, 0.0, np.tile(np.eye(4), (2, 1, 1)), [0.0])
    assert path.read_bytes()[:4] == b"RRF2"  # replaced by a recording only when asked


@needs_rerun
def test_the_recording_appears_whole_at_close_and_an_old_one_stays_until_then(tmp_path: Path) -> None:
    from robosight.viz.viewer import ArmViewer, read_recording

    path = tmp_path / "arm.rrd"
    path.write_bytes(b"SENTINEL")
    v = ArmViewer(["base", "l1"], recording_path=path, overwrite=True)
    for i in range(5):
        v.log_frame(i, i / 10, np.tile(np.eye(4), (2, 1, 1)), [0.1 * i])
    v.flush()
    assert path.read_bytes() == b"SENTINEL"  # written beside it, moved in at close
    v.close()
    assert path.read_bytes()[:4] == b"RRF2" and sorted(p.name for p in tmp_path.iterdir()) == ["arm.rrd"]
    assert sorted(read_recording(path).scalars["joints/q1"]) == [0, 1, 2, 3, 4]


@needs_rerun
def test_a_recording_without_a_frame_writes_no_file_and_keeps_an_old_one(tmp_path: Path) -> None:
    from robosight.viz.viewer import ArmViewer

    with ArmViewer(["base", "l1"], recording_path=tmp_path / "new.rrd") as v:
        assert v.frames_logged == 0
    old = tmp_path / "old.rrd"
    old.write_bytes(b"SENTINEL")
    with ArmViewer(["base", "l1"], recording_path=old, overwrite=True):
        pass
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old.rrd"] and old.read_bytes() == b"SENTINEL"


@needs_rerun
def test_a_recording_that_failed_leaves_no_file_and_no_temporary(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import rerun as rr

    from robosight.viz.viewer import ArmViewer

    path = tmp_path / "x.rrd"
    v = ArmViewer(["base", "l1"], recording_path=path)
    streams: list = []

    def failing_flush(self: object, *args: object, **kwargs: object) -> None:
        streams.append(self)
        raise RuntimeError("Flush timed out - not all log messages were sent")

    real_disconnect = rr.RecordingStream.disconnect
    monkeypatch.setattr(rr.RecordingStream, "flush", failing_flush)
    monkeypatch.setattr(rr.RecordingStream, "disconnect", lambda self: None)
    try:
        with pytest.raises(RobosightError):
            v.close()
    finally:
        monkeypatch.undo()
        for stream in streams[:1]:
            real_disconnect(stream)
    assert list(tmp_path.iterdir()) == []


@needs_rerun
def test_a_read_only_folder_is_one_clear_error_before_any_server_starts(
        read_only_dir: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from robosight.viz import viewer as viewer_module

    def no_server(*args: object, **kwargs: object) -> None:
        raise AssertionError("the web viewer was started before the recording path was checked")

    monkeypatch.setattr(viewer_module.subprocess, "Popen", no_server)
    path = read_only_dir / "x.rrd"
    with pytest.raises(InputError) as info:
        viewer_module.ArmViewer(["base", "l1"], recording_path=path, serve_web=True, web_port=0, grpc_port=0)
    message = str(info.value)
    assert str(path) in message and "not writable" in message and "\n" not in message
    assert not path.exists()


@needs_rerun
@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full (a device whose writes fail)")
def test_rerun_failing_to_write_at_start_is_an_input_error_not_a_runtime_error() -> None:
    from robosight.viz.viewer import ArmViewer

    with pytest.raises(InputError, match=r"cannot record to /dev/full: .*No space left") as info:
        ArmViewer(["base", "l1"], recording_path="/dev/full", overwrite=True)
    assert "\n" not in str(info.value)


@needs_rerun
def test_rerun_failing_to_write_later_is_one_robosight_error_on_flush_and_close(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import rerun as rr

    from robosight.viz.viewer import ArmViewer

    streams: list = []
    disconnected: list = []

    def failing_flush(self: object, *args: object, **kwargs: object) -> None:  # as when the file sink cannot write
        streams.append(self)
        raise RuntimeError("Flush timed out - not all log messages were sent")

    real_disconnect = rr.RecordingStream.disconnect
    path = tmp_path / "x.rrd"
    v = ArmViewer(["base", "l1"], recording_path=path)
    monkeypatch.setattr(rr.RecordingStream, "flush", failing_flush)
    monkeypatch.setattr(rr.RecordingStream, "disconnect", lambda self: disconnected.append(self))
    try:
        with pytest.raises(RobosightError, match="could not write the recording") as info:
            v.flush()
        assert str(path) in str(info.value) and "timed out" in str(info.value) and "\n" not in str(info.value)
        with pytest.raises(RobosightError, match="could not write the recording"):
            v.close()
        # rerun 0.41 blocks forever in disconnect() once its file sink failed: close() must not call it
        assert not disconnected
        v.close()  # a second close is a no-op
    finally:
        monkeypatch.undo()
        for stream in streams[:1]:
            real_disconnect(stream)
