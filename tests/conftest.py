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
