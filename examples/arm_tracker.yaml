# Joint angles of a robot arm from the markers on its links, with the joint stream for a controller and
# the records for later. The arm file describes the DH chain and where each marker sits (see
# src/robosight/robot/data/desktop_4dof.yaml).
# Run:   robosight run examples/arm_tracker.yaml --set source.input=camera:0 --set source.camera=cam.yaml
# Add {type: viewer, serve: true} to the sinks for the live 3-D twin (pip install 'robosight[viewer]').
source:
  input: arm.mp4
  camera: cam.yaml
stages:
  - {type: arm, arm: arm.yaml, method: fit}
sinks:
  - {type: records, path: robosight-arm/arm.jsonl}
  - {type: video, path: robosight-arm/arm_arm.mp4}
  - {type: joint_stream, port: 0}        # NDJSON on 127.0.0.1, a free port (printed)
