# The paper protocol (sweeps/paper.yaml: the same solvers, scenarios, trajectories, seeds,
# 8 s runs at 1 kHz with IK at 50 Hz) on the three-axis yaw-roll-pitch gimbal
# (configs/gimbal/three_axis.yaml), for the claim "relative algorithm performances remain
# consistent [on 2 and 3 DOF]" (paper section 3.3; studies/workspace_claims.py pairs
# each run with its two-axis twin by solver, scenario, trajectory and seed).
description: paper protocol on the three-axis gimbal
base_config: ../configs/gimbal/three_axis.yaml
solvers: [fabrik, de, hybrid, pso, ga]
scenarios: [S1, S2, S3]
trajectories: [circular, sinusoidal, step, moving45]
seeds: 3
simulation: {duration_s: 8.0, ik_rate_hz: 50, prediction: none, delay_steps: 0}
chunk_size: 128
