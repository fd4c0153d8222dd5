# The smallest complete config: only the gimbal section (the example geometry of docs/conventions.md).
# Every other section takes its defaults.
gimbal:
  joints:
    - {name: azimuth,   axis: [0, 0, 1], origin: [0.0, 0.0, 0.0],   limits_deg: [-170, 170]}
    - {name: elevation, axis: [0, 1, 0], origin: [0.03, 0.0, 0.05], limits_deg: [-45, 90]}
  camera: {origin: [0.02, 0.0, 0.01], los: [1, 0, 0]}
