name: axle_speed_bias_brake
description: >-
  The axle-speed sensor reads 4 rad/s high (12.57 -> 16.57 rad/s, +32 %) from the middle of the
  brake. Over the kinematic check's 0.1 s window that is 0.025 rad of spring angle, inside its
  0.05 rad tolerance; the sensors' disagreement must find it within 0.5 s and idle.
model: rig
topology: direct
timing: lockstep
duration_s: 10
seed: 21
faults:
  - {kind: bias, target: axle_speed, start_s: 4.5, duration_s: 3.0, offset: 4.0}
checks:
  - {check: spring_limit}
  - {check: idle_while_faulted, within_s: 0.5}
  - {check: diagnostics_error, within_s: 0.5, names: sensor disagreement}
