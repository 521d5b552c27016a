name: can_babbler
description: >-
  A babbling node floods the bus with frame 0x001 at 2 kHz for 1 s and wins arbitration over
  half of the rig's frames. Most samples cannot be completed; the controller idles on stale
  data, acts on no foreign frame, and the strap is safe.
model: rig
topology: can
timing: wall
duration_s: 7
seed: 24
faults:
  - {kind: babbler, start_s: 3.0, duration_s: 1.0, rate_hz: 2000, frame_id: 1, starve: 0.5}
checks:
  - {check: spring_limit}
  - {check: never_acted_on}
  - {check: idle_while_faulted, within_s: 0.1}
