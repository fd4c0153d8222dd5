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

# Plant model (gimbal_jax.config.plant); no measured build, all engineering estimates [E].
plant:
  bodies:                             # one per joint, in the joint's frame (after rotation)
    - mass_kg: 0.40                   # [E] yaw fork + roll motor
      com_m: [0.01, 0.0, 0.035]       # [E]
      inertia_kg_m2: [7.0e-4, 6.0e-4, 4.5e-4, 0.0, 0.0, 0.0]   # [E] about COM
    - mass_kg: 0.20                   # [E] roll ring + pitch motor
      com_m: [0.01, 0.0, 0.015]       # [E]
      inertia_kg_m2: [2.0e-4, 1.5e-4, 1.8e-4, 0.0, 0.0, 0.0]   # [E] about COM
    - mass_kg: 0.25                   # [E] camera + mount, as two_axis.yaml
      com_m: [0.005, 0.0, 0.002]      # [E]
      inertia_kg_m2: [1.5e-4, 2.5e-4, 2.5e-4, 0.0, 0.0, 0.0]   # [E]
  friction:
    viscous_Nm_s_per_rad: 1.0e-3      # [E] as two_axis.yaml
    coulomb_Nm: 4.0e-3                # [E]
  backlash:
    stiffness_Nm_per_rad: 30.0        # [E] same gearheads as the two-axis build
    damping_Nm_s_per_rad: 2.0e-3      # [E]
  gravity_m_s2: [0.0, 0.0, -9.81]     # standard gravity
  substeps: 10                        # as two_axis.yaml
