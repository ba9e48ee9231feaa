# The presenter walks off the set, behind the end of the set wall, waits, and comes back. The
# TV cameras hold a fixed framing of the set centre (keyframes), so the presenter leaves the
# picture: for loss detection and re-acquisition.
name: leave_and_return
description: presenter leaves the set (behind the set wall), waits, returns
duration_s: 36
set: greenwall
seed: 7
presenter:
  start: [0.0, 0.5]
  start_yaw_deg: -90
  script:
    - {action: stand, duration_s: 3.0}
    - {action: walk, path: [[2.5, 1.5], [4.2, 2.6], [4.2, 3.3]], speed_mps: 1.2}
    - {action: stand, duration_s: 8.0}
    - {action: walk, path: [[4.2, 2.4], [2.0, 1.0], [0.2, 0.5]], speed_mps: 1.0}
    - {action: turn, yaw_deg: -90, duration_s: 1.0}
    - {action: gesture, arm: both, duration_s: 2.5}
    - {action: stand, duration_s: 30}
robots:
  rx160l:
    mode: keyframes
    keyframes: [{t_s: 0, look_at: [0.0, 0.5, 1.35]}]
    hfov_deg: 34
  rx90:
    mode: keyframes
    keyframes: [{t_s: 0, look_at: [0.0, 0.5, 1.3]}]
    hfov_deg: 44
