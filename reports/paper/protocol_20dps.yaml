description: 20 deg/s + impulse protocol (paper design, simulator)
base_config: ../../configs/gimbal/two_axis.yaml
solvers:
- hybrid
scenarios:
- none
- S3
trajectories:
- moving20
seeds: 8
simulation:
  duration_s: 8.0
  ik_rate_hz: 50
chunk_size: 16
