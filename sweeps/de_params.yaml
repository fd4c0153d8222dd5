# F x CR x population for DE and the hybrid, under S2 (broadband disturbance).
description: DE parameters
base_config: ../configs/gimbal/two_axis.yaml
solvers: [de, hybrid]
scenarios: [S2]
trajectories: [circular]
seeds: 5
simulation: {duration_s: 8.0}
axes:
  - {param: params.F, values: [0.5, 0.8, 0.9], solvers: [de]}
  - {param: params.CR, values: [0.3, 0.9], solvers: [de]}
  - {param: params.de.F, values: [0.5, 0.8, 0.9], solvers: [hybrid]}
  - {param: params.de.CR, values: [0.3, 0.9], solvers: [hybrid]}
  - {param: solver.pop_size, values: [20, 50]}
chunk_size: 128
