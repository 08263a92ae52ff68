"""Sources (video file, image folder, camera, synthetic scene), sinks (JSONL, video) and the JSONL record
formats with their reader (:mod:`robosight.io.records`)."""

from robosight.io.records import FORMATS, POSES, RecordFormat, RecordHeader, read_pose_records
from robosight.io.sinks import ImageFolderSink, JsonlSink, VideoSink, pose_record
from robosight.io.sources import CameraSource, ImageFolderSource, SyntheticSource, VideoSource, open_source

__all__ = [
    "FORMATS",
    "POSES",
    "CameraSource",
    "ImageFolderSink",
    "ImageFolderSource",
    "JsonlSink",
    "RecordFormat",
    "RecordHeader",
    "SyntheticSource",
    "VideoSink",
    "VideoSource",
    "open_source",
    "pose_record",
    "read_pose_records",
]
