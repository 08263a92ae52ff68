"""The config-path overhead bench runs both paths on the same frames and reports their ratio."""

from __future__ import annotations

import pytest

from robosight.bench.compose import format_compose_report, run_compose_bench
from robosight.errors import InputError


def test_the_bench_times_both_paths_and_reports_the_ratio():
    rep = run_compose_bench(n_frames=5, repeats=2)
    assert len(rep.direct_ms) == len(rep.config_ms) == 2 and min(rep.direct_ms + rep.config_ms) > 0
    text = format_compose_report(rep)
    assert "| direct API" in text and "| config" in text and "< 2 %" in text


def test_bad_sizes_are_refused():
    with pytest.raises(InputError):
        run_compose_bench(n_frames=2)
