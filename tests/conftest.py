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

