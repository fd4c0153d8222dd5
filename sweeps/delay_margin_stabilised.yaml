# The stabilised design with one more control period of computation delay than its
# nominal one (issue 28: "still stable with +1 control period of delay").  Run by
# `gimbal-jax reproduce` (the "moving base" section's targets).
description: stabilised design, nominal and +1 period of delay
base_config: ../configs/gimbal/two_axis_stabilised.yaml
solvers: [hybrid]
scenarios: [S1, S3]
trajectories: [circular]
seeds: 4
simulation: {duration_s: 8.0}
axes:
  - {param: controller.computation_delay_s, values: [2.5e-4, 5.0e-4]}
