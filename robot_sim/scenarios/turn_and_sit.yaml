# The presenter turns on the spot (profile, back, front), walks to a stool, sits down, gestures
# while seated, stands up and walks off to the side. Tests the tracker on rotation and on the
# head-and-shoulders outline dropping by ~0.5 m.
name: turn_and_sit
description: turns in place, sits on a stool, gestures seated, stands up
duration_s: 32
set: cluttered
seed: 3
props:
  - {kind: stool, xy: [0.0, 0.9]}   # the pelvis of a seated 1.78 m presenter ends 0.44 m behind the feet
presenter:
  start: [0.0, 0.5]
  start_yaw_deg: -90
  script:
    - {action: stand, duration_s: 2.0}
    - {action: turn, by_deg: 90, duration_s: 1.5}
    - {action: stand, duration_s: 1.0}
    - {action: turn, by_deg: 90, duration_s: 1.5}
    - {action: stand, duration_s: 1.0}
    - {action: turn, by_deg: 90, duration_s: 1.5}
    - {action: stand, duration_s: 1.0}
    - {action: turn, yaw_deg: -90, duration_s: 1.5}
    - {action: stand, duration_s: 1.0}
    - {action: sit, duration_s: 2.0}
    - {action: stand, duration_s: 2.0}
    - {action: gesture, arm: right, duration_s: 3.0}
    - {action: stand, duration_s: 2.0}
    - {action: stand_up, duration_s: 2.0}
    - {action: stand, duration_s: 1.0}
    - {action: walk, to: [1.4, 0.3], speed_mps: 0.7, facing_deg: -90}
    - {action: turn, by_deg: 45, duration_s: 1.0}
    - {action: stand, duration_s: 30}
robots:
  rx160l: {mode: follow, hfov_deg: 30, follow_lag_s: 0.5, follow_target: neck}
  rx90: {mode: follow, hfov_deg: 40, follow_lag_s: 0.8, follow_target: neck}
