"""Sources (video file, image folder, camera, synthetic scene), sinks (JSONL, video) and the JSONL record
formats with their reader (:mod:`robosight.io.records`: :func:`read_records`)."""

from robosight.io.records import (
    ARM_TRACK,
    DETECTIONS,
    FORMATS,
    POSES,
    RecordFormat,
    RecordHeader,
    RecordReader,
    TruncatedRecordWarning,
    read_pose_records,
    read_records,
)
from robosight.io.sinks import ImageFolderSink, JsonlSink, VideoSink, pose_record
from robosight.io.sources import (
    CameraSource,
    ImageFolderSource,
    SyntheticSource,
    VideoSource,
    open_source,
)
from robosight.io.views import LIVE_FRAMES, is_video_input, read_views

__all__ = [
    "ARM_TRACK",
    "DETECTIONS",
    "FORMATS",
    "LIVE_FRAMES",
    "POSES",
    "CameraSource",
    "ImageFolderSink",
    "ImageFolderSource",
    "JsonlSink",
    "RecordFormat",
    "RecordHeader",
    "RecordReader",
    "SyntheticSource",
    "TruncatedRecordWarning",
    "VideoSink",
    "VideoSource",
    "is_video_input",
    "open_source",
    "pose_record",
    "read_pose_records",
    "read_records",
    "read_views",
]
