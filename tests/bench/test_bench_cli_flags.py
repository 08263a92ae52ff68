"""A bench command's bad flag is one line that names the flag (not the library parameter behind it), before
any work is done."""

from __future__ import annotations

import pytest

from robosight.cli import main


@pytest.mark.parametrize("args, message", [
    (["joint-stream", "--messages", "0"], "--messages must be >= 10, got 0"),
    (["joint-stream", "--stalled", "64"], "--stalled must be in 1..63, got 64"),
    (["joint-stream", "--payload-bytes", "600000"], "--payload-bytes must be in 0..500000"),
    (["bag", "--images", "3"], "--images must be >= 10, got 3"),
    (["bag", "--repeat", "0"], "--repeat must be >= 1"),
    (["run", "--frames", "2"], "--frames must be >= 5, got 2"),
    (["run", "--repeats", "0"], "--repeats must be >= 1"),
])
def test_bad_bench_flags_name_the_flag(args, message, capsys):
    assert main(["bench", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
