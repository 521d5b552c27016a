name: sedan_spring_freeze
description: >-
  The sedan on the EPA city cycle: the spring-angle sensor freezes for 60 s from t = 30 s,
  with the spring empty (it reads 0 rad from then on). The controller must catch it (torque
  against angle), idle, and keep theta_s within theta_smax. The bound, derived: the cycle's
  first deceleration after 30 s starts at 32 s (22.5 -> 22.1 mph). The controller answers
  every 0.1 s (control_period_s) and commands the brake gear on the first sample with the
  demand below -demand_enter, 32.1 s; the ratio actuator shifts in 0.05 s, and the spring
  then winds at R_s (R_BB - R_A) / (2 r_w) v = 0.34 x 1.12 / 0.62 x 10.0 m/s = 6.2 rad/s,
  so at the next sample (32.2 s) the torque is k_theta x 0.31 rad = 8 N·m against the 0 the
  frozen angle needs, far past the 0.5 N·m band. The finding is confirmed at the sample
  after (20 ms of persistence in 0.1 s samples): 32.3 s, 2.3 s after the fault. Checked at
  2.35 s (the detection and the idle), half a sample of margin for the float clock.
model: sedan
topology: direct
timing: lockstep
duration_s: 150
seed: 18
faults:
  - {kind: freeze, target: spring_angle, start_s: 30.0, duration_s: 60.0}
checks:
  - {check: spring_limit}
  - {check: diagnostics_error, within_s: 2.35, names: spring sensor}
  - {check: idle_while_faulted, within_s: 2.35}
