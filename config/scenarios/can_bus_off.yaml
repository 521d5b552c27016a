name: can_bus_off
description: >-
  The rig's CAN controller is bus-off for 0.5 s while braking: it neither sends nor
  receives. The controller's data go stale and it idles within its 15 ms stale timeout
  (plus the bus hop), and says so. Its idle cannot reach the rig: the rig's own fail-safe
  hears no GearCommand for 50 ms and engages idle itself, within the 0.25 s shift.
model: rig
topology: can
timing: wall
duration_s: 7
seed: 23
faults:
  - {kind: bus_off, start_s: 3.0, duration_s: 0.5}
checks:
  - {check: spring_limit}
  - {check: idle_while_faulted, within_s: 0.05}
  - {check: idle_while_faulted, within_s: 0.35, gear: engaged}
  - {check: diagnostics_level, node: mode_controller, level: WARN, within_s: 0.5}
