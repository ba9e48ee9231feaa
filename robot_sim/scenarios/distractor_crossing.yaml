# Other people cross the set: one in front of the presenter (between presenter and cameras), one
# behind, one passing close by in a shirt like the presenter's. For the trackers' robustness to
# distractors and for the overhead tracker's "follows the distractor" check.
name: distractor_crossing
description: three distractors cross in front of, behind and close to the presenter
duration_s: 32
set: greenwall
seed: 6
presenter:
  start: [0.0, 0.6]
  start_yaw_deg: -90
  script:
    - {action: stand, duration_s: 4.0}
    - {action: walk, to: [0.8, 0.5], speed_mps: 0.4, facing_deg: -90}
    - {action: gesture, arm: right, duration_s: 3.0}
    - {action: walk, to: [-0.6, 0.7], speed_mps: 0.4, facing_deg: -90}
    - {action: stand, duration_s: 30}
distractors:
  - start: [-4.0, -0.5]
    start_yaw_deg: 0
    appearance: {height_m: 1.72, shirt_rgb: [0.75, 0.2, 0.15], trousers_rgb: [0.2, 0.2, 0.25], face: astronaut_mirrored}
    script:
      - {action: stand, duration_s: 3.0}
      - {action: walk, to: [4.0, -0.5], speed_mps: 1.2}
      - {action: stand, duration_s: 4.0}
      - {action: walk, to: [-4.0, -0.7], speed_mps: 1.0}
      - {action: stand, duration_s: 30}
  - start: [4.0, 1.8]
    start_yaw_deg: 180
    appearance: {height_m: 1.84, build: 1.15, shirt_rgb: [0.85, 0.85, 0.8], trousers_rgb: [0.1, 0.1, 0.1], hair_rgb: [0.05, 0.05, 0.05], face: none}
    script:
      - {action: stand, duration_s: 6.0}
      - {action: walk, to: [-4.0, 1.7], speed_mps: 0.9}
      - {action: stand, duration_s: 30}
  - start: [-4.0, 1.0]
    start_yaw_deg: 0
    appearance: {height_m: 1.76, shirt_rgb: [0.17, 0.27, 0.58], trousers_rgb: [0.15, 0.15, 0.18], face: astronaut_mirrored}
    script:
      - {action: stand, duration_s: 14.0}
      - {action: walk, path: [[-1.0, 1.0], [0.0, 0.2], [1.2, -0.2], [4.0, -0.2]], speed_mps: 0.8}
      - {action: stand, duration_s: 30}
robots:
  rx160l: {mode: follow, hfov_deg: 30, follow_lag_s: 0.5, follow_target: neck}
  rx90: {mode: follow, hfov_deg: 40, follow_lag_s: 0.7, follow_target: neck}
