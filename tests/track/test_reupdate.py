"""OC-SORT's re-update (``robosight.track.reupdate``): what it does to a track lost and found again, and
the column form against the row form."""

from __future__ import annotations

import numpy as np
import pytest

from robosight.track.kalman import COV_BLOCKS, BoxKalman
from robosight.track.reupdate import reupdate_states


def _box(cx: float, cy: float = 200.0, w: float = 40.0, h: float = 100.0) -> np.ndarray:
    return np.array([[cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2]])


def _tracked(kf: BoxKalman, centres: list[float]) -> tuple[np.ndarray, np.ndarray]:
    mean, cov = kf.initiate(_box(centres[0]))
    for c in centres[1:]:
        mean, cov = kf.predict(mean, cov)
        mean, cov = kf.update(mean, cov, _box(c))
    return mean, cov


@pytest.mark.parametrize("param", ["xyah", "xywh"])
def test_the_reupdate_is_the_filter_run_on_the_straight_line_through_the_gap(param):
    # 5 px/frame for 15 frames, then lost for 10 frames (while slowing down and growing), found at frame 25:
    # the re-update must be the filter fed the nine boxes on the straight line between the last box seen
    # and the new one (centre, width and height interpolated), predicted to frame 25.
    kf = BoxKalman(param)
    mean, cov = _tracked(kf, [100.0 + 5 * i for i in range(15)])
    last, found = _box(170.0), _box(180.0, cy=210.0, w=50.0, h=120.0)
    m_oru, c_oru = reupdate_states(kf, mean, cov, last, found, np.array([10]))
    m_ref, c_ref = kf.predict(mean, cov)
    for s in range(1, 10):
        f = s / 10
        virtual = _box(170.0 + 10.0 * f, cy=200.0 + 10.0 * f, w=40.0 + 10.0 * f, h=100.0 + 20.0 * f)
        m_ref, c_ref = kf.predict(*kf.update(m_ref, c_ref, virtual))
    np.testing.assert_allclose(m_oru, m_ref, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(c_oru, c_ref, rtol=1e-12, atol=1e-9)
    # The virtual boxes pull the state onto the line: predicted to frame 25 near the box found there (180 px),
    # not where ten frames at the old 4.8 px/frame would carry it (218 px), and the velocity off the old value
    # towards the line's 1 px/frame.
    plain = mean
    for _ in range(10):
        plain = kf.predict(plain, cov)[0]
    assert abs(plain[0, 0] - 218.3) < 0.1
    assert abs(m_oru[0, 0] - 180.0) < 3.0
    assert m_oru[0, 4] < mean[0, 4] - 2.0
    # A track seen in the frame before (gap 1) is only predicted.
    m1, c1 = reupdate_states(kf, mean, cov, last, found, np.array([1]))
    np.testing.assert_array_equal(m1, kf.predict(mean, cov)[0])


def test_the_column_form_gives_the_row_forms_bits():
    rng = np.random.default_rng(4)
    kf = BoxKalman("xywh")
    k = 6
    xy = rng.uniform(50, 500, (k, 2))
    wh = rng.uniform(20, 120, (k, 2))
    boxes = np.concatenate([xy, xy + wh], axis=1)
    mean, cov = kf.initiate(boxes)
    for _ in range(5):
        mean, cov = kf.predict(mean, cov)
        boxes = boxes + rng.normal(3, 1, boxes.shape)
        mean, cov = kf.update(mean, cov, boxes)
    new_box = boxes + rng.normal(20, 5, boxes.shape)
    gap = np.array([2, 7, 3, 7, 2, 12])  # mixed gaps, ties, out of order
    m_row, c_row = reupdate_states(kf, mean.copy(), cov.copy(), boxes, new_box, gap)
    blocks = cov.reshape(-1, 64)[:, COV_BLOCKS]
    m_col, b_col = reupdate_states(kf, mean.T.copy(), blocks.T.copy(), boxes, new_box, gap, columns=True)
    np.testing.assert_array_equal(m_col.T, m_row)
    np.testing.assert_array_equal(b_col.T, c_row.reshape(-1, 64)[:, COV_BLOCKS])
    # Entries outside the blocks stay zero in the row form, so the blocks are the whole covariance.
    rest = np.ones(64, bool)
    rest[COV_BLOCKS] = False
    assert np.all(c_row.reshape(-1, 64)[:, rest] == 0)
