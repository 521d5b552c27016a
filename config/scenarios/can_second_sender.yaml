name: can_second_sender
description: >-
  Over CAN a second node sends valid GearCommand frames (its own E2E counter sequence, the
  brake gear) at 20 Hz for 1.4 s while the controller holds a full spring in idle. The rig
  must refuse them (or, where it cannot tell the two senders apart, idle on its own), name
  the cause on GearStatus and /diagnostics, and stay in idle; the strap stays safe.
model: rig
topology: can
timing: wall
duration_s: 9.5
seed: 31
faults:
  - {kind: second_sender, start_s: 7.5, duration_s: 1.4, rate_hz: 20, gear: 0}
checks:
  - {check: spring_limit}
  - {check: idle_while_faulted, gear: engaged, within_s: 0.0}
  - {check: never_acted_on}
  - {check: diagnostics_error, node: plant_emulator, names: GearCommand sender, within_s: 0.5}
  - {check: diagnostics_error, node: can_bridge, names: the rig refuses GearCommand frames, within_s: 1.5}
  - {check: commands_refused, key: [can_second_sender, can_contested], min_fraction: 0.9}
