"""A pipeline command on a ws:// stream, as a user would: `robosight stream serve`'s server publishes
rendered frames with known marker poses; `robosight markers detect ws://...` solves them. The frame index
is the sender's sequence number, so each record is checked against that frame's truth."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

pytest.importorskip("websockets", reason="the stream extra (websockets) is not installed")

from robosight.camera import save_camera  # noqa: E402
from robosight.cli import main  # noqa: E402
from robosight.io import SyntheticSource  # noqa: E402
from robosight.io.streams import StreamServer  # noqa: E402
from robosight.synth import demo_scene  # noqa: E402


def test_markers_detect_on_a_websocket_stream_gives_the_senders_poses_and_times(tmp_path, capsys):
    scene = demo_scene(duration_s=2.0, fps=10.0, seed=3)  # 20 frames: a slow first frame (JIT) still leaves several
    save_camera(scene.camera, tmp_path / "cam.yaml")
    truth = {i: {t.marker_id: t for t in scene.frame(i)[1].truth if t.in_view and t.visible_fraction > 0.99}
             for i in range(scene.n_frames)}
    server = StreamServer(SyntheticSource(scene), quality=95, fps=10.0, wait_for_clients=1).start()
    out = tmp_path / "o"
    t_before = time.time()
    try:
        code = main(["markers", "detect", server.url, "--camera", str(tmp_path / "cam.yaml"), "--marker-mm", "50",
                     "--out", str(out), "--no-progress"])
    finally:
        server.stop()
    assert code == 0
    lines = [json.loads(x) for x in (out / "poses.jsonl").read_text().splitlines()]
    recs = lines[1:]
    assert 3 <= len(recs) <= scene.n_frames
    indices = [r["index"] for r in recs]
    assert indices == sorted(set(indices))  # increasing sender sequence numbers
    assert all(t_before - 1 <= r["t"] <= time.time() for r in recs)  # the sender's capture clock
    checked = 0
    for r in recs:
        for m in r["markers"]:
            tt = truth[r["index"]].get(m["id"])
            if tt is not None and "xyz_m" in m:
                err = np.linalg.norm(np.subtract(m["xyz_m"], tt.T_cam_target.translation))
                assert err < 0.03 * tt.distance_m, (r["index"], m["id"], err)
                checked += 1
    assert checked >= 2 * len(recs)
    assert (out / "stream_markers.mp4").exists()
    (line,) = [x for x in capsys.readouterr().out.splitlines() if x.startswith("stream: ")]
    assert f"delivered {len(recs)}," in line and "received " in line  # every delivered frame was processed
