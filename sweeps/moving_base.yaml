# The paper design on a moving base (issue 28): each shipped base-motion profile
# (gimbal_jax/data/base_profiles/) under S1-S3, hybrid IK at 50 Hz, the paper's 8 s runs.
# Run by `gimbal-jax reproduce` (the "moving base" section); alone:
# `gimbal-jax sweep sweeps/moving_base.yaml --out runs/moving_base`
description: paper design on a moving base
base_config: ../configs/gimbal/two_axis.yaml
solvers: [hybrid]
scenarios: [S1, S2, S3]
trajectories: [circular]
seeds: 8
simulation: {duration_s: 8.0}
axes:
  - {param: plant.base_motion.kind, values: [vehicle, ship, multirotor, fixed_wing]}
chunk_size: 96
