# Which terms dominate the closed-loop LOS error: one term removed at a time (zip mode).
# The analytic IK isolates the control side (the hybrid's own IK error is < 1e-6 rad).
# Rows: 1 default; 2 no backlash; 3 encoder on the load; 4 IK at 1 kHz; 5 constant-velocity
# prediction of the reference; 6 all of 2-5.  Scenarios none, S1-S3 give the disturbances' share.
description: error budget
base_config: ../configs/gimbal/two_axis.yaml
solvers: [analytic]
scenarios: [none, S1, S2, S3]
trajectories: [circular]
seeds: 4
simulation: {duration_s: 8.0}
mode: zip
axes:
  - {param: hardware.gearhead.backlash_deg, values: [1.0, 0.0, 1.0, 1.0, 1.0, 0.0]}
  - {param: hardware.encoder.side, values: [motor, motor, load, motor, motor, load]}
  - {param: sim.ik_rate_hz, values: [50, 50, 50, 1000, 50, 1000]}
  - {param: controller.predictor, values: [hold, hold, hold, hold, constant_velocity, constant_velocity]}
chunk_size: 32
