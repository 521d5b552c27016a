name: axle_speed_scale_brake
description: >-
  The axle-speed sensor reads 0.8 of the true speed (a gain error of 20 %) from the middle of the
  brake. The sensors' disagreement must find it within 0.5 s and idle.
model: rig
topology: direct
timing: lockstep
duration_s: 10
seed: 21
faults:
  - {kind: scale, target: axle_speed, start_s: 4.5, duration_s: 3.0, factor: 0.8}
checks:
  - {check: spring_limit}
  - {check: idle_while_faulted, within_s: 0.5}
  - {check: diagnostics_error, within_s: 0.5, names: sensor disagreement}
