# Two-axis gimbal of the study: example geometry of DESIGN.md (the geometry of the
# shared reference targets) and the paper's hardware (Table 1).
#
# Sources: [T1] paper Table 1 (components, rates, algorithm parameters);
#          [DS]  Faulhaber 2232 ... SR series data sheet, variant 012 (12 V).  The values
#                were transcribed from the manufacturer's published data, not re-checked
#                against the current sheet in this offline build: treat them as ESTIMATES
#                until verified on the bench;
#          [E]   engineering estimate (no published value for this build).
gimbal:
  joints:
    - {name: azimuth,   axis: [0, 0, 1], origin: [0.0, 0.0, 0.0],   limits_deg: [-170, 170]}
    - {name: elevation, axis: [0, 1, 0], origin: [0.03, 0.0, 0.05], limits_deg: [-45, 90]}
  camera: {origin: [0.02, 0.0, 0.01], los: [1, 0, 0], up: [0, 0, 1]}

hardware:
  motor:                              # [T1] Faulhaber 2232U012S
    model: Faulhaber 2232U012S
    nominal_voltage_V: 12.0           # [DS]
    resistance_ohm: 4.09              # [DS] terminal resistance (estimate)
    inductance_H: 1.3e-4              # [DS] rotor inductance 130 uH (estimate)
    torque_constant_Nm_per_A: 0.0136  # [DS] 13.6 mNm/A (estimate)
    back_emf_V_s_per_rad: 0.0136      # [DS] 1.43 mV/rpm = 0.0136 V s/rad (estimate)
    rotor_inertia_kg_m2: 3.8e-8       # [DS] 0.38 g cm^2 (estimate)
    no_load_current_A: 0.006          # [DS] (estimate)
  gearhead:                           # [T1] 14:1 gearhead
    ratio: 14.0                       # [T1]
    efficiency: 0.8                   # [E] typical planetary stage efficiency
    backlash_deg: 1.0                 # [E] typical no-load backlash of small planetary heads
  encoder:                            # [T1] US Digital E8P, 4096 CPR
    model: US Digital E8P
    cpr: 4096                         # [T1]
    quadrature: 4                     # [E] x4 decoding on the Teensy
    side: motor                       # [E] encoder on the motor shaft
    noise_counts: 0.0
  driver:                             # [T1] Pololu G2 High-Power Motor Driver 18v17
    model: Pololu G2 High-Power Motor Driver 18v17
    supply_V: 12.0                    # [T1] 12 V supply (motor nominal voltage)
    current_limit_A: 17.0             # Pololu: 17 A continuous rating of the 18v17
  microcontroller: Teensy 4.1 (ARM Cortex-M7 @ 600 MHz)   # [T1]
  control_rate_hz: 1000               # [T1]
  serial_baud: 1000000                # [T1] USB serial at 1 Mbps

# Plant model (gimbal_jax.config.plant): rigid bodies, losses, environment.  No
# measured build exists, so every value here is an engineering estimate [E].
plant:
  bodies:                             # one per joint, in the joint's frame (after rotation)
    - mass_kg: 0.35                   # [E] aluminium yoke + elevation motor/gearhead/encoder
      com_m: [0.015, 0.0, 0.03]       # [E] yoke COM, between azimuth axis and elevation motor
      inertia_kg_m2: [6.0e-4, 5.0e-4, 4.0e-4, 0.0, 0.0, 0.0]   # [E] Ixx Iyy Izz Ixy Ixz Iyz about COM
    - mass_kg: 0.25                   # [E] small camera + mount
      com_m: [0.005, 0.0, 0.002]      # [E] residual imbalance of a few mm (gravity torque ~12 mN m)
      inertia_kg_m2: [1.5e-4, 2.5e-4, 2.5e-4, 0.0, 0.0, 0.0]   # [E] ~5x5x8 cm, 0.25 kg box
  friction:
    viscous_Nm_s_per_rad: 1.0e-3      # [E] bearings + grease, load side
    coulomb_Nm: 4.0e-3                # [E] bearing/seal/cable drag, load side (~1 % of stall torque at the load)
    stribeck_Nm: 0.0                  # [E] off: no breakaway data
    stribeck_velocity_rad_s: 0.01     # [E] typical Stribeck speed when enabled
    smooth: false                     # sign() friction (set true for gradients)
    smooth_width_rad_s: 1.0e-3        # [E] tanh width when smooth
  backlash:                           # width: hardware.gearhead.backlash_deg
    stiffness_Nm_per_rad: 30.0        # [E] torsional stiffness of a 22 mm planetary head at its output
    damping_Nm_s_per_rad: 2.0e-3      # [E] ~7 % of critical on the reflected rotor inertia N^2 J_m
  gravity_m_s2: [0.0, 0.0, -9.81]     # standard gravity, base z up (DESIGN.md)
  base_motion:
    kind: none                        # fixed base; 'sinusoid' for a moving platform
  substeps: 10                        # h = 0.1 ms at 1 kHz: h*omega_n ~ 0.2 for the contact mode;
                                      # NOT converged for the backlash rattle (LOS error grows to
                                      # ~1.7x at 160): reports/benchmarks/sim.md, convergence
                                      # (stability needs < 2); measured in tests/test_plant.py
