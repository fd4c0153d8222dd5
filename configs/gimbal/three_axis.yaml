# Three-axis yaw–roll–pitch gimbal (the paper's "three-degree-of-freedom" variant).
# Yaw about base +z, roll about the yaw frame's +x, pitch about the roll frame's +y;
# small offsets between the axes, camera LOS +x.  Hardware as the two-axis build.
# Geometry values are an engineering example [E], not a measured build.
gimbal:
  joints:
    - {name: yaw,   axis: [0, 0, 1], origin: [0.0, 0.0, 0.0],   limits_deg: [-170, 170]}
    - {name: roll,  axis: [1, 0, 0], origin: [0.02, 0.0, 0.06], limits_deg: [-30, 30]}
    - {name: pitch, axis: [0, 1, 0], origin: [0.01, 0.0, 0.02], limits_deg: [-45, 90]}
  camera: {origin: [0.02, 0.0, 0.01], los: [1, 0, 0], up: [0, 0, 1]}
