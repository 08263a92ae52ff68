# Marker poses from a live webcam (device 0), written as robosight.poses records and an annotated video.
# Run:   robosight run examples/markers_webcam.yaml --set source.camera=cam.yaml
# Stop with Ctrl-C (the files are complete), or set source.max_frames / source.duration_s.
# The test suite runs it with a video file standing in for the camera (tests/test_run.py).
source:
  input: camera:0
  camera: cam.yaml          # the camera's calibration (robosight calibrate ... --out cam.yaml)
  width: 640
  height: 480
stages:
  - type: markers
    dictionary: 6x6_250
    marker_length_m: 0.05   # the printed black square, metres
    video_mode: true
sinks:
  - {type: records, path: robosight-webcam/poses.jsonl}
  - {type: video, path: robosight-webcam/webcam_markers.mp4}
