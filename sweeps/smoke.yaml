# A tiny sweep for tests and a first look: two solvers, one scenario, 0.2 s runs.
description: smoke test of the sweep machinery
base_config: ../configs/gimbal/two_axis.yaml
solvers: [analytic, hybrid]
scenarios: [S1]
trajectories: [circular]
seeds: 2
simulation: {duration_s: 0.2}
axes:
  - {param: params.de.F, values: [0.5, 0.8]}
chunk_size: 4
