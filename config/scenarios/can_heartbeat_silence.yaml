name: can_heartbeat_silence
description: >-
  Over CAN the rig's heartbeat alone goes silent for 3 s while its state frames keep coming.
  The controller-side bridge must report the silent heartbeat (WARN) within 1.5 s.
model: rig
topology: can
timing: wall
duration_s: 7
seed: 22
faults:
  - {kind: heartbeat_silence, start_s: 2.0, duration_s: 3.0}
checks:
  - {check: spring_limit}
  - {check: diagnostics_level, node: can_bridge, level: WARN, within_s: 1.5}
