# Run-down of the full-stack test (tests/integration): manual cues only, so every take is the test's.
id: integration_show
name: Full-stack test show
scenes:
  - id: left
    name: Presenter on the left third
    transition_s: 1.0
    cameras:
      cam1: {roi: [0.24, 0.30, 0.42, 0.50], target_height: 0.20}
      cam2: {roi: [0.24, 0.30, 0.42, 0.50], target_height: 0.20}
  - id: right
    name: Presenter on the right third
    transition_s: 1.0
    cameras:
      cam1: {roi: [0.58, 0.30, 0.76, 0.50], target_height: 0.20}
      cam2: {roi: [0.58, 0.30, 0.76, 0.50], target_height: 0.20}
