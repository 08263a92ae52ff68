"""What the marker benches share: the bins, goals and matching tolerance of the tables, the
:data:`Detect` form of a detector with its OpenCV and robosight wrappers, matching detections to the
truth by location, the number formatting and NaN-aware statistics of the tables, and
:func:`write_report`."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.camera import CameraModel
from robosight.files import atomic_write
from robosight.markers import MarkerDetector, get_dictionary

Detect = Callable[[NDArray[Any]], tuple[NDArray, NDArray]]  # grey -> (ids (N,), corners (N,4,2))

DISTANCE_BINS = ((0.3, 0.7), (0.7, 1.3), (1.3, 2.0))
TILT_BINS = ((0.0, 30.0), (30.0, 50.0), (50.0, 70.0))
#: Motion-blur streak lengths (px) of the "By motion blur" table; 0 = sharp views.
BLUR_BINS = ((3.0, 5.0), (5.0, 7.0), (7.0, 9.0))
MARKER_LENGTH_M = 0.05
#: A detection matches a true marker of its id when every corner is within this many pixels.
MATCH_MAX_PX = 10.0
#: Issue 11's goals for robosight at 0.7-1.3 m, all frames including motion blur.
GOAL_T_MEDIAN_MM = 0.8
GOAL_T_P90_MM = 5.0
GOAL_BLUR_RMSE_PX = 0.25

#: The baseline of the crowd, video-speed and real-photo tables: OpenCV's ArucoDetector, default parameters.
OPENCV_DEFAULT = "OpenCV default"


def opencv_method(dictionary: str, refinement: int) -> Detect:
    """OpenCV's ``ArucoDetector`` (default parameters, ``cornerRefinementMethod = refinement``) as a
    :data:`Detect`; no markers gives empty arrays."""
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = refinement
    det = cv2.aruco.ArucoDetector(get_dictionary(dictionary), params)

    def run(gray):
        corners, ids, _ = det.detectMarkers(gray)
        if ids is None or len(ids) == 0:
            return np.zeros(0, int), np.zeros((0, 4, 2))
        return ids.ravel(), np.stack([c.reshape(4, 2) for c in corners]).astype(float)

    return run


def robosight_method(dictionary: str, camera: CameraModel) -> Detect:
    """robosight's :class:`MarkerDetector` for ``camera`` as a :data:`Detect`."""
    det = MarkerDetector(dictionary)

    def run(gray):
        d = det(gray, camera)
        return d.ids, d.corners

    return run


def match_by_location(
    ids: NDArray, corners: NDArray, truth_ids: NDArray, truth_corners: NDArray, max_px: float = MATCH_MAX_PX
) -> NDArray[np.intp]:
    """Pairs ``(truth_index, detection_index)`` of detections matched to true markers, (M, 2).

    A detection (``ids`` (N,), ``corners`` (N, 4, 2) pixels) can match a true marker (``truth_ids`` (T,),
    ``truth_corners`` (T, 4, 2)) of the same id whose corners are all within ``max_px`` of its own (same
    corner order); pairs are taken greedily from the closest (smallest largest-corner distance), each truth
    and each detection at most once. Detections left over are false positives (a wrong id, or the right id
    in the wrong place), truths left over are misses.
    """
    ids = np.asarray(ids, np.int64).reshape(-1)
    truth_ids = np.asarray(truth_ids, np.int64).reshape(-1)
    if not len(ids) or not len(truth_ids):
        return np.zeros((0, 2), np.intp)
    c = np.asarray(corners, float).reshape(-1, 4, 2)
    k = np.asarray(truth_corners, float).reshape(-1, 4, 2)
    cost = np.linalg.norm(k[:, None] - c[None], axis=3).max(axis=2)  # (T, N) px
    cost[(truth_ids[:, None] != ids[None]) | ~(cost <= max_px)] = np.inf
    ti, di = np.nonzero(np.isfinite(cost))
    order = np.argsort(cost[ti, di], kind="stable")
    used_t, used_d, pairs = set(), set(), []
    for t, d in zip(ti[order].tolist(), di[order].tolist()):  # candidate pairs, not pixels: few
        if t not in used_t and d not in used_d:
            used_t.add(t)
            used_d.add(d)
            pairs.append((t, d))
    return np.array(pairs, np.intp).reshape(-1, 2)


def match_truth(ids, corners, truth: Sequence) -> tuple[dict[int, int], int]:
    """``{truth index: detection index}`` of :func:`match_by_location` against :class:`TargetTruth`
    markers, and how many detections matched none."""
    ids = np.asarray(ids).reshape(-1)
    pairs = match_by_location(ids, corners, np.array([t.marker_id for t in truth], np.int64),
                              np.array([t.keypoints_px for t in truth]).reshape(-1, 4, 2))
    return dict(pairs.tolist()), len(ids) - len(pairs)


def nan_mean(a: NDArray) -> float:
    """Mean of the finite values of ``a``; NaN when there are none."""
    a = np.asarray(a, float)
    a = a[np.isfinite(a)]
    return float(a.mean()) if len(a) else float("nan")


def write_report(path: str | Path, text: str, overwrite: bool = False) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (:func:`robosight.files.atomic_write`: a reader never
    sees half a report). An existing ``path`` is never replaced unless ``overwrite``; :class:`InputError`
    then (and when the folder is missing or ``path`` is a folder)."""
    return atomic_write(path, text, overwrite)
