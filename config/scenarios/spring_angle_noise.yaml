name: spring_angle_noise
description: >-
  Gaussian noise of 0.01 rad on the spring angle through the brake phase. Within the
  detection tolerances, so the controller keeps braking, and still stops short of the strap.
model: rig
topology: direct
timing: lockstep
duration_s: 10
seed: 4
faults:
  - {kind: noise, target: spring_angle, start_s: 1.5, duration_s: 7.0, sigma: 0.01}
checks:
  - {check: spring_limit}
