name: spring_angle_sign_flip
description: >-
  The spring angle reads with the wrong sign for 2 s while braking (a swapped encoder
  channel). The controller would see an empty spring; the torque check must idle it.
model: rig
topology: direct
timing: lockstep
duration_s: 8
seed: 7
faults:
  - {kind: sign_flip, target: spring_angle, start_s: 4.0, duration_s: 2.0}
checks:
  - {check: spring_limit}
  - {check: idle_while_faulted, within_s: 0.05}
  - {check: diagnostics_error, within_s: 0.05, names: spring sensor}
