# Detect, track and place objects in 3-D on a video: colour blobs (no weights needed; use a YOLO .onnx
# in `model` for real objects), a persistent id per object, and each object's position in the camera
# frame from its known width.
# Run:   robosight run examples/detect_track_3d.yaml --set source.input=run.mp4 --set source.camera=cam.yaml
source:
  input: run.mp4
  camera: cam.yaml
stages:
  - {type: detect, model: "color:red,green,blue"}
  - {type: locate, object_width_m: 0.06}   # every object is 6 cm wide
  - {type: track, tracker: botsort}
sinks:
  - {type: records, path: robosight-track3d/tracks.jsonl}
  - {type: video, path: robosight-track3d/run_tracks.mp4}
