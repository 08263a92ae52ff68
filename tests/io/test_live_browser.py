"""A real headless Chromium watches a running marker pipeline through the live sink: the screenshot shows
the annotated frame (a block of a colour only the annotator draws, where it drew it), and the records
panel updates with the scene's marker ids at their true distances.

The pipeline runs the real stages (synthetic demo scene -> marker poses -> ``pose_record`` and
``annotate_markers``) in a thread at about 20 fps. Everything listens on 127.0.0.1. Every wait has a
deadline; nothing asserts a duration.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import pytest

pytest.importorskip("aiohttp", reason="aiohttp not installed (pip install 'robosight[stream]')")
pytest.importorskip("websocket", reason="websocket-client not installed (test extra)")

from browser import CHROMIUM, browser, evaluate  # noqa: E402

from robosight.frames import Frame, Result  # noqa: E402
from robosight.io import SyntheticSource, pose_record  # noqa: E402
from robosight.io.live import LiveSink  # noqa: E402
from robosight.markers import MarkerDetector  # noqa: E402
from robosight.markers.stage import MarkerPoseStage  # noqa: E402
from robosight.pipeline import run_pipeline  # noqa: E402
from robosight.synth import demo_scene  # noqa: E402
from robosight.viz import annotate_markers  # noqa: E402

pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="no chromium on PATH (apt-get install chromium)")

MAGENTA_BGR = (255, 0, 255)  # drawn by the annotator only: neither the scene nor the page has it
BLOCK = (540, 400, 630, 470)  # u0, v0, u1, v1 in the 640x480 frame
FPS = 20.0
PAGE_TIMEOUT_S = 60.0

# The panel as the user sees it: its text, the frame it shows, and the cells of the markers table.
PANEL_JS = """(() => {
  const panel = document.getElementById('records');
  if (!panel) return {text: '', rows: [], frames: 0};  // the page is still loading
  const table = panel.querySelector('table');
  const rows = table ? Array.from(table.rows).slice(1).map(r => Array.from(r.cells).map(c => c.textContent)) : [];
  return {text: panel.innerText, rows: rows, frames: Number(document.getElementById('frame-count').textContent)};
})()"""
IMAGE_RECT_JS = """(() => {
  const img = document.getElementById('video'); const r = img.getBoundingClientRect();
  return [r.x, r.y, r.width, r.height, img.naturalWidth, img.naturalHeight];
})()"""


def annotate(frame, result):
    img = annotate_markers(frame, result, 0.05)
    u0, v0, u1, v1 = BLOCK
    img[v0:v1, u0:u1] = MAGENTA_BGR
    return img


class PacedSource:
    """The demo scene at about ``FPS`` frames a second until ``stop`` is set; keeps each frame's true
    marker positions (camera frame, metres) by frame index."""

    def __init__(self, stop: threading.Event) -> None:
        self._inner = SyntheticSource(demo_scene(duration_s=60.0, fps=FPS))
        self.camera = self._inner.camera
        self.fps = FPS
        self.stop = stop
        self.truth: dict[int, dict[int, np.ndarray]] = {}

    def __iter__(self) -> Iterator[Frame]:
        t0 = time.monotonic()
        for frame in self._inner:
            if self.stop.is_set():
                return
            self.truth[frame.index] = {t.marker_id: t.T_cam_target.translation for t in frame.truth}
            delay = t0 + frame.index / FPS - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            yield frame

    def close(self) -> None:
        pass


def _wait_page(cdp, condition, what: str):
    deadline = time.monotonic() + PAGE_TIMEOUT_S
    value = None
    while time.monotonic() < deadline:
        value = evaluate(cdp, PANEL_JS)
        if condition(value):
            return value
        time.sleep(0.2)
    raise AssertionError(f"{what} within {PAGE_TIMEOUT_S:.0f} s; the page shows {value}")


def _frame_of(text: str) -> int:
    return int(text.split("frame ", 1)[1].split()[0])


def _check_rows_against_truth(panel: dict, truth: dict[int, dict[int, np.ndarray]]) -> None:
    index = _frame_of(panel["text"])
    true_xyz = truth[index]
    posed = [r for r in panel["rows"] if r[3] != "–"]
    assert len(posed) >= 2, panel
    for cells in posed:
        marker_id = int(cells[0].split()[0])
        assert marker_id in true_xyz, (marker_id, sorted(true_xyz))
        shown = np.array([float(c) for c in cells[1:4]])  # x, y, z in m, 3 decimals
        expected = true_xyz[marker_id]
        # A 5 cm marker's depth is the least certain part of its pose (a few % at 2 m); across, much less.
        tolerance = np.array([0.02, 0.02, 0.08]) * expected[2] + 0.01
        assert np.all(np.abs(shown - expected) < tolerance), (marker_id, shown, expected)


def _magenta_share(shot: np.ndarray, rect: list[float]) -> float:
    """Share of magenta pixels where the page drew the block of the 640x480 frame."""
    x, y, w, h, nat_w, nat_h = rect
    sx, sy = w / nat_w, h / nat_h
    u0, v0, u1, v1 = BLOCK
    pad = 6  # stay inside the block: JPEG and scaling blur its edges
    patch = shot[int(y + (v0 + pad) * sy): int(y + (v1 - pad) * sy), int(x + (u0 + pad) * sx): int(x + (u1 - pad) * sx)]
    assert patch.size, (rect, shot.shape)
    close = np.abs(patch.astype(int) - MAGENTA_BGR).max(axis=2) < 50
    return float(close.mean())


def _first_record(path: Path, key: str) -> dict:
    """The first record of a real JSONL file (written by the real writers) whose ``key`` is non-empty."""
    for line in path.read_text().splitlines():
        rec = json.loads(line)
        if "header" not in rec and rec.get(key):
            return rec
    raise AssertionError(f"{path} has no record with {key}")


ROWS_JS = """(() => {
  const out = {};
  for (const h of document.querySelectorAll('#records h3')) {
    const t = h.nextElementSibling;
    if (t && t.tagName === 'TABLE')
      out[h.textContent.split(' (')[0]] = Array.from(t.rows).slice(1).map(r => Array.from(r.cells).map(c => c.textContent));
  }
  return out;
})()"""


def test_the_panel_renders_detection_and_arm_records_by_their_fields(tmp_path: Path, real_record_files) -> None:
    detections = _first_record(real_record_files["robosight.detections"], "objects")
    arm = _first_record(real_record_files["robosight.arm_track"], "arm")
    image = np.full((120, 160, 3), 90, np.uint8)
    with browser(tmp_path / "profile") as cdp:
        for rec in (detections, arm):
            sink = LiveSink(None, lambda f, r, rec=rec: rec, None)
            try:
                cdp.call("Page.navigate", url=sink.url)
                deadline = time.monotonic() + PAGE_TIMEOUT_S
                tables: dict = {}
                while time.monotonic() < deadline and not tables:
                    sink.write(Frame(image, 0.0, 0), Result())
                    time.sleep(0.2)
                    tables = evaluate(cdp, ROWS_JS) or {}
            finally:
                sink.close()
            if rec is detections:
                rows = tables["detections"]
                assert len(rows) == len(rec["objects"])
                for cells, obj in zip(rows, rec["objects"]):
                    assert cells[0] == f"#{obj['tracker_id']}" and cells[1] == obj["class_name"]
                    assert float(cells[2]) == pytest.approx(obj["confidence"], abs=0.005)
                    assert [float(v) for v in cells[3].split(", ")] == pytest.approx(obj["xyxy_px"], abs=0.5)
            else:
                rows = tables["arm joints"]
                entry = rec["arm"]
                assert [c[0] for c in rows] == entry["joint_names"]
                for cells, q, held in zip(rows, entry["q_deg"], entry["held"]):
                    assert cells[1] == "–" if q is None else float(cells[1]) == pytest.approx(q, abs=0.005)
                    assert cells[3] == ("held" if held else "estimated")


def test_chromium_shows_the_live_frames_and_records_of_a_running_marker_pipeline(tmp_path: Path) -> None:
    stop = threading.Event()
    source = PacedSource(stop)
    stage = MarkerPoseStage(MarkerDetector("6x6_250"), 0.05, source.camera)
    sink = LiveSink(None, pose_record, annotate)
    runner = threading.Thread(target=run_pipeline, args=(source, [stage], [sink]), daemon=True)
    runner.start()
    try:
        with browser(tmp_path / "profile") as cdp:
            cdp.call("Page.navigate", url=sink.url)
            first = _wait_page(cdp, lambda p: p["frames"] >= 3 and "frame " in p["text"] and p["rows"],
                               "no frame and markers table")
            second = _wait_page(cdp, lambda p: p["frames"] > first["frames"] and "frame " in p["text"]
                                and _frame_of(p["text"]) > _frame_of(first["text"]) and p["rows"],
                                "the panel did not update")
            for panel in (first, second):
                _check_rows_against_truth(panel, source.truth)
            assert "markers (" in second["text"].lower() and "roll°" in second["text"]  # headings are upper-cased

            deadline = time.monotonic() + PAGE_TIMEOUT_S
            share, rect, shot = 0.0, None, None
            while time.monotonic() < deadline and share <= 0.9:
                rect = evaluate(cdp, IMAGE_RECT_JS)
                shot = cdp.screenshot()
                share = _magenta_share(shot, rect) if rect[4:] == [640, 480] else 0.0
            cv2.imwrite(str(tmp_path / "live.png"), shot)
            assert share > 0.9, f"the annotated block is not on screen ({rect}; see {tmp_path})"
            header = shot[: max(int(rect[1]) - 2, 1)]
            assert (np.abs(header.astype(int) - MAGENTA_BGR).max(axis=2) < 50).mean() < 0.01

            # Stats come twice a second: wait for one that covers the frames the page had shown.
            deadline = time.monotonic() + PAGE_TIMEOUT_S
            stats = evaluate(cdp, "window.live.lastStats")
            while time.monotonic() < deadline and not (stats and stats["sent"] >= second["frames"]):
                time.sleep(0.2)
                stats = evaluate(cdp, "window.live.lastStats")
            assert stats["sent"] >= second["frames"] and stats["fps"] > 0 and stats["latency_ms"] is not None
            assert int(evaluate(cdp, "document.getElementById('stat-sent').textContent")) >= second["frames"] - 1
    finally:
        stop.set()
        runner.join(30.0)
        sink.close()
    assert not runner.is_alive()
    assert not sink.server.running
