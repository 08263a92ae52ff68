"""The live web viewer really draws the arm in a browser: headless Chromium over the DevTools protocol.

Everything listens on 127.0.0.1: rerun's web and gRPC servers (ArmViewer(serve_web=True)) and Chromium's
debugging port. Chromium resolves no host but 127.0.0.1 (``--host-resolver-rules``), so the page's
web-font links fail fast instead of reaching out. Skipped without Chromium, rerun-sdk or websocket-client.
"""

from __future__ import annotations

import subprocess
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

pytest.importorskip("rerun", reason="rerun-sdk not installed (pip install 'robosight[viewer]')")
websocket = pytest.importorskip("websocket", reason="websocket-client not installed (test extra)")

from browser import (  # noqa: E402
    CHROMIUM,
    HOST,
    Cdp,
    free_port,
    page_ws_url,
    start_chromium,
    stop_chromium,
)

from robosight.viz.viewer import SKELETON_RGB, ArmViewer  # noqa: E402

pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="no chromium on PATH (apt-get install chromium)")

LOAD_TIMEOUT_S = 35.0  # the viewer's wasm needs ~5-10 s to start on SwiftShader
MIN_ARM_PIXELS = 150
MIN_IMAGE_PIXELS = 2000


IMAGE_BGR = (0, 190, 0)  # the camera picture: pure green, a colour the viewer's own UI never uses


def _pixels_of(img_bgr: np.ndarray, bgr: tuple[int, int, int], tol: int = 30) -> int:
    target = np.array(bgr, dtype=np.int16)
    return int((np.abs(img_bgr.astype(np.int16) - target).max(axis=2) < tol).sum())


def _arm_pixels(img_bgr: np.ndarray) -> int:
    """Skeleton-coloured pixels inside the 3-D view (the blueprint's left 3/5; the top bar, which can
    show an orange 'Software rasterizer' warning, and the time panel are left out)."""
    h, w = img_bgr.shape[:2]
    return _pixels_of(img_bgr[45 : h - 45, : int(0.55 * w)], SKELETON_RGB[::-1])


def _image_pixels(img_bgr: np.ndarray) -> int:
    """Pixels of the camera picture's colour inside the right-hand column (the 2-D camera view)."""
    h, w = img_bgr.shape[:2]
    return _pixels_of(img_bgr[45 : h - 45, int(0.62 * w) :], IMAGE_BGR, tol=20)


def _drawn(img_bgr: np.ndarray) -> bool:
    return _arm_pixels(img_bgr) >= MIN_ARM_PIXELS and _image_pixels(img_bgr) >= MIN_IMAGE_PIXELS


def _log_demo_arm(viewer: ArmViewer, n_frames: int = 30) -> None:
    image = np.full((120, 160, 3), IMAGE_BGR, np.uint8)
    for i in range(n_frames):
        a = 0.6 * np.sin(i / 5.0)
        T = np.tile(np.eye(4), (4, 1, 1))
        # A planar 3-link arm in the base's x-z plane, 0.3 m per link, swinging about y.
        angle = 0.0
        for k in range(1, 4):
            angle += a if k > 1 else 0.3
            T[k, :3, :3] = [[np.cos(angle), 0, np.sin(angle)], [0, 1, 0], [-np.sin(angle), 0, np.cos(angle)]]
            T[k, :3, 3] = T[k - 1, :3, 3] + T[k - 1, :3, :3] @ [0, 0, 0.3]
        # The camera 1.5 m in front of the base (base x), looking back at the arm (camera z = -base x).
        T_base_cam = np.eye(4)
        T_base_cam[:3, :3] = [[0, 0, -1], [1, 0, 0], [0, -1, 0]]
        T_base_cam[:3, 3] = [1.5, 0.0, 0.4]
        T_cam_base = np.linalg.inv(T_base_cam)
        viewer.log_frame(i, i / 30.0, T, [0.3, a, a], image_bgr=image, T_cam_base=T_cam_base)
    viewer.flush()


def test_web_viewer_draws_the_arm_in_headless_chromium(tmp_path: Path) -> None:
    viewer = ArmViewer(["base", "link1", "link2", "link3"], serve_web=True, web_port=0, grpc_port=0)
    chromium: subprocess.Popen[bytes] | None = None
    cdp: Cdp | None = None
    try:
        assert viewer.web_url is not None and viewer.web_url.startswith(f"http://{HOST}:")
        _log_demo_arm(viewer)
        debug_port = free_port()
        chromium = start_chromium(tmp_path / "profile", debug_port)
        cdp = Cdp(page_ws_url(debug_port, chromium))
        cdp.call("Page.enable")
        cdp.call("Page.navigate", url=viewer.web_url)
        early = cdp.screenshot()  # the page as it starts: the viewer's wasm takes seconds to load
        cv2.imwrite(str(tmp_path / "early.png"), early)
        assert not _drawn(early), "the arm and the picture are on the page before the viewer loaded"

        deadline = time.monotonic() + LOAD_TIMEOUT_S
        shot = early
        while time.monotonic() < deadline and not _drawn(shot):
            time.sleep(1.0)
            shot = cdp.screenshot()
        cv2.imwrite(str(tmp_path / "loaded.png"), shot)
        assert _drawn(shot), (
            f"after {LOAD_TIMEOUT_S:.0f} s the viewer shows {_arm_pixels(shot)} arm-coloured pixels in "
            f"the 3-D view and {_image_pixels(shot)} of the camera picture (screenshots in {tmp_path})"
        )
        # A drawn viewer (panels, text, the arm) has many more colours than the loading screen.
        distinct = len(np.unique(shot.reshape(-1, 3) // 8, axis=0))
        assert distinct > len(np.unique(early.reshape(-1, 3) // 8, axis=0))
    finally:
        if cdp is not None:
            cdp.close()
        if chromium is not None:
            stop_chromium(chromium)
        viewer.close()
