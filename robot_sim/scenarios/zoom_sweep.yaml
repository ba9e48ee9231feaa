# The presenter stays near the centre while both lenses sweep their zoom range; cam2 keeps a
# fixed focus at 2.5 m so the picture defocuses as the presenter steps back (focus blur).
name: zoom_sweep
description: zoom sweeps over the full lens range; cam2 with a fixed, wrong focus
duration_s: 30
set: greenwall
seed: 4
presenter:
  start: [0.0, 0.4]
  start_yaw_deg: -90
  script:
    - {action: stand, duration_s: 6.0}
    - {action: walk, to: [0.4, 0.6], speed_mps: 0.3, facing_deg: -90}
    - {action: gesture, arm: left, duration_s: 3.0}
    - {action: walk, to: [-0.3, 1.2], speed_mps: 0.3, facing_deg: -90}
    - {action: stand, duration_s: 30}
robots:
  rx160l:
    mode: follow
    follow_lag_s: 0.3
    follow_target: neck
    zoom_keys: [{t_s: 0, hfov_deg: 50}, {t_s: 8, hfov_deg: 8}, {t_s: 12, hfov_deg: 8}, {t_s: 22, hfov_deg: 60}, {t_s: 30, hfov_deg: 25}]
  rx90:
    mode: follow
    follow_lag_s: 0.3
    follow_target: neck
    focus_m: 2.5
    zoom_keys: [{t_s: 0, hfov_deg: 60}, {t_s: 14, hfov_deg: 10}, {t_s: 30, hfov_deg: 45}]
