name: axle_speed_bias_launch
description: >-
  The axle-speed sensor reads 3 rad/s low from the start of the launch. The shift into the
  launch gear takes the first 0.28 s (half an axle turn), while the spring holds and the two
  sensors cannot disagree; once the spring moves, the sensors' disagreement must find the
  bias within 0.5 s and idle: within 0.28 + 0.5 s of the fault, checked at 0.6 s (found
  0.23 s after the engagement here).
model: rig
topology: direct
timing: lockstep
duration_s: 14
seed: 21
faults:
  - {kind: bias, target: axle_speed, start_s: 9.0, duration_s: 3.0, offset: -3.0}
checks:
  - {check: spring_limit}
  - {check: idle_while_faulted, within_s: 0.6}
  - {check: diagnostics_error, within_s: 0.6, names: sensor disagreement}
