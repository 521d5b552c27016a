# The baseline: the §6 rig with the default operator profile and no fault.
name: healthy_rig
description: >-
  No fault: the rig brakes until the controller stops at the spring limit, holds, and launches.
  The spring stays within the strap and the energy balance holds over the whole run.
model: rig
topology: direct
timing: lockstep
duration_s: 12
seed: 1
faults: []
checks:
  - {check: spring_limit}
  - {check: energy_balance, tolerance: 0.03}
