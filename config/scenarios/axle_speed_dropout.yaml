name: axle_speed_dropout
description: >-
  The axle-speed sensor reads nothing (NaN) for one second while braking: idle at once, and
  ERROR naming the axle speed.
model: rig
topology: direct
timing: lockstep
duration_s: 7
seed: 8
faults:
  - {kind: dropout, target: axle_speed, start_s: 3.0, duration_s: 1.0}
checks:
  - {check: spring_limit}
  - {check: idle_while_faulted, within_s: 0.03}
  - {check: diagnostics_error, within_s: 0.05, names: axle speed}
