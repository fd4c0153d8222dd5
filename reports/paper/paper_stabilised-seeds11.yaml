description: 'The paper''s protocol (8 s, IK at 50 Hz, S1-S3, every solver) on the
  stabilised design (configs/gimbal/two_axis_stabilised.yaml: direct drive, 20-bit
  axis encoder, payload gyro, 4 kHz stabilised controller), plus the undisturbed case;
  reproduce runs it with enough seeds per cell (11) for its Holm-adjusted solver comparison
  to reach 5 %.

  '
base_config: ../../configs/gimbal/two_axis_stabilised.yaml
solvers:
- fabrik
- de
- hybrid
- pso
- ga
scenarios:
- none
- S1
- S2
- S3
trajectories:
- circular
- moving45
seeds: 11
simulation:
  duration_s: 8.0
  ik_rate_hz: 50
chunk_size: 128
