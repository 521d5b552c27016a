name: derailleur_stuck_shifting
description: >-
  The derailleur starts the shift into the brake gear and never finishes it, reporting
  shifting all the while. The engage timeout must catch it, name it, and idle.
model: rig
topology: direct
timing: lockstep
duration_s: 6
seed: 14
faults:
  - {kind: stuck_shifting, start_s: 0.5, duration_s: 4.0}
checks:
  - {check: spring_limit}
  - {check: diagnostics_error, within_s: 1.2, names: reports shifting}
  - {check: idle_while_faulted, within_s: 1.2}
