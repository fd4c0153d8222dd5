# The paper's simulation protocol (Tables 1-3): every solver x S1-S3 x trajectories x seeds,
# 8 s runs at 1 kHz with IK at 50 Hz.  `gimbal-jax reproduce --seeds N` runs it with N seeds.
description: paper protocol
base_config: ../configs/gimbal/two_axis.yaml
solvers: [fabrik, de, hybrid, pso, ga]
scenarios: [S1, S2, S3]
trajectories: [circular, sinusoidal, step, moving45]
seeds: 3
simulation: {duration_s: 8.0, ik_rate_hz: 50, prediction: none, delay_steps: 0}
chunk_size: 128
