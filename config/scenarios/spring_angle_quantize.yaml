name: spring_angle_quantize
description: >-
  The spring angle reads in coarse 0.02 rad steps (a worn encoder) through the brake phase.
  The controller keeps working and stops short of the strap.
model: rig
topology: direct
timing: lockstep
duration_s: 10
seed: 6
faults:
  - {kind: quantize, target: spring_angle, start_s: 1.0, duration_s: 8.0, step: 0.02}
checks:
  - {check: spring_limit}
