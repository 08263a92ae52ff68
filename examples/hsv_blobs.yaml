# Colour blobs with tuned HSV ranges: what seed 001's ROS node took as parameters (h, s, v low:high,
# OpenCV's H 0-179). Each named range becomes a class.
# Run:   robosight run examples/hsv_blobs.yaml --set source.input=images/
source:
  input: images
stages:
  - type: detect
    model: "color:ball=0,120,70:10,255,255;cube=35,80,60:85,255,255"
sinks:
  - {type: records, path: robosight-hsv/detections.jsonl}
  - {type: images, folder: robosight-hsv, suffix: _detections.png}
