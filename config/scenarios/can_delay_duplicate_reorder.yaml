name: can_delay_duplicate_reorder
description: >-
  Over CAN: 2 ms delay with 3 ms of jitter (2-4 s), then 10 % duplicated frames (4-6 s), then
  10 % reordered frames (6-8 s). Duplicates and reordered frames fail the E2E counter check
  and are counted; nothing the rig did not send is acted on.
model: rig
topology: can
timing: wall
duration_s: 9
seed: 20
faults:
  - {kind: delay, start_s: 2.0, duration_s: 2.0, delay_s: 0.002, jitter_s: 0.003}
  - {kind: duplicate, start_s: 4.0, duration_s: 2.0, probability: 0.1}
  - {kind: reorder, start_s: 6.0, duration_s: 2.0, probability: 0.1}
checks:
  - {check: spring_limit}
  - {check: never_acted_on}
  # A duplicated heartbeat carries no counter and cannot be caught: heartbeats are 10 of the
  # rig's 910 frames a second (1.1 %), so at least 97 % of the duplicates must be counted.
  - {check: frames_counted, kind: counter, faults: [duplicate], min_fraction: 0.97}
