"""The live web viewer really draws the arm in a browser: headless Chromium over the DevTools protocol.

Everything listens on 127.0.0.1: rerun's web and gRPC servers (ArmViewer(serve_web=True)) and Chromium's
debugging port. Chromium resolves no host but 127.0.0.1 (``--host-resolver-rules``), so the page's
web-font links fail fast instead of reaching out. Skipped without Chromium, rerun-sdk or websocket-client.
"""

from __future__ import annotations

import contextlib
import http.client
import itertools
import json
import os
import shutil
import signal
import socket
import subprocess
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

pytest.importorskip("rerun", reason="rerun-sdk not installed (pip install 'robosight[viewer]')")
websocket = pytest.importorskip("websocket", reason="websocket-client not installed (test extra)")

from robosight.viz.viewer import SKELETON_RGB, ArmViewer  # noqa: E402

CHROMIUM = next(
    (p for p in (shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome")) if p), None
)
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="no chromium on PATH (apt-get install chromium)")

HOST = "127.0.0.1"
LOAD_TIMEOUT_S = 35.0  # the viewer's wasm needs ~5-10 s to start on SwiftShader
MIN_ARM_PIXELS = 150
MIN_IMAGE_PIXELS = 2000


def _free_port() -> int:
    with socket.socket() as s:
        s.bind((HOST, 0))
        return int(s.getsockname()[1])


def _http_json(port: int, path: str) -> Any:
    conn = http.client.HTTPConnection(HOST, port, timeout=2.0)
    try:
        conn.request("GET", path)
        return json.loads(conn.getresponse().read())
    finally:
        conn.close()


class _Cdp:
    """A minimal Chrome DevTools Protocol client: send a command, wait for its reply (events skipped)."""

    def __init__(self, ws_url: str) -> None:
        self._ws = websocket.create_connection(ws_url, timeout=10.0, suppress_origin=True)
        self._ids = itertools.count(1)

    def call(self, method: str, **params: Any) -> dict[str, Any]:
        msg_id = next(self._ids)
        self._ws.send(json.dumps({"id": msg_id, "method": method, "params": params}))
        deadline = time.monotonic() + 15.0
        while time.monotonic() < deadline:
            reply = json.loads(self._ws.recv())
            if reply.get("id") == msg_id:
                if "error" in reply:
                    raise RuntimeError(f"CDP {method}: {reply['error']}")
                return dict(reply.get("result", {}))
        raise TimeoutError(f"CDP {method}: no reply")

    def screenshot(self) -> np.ndarray:
        import base64

        deadline = time.monotonic() + 5.0
        while True:  # right after a navigation the page can be briefly "not attached"
            try:
                data = base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])
                break
            except RuntimeError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.1)
        img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
        assert img is not None, "Chromium returned an undecodable screenshot"
        return img

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self._ws.close()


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


def _start_chromium(profile: Path, debug_port: int) -> subprocess.Popen[bytes]:
    assert CHROMIUM is not None
    args = [
        CHROMIUM,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--enable-unsafe-swiftshader",
        "--disable-background-networking",
        "--disable-component-update",
        "--no-first-run",
        "--disable-sync",
        "--disable-extensions",
        "--disable-dev-shm-usage",
        f"--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE {HOST}",
        "--window-size=1280,800",
        f"--user-data-dir={profile}",
        f"--remote-debugging-address={HOST}",
        f"--remote-debugging-port={debug_port}",
        "about:blank",
    ]
    return subprocess.Popen(
        args,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # its own process group, so its helpers go down with it
    )


def _stop_chromium(proc: subprocess.Popen[bytes]) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGTERM)
    try:
        proc.wait(timeout=5.0)
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=5.0)


def _page_ws_url(debug_port: int, proc: subprocess.Popen[bytes]) -> str:
    deadline = time.monotonic() + 15.0
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"chromium exited with code {proc.returncode}")
        with contextlib.suppress(OSError, ValueError, http.client.HTTPException):
            pages = [t for t in _http_json(debug_port, "/json/list") if t.get("type") == "page"]
            if pages:
                return str(pages[0]["webSocketDebuggerUrl"])
        time.sleep(0.2)
    raise TimeoutError("chromium's DevTools endpoint did not come up in 15 s")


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
    cdp: _Cdp | None = None
    try:
        assert viewer.web_url is not None and viewer.web_url.startswith(f"http://{HOST}:")
        _log_demo_arm(viewer)
        debug_port = _free_port()
        chromium = _start_chromium(tmp_path / "profile", debug_port)
        cdp = _Cdp(_page_ws_url(debug_port, chromium))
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
            _stop_chromium(chromium)
        viewer.close()
