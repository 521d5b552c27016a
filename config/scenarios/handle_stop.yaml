name: handle_stop
description: >-
  A slower operator (1 rev/s, a profile of its own) brakes, and the handle stops dead for one
  second (a jam). The spring holds its charge, braking resumes after, the strap is safe and the
  energy balance holds outside the jam.
model: rig
topology: direct
timing: lockstep
duration_s: 11
seed: 17
plant_emulator:
  profile.phase_names: [spin_up, brake, hold, launch]
  profile.drive: [speed, speed, speed, torque]
  profile.value: [6.283185307179586, 6.283185307179586, 6.283185307179586, 0.0]
  profile.demand: [0.0, -2.0, 0.0, 2.0]
  profile.duration_s: [1.0, 6.0, 1.0, 3.0]
faults:
  - {kind: handle_stop, start_s: 3.0, duration_s: 1.0}
checks:
  - {check: spring_limit}
  - {check: energy_balance, tolerance: 0.03}
