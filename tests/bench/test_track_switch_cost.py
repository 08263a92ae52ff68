"""The per-switch cost breakdown: every configuration measured on the same frames, one table row each."""

from __future__ import annotations

import pytest

from robosight.bench.track import synthetic_frames
from robosight.bench.track_runners import ALL_IDEAS
from robosight.bench.track_switch_cost import format_report, main, measure
from robosight.errors import InputError


def test_every_switch_alone_and_all_together_are_measured_and_tabled():
    frames = synthetic_frames(10, 30)[0]
    res = measure("tiny", [frames], repeats=1)
    expected = ["default", *(f"{k}={v}" for k, v in ALL_IDEAS.items()), "all"]
    assert list(res.us_per_frame) == expected and res.frames == 30
    assert all(v > 0 for v in res.us_per_frame.values())
    table = format_report([res]).splitlines()
    rows = [line for line in table if line.startswith("| ") and not line.startswith("| configuration")]
    assert [r.split(" | ")[0][2:] for r in rows] == expected


@pytest.mark.parametrize("sequences, repeats, words", [([[]], 1, "no frames"), ([], 1, "no frames"),
                                                        (None, 0, "repeats")])
def test_bad_arguments_are_refused(sequences, repeats, words):
    seqs = sequences if sequences is not None else [synthetic_frames(10, 5)[0]]
    with pytest.raises(InputError, match=words):
        measure("x", seqs, repeats=repeats)


def test_the_command_prints_the_synthetic_table_without_mot_data(tmp_path, capsys):
    assert main(["--mot-dir", str(tmp_path / "absent"), "--objects", "10", "--repeats", "1"]) == 0
    out = capsys.readouterr().out
    assert "| configuration | 10 objects: µs/frame (Δ default) |" in out and "| all |" in out
