name: can_bad_crc_counter_jump
description: >-
  Over CAN: 20 % of the protected frames carry a bad CRC (2-4 s), then 10 % jump their
  counter ahead by 3 with a valid CRC (5-7 s). Every bad frame is dropped and counted, and
  none is acted on.
model: rig
topology: can
timing: wall
duration_s: 8
seed: 21
faults:
  - {kind: bad_crc, start_s: 2.0, duration_s: 2.0, probability: 0.2}
  - {kind: counter_jump, start_s: 5.0, duration_s: 2.0, probability: 0.1, jump: 3}
checks:
  - {check: spring_limit}
  - {check: frames_counted, kind: crc, faults: [bad_crc]}
  - {check: frames_counted, kind: counter, faults: [counter_jump]}
  - {check: never_acted_on}
