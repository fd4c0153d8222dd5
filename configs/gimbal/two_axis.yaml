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
