# The presenter walks through the cluttered set (desk, shelves, posters, screens, sofa, plants):
# background colours and textures that resemble the presenter's make tracking harder.
name: cluttered_walk
description: presenter walks a waypoint path in the cluttered set; cameras follow
duration_s: 40
set: cluttered
seed: 2
presenter:
  start: [-1.5, 0.5]
  start_yaw_deg: -90
  script:
    - {action: stand, duration_s: 2.0}
    - {action: walk, to: [1.0, 0.4], speed_mps: 0.7, facing_deg: -90}
    - {action: gesture, arm: left, duration_s: 2.0}
    - {action: walk, path: [[0.2, 0.9], [-0.6, 0.9]], speed_mps: 0.8}
    - {action: turn, yaw_deg: -90, duration_s: 1.0}
    - {action: stand, duration_s: 1.5}
    - {action: walk, to: [-2.0, 0.0], speed_mps: 1.0, facing_deg: -90}
    - {action: walk, path: [[-1.0, -0.4], [0.5, 0.2]], speed_mps: 0.6}
    - {action: turn, yaw_deg: -90, duration_s: 1.0}
    - {action: gesture, arm: both, duration_s: 2.5}
    - {action: walk, to: [0.0, 0.6], speed_mps: 0.4, facing_deg: -90}
    - {action: stand, duration_s: 30}
robots:
  rx160l: {mode: follow, hfov_deg: 28, follow_lag_s: 0.5, follow_target: neck, aim_offset_m: [0, 0, -0.05]}
  rx90: {mode: follow, hfov_deg: 36, follow_lag_s: 0.7, follow_target: neck}
