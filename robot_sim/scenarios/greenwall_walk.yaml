# The presenter walks in front of the chroma-key wall: sideways facing the cameras, towards and
# away from them, turning, with a gesture. Both TV cameras follow with an operator's lag.
name: greenwall_walk
description: presenter walks a waypoint path in front of the green wall; cameras follow
duration_s: 40
set: greenwall
seed: 1
presenter:
  start: [-1.2, 0.6]
  start_yaw_deg: -90
  script:
    - {action: stand, duration_s: 2.0}
    - {action: walk, to: [1.2, 0.6], speed_mps: 0.6, facing_deg: -90}
    - {action: stand, duration_s: 1.0}
    - {action: gesture, arm: right, duration_s: 2.5}
    - {action: walk, to: [0.6, -0.2], speed_mps: 0.5, facing_deg: -90}
    - {action: walk, path: [[0.0, 1.4], [-0.8, 1.4]], speed_mps: 0.9}
    - {action: turn, yaw_deg: -90, duration_s: 1.2}
    - {action: stand, duration_s: 1.5}
    - {action: walk, to: [-1.4, 0.2], speed_mps: 1.2, facing_deg: -90}
    - {action: gesture, arm: both, duration_s: 2.0}
    - {action: walk, to: [0.0, 0.4], speed_mps: 0.4, facing_deg: -90}
    - {action: stand, duration_s: 30}
robots:
  rx160l: {mode: follow, hfov_deg: 26, follow_lag_s: 0.5, follow_target: neck, aim_offset_m: [0, 0, -0.05]}
  rx90: {mode: follow, hfov_deg: 34, follow_lag_s: 0.7, follow_target: neck}
