name: strap_break
description: >-
  The strap snaps at t = 5 s while braking: the spring's torque is gone at once. The
  controller must see the torque missing for the angle, report the broken spring and stay
  idle for good.
model: rig
topology: direct
timing: lockstep
duration_s: 8
seed: 15
faults:
  - {kind: strap_break, start_s: 5.0}
checks:
  - {check: diagnostics_error, within_s: 0.05, names: spring broken}
  - {check: idle_while_faulted, within_s: 0.05}
