# The sample show for deploy/studio-4robots.yaml (cam1–cam4).
id: sample_show_4cams
name: Evening news (sample)
description: Wide opener, presenter left and right of the graphics, a close-up, and a cued wide close.
loop: false
scenes:
- id: centre
  name: Opener, presenter centred
  duration_s: 15
  transition_s: 2.0
  cameras:
    cam1:
      roi: [0.42, 0.3, 0.58, 0.48]
      target_height: 0.16
      balance: {x: 50, y: 50, pan: 60, tilt: 60}
    cam2:
      roi: [0.42, 0.3, 0.58, 0.48]
      target_height: 0.2
    cam3:
      roi: [0.42, 0.3, 0.58, 0.48]
      target_height: 0.16
      balance: {x: 50, y: 50, pan: 60, tilt: 60}
    cam4:
      roi: [0.42, 0.3, 0.58, 0.48]
      target_height: 0.2
- id: left_third
  name: Presenter on the left third, graphics on the right
  duration_s: 20
  transition_s: 1.5
  cameras:
    cam1:
      roi: [0.24, 0.32, 0.42, 0.48]
      target_height: 0.22
    cam2:
      roi: [0.24, 0.32, 0.42, 0.48]
      target_height: 0.22
    cam3:
      roi: [0.24, 0.32, 0.42, 0.48]
      target_height: 0.22
    cam4:
      roi: [0.24, 0.32, 0.42, 0.48]
      target_height: 0.22
- id: right_third
  name: Presenter on the right third, graphics on the left
  duration_s: 20
  transition_s: 1.5
  cameras:
    cam1:
      roi: [0.58, 0.32, 0.76, 0.48]
      target_height: 0.22
    cam2:
      roi: [0.58, 0.32, 0.76, 0.48]
      target_height: 0.22
    cam3:
      roi: [0.58, 0.32, 0.76, 0.48]
      target_height: 0.22
    cam4:
      roi: [0.58, 0.32, 0.76, 0.48]
      target_height: 0.22
- id: close_up
  name: Close-up for the headline
  duration_s: 15
  transition_s: 2.5
  cameras:
    cam1:
      roi: [0.43, 0.52, 0.57, 0.68]
      target_height: 0.42
      balance: {x: 40, y: 40, pan: 35, tilt: 35}
    cam2:
      roi: [0.4, 0.4, 0.6, 0.56]
      target_height: 0.3
    cam3:
      roi: [0.43, 0.52, 0.57, 0.68]
      target_height: 0.42
      balance: {x: 40, y: 40, pan: 35, tilt: 35}
    cam4:
      roi: [0.4, 0.4, 0.6, 0.56]
      target_height: 0.3
- id: wide_close
  name: Wide close, held viewing angle (manual cue)
  transition_s: 3.0
  cameras:
    cam1:
      roi: [0.4, 0.28, 0.6, 0.46]
      target_height: 0.14
    cam2:
      roi: [0.4, 0.28, 0.6, 0.46]
      target_height: 0.16
      control_mode: hold_angle
      viewing_angle_deg: 0.0
      focus_mode: fixed
      focus_m: 4.0
    cam3:
      roi: [0.4, 0.28, 0.6, 0.46]
      target_height: 0.14
    cam4:
      roi: [0.4, 0.28, 0.6, 0.46]
      target_height: 0.16
      control_mode: hold_angle
      viewing_angle_deg: 0.0
      focus_mode: fixed
      focus_m: 4.0
