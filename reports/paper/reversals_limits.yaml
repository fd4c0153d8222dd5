description: abrupt reversals and targets near the joint limits (paper design)
base_config: ../../configs/gimbal/two_axis.yaml
solvers:
- fabrik
- de
- hybrid
- pso
- ga
scenarios:
- S1
- S2
- S3
trajectories:
- moving20
- moving45
- near_limits
seeds: 3
simulation:
  duration_s: 8.0
  ik_rate_hz: 50
  prediction: none
  delay_steps: 0
chunk_size: 128
