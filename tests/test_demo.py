"""The demo's acceptance figures, measured on the full default scene against its ground truth."""

from __future__ import annotations

import pytest

from robosight.apps.demo import run_demo


@pytest.fixture(scope="module")
def summary(tmp_path_factory):
    s, _ = run_demo(tmp_path_factory.mktemp("demo"), write_video=False, progress=False)
    return s


def test_full_demo_detects_at_least_99_percent_of_visible_markers_of_20_px(summary):
    assert summary.frames == 300
    assert summary.overall.eligible > 600
    assert summary.overall.detection_rate >= 0.99


def test_full_demo_median_translation_error_within_1m_is_below_5_mm(summary):
    assert summary.within_1m.poses > 400
    assert summary.within_1m.t_median_mm <= 5.0


def test_full_demo_has_no_false_positives(summary):
    assert summary.false_positives == 0


def test_the_occluded_marker_is_excluded_while_hidden(summary):
    # Some frames have a marker hidden by the card: they must not count as eligible.
    assert summary.overall.eligible < 5 * 300


def test_video_mode_keeps_mirrored_poses_rare_within_1m(summary):
    # The two poses of a small near-frontal square differ by a fraction of a pixel: a corner method whose
    # errors repeat from frame to frame (a sampling-phase bias) misleads the AmbiguityResolver over time.
    # Within 1 m the demo's markers are 30-120 px; one wrong pose in 600 is already a warning.
    assert summary.within_1m.flips <= 3
    assert summary.overall.flips <= 0.1 * summary.overall.poses
