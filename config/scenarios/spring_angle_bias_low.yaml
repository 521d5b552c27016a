name: spring_angle_bias_low
description: >-
  The spring-angle sensor reads 0.6 rad low from t = 3 s. Trusted, the controller would charge
  0.6 rad past its limit, through the strap's stop; the torque check must catch the offset.
model: rig
topology: direct
timing: lockstep
duration_s: 10
seed: 5
faults:
  - {kind: bias, target: spring_angle, start_s: 3.0, duration_s: 6.0, offset: -0.6}
checks:
  - {check: spring_limit}
  - {check: idle_while_faulted, within_s: 0.05}
  - {check: diagnostics_error, within_s: 0.05, names: spring sensor}
