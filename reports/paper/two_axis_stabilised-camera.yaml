# Two-axis gimbal, STABILISED variant: the paper's geometry and payload
# (two_axis.yaml) on a hardware set built for inertial stabilisation, with the
# stabilised controller (components/stabilised.py).  No such build was measured: it
# is a documented, physically plausible design.  What each change buys is measured
# as error-budget rows by `gimbal-jax reproduce` (reports/paper/report.md).
#
# The changes against the paper's hardware, and why (Hilkert, "Inertially
# stabilized platform technology", IEEE Control Systems Magazine 28(1), 2008):
#   1. direct drive instead of a 14:1 gearhead: no backlash and no gear compliance
#      between the motor and the payload gyro (the paper hardware's 1 deg free play
#      and its ~100 Hz contact mode are what limit its loop);
#   2. a 20-bit absolute encoder on the axis instead of a 4096-CPR encoder on the
#      motor: the controller sees the load angle itself, to 6 urad;
#   3. a low-noise MEMS rate gyro on the payload (the rate loop's sensor);
#   4. the control loop at 4 kHz on the same Teensy 4.1 (600 MHz; a 5-10 kHz inner
#      loop fits, issue 12), with one period of computation delay modelled.
#
# Sources: [T1] paper Table 1; [DS] manufacturer data sheet, values as recalled in
# this offline build (the sheet could not be opened; consistency checks given);
# [E] engineering estimate with its reasoning; [D] derived (formula given).
gimbal:
  joints:
    - {name: azimuth,   axis: [0, 0, 1], origin: [0.0, 0.0, 0.0],   limits_deg: [-170, 170]}
    - {name: elevation, axis: [0, 1, 0], origin: [0.03, 0.0, 0.05], limits_deg: [-45, 90]}
  camera: {origin: [0.02, 0.0, 0.01], los: [1, 0, 0], up: [0, 0, 1]}

hardware:
  motor:                              # 40 mm-class direct-drive brushless gimbal motor
    model: direct-drive BLDC gimbal motor, 4108 class (FOC-driven as a DC torque motor)
    nominal_voltage_V: 12.0           # [E] 3S-4S class winding
    resistance_ohm: 10.0              # [E] phase-to-phase, high-turn gimbal winding (8-15 Ohm)
    inductance_H: 1.5e-3              # [E] L/R = 0.15 ms, below the 0.25 ms control period
    torque_constant_Nm_per_A: 0.30    # [E] k_t = k_e (SI); stall 12 V/10 Ohm * 0.30 = 0.36 N m,
                                      # 3.6x the largest disturbance (S3, 0.10 N m)
    back_emf_V_s_per_rad: 0.30        # [E] = k_t (SI identity)
    rotor_inertia_kg_m2: 2.2e-5       # [E] outer rotor ~40 g at r ~21 mm: m r^2 = 1.8e-5
    no_load_current_A: 0.01           # [E] bearing + cogging drag k_t I_0 = 3 mN m
    rated_current_A: 0.69             # [D] the two-node limit of the thermal data below:
                                      # 100 K over (3 + 12) K/W with R hot-corrected to 125 C
                                      # (components/thermal.rated_current) = 0.69 A
    thermal_resistance_winding_housing_K_per_W: 3.0    # [E] large open stator
    thermal_resistance_housing_ambient_K_per_W: 12.0   # [E]
    thermal_time_constant_winding_s: 20.0              # [E]
    thermal_time_constant_housing_s: 600.0             # [E]
    max_winding_temperature_C: 125.0                   # [E] class-F enamel with margin
    cogging_Nm: 0.002                 # [E] low-cogging gimbal winding (1-3 mN m class)
    cogging_periods_per_rev: 84       # [D] 12 slots / 14 poles: lcm(12, 14) = 84 per turn
  gearhead:                           # none: direct drive
    ratio: 1.0
    efficiency: 1.0
    backlash_deg: 0.0
  encoder:                            # on the axis (load side)
    model: RLS AksIM-2 20-bit absolute (off-axis) encoder
    cpr: 262144                       # [DS] 2^20 counts per turn = cpr * quadrature
    quadrature: 4
    side: load
    noise_counts: 0.5                 # [E] about one count peak-to-peak
    delay_s: 0.0                      # [E] read at the start of each control period
    eccentricity_arcsec: 10.0         # [E] once-per-turn residual after the encoder's
                                      # self-calibration (off-axis ring on a real shaft)
  gyro:                               # payload rate gyro, one per axis (the rate loop's sensor)
    present: true
    model: Analog Devices ADXRS290 class (low-noise MEMS pitch/roll gyroscope)
    noise_density_deg_s_rthz: 0.004   # [DS] "ultralow noise 0.004 deg/s/sqrt(Hz)"
    bias_deg_s: 0.05                  # [E] residual after the start-up zero-rate calibration
    bias_random_walk_deg_s_rts: 1.0e-4  # [E] in-run drift (bias instability ~20 deg/h class)
    bandwidth_hz: 380.0               # [DS] the widest selectable low-pass setting
    full_scale_deg_s: 100.0           # [DS] +-100 deg/s (moving45's 45 deg/s fits)
    resolution_deg_s: 0.005           # [DS] 200 LSB per deg/s
    delay_s: 2.5e-4                   # [E] one sample of data age (read over SPI after
                                      # data-ready), on top of the 380 Hz filter's lag
    misalignment_deg: 0.5             # [E] per axis: part placement and board mounting
    scale_factor_error: 0.01          # [E] 1 % residual after a one-point calibration
    g_sensitivity_deg_s_per_g: 0.01   # [E] MEMS linear-acceleration sensitivity
  base_imu:                           # the platform's IMU: base rate and attitude for the
    present: true                     # inertial hold and the gravity feed-forward
    model: Analog Devices ADIS16470 class (tactical MEMS IMU)
    noise_density_deg_s_rthz: 0.0057  # [DS] angular random walk 0.34 deg/sqrt(h)
    bias_deg_s: 0.01                  # [E] residual after alignment (in-run stability 8 deg/h [DS])
    bias_random_walk_deg_s_rts: 1.0e-4  # [E]
    bandwidth_hz: 550.0               # [DS]
    full_scale_deg_s: 2000.0          # [DS]
    resolution_deg_s: 1.5e-6          # [DS] 32-bit burst output
    delay_s: 1.0e-3                   # [E] data-ready to the gimbal controller (SPI / bus)
    attitude_error_deg: 0.1           # [E] an aided AHRS, per axis
  tracker: {kind: camera, frame_rate_hz: 60.0, latency_frames: 1}
  driver:
    model: field-oriented BLDC driver (SimpleFOC / ODrive class)
    supply_V: 12.0                    # [T1] the paper's 12 V supply
    current_limit_A: 5.0              # [E]
  ambient_temperature_C: 25.0         # [E] laboratory
  microcontroller: Teensy 4.1 (ARM Cortex-M7 @ 600 MHz)   # [T1]
  control_rate_hz: 4000               # [E] 4 kHz control loop (IK still at the paper's 50 Hz)
  serial_baud: 1000000                # [T1]

controller:
  kind: stabilised
  predictor: constant_acceleration    # second-order extrapolation between 50 Hz IK updates
  computation_delay_s: 2.5e-4         # [E] one control period: sensors read, voltage applied
                                      # at the next period's start
  source: "tuned by gimbal-jax tune sweeps/tune_stabilised.yaml --out reports/tune (reports/tune/tuned.yaml: the same gains, tests/test_tune_margins.py checks it; copied by hand, no command writes them here): the linearised loop with the 400 Hz structural mode and the gyro's sample delay, under GM >= 6 dB / PM >= 40 deg on the nominal plant and its 8 +-20 % corners and stability with one more period of delay. Sine sweep through the nonlinear simulator (1 V probe, every unmodelled term on): azimuth GM 10.6 dB / PM 52 deg, elevation 9.8 dB / 62 deg (linear model 10.5 / 44, 9.8 / 43: the sweep's extra phase is the Coulomb friction's damping). Before the friction feed-forward moved off the rate command (components/stabilised.py, C3) the same loop measured 5.6 / 36 and 4.1 / 39 (0.3 V probe); the hand-cut gains shipped before, kp_rate 650/714, ki_rate 28700/71000, kp_pos 143.4/86.3, ki_pos 3602/1678, had 1.5-1.8x less LOS error under S2 and were unstable with +1 period in a linear corner"
  # The gains not listed keep the design rule of sim/controller.default_stab_gains
  # (feed-forward on, reference governor, limits); the tuner starts from that rule too.
  gains:                              # per joint: azimuth, elevation
    kp_pos: [106.275, 64.7953]
    ki_pos: [2430.08, 1037.97]
    kp_rate: [331.526, 386.666]
    ki_rate: [15155.3, 41986.1]

plant:
  bodies:                             # the payload of two_axis.yaml (same yoke and camera) [E]
    - mass_kg: 0.35
      com_m: [0.015, 0.0, 0.03]
      inertia_kg_m2: [6.0e-4, 5.0e-4, 4.0e-4, 0.0, 0.0, 0.0]
    - mass_kg: 0.25
      com_m: [0.005, 0.0, 0.002]
      inertia_kg_m2: [1.5e-4, 2.5e-4, 2.5e-4, 0.0, 0.0, 0.0]
  friction:                           # load bearings as two_axis.yaml [E]
    viscous_Nm_s_per_rad: 1.0e-3
    coulomb_Nm: 4.0e-3
    stribeck_Nm: 0.0
    stribeck_velocity_rad_s: 0.01
    smooth: false
    smooth_width_rad_s: 1.0e-3
  backlash:                           # no free play: the rotor-to-payload coupling (shaft, hub)
    stiffness_Nm_per_rad: 10000.0      # [E] 10 mm steel shaft ~30 mm long: G J_p / l = 2.6e3;
                                      # a short hub is stiffer: 1e4 (mode ~3.5 kHz with the
                                      # rotor, above the loop's Nyquist frequency)
    damping_Nm_s_per_rad: 2.0e-2      # [E] ~2 % of critical on the rotor: 0.04 sqrt(k J_r)
  gravity_m_s2: [0.0, 0.0, -9.81]
  base_motion:                        # none: the paper's fixed base; a profile name
    kind: none                        # (vehicle, ship, multirotor, fixed_wing) moves it
  structural_mode:                    # yoke mode between motor and payload/gyro
    present: true
    frequency_hz: 400.0               # [E] 150-400 Hz is typical of a small yoke; the
                                      # tuned loop is unstable below ~300 Hz at this
                                      # damping (measured: 250 Hz limit-cycles). At 400 Hz
                                      # the mode costs 3.4 dB of gain margin (linear model
                                      # 14.2 -> 10.8 dB azimuth) and the margins hold
                                      # without a notch filter (none in the controller)
    damping_ratio: 0.02               # [E] 0.01-0.03 of a bolted aluminium yoke
  cable:                              # flex harness across each axis
    stiffness_Nm_per_rad: 0.01        # [E] a flat flex cable in a service loop
    hysteresis_Nm: 0.001              # [E]
  substeps: 16                        # h = 15.6 us at 4 kHz: within the 1 % contract of 16x finer
                                      # sub-steps (bench sim: 16 vs 256 mean 0.55 %, max 0.31 %,
                                      # energy 0.10 %; 8 vs 128 was 1.16 % on the mean)
