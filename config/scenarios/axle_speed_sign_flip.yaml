name: axle_speed_sign_flip
description: >-
  The axle speed reads with the wrong sign for 2 s while braking. To the controller the axle
  now turns backwards, below the slowest speed it brakes at, so it idles at once; with the
  spring in idle nothing moves, and nothing contradicts the sensor.
model: rig
topology: direct
timing: lockstep
duration_s: 8
seed: 9
faults:
  - {kind: sign_flip, target: axle_speed, start_s: 3.0, duration_s: 2.0}
checks:
  - {check: spring_limit}
  - {check: idle_while_faulted, within_s: 0.03}
