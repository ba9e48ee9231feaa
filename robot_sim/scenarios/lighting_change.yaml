# The studio light changes while the presenter talks and moves a little: dimming, a warm colour
# shift, the key light moving to the other side, a flash, then back to normal.
name: lighting_change
description: light cues (dim, warm, key light direction, flash) while the presenter moves
duration_s: 34
set: cluttered
seed: 8
lights: {direction: [0.3, -1.0, 2.0], intensity: 1.0, color: [1.0, 1.0, 1.0]}
light_cues:
  - {t_s: 6, ramp_s: 2.0, intensity: 0.5}
  - {t_s: 12, ramp_s: 1.0, color: [1.0, 0.78, 0.55]}
  - {t_s: 17, ramp_s: 0.0, direction: [-1.0, -0.6, 1.2]}
  - {t_s: 22, ramp_s: 0.2, intensity: 1.35}
  - {t_s: 24, ramp_s: 0.5, intensity: 1.0, color: [1.0, 1.0, 1.0], direction: [0.3, -1.0, 2.0]}
presenter:
  start: [-0.6, 0.5]
  start_yaw_deg: -90
  script:
    - {action: stand, duration_s: 3.0}
    - {action: walk, to: [0.6, 0.5], speed_mps: 0.4, facing_deg: -90}
    - {action: gesture, arm: right, duration_s: 3.0}
    - {action: walk, to: [0.0, 0.9], speed_mps: 0.4, facing_deg: -90}
    - {action: turn, by_deg: 60, duration_s: 1.0}
    - {action: turn, yaw_deg: -90, duration_s: 1.0}
    - {action: walk, to: [-0.8, 0.4], speed_mps: 0.5, facing_deg: -90}
    - {action: stand, duration_s: 30}
robots:
  rx160l: {mode: follow, hfov_deg: 30, follow_lag_s: 0.5, follow_target: neck}
  rx90: {mode: follow, hfov_deg: 40, follow_lag_s: 0.7, follow_target: neck}
