name: handle_stop
description: >-
  The handle stops dead for one second while braking (a jam). The spring holds its charge,
  braking resumes after, the strap is safe and the energy balance holds outside the jam.
model: rig
topology: direct
timing: lockstep
duration_s: 10
seed: 17
faults:
  - {kind: handle_stop, start_s: 3.0, duration_s: 1.0}
checks:
  - {check: spring_limit}
  - {check: energy_balance, tolerance: 0.03}
