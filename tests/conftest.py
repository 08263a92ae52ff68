"""The suite's shared settings: property tests (hypothesis) are seeded, so a run is reproducible and CI
never fails on an example that the previous run did not draw. A test's own ``@settings`` still sets its
example count; ``HYPOTHESIS_PROFILE=explore`` draws fresh examples (to look for new failures locally).
Shared fixtures: ``read_only_dir``."""

from __future__ import annotations

import os
import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

settings.register_profile("seeded", derandomize=True, database=None, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("explore", deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "seeded"))


@pytest.fixture
def read_only_dir(tmp_path: Path) -> Iterator[Path]:
    """A folder nobody may create files in: mode 0o555, or ``chattr +i`` for root (who ignores modes)."""
    d = tmp_path / "ro"
    d.mkdir()
    root = getattr(os, "geteuid", lambda: 1)() == 0
    if root and (shutil.which("chattr") is None
                 or subprocess.run(["chattr", "+i", str(d)], capture_output=True).returncode != 0):
        pytest.skip("running as root and chattr +i is not available here to make a read-only folder")
    if not root:
        d.chmod(0o555)
    yield d
    if root:
        subprocess.run(["chattr", "-i", str(d)], check=True)
    else:
        d.chmod(0o755)



@pytest.fixture
def joint_servers(monkeypatch: pytest.MonkeyPatch) -> list:
    """Every :class:`~robosight.io.joint_stream.JointStreamServer` made during the test, in order (the
    class is replaced by a subclass that records its instances), to compare what a command printed with the
    port each server really bound."""
    import robosight.io.joint_stream as joint_stream

    servers: list = []

    class Recorded(joint_stream.JointStreamServer):
        def __init__(self, *args, **kwargs) -> None:
            super().__init__(*args, **kwargs)
            servers.append(self)

    monkeypatch.setattr(joint_stream, "JointStreamServer", Recorded)
    return servers


@pytest.fixture(scope="session")
def arm_video(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, object]:
    """A rendered MP4 of the desktop arm (12 frames, seed 2), its camera file ``cam.yaml`` beside it, and
    the true joint angles per frame, (12, 4) radians: ``(folder, q_true)``."""
    import cv2
    import numpy as np

    from robosight.camera import save_camera
    from robosight.robot import desktop_4dof
    from robosight.synth.arm import ArmScene

    d = tmp_path_factory.mktemp("arm_video")
    scene = ArmScene(desktop_4dof(), duration_s=1.2, fps=10.0, seed=2)
    save_camera(scene.camera, d / "cam.yaml")
    writer = cv2.VideoWriter(str(d / "arm.mp4"), cv2.VideoWriter.fourcc(*"mp4v"), 10.0, scene.camera.size)
    q = []
    for i in range(scene.n_frames):
        image, truth = scene.render(i)
        writer.write(image)
        q.append(truth.q_true)
    writer.release()
    return d, np.array(q)


@pytest.fixture
def printed_cube(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    """README "Markers"'s cube (``markers generate --layout cube ... --marker-mm 40 --cube-mm 60``) printed in
    ``tmp_path`` (the current folder: ``cube.pdf``, ``cube.yaml``), with ``cam.yaml`` and one rendered view
    ``img/cube.png`` of it at 0.45 m showing three faces. Returns a namespace: ``folder``, ``T_cam_cube``
    and ``marker_poses`` (the true ``T_cam_marker`` of each marker in view, by id)."""
    from types import SimpleNamespace

    import cv2
    import numpy as np
    from scipy.spatial.transform import Rotation

    from robosight.camera import save_camera
    from robosight.cli import main
    from robosight.geometry import Transform
    from robosight.markers import load_body
    from robosight.synth import Imaging, Placement, Renderer, marker_target
    from robosight.synth.scenes import cluttered_background, demo_camera

    monkeypatch.chdir(tmp_path)
    assert main("markers generate --layout cube --ids 0-5 --marker-mm 40 --cube-mm 60 --out cube.pdf".split()) == 0
    body = load_body(tmp_path / "cube.yaml")
    cam = demo_camera()
    save_camera(cam, tmp_path / "cam.yaml")
    # +z face towards the camera (a half turn about x), then tilted so that three faces show
    R = Rotation.from_euler("yx", [35, -30], degrees=True).as_matrix() @ np.diag([1.0, -1.0, -1.0])
    T_cam_cube = Transform.from_rt(R, (0.01, -0.01, 0.45))
    placements = []
    for mid in body.ids:
        T = T_cam_cube @ body.T_body_marker(int(mid))
        if T.rotation[:, 2] @ T.translation < -0.3 * np.linalg.norm(T.translation):  # faces the camera
            placements.append(Placement(marker_target("6x6_250", int(mid), 0.04), T))
    assert len(placements) == 3
    image = Renderer(cam).render(placements, cluttered_background(cam.size), Imaging(blur_sigma_px=0.6, noise_sigma=2.0),
                                 np.random.default_rng(3)).image
    (tmp_path / "img").mkdir()
    cv2.imwrite(str(tmp_path / "img" / "cube.png"), image)
    return SimpleNamespace(folder=tmp_path, T_cam_cube=T_cam_cube,
                           marker_poses={p.target.marker_id: p.T_cam_target for p in placements})
