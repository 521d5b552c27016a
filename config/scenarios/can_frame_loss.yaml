name: can_frame_loss
description: >-
  Over CAN, 5 % of the rig's frames are lost at random from 2 s to 5 s, and 1 in 200 frames
  starts a burst of 12 lost frames. The receiver publishes no sample it could not complete,
  and the strap is safe.
model: rig
topology: can
timing: wall
duration_s: 8
seed: 19
faults:
  - {kind: frame_loss, start_s: 2.0, duration_s: 3.0, probability: 0.05, burst_rate: 0.005,
     burst_frames: 12}
checks:
  - {check: spring_limit}
  - {check: never_acted_on}
