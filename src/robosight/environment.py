"""What a benchmark or demo ran on: library versions, the machine and its load, for reports that are
compared across machines (ratios within a run are what to compare; this says which run it was)."""

from __future__ import annotations

import os
import platform
from collections.abc import Mapping, Sequence


def cpu_count() -> int:
    """CPUs this process may run on (its affinity mask where the OS has one)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def environment(packages: Sequence[str] = ()) -> dict[str, str]:
    """robosight, NumPy, SciPy, OpenCV and Python versions, the machine and CPU count, OpenCV's thread
    count and the 1-minute load average; plus the installed version of each of ``packages`` (distribution
    names) that is present."""
    from importlib.metadata import PackageNotFoundError, version

    import cv2
    import numpy as np
    import scipy

    from robosight import __version__

    env = {
        "robosight": __version__,
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "opencv": cv2.__version__,
        "python": platform.python_version(),
        "machine": f"{platform.machine()}, {cpu_count()} CPUs",
        "opencv threads": str(cv2.getNumThreads()),
    }
    for name in packages:
        try:
            env[name] = version(name)
        except PackageNotFoundError:
            pass
    if hasattr(os, "getloadavg"):
        env["load average (1 min)"] = f"{os.getloadavg()[0]:.2f}"
    return env


def environment_line(env: Mapping[str, str]) -> str:
    """``env`` (as :func:`environment` returns it) as one Markdown list item: ``- robosight 1.2, numpy ...``."""
    return "- " + ", ".join(f"{k} {v}" for k, v in env.items())
