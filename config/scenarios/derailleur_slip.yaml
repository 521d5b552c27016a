name: derailleur_slip
description: >-
  With the spring full and the derailleur in idle, the chain jumps onto the brake sprocket
  at t = 7.5 s and winds the spring further until the derailleur shifts back. The
  controller must report the slip at once, stay idle, and the strap must hold.
model: rig
topology: direct
timing: lockstep
duration_s: 9
seed: 13
faults:
  - {kind: slip, start_s: 7.5, duration_s: 0.5}
checks:
  - {check: spring_limit}
  - {check: diagnostics_error, within_s: 0.1, names: derailleur slip}
  - {check: idle_while_faulted, within_s: 0.05}
