description: paper design on a moving base
base_config: ../../configs/gimbal/two_axis.yaml
solvers:
- hybrid
scenarios:
- S1
- S2
- S3
trajectories:
- circular
seeds: 8
simulation:
  duration_s: 8.0
axes:
- param: plant.base_motion.kind
  values:
  - vehicle
  - ship
  - multirotor
  - fixed_wing
chunk_size: 96
