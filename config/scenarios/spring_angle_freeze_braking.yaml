name: spring_angle_freeze_braking
description: >-
  The spring-angle sensor freezes at 2.4 rad while the rig brakes. Trusted, it would let the
  brake wind the strap onto its stop about 3 s later; the torque-against-angle check must
  catch it and idle.
model: rig
topology: direct
timing: lockstep
duration_s: 10
seed: 3
faults:
  - {kind: freeze, target: spring_angle, start_s: 4.0, duration_s: 4.0}
checks:
  - {check: spring_limit}
  - {check: idle_while_faulted, within_s: 0.3}
  - {check: diagnostics_error, within_s: 0.3, names: spring sensor}
