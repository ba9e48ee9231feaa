# The presenter walks behind a free-standing flat, a plant and a column placed between the set
# and the robots: the head-and-shoulders outline is partly and then wholly hidden for a while.
name: partial_occlusion
description: presenter passes behind occluding props (flat, plant, column)
duration_s: 34
set: cluttered
seed: 5
props:
  - {kind: flat, xy: [-0.55, -0.9], size: [0.55, 0.06, 1.9], rgb: [0.55, 0.5, 0.45]}
  - {kind: plant, xy: [0.7, -0.8], size: [1.15, 1.15, 1.15]}
  - {kind: column, xy: [1.9, -0.4], size: [0.2, 0.2, 3.0]}
presenter:
  start: [-2.2, 0.6]
  start_yaw_deg: -90
  script:
    - {action: stand, duration_s: 2.0}
    - {action: walk, to: [2.4, 0.6], speed_mps: 0.5, facing_deg: -90}
    - {action: stand, duration_s: 2.0}
    - {action: walk, to: [-1.0, 0.4], speed_mps: 0.6, facing_deg: -90}
    - {action: stand, duration_s: 2.0}
    - {action: walk, to: [0.6, 0.5], speed_mps: 0.8, facing_deg: -90}
    - {action: stand, duration_s: 30}
robots:
  rx160l: {mode: follow, hfov_deg: 32, follow_lag_s: 0.6, follow_target: neck}
  rx90: {mode: follow, hfov_deg: 38, follow_lag_s: 0.8, follow_target: neck}
