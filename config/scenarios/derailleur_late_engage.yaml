name: derailleur_late_engage
description: >-
  Every shift takes 1 s longer than the controller allows for. Trusted, the late shift to
  idle at full charge would wind the strap onto its stop; the engage timeout must catch the
  late brake shift first and idle.
model: rig
topology: direct
timing: lockstep
duration_s: 10
seed: 12
faults:
  - {kind: late_engage, start_s: 0.5, duration_s: 9.0, delay_s: 1.0}
checks:
  - {check: spring_limit}
  - {check: diagnostics_error, within_s: 1.2, names: derailleur no engage}
