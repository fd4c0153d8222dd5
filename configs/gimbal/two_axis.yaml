# Two-axis gimbal of the study: example geometry of docs/conventions.md (the geometry of the
# shared reference targets) and the paper's hardware (Table 1).
#
# Sources: [T1] paper Table 1 (components, rates, algorithm parameters);
#          [DS]  FAULHABER DC-Micromotors data sheet, series 2232 ... SR, winding 012 SR
#                (12 V).  This offline build could not open the current sheet: the values
#                are as recalled from the published sheet and CHECKED for consistency:
#                  - mechanical time constant R J / k_M^2 = 4.09 * 3.8e-7 / 0.016^2
#                    = 6.1 ms, the sheet's 6 ms (the old 0.38 g cm^2 / 13.6 mNm/A gave
#                    0.84 ms: a transcription slip);
#                  - back-EMF 1.68 mV/rpm = 16.0e-3 V s/rad = k_M (SI identity);
#                  - neighbour of the family: the 13 mm 1331 ... SR sheet (public copy,
#                    paperzz.com "3,2 mNm DC-Micromotors") lists J = 0.71 g cm^2,
#                    R_th1/R_th2 = 6/25 K/W, tau_w1/tau_w2 = 5/190 s: a 22 mm rotor of
#                    3.8 g cm^2 with 5/20 K/W and 9/500 s is the right order;
#                [DSP] FAULHABER product index (public copy, vdocuments.us "DC-Motors"):
#                      "2232 ... SR Precious Metal Commutation 10 mNm" rated torque;
#          [E]   engineering estimate (no published value for this build);
#          [D]   derived from the values above (formula given).
gimbal:
  joints:
    - {name: azimuth,   axis: [0, 0, 1], origin: [0.0, 0.0, 0.0],   limits_deg: [-170, 170]}
    - {name: elevation, axis: [0, 1, 0], origin: [0.03, 0.0, 0.05], limits_deg: [-45, 90]}
  camera: {origin: [0.02, 0.0, 0.01], los: [1, 0, 0], up: [0, 0, 1]}

hardware:
  motor:                              # [T1] Faulhaber 2232U012S
    model: Faulhaber 2232U012S
    nominal_voltage_V: 12.0           # [DS]
    resistance_ohm: 4.09              # [DS] terminal resistance at 22 C
    inductance_H: 1.78e-4             # [DS] rotor inductance 178 uH
    torque_constant_Nm_per_A: 0.016   # [DS] k_M 16.0 mNm/A
    back_emf_V_s_per_rad: 0.016       # [DS] k_E 1.68 mV/rpm = 16.0e-3 V s/rad
    rotor_inertia_kg_m2: 3.8e-7       # [DS] 3.8 g cm^2 (was 3.8e-8: a slip, see above)
    no_load_current_A: 0.018          # [DS] I_0 18 mA (friction torque k_M I_0 = 0.29 mNm)
    rated_current_A: 0.64             # [D] rated torque 10 mNm [DSP] / k_M + I_0; the
                                      # two-node limit below allows 0.84 A at 25 C ambient
    thermal_resistance_winding_housing_K_per_W: 5.0    # [DS] R_th1
    thermal_resistance_housing_ambient_K_per_W: 20.0   # [DS] R_th2
    thermal_time_constant_winding_s: 9.0               # [DS] tau_w1
    thermal_time_constant_housing_s: 500.0             # [DS] tau_w2
    max_winding_temperature_C: 125.0                   # [DS] rotor/winding max. permissible
  gearhead:                           # [T1] 14:1 gearhead
    ratio: 14.0                       # [T1]
    efficiency: 0.8                   # [E] typical planetary stage efficiency
    backlash_deg: 1.0                 # [E] typical no-load backlash of small planetary heads
  encoder:                            # [T1] US Digital E8P, 4096 CPR
    model: US Digital E8P
    cpr: 4096                         # [T1]
    quadrature: 4                     # [E] x4 decoding on the Teensy
    side: motor                       # [E] encoder on the motor shaft
    noise_counts: 0.0                 # [E] ideal quantiser (reconstructed at mid-count)
    delay_s: 0.0                      # [E] read at the start of each control period
  driver:                             # [T1] Pololu G2 High-Power Motor Driver 18v17
    model: Pololu G2 High-Power Motor Driver 18v17
    supply_V: 12.0                    # [T1] 12 V supply (motor nominal voltage)
    current_limit_A: 17.0             # Pololu: 17 A continuous rating of the 18v17 (the
                                      # driver's limit; the motor's is rated_current_A)
  ambient_temperature_C: 25.0         # [E] laboratory
  microcontroller: Teensy 4.1 (ARM Cortex-M7 @ 600 MHz)   # [T1]
  control_rate_hz: 1000               # [T1]
  serial_baud: 1000000                # [T1] USB serial at 1 Mbps

# The controller the runs above use, written out: the paper's cascaded PI on the motor
# encoder with the default gains (components/controller.py DEFAULT_GAINS, chosen by a
# measured grid on this plant; not tuned to a paper figure).  These are the values a
# config without this section also runs: results are bit-identical.
controller:
  kind: cascaded_pi
  predictor: hold                     # the setpoint held between 50 Hz IK updates (the paper's)
  predictor_params: {alpha: 0.5, beta: 0.2, tracking_index: 1.0}   # read by alpha_beta / kalman only
  computation_delay_s: 0.0            # voltage applied in the period the sensors are read
  source: "default gains (components/controller.py DEFAULT_GAINS, grid-chosen on this plant)"
  gains:                              # per joint: azimuth, elevation
    kp_pos: [50.0, 50.0]              # 1/s, position loop
    ki_pos: [50.0, 50.0]              # 1/s^2
    kp_vel: [1.0, 1.0]                # V s/rad, velocity loop
    ki_vel: [10.0, 10.0]              # V/rad
    k_ff: [1.0, 1.0]                  # rate feed-forward (fraction)
    k_emf: [1.0, 1.0]                 # back-EMF compensation (fraction)
    vel_filter_hz: [150.0, 150.0]     # Hz, velocity estimate filter
    omega_max: [4.0, 4.0]             # rad/s at the load, rate command limit
    v_max: [12.0, 12.0]               # V, voltage limit (the 12 V supply)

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
    damping_Nm_s_per_rad: 2.0e-3      # [E] ~2 % of critical on the reflected rotor inertia
                                      # N^2 J_m = 7.4e-5 kg m^2 (contact mode sqrt(k/N^2 J_m)
                                      # = 636 rad/s = 101 Hz, inside the control band)
  gravity_m_s2: [0.0, 0.0, -9.81]     # standard gravity, base z up (docs/conventions.md#frames)
  base_motion:
    kind: none                        # fixed base; 'sinusoid' for a moving platform
  substeps: 10                        # h = 0.1 ms at 1 kHz; the contact is implicit
                                      # (components/backlash.py) and converged: mean/max LOS
                                      # error and electrical energy within 1 % of 160
                                      # sub-steps, also for a light rotor (3.8e-8) with a
                                      # 10x stiffer mesh (reports/benchmarks/sim.md,
                                      # tests/test_convergence.py)
