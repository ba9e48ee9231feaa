# The full-stack test's show (tests/integration): the robots start looking away from the presenter
# (start-up must find him), he walks slowly across the green wall, stands for a scene take and an
# ROI change, walks behind a free-standing flat (loss → handover → re-acquire) and stands for the
# fault steps (tracker killed, router restarted, e-stop). Robots are driven over Zenoh only.
name: integration_show
description: full-stack test show - start-up, walk, takes, occlusion, faults
duration_s: 46
set: greenwall
seed: 3
props:
  - {kind: flat, xy: [-0.85, -0.75], size: [0.5, 0.06, 2.0], rgb: [0.55, 0.5, 0.45]}
presenter:
  start: [0.9, 0.5]
  start_yaw_deg: -90
  script:
    - {action: stand, duration_s: 6.0}
    - {action: walk, to: [0.3, 0.5], speed_mps: 0.3, facing_deg: -90}
    - {action: stand, duration_s: 7.0}
    - {action: walk, to: [-1.8, 0.45], speed_mps: 0.4, facing_deg: -90}
    - {action: stand, duration_s: 40}
robots:
  rx160l: {mode: external, q_deg: [0, 0, 90, -90, 30, 0], hfov_deg: 30}
  rx90: {mode: external, q_deg: [-25, 0, 90, 180, 90, 0], hfov_deg: 34}
