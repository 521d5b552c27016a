name: can_bus_off_brake_long
description: >-
  The rig's CAN controller is bus-off for 5 s from the middle of the brake, long enough for
  the brake to wind the strap onto its stop. The controller's idle cannot reach the rig; the
  rig's own fail-safe must engage idle within 0.35 s (50 ms to count the controller silent,
  then half an axle turn of shift at 12.57 rad/s) and hold it until the controller has been
  heard again for 0.3 s.
model: rig
topology: can
timing: wall
duration_s: 10
seed: 24
faults:
  - {kind: bus_off, start_s: 3.0, duration_s: 5.0}
checks:
  - {check: spring_limit}
  - {check: idle_while_faulted, within_s: 0.05}
  - {check: idle_while_faulted, within_s: 0.35, gear: engaged}
  - {check: diagnostics_level, node: plant_emulator, level: WARN, within_s: 0.2}
