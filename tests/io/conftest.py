"""Record files written by the real writers, once per session: a poses file (the synthetic demo), a
detections file (colour blobs detected and tracked through the pipeline) and an arm file (the synthetic
arm demo). Tests copy them before changing them."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from robosight.frames import Frame

DETECTIONS_HEADER = {"format": "robosight.detections", "units": {"t": "s", "xyxy_px": "px"}, "model": "color:red",
                     "class_names": ["red"], "tracker": "bytetrack", "cmc": False}


def moving_red_squares(n: int = 6) -> list[Frame]:
    """``n`` frames (64x96) of two red squares moving right, with sources."""
    frames = []
    for i in range(n):
        img = np.full((64, 96, 3), 90, np.uint8)
        cv2.rectangle(img, (5 + 4 * i, 8), (20 + 4 * i, 23), (0, 0, 255), -1)
        cv2.rectangle(img, (60, 30 + 2 * i), (75, 45 + 2 * i), (0, 0, 255), -1)
        frames.append(Frame(img, i / 10, i, None, source=f"frames/{i:03d}.png"))
    return frames


@pytest.fixture
def red_square_frames():
    """:func:`moving_red_squares`, for tests (test modules here are not a package)."""
    return moving_red_squares


@pytest.fixture(scope="session")
def real_record_files(tmp_path_factory) -> dict[str, Path]:
    from robosight.apps.arm import run_arm_demo
    from robosight.apps.demo import run_demo
    from robosight.detect.color import ColorBlobDetector
    from robosight.detect.stage import DetectStage
    from robosight.io import JsonlSink
    from robosight.io.sinks import detection_record
    from robosight.pipeline import run_pipeline
    from robosight.track.factory import make_tracker
    from robosight.track.stage import TrackStage

    root = tmp_path_factory.mktemp("records")
    run_demo(root / "demo", duration_s=0.4, fps=10.0, write_video=False, progress=False)
    run_arm_demo(root / "arm", duration_s=0.5, fps=10.0, write_video=False, occlusions=[])
    sink = JsonlSink(root / "tracks.jsonl", detection_record, header=dict(DETECTIONS_HEADER))
    stats = run_pipeline(moving_red_squares(), [DetectStage(ColorBlobDetector(colors=("red",))),
                                                TrackStage(make_tracker("bytetrack"))], [sink])
    assert stats.frames_processed == 6
    return {"robosight.poses": root / "demo" / "poses.jsonl", "robosight.detections": root / "tracks.jsonl",
            "robosight.arm_track": root / "arm" / "arm.jsonl"}
