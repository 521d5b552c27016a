name: spring_angle_dropout
description: >-
  The spring-angle sensor reads nothing (NaN) for one second while the rig brakes. The
  controller must idle at once, say ERROR naming the spring angle, and brake again after.
model: rig
topology: direct
timing: lockstep
duration_s: 8
seed: 2
faults:
  - {kind: dropout, target: spring_angle, start_s: 3.0, duration_s: 1.0}
checks:
  - {check: spring_limit}
  - {check: idle_while_faulted, within_s: 0.03}
  - {check: diagnostics_error, within_s: 0.05, names: spring angle}
