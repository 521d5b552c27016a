name: axle_speed_freeze_noise
description: >-
  The axle speed freezes during spin-up at a plausible value, then reads with 0.2 rad/s of
  noise. Both stay within the kinematic tolerance: the controller brakes as usual, and the
  strap is safe.
model: rig
topology: direct
timing: lockstep
duration_s: 10
seed: 10
faults:
  - {kind: freeze, target: axle_speed, start_s: 0.2, duration_s: 1.0}
  - {kind: noise, target: axle_speed, start_s: 2.0, duration_s: 6.0, sigma: 0.2}
checks:
  - {check: spring_limit}
