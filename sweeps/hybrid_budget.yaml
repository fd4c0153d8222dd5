# Generations and seed spread of the hybrid (as published: no polish).
description: hybrid budget
base_config: ../configs/gimbal/two_axis.yaml
solvers: [hybrid]
scenarios: [S1, S2]
trajectories: [circular, moving45]
seeds: 5
simulation: {duration_s: 8.0}
axes:
  - {param: solver.generations, values: [5, 12, 25]}
  - {param: params.spread, log_range: [0.001, 0.1, 3]}
  - {param: solver.polish_steps, values: [0]}
chunk_size: 128
