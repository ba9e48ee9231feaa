# The sample show for deploy/studio-1robot.yaml (cam1 only).
id: sample_show_1cam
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
- id: left_third
  name: Presenter on the left third, graphics on the right
  duration_s: 20
  transition_s: 1.5
  cameras:
    cam1:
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
- id: close_up
  name: Close-up for the headline
  duration_s: 15
  transition_s: 2.5
  cameras:
    cam1:
      roi: [0.43, 0.52, 0.57, 0.68]
      target_height: 0.42
      balance: {x: 40, y: 40, pan: 35, tilt: 35}
- id: wide_close
  name: Wide close, held viewing angle (manual cue)
  transition_s: 3.0
  cameras:
    cam1:
      roi: [0.4, 0.28, 0.6, 0.46]
      target_height: 0.14
