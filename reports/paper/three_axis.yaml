description: paper protocol on the three-axis gimbal
base_config: ../../configs/gimbal/three_axis.yaml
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
- circular
- sinusoidal
- step
- moving45
seeds: 3
simulation:
  duration_s: 8.0
  ik_rate_hz: 50
  prediction: none
  delay_steps: 0
chunk_size: 128
