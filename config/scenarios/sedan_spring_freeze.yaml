name: sedan_spring_freeze
description: >-
  The sedan on the EPA city cycle: the spring-angle sensor freezes for 60 s from t = 30 s.
  The controller must catch it (torque against angle), idle, and keep theta_s within
  theta_smax.
model: sedan
topology: direct
timing: lockstep
duration_s: 150
seed: 18
faults:
  - {kind: freeze, target: spring_angle, start_s: 30.0, duration_s: 60.0}
checks:
  - {check: spring_limit}
  - {check: diagnostics_error, within_s: 60.0, names: spring sensor}
