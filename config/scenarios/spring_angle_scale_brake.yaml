name: spring_angle_scale_brake
description: >-
  The spring-angle sensor reads 1.2 times the true angle (a gain error of 20 %) from the
  middle of the brake, 0.4 rad high at 2 rad. The torque against the angle finds it at once
  (the load cell says the true angle); without the torque the sensors' disagreement would.
model: rig
topology: direct
timing: lockstep
duration_s: 10
seed: 22
faults:
  - {kind: scale, target: spring_angle, start_s: 4.5, duration_s: 3.0, factor: 1.2}
checks:
  - {check: spring_limit}
  - {check: idle_while_faulted, within_s: 0.5}
  - {check: diagnostics_error, within_s: 0.5, names: spring sensor}
