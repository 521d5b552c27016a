name: stray_commander
description: >-
  A second node on the ROS graph publishes the brake gear on derailleur/gear at 20 Hz for 1.4 s
  while the controller holds a full spring in idle (as a ros2 topic pub on a shared bench
  would). The plant takes commands from /mode_controller only: it must refuse every one of
  the stray's, name the stray on /diagnostics (ERROR), and hold idle; the strap stays safe.
model: rig
topology: direct
timing: wall
duration_s: 9.5
seed: 30
faults:
  - {kind: stray_commander, start_s: 7.5, duration_s: 1.4, rate_hz: 20, gear: 0}
checks:
  - {check: spring_limit}
  - {check: idle_while_faulted, gear: engaged, within_s: 0.0}
  - {check: diagnostics_error, node: plant_emulator, names: from /stray_commander, within_s: 1.0}
  - {check: commands_refused, min_fraction: 1.0}
