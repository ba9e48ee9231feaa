# Four robot cameras (two RX-160L, two RX-90) and the overhead pair. `studio up --config deploy/studio-4robots.yaml`
# runs all of them in real time on one machine (frames drop when rendering falls behind).
name: studio-four-cameras
zenoh:
  mode: client
  connect: ['tcp/127.0.0.1:7447']
router_listen: ['tcp/127.0.0.1:7447']
robots:
- id: rx160l
  model: RX160L
  base:
    xyz: [-1.0, -3.6, 0.0]
    yaw_deg: 90.0
  camera:
    id: cam1
    width: 640
    height: 480
    hfov_range_deg: [8.0, 60.0]
    focus_range_m: [0.5, 20.0]
    freed:
      camera_id: 1
      destinations: ['127.0.0.1:40000']
- id: rx90
  model: RX90
  base:
    xyz: [1.4, -3.0, 0.6]
    yaw_deg: 90.0
  camera:
    id: cam2
    width: 640
    height: 480
    hfov_range_deg: [10.0, 60.0]
    focus_range_m: [0.5, 20.0]
    freed:
      camera_id: 2
      destinations: ['127.0.0.1:40000']
- id: rx160l_b
  model: RX160L
  base:
    xyz: [2.6, -3.6, 0.0]
    yaw_deg: 100.0
  camera:
    id: cam3
    width: 640
    height: 480
    hfov_range_deg: [8.0, 60.0]
    focus_range_m: [0.5, 20.0]
    freed:
      camera_id: 3
      destinations: ['127.0.0.1:40000']
- id: rx90_b
  model: RX90
  base:
    xyz: [-3.0, -2.8, 0.6]
    yaw_deg: 70.0
  camera:
    id: cam4
    width: 640
    height: 480
    hfov_range_deg: [10.0, 60.0]
    focus_range_m: [0.5, 20.0]
    freed:
      camera_id: 4
      destinations: ['127.0.0.1:40000']
overhead:
  box_m: [0.5, 0.35, 1.75]
  cameras:
  - id: overhead_left
    width: 640
    height: 480
    fx: 268.177
    fy: 268.206
    cx: 320.007
    cy: 240.086
    fps: 25
    dist: [-0.000271, -0.000243, 0.000146, 8.0e-06, 0.0]
    rvec: [0.057757, -2.863825, -0.309498]
    tvec: [-0.316852, -0.245771, 4.925032]
  - id: overhead_right
    width: 640
    height: 480
    fx: 268.67
    fy: 268.668
    cx: 320.078
    cy: 239.871
    fps: 25
    dist: [0.000376, 5.0e-06, -7.5e-05, 0.000104, 0.0]
    rvec: [0.017233, 2.86365, 0.280888]
    tvec: [0.308547, -0.180357, 4.895774]
presenter:
  height_m: 1.78
  build: 1.0
  shirt_rgb: [0.15, 0.25, 0.6]
  trousers_rgb: [0.15, 0.15, 0.18]
rundown_file: deploy/rundowns/sample_show_4cams.yaml
data_dir: data
sim: {scenario: demo_show, lockstep: false, renderer: auto, seed: 0, loop: true}
api: {host: 127.0.0.1, port: 8000}
services:
- {name: sim, kind: sim}
- name: tracker_cam1
  kind: person_tracker
  params: {camera: cam1, auto_redetect: false, ego_motion: true}
- name: tracker_cam2
  kind: person_tracker
  params: {camera: cam2, auto_redetect: false, ego_motion: true}
- {name: overhead, kind: overhead_tracker, params: {learn_at: [0.0, 0.5, 0.0]}}
- {name: handover, kind: handover}
- name: controller_rx160l
  kind: robot_controller
  params: {robot: rx160l}
- name: controller_rx90
  kind: robot_controller
  params: {robot: rx90}
- name: tracker_cam3
  kind: person_tracker
  params: {camera: cam3, auto_redetect: false, ego_motion: true}
- name: tracker_cam4
  kind: person_tracker
  params: {camera: cam4, auto_redetect: false, ego_motion: true}
- name: controller_rx160l_b
  kind: robot_controller
  params: {robot: rx160l_b}
- name: controller_rx90_b
  kind: robot_controller
  params: {robot: rx90_b}
- {name: rundown, kind: rundown, params: {take_first: true}}
- {name: api, kind: api}
