name: derailleur_no_engage
description: >-
  The derailleur ignores every command for 3 s from t = 0.5 s, so the brake gear asked for at
  1 s never engages. The controller must notice (engage timeout), idle, and stay idle.
model: rig
topology: direct
timing: lockstep
duration_s: 6
seed: 11
faults:
  - {kind: no_engage, start_s: 0.5, duration_s: 3.0}
checks:
  - {check: spring_limit}
  - {check: diagnostics_error, within_s: 1.2, names: derailleur no engage}
  - {check: idle_while_faulted, within_s: 1.2}
