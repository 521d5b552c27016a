name: drag_rise
description: >-
  The mechanism's drag rises by 3 N·m for 4 s (a dragging brake pad). The operator pushes
  harder; the controller carries on, the strap is safe, and the energy balance holds.
model: rig
topology: direct
timing: lockstep
duration_s: 12
seed: 16
faults:
  - {kind: drag_rise, start_s: 2.0, duration_s: 4.0, torque_nm: 3.0}
checks:
  - {check: spring_limit}
  - {check: energy_balance, tolerance: 0.03}
