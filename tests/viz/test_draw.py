"""Marker overlays: every detection row gets its own outline and label, also copies of one id."""

from __future__ import annotations

import cv2
import numpy as np

from robosight.frames import Frame, Result
from robosight.geometry import Transform
from robosight.markers import MarkerDetections
from robosight.markers.pose import MarkerPose
from robosight.viz import annotate_markers
from robosight.viz.draw import marker_labels

GREY = 180
QUADS = np.array([[[100, 200], [160, 200], [160, 260], [100, 260]],
                  [[420, 150], [480, 150], [480, 210], [420, 210]]], float)


def _label_box_width(img, quad) -> int:
    """Width of the darkened label box in the band just above ``quad`` (0 if none)."""
    top, left, right = int(quad[:, 1].min()), int(quad[:, 0].min()), int(quad[:, 0].max())
    band = img[top - 24 : top - 4, left - 60 : right + 60].min(axis=2)
    cols = np.flatnonzero((band < 0.5 * GREY).sum(axis=0) >= 8)
    return int(cols.max() - cols.min() + 1) if len(cols) else 0


def test_two_markers_of_one_id_get_two_outlines_and_their_own_labels():
    image = np.full((480, 640, 3), GREY, np.uint8)
    T = Transform.from_rt(np.diag([1.0, -1.0, -1.0]), (0.0, 0.0, 0.8))  # 800 mm away
    result = Result(markers=MarkerDetections([0, 0], QUADS),
                    marker_poses=[MarkerPose(0, T, 0.3, True, detection_index=1)])  # a pose for the 2nd only
    labels = marker_labels(result)
    assert labels == ["id 0", "id 0  800 mm ?"]
    img = annotate_markers(Frame(image, 0.0, 0), result)
    for quad, label in zip(QUADS, labels):
        x0, y0 = quad.min(axis=0).astype(int)
        x1, y1 = quad.max(axis=0).astype(int)
        edge = img[y0 - 1 : y1 + 2, x0 - 1 : x1 + 2].astype(int)
        assert (np.abs(edge - GREY).sum(axis=2) > 60).sum() > 150  # the outline (4 x 60 px) is drawn
        text_w = cv2.getTextSize(label, cv2.FONT_HERSHEY_SIMPLEX, 0.45, 1)[0][0]
        assert abs(_label_box_width(img, quad) - (text_w + 4)) <= 2
    assert _label_box_width(img, QUADS[1]) > _label_box_width(img, QUADS[0]) + 40  # distance only at the 2nd


def test_a_frame_without_markers_is_annotated_with_its_time_only():
    image = np.full((120, 200, 3), GREY, np.uint8)
    img = annotate_markers(Frame(image, 1.25, 7), Result())
    assert img.shape == image.shape and (img != GREY).any() and (img[60:] == GREY).all()
