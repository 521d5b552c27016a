name: can_bus_off_launch
description: >-
  The rig's CAN controller is bus-off for 1.5 s from the start of the launch. The rig's own
  fail-safe must engage idle within 0.35 s and hold it; the strap stays off its stop.
model: rig
topology: can
timing: wall
duration_s: 12
seed: 25
faults:
  - {kind: bus_off, start_s: 9.2, duration_s: 1.5}
checks:
  - {check: spring_limit}
  - {check: idle_while_faulted, within_s: 0.35, gear: engaged}
