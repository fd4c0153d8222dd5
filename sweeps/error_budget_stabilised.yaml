description: >
  Error budget of the stabilised design: one element of the design taken back at a
  time (analytic IK, circular target, 4 seeds, 8 s).  Rows, in order: as designed;
  a 1 deg free play at the axis (a gearhead's backlash); the paper's encoder
  resolution (4096 x 4 counts) on the axis; the setpoint held between IK updates;
  no rate/acceleration feed-forward; no gravity/friction feed-forward.
base_config: ../configs/gimbal/two_axis_stabilised.yaml
solvers: [analytic]
scenarios: [none, S1, S2, S3]
trajectories: [circular]
seeds: 4
simulation: {duration_s: 8.0}
mode: zip
axes:
  - {param: plant.backlash_width, values: [0.0, 0.017453, 0.0, 0.0, 0.0, 0.0]}
  - {param: plant.encoder_counts_per_rev, values: [1048576, 1048576, 16384, 1048576, 1048576, 1048576]}
  - {param: sim.prediction, values: [constant_acceleration, constant_acceleration, constant_acceleration, hold, constant_acceleration, constant_acceleration]}
  - {param: gains.k_ff, values: [1.0, 1.0, 1.0, 1.0, 0.0, 1.0]}
  - {param: gains.k_acc, values: [1.0, 1.0, 1.0, 1.0, 0.0, 1.0]}
  - {param: gains.k_grav, values: [1.0, 1.0, 1.0, 1.0, 1.0, 0.0]}
  - {param: gains.k_fric, values: [1.0, 1.0, 1.0, 1.0, 1.0, 0.0]}
chunk_size: 48
