"""Headless Chromium for browser tests, over the DevTools protocol (CDP) with websocket-client.

Everything listens on 127.0.0.1: the page under test and Chromium's debugging port. Chromium resolves no
host but 127.0.0.1 (``--host-resolver-rules``), so nothing reaches out. Use :func:`browser` as a context
manager; tests skip (``CHROMIUM is None``) where no Chromium is on PATH.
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
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np

CHROMIUM = next(
    (p for p in (shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome")) if p), None
)

HOST = "127.0.0.1"


def free_port() -> int:
    with socket.socket() as s:
        s.bind((HOST, 0))
        return int(s.getsockname()[1])


def http_json(port: int, path: str) -> Any:
    conn = http.client.HTTPConnection(HOST, port, timeout=2.0)
    try:
        conn.request("GET", path)
        return json.loads(conn.getresponse().read())
    finally:
        conn.close()


class Cdp:
    """A minimal Chrome DevTools Protocol client: send a command, wait for its reply (events skipped)."""

    def __init__(self, ws_url: str) -> None:
        import websocket

        self._ws = websocket.create_connection(ws_url, timeout=10.0, suppress_origin=True)
        self._ids = itertools.count(1)

    #: How long one command may take (bounded; above the pages' own 20 s limits, so those fail with their
    #: message first). A busy 2-core CI machine decoding video in software needed more than the 10 s once.
    CALL_TIMEOUT_S = 40.0

    def call(self, method: str, **params: Any) -> dict[str, Any]:
        msg_id = next(self._ids)
        self._ws.send(json.dumps({"id": msg_id, "method": method, "params": params}))
        deadline = time.monotonic() + self.CALL_TIMEOUT_S
        while time.monotonic() < deadline:
            self._ws.settimeout(max(0.1, deadline - time.monotonic()))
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


def start_chromium(profile: Path, debug_port: int) -> subprocess.Popen[bytes]:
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


def stop_chromium(proc: subprocess.Popen[bytes]) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGTERM)
    try:
        proc.wait(timeout=5.0)
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=5.0)


def page_ws_url(debug_port: int, proc: subprocess.Popen[bytes]) -> str:
    deadline = time.monotonic() + 15.0
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"chromium exited with code {proc.returncode}")
        with contextlib.suppress(OSError, ValueError, http.client.HTTPException):
            pages = [t for t in http_json(debug_port, "/json/list") if t.get("type") == "page"]
            if pages:
                return str(pages[0]["webSocketDebuggerUrl"])
        time.sleep(0.2)
    raise TimeoutError("chromium's DevTools endpoint did not come up in 15 s")


def evaluate(cdp: Cdp, expression: str, await_promise: bool = False) -> Any:
    """The value of a JavaScript expression in the page (``Runtime.evaluate``, by value)."""
    reply = cdp.call("Runtime.evaluate", expression=expression, returnByValue=True, awaitPromise=await_promise)
    if "exceptionDetails" in reply:
        raise RuntimeError(f"page script failed: {reply['exceptionDetails'].get('text')}: {expression[:80]}")
    return reply.get("result", {}).get("value")


@contextlib.contextmanager
def browser(profile: Path) -> Iterator[Cdp]:
    """A headless Chromium on a fresh profile with one page attached; stopped (process group) on exit."""
    import websocket  # noqa: F401  (websocket-client; callers importorskip it)

    debug_port = free_port()
    proc = start_chromium(profile, debug_port)
    cdp: Cdp | None = None
    try:
        cdp = Cdp(page_ws_url(debug_port, proc))
        cdp.call("Page.enable")
        yield cdp
    finally:
        if cdp is not None:
            cdp.close()
        stop_chromium(proc)
