"""Converters from model outputs (ONNX heads, ultralytics results) to :class:`Detections`.

Kept apart from the container so that it knows nothing about any model format."""
