"""`robosight.bench.track`: the tables, ratios, ID-switch counts and peer handling on small runs."""

from __future__ import annotations

import numpy as np
import pytest

from robosight.bench.track import (
    TRACKER_KEYS,
    SceneResult,
    TrackBenchResult,
    TrackerTiming,
    format_track_report,
    make_runners,
    run_track_bench,
    synthetic_frames,
)
from robosight.errors import InputError


def test_synthetic_scene_is_seeded_and_has_the_objects_in_view():
    a, desc = synthetic_frames(10, 20, seed=3)
    b, _ = synthetic_frames(10, 20, seed=3)
    assert len(a) == 20 and "10 objects" in desc
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.xyxy, y.xyxy)
        np.testing.assert_array_equal(x.data["truth_id"], y.data["truth_id"])
    assert 7 <= np.mean([len(d) for d in a]) <= 13
    assert set(np.concatenate([d.data["truth_id"] for d in a]).tolist()) - {-1} <= set(range(1, 11))


def test_small_run_reports_every_tracker_with_fps_percentiles_and_id_switches():
    res = run_track_bench(["10"], frames=60, repeats=2, only=["sort", "botsort", "trackers-bytetrack"])
    (scene,) = res.scenes
    assert [t.key for t in scene.timings][:2] == ["sort", "botsort"]
    for t in scene.timings:
        assert len(t.pass_fps) == 2 and len(t.frame_ms) == 2 * 60
        assert t.fps > 0 and t.percentile_ms(50) <= t.percentile_ms(99)
        assert t.idsw is not None and 0 <= t.idsw < 30
        assert t.best_of_passes_ms(99) <= t.percentile_ms(99) * 1.05 + 0.05
    text = format_track_report(res)
    assert "| robosight BoT-SORT (default) |" in text and "## Environment" in text


def test_ratio_is_against_the_fastest_peer_bytetrack():
    scene = SceneResult("10", "x", 10, 5.0, [
        TrackerTiming("botsort", [3000.0], [0.3]),
        TrackerTiming("sv-bytetrack", [500.0], [2.0]),
        TrackerTiming("trackers-bytetrack", [1000.0, 1500.0, 1200.0], [1.0]),
        TrackerTiming("trackers-sort", [9000.0], [0.1]),  # not a ByteTrack: not the reference
    ], 1)
    ref = scene.fastest_peer_bytetrack()
    assert ref is not None and ref.key == "trackers-bytetrack" and ref.fps == 1200.0
    text = format_track_report(TrackBenchResult([scene], None, {"machine": "test"}, []))
    assert "| robosight BoT-SORT (default) | 3,000 | 0.300 | 0.300 | 0.300 | 2.50 |" in text
    assert "2.50× trackers ByteTrack → met" in text


def test_missing_peers_are_skipped_with_a_note(monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_peers(name, *args, **kwargs):
        if name.split(".")[0] in ("supervision", "trackers"):
            raise ImportError(name)
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_peers)
    notes: list[str] = []
    runners = make_runners(None, notes)
    assert [r.key for r in runners] == ["sort", "bytetrack", "botsort", "botsort-ideas", "ocsort"]
    assert any("not installed" in n for n in notes)


def test_unknown_names_are_refused():
    with pytest.raises(InputError, match="unknown tracker"):
        make_runners(["deepsort"], [])
    with pytest.raises(InputError, match="unknown scene"):
        run_track_bench(["mot17"])
    assert "botsort" in TRACKER_KEYS


def test_absent_default_mot15_folder_is_a_note_but_a_named_one_is_an_error(tmp_path, monkeypatch):
    import robosight.bench.track as bench_track
    from robosight.errors import InputError

    monkeypatch.setattr(bench_track, "MOT15_DIR", tmp_path / "not-here")  # a machine without ../shared
    res = run_track_bench(["mot15"], only=["sort"])
    assert res.scenes == [] and any("MOT15 skipped" in n for n in res.notes)
    with pytest.raises(InputError, match="does not exist"):  # asked for by name: a typo is not skipped
        run_track_bench(["mot15"], only=["sort"], mot_dir=tmp_path / "none")


def test_peers_on_a_synthetic_scene_when_installed():
    pytest.importorskip("trackers")
    res = run_track_bench(["10"], frames=40, repeats=1, only=["bytetrack", "trackers-bytetrack", "trackers-sort"])
    keys = [t.key for t in res.scenes[0].timings]
    assert keys == ["bytetrack", "trackers-bytetrack", "trackers-sort"]
    assert all(t.idsw is not None for t in res.scenes[0].timings)
