"""robosight.bench.track_digest: the bit-identity listing of the trackers' outputs."""

from __future__ import annotations

import numpy as np

from robosight.bench.track import synthetic_frames
from robosight.bench.track_digest import configurations, digest, track_digests
from robosight.detect import Detections


def test_a_digest_repeats_and_tells_configurations_and_outputs_apart():
    frames = synthetic_frames(10, 60, 0)[0]
    configs = configurations()
    a = digest(configs["botsort"], [frames])
    assert a == digest(configs["botsort"], [frames])  # deterministic
    assert a != digest(configs["bot+reupdate+momentum"], [frames])
    moved = [Detections(d.xyxy + np.float32(0.5), d.confidence, d.class_id, data=d.data) for d in frames]
    assert a != digest(configs["botsort"], [moved])  # any change of the boxes shows


def test_the_listing_covers_every_configuration_on_each_scene(tmp_path):
    rows = list(track_digests(tmp_path / "no-mot", synthetic=(10,), panning=False))
    assert [r[0] for r in rows] == list(configurations())
    assert {r[1] for r in rows} == {"syn10"}
    assert all(len(r[2]) == 16 for r in rows)
