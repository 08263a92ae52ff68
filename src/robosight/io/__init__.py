"""Sources (video file, image folder, camera, synthetic scene) and sinks (JSONL, video)."""

from robosight.io.sinks import ImageFolderSink, JsonlSink, VideoSink, pose_record
from robosight.io.sources import CameraSource, ImageFolderSource, SyntheticSource, VideoSource, open_source

__all__ = [
    "CameraSource",
    "ImageFolderSink",
    "ImageFolderSource",
    "JsonlSink",
    "SyntheticSource",
    "VideoSink",
    "VideoSource",
    "open_source",
    "pose_record",
]
